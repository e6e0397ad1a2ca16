"""Batch sweeps: for each mission one NLP, then STPP_p for each p, a result file per case.

Each mission's STPP cases are one series (STPP_p warm-starts from the mission's NLP
and from STPP_{p-1}; the starts of every p share the workers,
:func:`auvplan.methods.stpp.method.solve_series`), the results written in order of p. The two
methods check each other: when an STPP plan is faster than the NLP beyond its
discretisation error, the NLP is solved again from that plan and the
summary and the NLP file say so (``resolved_from_plan``). Missions are independent
and run in parallel with ``jobs`` > 1 (forked processes) or on a Dask cluster
(``scheduler``). Every case is deterministic, so the results do not depend on how they
were scheduled. A failed case is recorded and the
sweep goes on. With ``resume``, a case whose result file exists and was made from the
same inputs (the SHA-256 of the resolved mission, the settings and p, stored in the
file as ``input_hash``) is read instead of solved.
"""
from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py

from auvplan.config.loader import Mission, with_overrides
from auvplan.numerics import interrupt
from auvplan.numerics.parallel import map_forked
from auvplan.outputs.hdf5 import read_result, write_result

COLUMNS = ("mission", "p", "final_time", "ratio_to_nlp", "status", "time_s", "file",
           "message", "resolved_from", "first_final_time")
#: The case of a mission's NLP (the other cases are the p of STPP_p).
NLP_CASE = "nlp"


@dataclass
class SweepRow:
    """One case of a sweep: a mission's NLP (``p`` = :data:`NLP_CASE`) or its STPP_p.

    Attributes
    ----------
    mission : str
    p : int or str
    final_time : float
        T, s (NaN where the case did not converge).
    ratio_to_nlp : float
        T over the NLP's T.
    status : str
    time_s : float
        The case's wall time, s.
    file : str
        Its result file ("" where none was written).
    message : str
        ``reused``, an error, a re-solve's note.
    resolved_from : str
        The NLP case: the plan it was solved again from (``stpp5``), if any.
    first_final_time : float
        The NLP case: T before that re-solve, s.
    """

    mission: str
    p: int | str
    final_time: float
    ratio_to_nlp: float
    status: str
    time_s: float
    file: str
    message: str = ""
    resolved_from: str = ""
    first_final_time: float = float("nan")

    @property
    def is_nlp(self) -> bool:
        """The row of the mission's NLP."""
        return self.p == NLP_CASE

    def to_dict(self) -> dict:
        """The row as ``summary.csv`` and ``auvplan sweep --json`` give it (the re-solve's
        keys only where there was one).
        """
        out = dataclasses.asdict(self)
        if not self.resolved_from:
            del out["resolved_from"], out["first_final_time"]
        return out


def case_hash(mission: Mission, p) -> str:
    """SHA-256 of everything a case's result depends on: the resolved mission (vehicle,
    boundary states, every NLP and STPP setting) and the case.
    """
    return hashlib.sha256(f"{mission.to_yaml()}|case={p}".encode()).hexdigest()


def case_path(outdir, mission: Mission, p) -> Path:
    """The result file of a case in ``outdir``: ``<mission>-nlp.h5`` for the NLP (p =
    "nlp"), ``<mission>-stpp<p>.h5`` for STPP_p.
    """
    name = NLP_CASE if p == NLP_CASE else f"stpp{p}"
    return Path(outdir) / f"{mission.name}-{name}.h5"


def _reusable(path: Path, digest: str):
    if not path.exists():
        return None
    try:
        with h5py.File(path, "r") as fh:
            if fh.attrs.get("input_hash") != digest:
                return None
        result = read_result(path)
    except Exception:  # unreadable or stale: solve again
        return None
    return result if result.converged else None


def _row(mission, p, result, wall, path, nlp_T, message="") -> SweepRow:
    T = result.final_time if result is not None and result.converged else float("nan")
    return SweepRow(mission=mission.name, p=NLP_CASE if p is None else p, final_time=T,
                    ratio_to_nlp=T / nlp_T if nlp_T == nlp_T and nlp_T else float("nan"),
                    status=result.status if result is not None else "error",
                    time_s=round(wall, 3), file=str(path), message=message)


def mission_cases(mission: Mission, switches, outdir, resume=False, progress=None,
                  inner_jobs=None):
    """Run one mission's NLP and STPP_p cases; returns their summary rows.

    ``inner_jobs`` (processes for the starts of each solve) replaces the mission's
    ``nlp.jobs`` and ``stpp.jobs`` when given: 1 where missions already run in
    parallel.
    """
    from auvplan.methods.nlp.method import solve_nlp

    say = progress or (lambda msg: None)
    outdir = Path(outdir)
    rows = []
    path = case_path(outdir, mission, NLP_CASE)
    digest = case_hash(mission, NLP_CASE)
    t0 = time.perf_counter()
    nlp = _reusable(path, digest) if resume else None
    reused = nlp is not None
    try:
        if nlp is None:
            nlp = solve_nlp(mission, with_overrides(mission.nlp, jobs=inner_jobs))
            write_result(path, nlp, {"input_hash": digest})
        message = "reused" if reused else ""
    except Exception as exc:  # record and go on, unless it is a signal in disguise
        interrupt.check()
        nlp, message = None, f"{type(exc).__name__}: {exc}"
    nlp_T = nlp.final_time if nlp is not None and nlp.converged else float("nan")
    rows.append(_row(mission, None, nlp, time.perf_counter() - t0, path, nlp_T, message))
    say(f"{mission.name}: NLP {rows[-1].status}")
    plans = []
    if nlp is None or not nlp.converged:
        for p in switches:
            rows.append(_row(mission, p, None, 0.0, "", nlp_T,
                             "skipped: the mission's NLP did not converge"))
    else:
        rows += _stpp_cases(mission, switches, nlp, _Cases(outdir, resume, inner_jobs, say),
                            plans)
    beaten = plan_beating(nlp, plans) if nlp is not None and nlp.converged else None
    if beaten is not None:
        rows = _resolve_from_plan(mission, nlp, beaten, rows, outdir, say)
    return rows


@dataclass
class _Cases:
    """How a mission's cases are run: where, reusing what is there, with how many
    processes per solve, saying what.
    """

    outdir: Path
    resume: bool
    inner_jobs: int | None
    say: Callable


def _stpp_cases(mission, switches, nlp, how: _Cases, plans: list) -> list:
    """The STPP_p rows of a mission (its NLP converged), solved as one series (the
    starts of every p share the workers, :func:`auvplan.methods.stpp.method.solve_series`);
    each result is written as it comes. A case that fails is recorded and the rest are
    solved as a new series (without that p's result as a start). Converged plans are
    appended to ``plans``.
    """
    from auvplan.methods.stpp.method import solve_series

    outdir, resume, inner_jobs, say = how.outdir, how.resume, how.inner_jobs, how.say
    nlp_T = nlp.final_time

    known, paths, digests = {}, {}, {}
    for p in switches:
        paths[p] = case_path(outdir, mission, p)
        digests[p] = case_hash(mission, p)
        result = _reusable(paths[p], digests[p]) if resume else None
        if result is not None:
            known[p] = result
    settings = with_overrides(mission.stpp, jobs=inner_jobs)
    rows, remaining, previous = [], list(switches), None
    while remaining:
        t0 = time.perf_counter()
        try:
            for result in solve_series(mission, remaining, settings, nlp=nlp,
                                       previous=previous, known=known):
                p = remaining[0]
                if p not in known:
                    write_result(paths[p], result, {"input_hash": digests[p]})
                remaining.pop(0)
                rows.append(_row(mission, p, result, time.perf_counter() - t0, paths[p],
                                 nlp_T, "reused" if p in known else ""))
                say(f"{mission.name}: STPP_{p} {rows[-1].status}")
                t0 = time.perf_counter()
                previous = result if result.converged else None
                if previous is not None:
                    plans.append(previous)
        except Exception as exc:  # record and go on, unless it is a signal in disguise
            interrupt.check()
            p = remaining.pop(0)
            rows.append(_row(mission, p, None, time.perf_counter() - t0, paths[p], nlp_T,
                             f"{type(exc).__name__}: {exc}"))
            say(f"{mission.name}: STPP_{p} error")
            previous = None
    return rows


def plan_beating(nlp, plans):
    """The fastest plan that beats the NLP beyond its discretisation error, or None.

    Every STPP_p plan is feasible for the continuous problem, so the continuous optimum
    is at most its T; the NLP's T may exceed it by its discretisation error only
    (:func:`auvplan.methods.nlp.method.time_slack`). A plan faster than that shows that the NLP
    sits in a worse local optimum.
    """
    from auvplan.methods.nlp.method import time_slack

    best = min(plans, key=lambda r: r.final_time, default=None)
    if best is None or nlp.final_time <= best.final_time * (1 + time_slack(nlp)):
        return None
    return best


def _resolve_from_plan(mission, nlp, plan, rows, outdir, say):
    """Solve the mission's NLP again from ``plan``; keep it if it is better, and record
    what happened in the summary rows and the NLP file.
    """
    from auvplan.methods.nlp.method import solve_nlp

    say(f"{mission.name}: STPP_{plan.switches} (T = {plan.final_time:.6f}) beats the NLP "
        f"(T = {nlp.final_time:.6f}): solving the NLP again from that plan")
    t0 = time.perf_counter()
    again = solve_nlp(mission, plan=plan, default_starts_too=False)
    wall = time.perf_counter() - t0
    path = case_path(outdir, mission, NLP_CASE)
    note = (f"re-solved from the STPP_{plan.switches} plan: T {nlp.final_time:.6f} -> "
            f"{again.final_time:.6f}" if again.converged else
            f"re-solve from the STPP_{plan.switches} plan did not converge "
            f"({again.status}); the first NLP is kept")
    if again.converged and again.final_time < nlp.final_time:
        again.warnings = list(again.warnings) + [note]
        write_result(path, again, {"input_hash": case_hash(mission, NLP_CASE),
                                   "resolved_from_plan": f"stpp{plan.switches}"})
        nlp_T = again.final_time
        for r in rows:
            if r.is_nlp:
                r.final_time, r.time_s = nlp_T, round(r.time_s + wall, 3)
                r.message, r.ratio_to_nlp = note, 1.0
                r.resolved_from, r.first_final_time = f"stpp{plan.switches}", nlp.final_time
            elif r.final_time == r.final_time:
                r.ratio_to_nlp = r.final_time / nlp_T
    else:
        for r in rows:
            if r.is_nlp:
                r.message = note
    say(f"{mission.name}: {note}")
    return rows


def _worker(args):
    return mission_cases(*args, inner_jobs=1)  # missions in parallel: one process each


def _complete(mission, switches, outdir) -> bool:
    """Whether every case of a mission has a reusable result in ``outdir`` (its NLP
    and every STPP_p; ``--resume``).
    """
    return all(_reusable(case_path(outdir, mission, case), case_hash(mission, case))
               is not None for case in [NLP_CASE, *switches])


def run_sweep(missions, switches, outdir, jobs=1, resume=False, scheduler=None,
              progress=None):
    """Run every mission's cases; returns all summary rows (missions in order).

    Parameters
    ----------
    missions : list of Mission
    switches : list of int
    outdir : path
    jobs : int
        Processes on this machine (missions in parallel).
    resume : bool
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:port``); needs ``auvplan[cluster]``.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    tasks = [(m, list(switches), str(outdir), resume) for m in missions]
    if scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            from auvplan.config.errors import ConfigError

            raise ConfigError("--scheduler needs Dask: pip install 'auvplan[cluster]'") \
                from None
        with Client(scheduler) as client:
            futures = client.map(_worker, tasks, pure=False)
            results = client.gather(futures)
    else:
        # with --resume a mission whose every case is reusable takes no process, and
        # a single mission left to solve runs here with its own workers for the
        # starts (not one process of a pool that has nothing else to do)
        pending = [i for i, t in enumerate(tasks)
                   if not (resume and _complete(t[0], switches, outdir))]
        solved = {}
        if jobs > 1 and len(pending) > 1:
            solved = dict(zip(pending, map_forked(_worker, [tasks[i] for i in pending],
                                                  jobs)))
        results = []
        for i, t in enumerate(tasks, 1):
            if i - 1 in solved:
                results.append(solved[i - 1])
                continue
            say = None if progress is None else (
                lambda msg, i=i: progress(f"[mission {i}/{len(tasks)}] {msg}"))
            results.append(mission_cases(*t, progress=say))
    rows = [r for rs in results for r in rs]
    write_summary(rows, outdir)
    return rows


def write_summary(rows, outdir):
    """``summary.csv`` and ``summary.png`` (T against p, the NLP bound dashed)."""
    from auvplan.outputs.hdf5 import write_csv
    from auvplan.outputs.plots import summary_axes

    outdir = Path(outdir)
    write_csv(outdir / "summary.csv", [r.to_dict() for r in rows], COLUMNS)
    fig, ax = summary_axes()
    for name in dict.fromkeys(r.mission for r in rows):
        mine = [r for r in rows if r.mission == name]
        pts = [(r.p, r.final_time) for r in mine if not r.is_nlp
               and r.final_time == r.final_time]
        line = ax.plot([p for p, _ in pts], [t for _, t in pts], "o-", label=name)[0]
        nlp = [r.final_time for r in mine if r.is_nlp]
        if nlp and nlp[0] == nlp[0]:
            ax.axhline(nlp[0], color=line.get_color(), ls="--", lw=1)
    ax.set_xlabel("number of switching times p")
    ax.set_ylabel("final time T (s)")
    ax.set_title("STPP_p final time; dashed: NLP bound")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(outdir / "summary.png", dpi=110)
    return fig


def format_table(rows) -> str:
    """The summary as a plain-text table."""
    head = f"{'mission':<20} {'p':>4} {'T (s)':>11} {'T/T_NLP':>8} {'status':<14} {'time (s)':>8}"
    out = [head, "-" * len(head)]
    for r in rows:
        T = f"{r.final_time:.6f}" if r.final_time == r.final_time else "-"
        ratio = f"{r.ratio_to_nlp:.4f}" if r.ratio_to_nlp == r.ratio_to_nlp else "-"
        out.append(f"{r.mission:<20} {str(r.p):>4} {T:>11} {ratio:>8} "
                   f"{r.status:<14} {r.time_s:>8.1f}")
    return "\n".join(out)


def parse_switches(text: str) -> list:
    """'1-6' or '1,3,5' -> a sorted list of switch counts, each checked by the
    declaration of ``stpp.switches``; ``ValueError`` otherwise.
    """
    from auvplan.config.settings import check_value

    out = set()
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            lo, hi = int(a), int(b)
            if lo > hi:
                raise ValueError(text)
            out.update(range(lo, hi + 1))
        else:
            out.add(int(part))
    if not out:
        raise ValueError(text)
    for p in out:
        check_value("stpp", "switches", p)
    return sorted(out)


__all__ = ["SweepRow", "run_sweep", "mission_cases", "parse_switches", "format_table"]
