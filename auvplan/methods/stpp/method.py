"""STPP_p, the method (docs/methods.md, "STPP_p").

p switching times, constant thrust on each of the p + 1 arcs: the small NLP of
:mod:`.program`, solved from several deterministic starts (:mod:`.warmstart`), each
in the phases of :mod:`.start`; the best converged start is kept, its state limits
checked on a dense re-flight, and the plan re-flown.

:class:`StppMethod` is the method object; :func:`solve_stpp` and
:func:`solve_series` are its functional forms from a mission.
"""
from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from auvplan.config.errors import ConfigError
from auvplan.config.loader import Mission, StppSettings
from auvplan.methods.base import Method, Progress, quiet
from auvplan.methods.result import CONVERGED, Leg, NlpResult, StppResult
from auvplan.methods.stpp import warmstart as ws
from auvplan.methods.stpp.program import (  # noqa: F401 (the method's public names)
    DOMINATED_FACTOR,
    STALL_WINDOW,
    _StppExactProblem,
    _StppProblem,
    auv_system,
    exact_applies,
    exact_hessian,
    ipopt_options,
    search_stalled,
    variable_scale,
)
from auvplan.methods.stpp.shooting import ArcSystem, InvalidPoint, Shooting, Tolerances
from auvplan.methods.stpp.start import (  # noqa: F401 (the method's public names)
    POLISH_MAX_ITER,
    QUASI_NEWTON_FAILURES,
    Continuation,
    StartRecord,
    StartTask,
    path_samples,
    samples_of,
    solve_start,
)
from auvplan.methods.stpp.warmstart import StppStart
from auvplan.model.legs import Switches, arcs_per_leg, grid_leg_ends, leg_switches
from auvplan.model.problem import Problem
from auvplan.numerics.flight import STATE_TOLERANCE, dense_violation, fly_legs
from auvplan.numerics.parallel import ForkedPool, Scheduler
from auvplan.solvers.ipopt import load

#: Re-solves with twice the path samples when the dense re-flight breaks a limit.
PATH_REFINEMENTS = 2
#: Points per arc of the dense re-flight that checks the limits.
CHECK_POINTS_PER_ARC = 400
#: Variants of the NLP's structure (the bang-bang one) kept among the starts of a
#: continued STPP_p, before the splits of the plan of p - 1 (docs/methods.md, "The
#: splits of the previous plan").
CONTINUED_VARIANTS = 1
#: Starts whose objectives agree to this (relative) reached the same optimum: among
#: them the best converged wins (:func:`best_converged`).
TIE = 1e-9


def split_name(rank: int) -> str:
    """The name of the continuation start that splits the arc of ``rank`` (0: the
    best-ranked, ``from-p-1``; then ``from-p-1:2``, ``from-p-1:3``, ...).
    """
    return "from-p-1" if rank == 0 else f"from-p-1:{rank + 1}"


def case_settings(settings: StppSettings, p: Switches) -> StppSettings:
    """The settings of STPP_p: ``switches`` p, or ``leg_switches`` for per-leg counts."""
    if np.ndim(p) == 0:
        return settings.model_copy(update={"switches": int(p), "leg_switches": None})  # type: ignore[arg-type]
    return settings.model_copy(update={"leg_switches": tuple(int(q) for q in p)})  # type: ignore[union-attr]


def switches_of(settings: StppSettings) -> Switches:
    """The p a settings section asks for: ``leg_switches`` (a tuple) where given, else
    ``switches``.
    """
    return tuple(settings.leg_switches) if settings.leg_switches else settings.switches


def nlp_leg_ends(nlp: NlpResult) -> np.ndarray:
    """The grid index of every leg's ends of an NLP result (0 and N for one leg)."""
    return grid_leg_ends([leg.nodes for leg in nlp.legs], len(nlp.control))


def best_converged(records: Sequence[StartRecord]) -> StartRecord:
    """The winner among converged start records (docs/methods.md, "STPP_p").

    The smallest objective; of the starts within :data:`TIE` of it (the same optimum,
    reached to the last digits Ipopt resolves), one that ended ``optimal`` before one
    at the acceptable level, then the smallest constraint violation (on the paper
    mission with a 0.5 s thruster lag, STPP_2 has three starts within 2e-12 of each
    other at its optimum, the smallest T acceptable with the largest violation).

    Parameters
    ----------
    records : sequence of StartRecord
        At least one.

    Returns
    -------
    StartRecord
    """
    lowest = min(r.objective for r in records)
    tied = [r for r in records if r.objective <= lowest + TIE * max(abs(lowest), 1.0)]
    return min(tied, key=lambda r: (r.status != "optimal", r.constraint_violation))


def starts_of(nlp: NlpResult, problem: Problem, p: Switches, settings: StppSettings,
              previous: StppResult | None, structure: tuple) -> list[StppStart]:
    """The starts of STPP_p, in order. ``structure`` is the NLP control's segmentation
    into p + 1 pieces (:func:`.warmstart.segment`'s durations and thrusts), computed
    once per p of a series.
    """
    lo, hi = problem.tau_min, problem.tau_max
    durations, thrusts = structure
    out = [StppStart("nlp-structure", durations, thrusts)] + ws.variants(
        durations, thrusts, lo, hi, max(settings.starts - 1, 0), settings.seed)
    out = out[: max(settings.starts, 1)]
    one_less = tuple(q - 1 for q in leg_switches(problem, p))
    if (previous is not None and previous.converged and min(one_less) >= 0
            and leg_switches(problem, previous.switches) == one_less):
        # the continuation (docs/methods.md, "The splits of the previous plan"): the
        # NLP's structure and its bang-bang variant, then the plan of p - 1 with one
        # arc split, the starts - 1 best-ranked arcs, one start each, in place of the
        # perturbed variants (which fill in where that plan has fewer arcs)
        splits = [StppStart(split_name(rank), d, t) for rank, (d, t) in enumerate(
            ws.split_arcs_legs(previous.durations, previous.thrusts,
                               ws.NlpControl(nlp.time, nlp.control, nlp_leg_ends(nlp)),
                               lo, hi, tuple(q + 1 for q in one_less), len(out) - 1))]
        head = 1 + CONTINUED_VARIANTS
        fill = max(len(out) - head - len(splits), 0)
        out = out[:head] + splits + out[head:head + fill]
    ramp = settings.ramp
    if ramp > 0.0:  # make room for the ramps: each junction takes S from its arcs
        fixed = []
        for start in out:
            dd = start.durations.copy()
            dd[:-1] -= ramp / 2
            dd[1:] -= ramp / 2
            fixed.append(StppStart(start.name, np.maximum(dd, 0.0), start.thrusts))
        out = fixed
    return out


def _check_settings(problem: Problem, settings: StppSettings) -> None:
    """What STPP does not implement, as a one-line error on the mission's file."""
    source = problem.mission.source if problem.mission is not None else None
    rated = bool(np.any(np.isfinite(problem.rate_limit)))
    if rated and settings.ramp > 0:
        raise ConfigError("a vehicle with a rate_limit makes its own ramps (change over "
                          "rate); give ramp 0", file=source or None, key="stpp.ramp")
    if rated and not problem.is_time_optimal:
        raise ConfigError("the energy objective is not implemented with rate-limited "
                          "thrusters in STPP (the NLP takes it)", file=source or None,
                          key="objective")
    if settings.ramp > 0 and not problem.is_time_optimal:
        raise ConfigError("the energy objective is not implemented with ramps (use "
                          "ramp 0)", file=source or None, key="stpp.ramp")


def warm_start_nlp(problem: Problem, settings: StppSettings,
                   progress: Progress) -> NlpResult:
    """The NLP whose switching structure seeds the starts: on its first stable grid,
    or on ``settings.warm_nodes`` intervals.
    """
    # Pyomo loads only here: not for a plan from an NLP file
    from auvplan.config.loader import with_overrides
    from auvplan.methods.nlp.method import NlpMethod

    mission = problem.require_mission()
    if settings.warm_nodes is None:  # the first stable grid of the automatic NLP
        progress("solving the NLP on its first stable grid for the switching structure")
        nlp = NlpMethod(first_level_only=True).solve(problem, mission.nlp)
    else:
        progress(f"solving the NLP on N = {settings.warm_nodes} for the switching "
                 f"structure")
        nlp = NlpMethod().solve(problem, with_overrides(mission.nlp,
                                                        refine=(settings.warm_nodes,)))
    if not nlp.converged:
        progress(f"warning: the warm-start NLP did not converge ({nlp.status})")
    return nlp


def _infeasible(problem: Problem, p: Switches, settings: StppSettings,
                reason: str) -> StppResult:
    """STPP_p of a mission that cannot be flown (the NLP's reason): no start tried."""
    n_u = len(problem.tau_min)
    mission = problem.require_mission()
    return StppResult(
        status="infeasible", final_time=float("nan"), switches=p, durations=np.zeros(0),
        thrusts=np.zeros((0, n_u)), ramp=settings.ramp, terminal_error=float("nan"),
        time=np.zeros(1), state=np.asarray(problem.chi0, float)[None],
        control=np.zeros((1, n_u)), starts=[],
        initial_guess={"name": "", "durations": np.zeros(0), "thrusts": np.zeros((0, n_u))},
        diagnosis=reason, mission=mission, inputs=mission.inputs)


@dataclass
class _Case:
    """One STPP_p of a series: its task, the starts submitted so far and their
    records.
    """

    p: Switches
    task: StartTask
    submitted: dict[str, StppStart] = field(default_factory=dict)
    records: dict[str, StartRecord] = field(default_factory=dict)
    order: list[str] | None = None   # the start names in their final order, once known

    def complete(self) -> bool:
        return self.order is not None and all(n in self.records for n in self.order)


def _run_start(tasks: dict, item: tuple) -> StartRecord:
    """A worker's job: one start of one p (the tasks are inherited through fork)."""
    p, start = item
    return solve_start(tasks[p], start)


class StppMethod(Method):
    """STPP_p: p switching times, constant thrust on each arc.

    Parameters
    ----------
    nlp : NlpResult, optional
        An NLP solution of the same mission whose control seeds the starts. Without
        it, the NLP is solved on its first stable grid (or ``settings.warm_nodes``).
    previous : StppResult, optional
        A solution with p - 1 switches: after the NLP's structure, the starts are that
        plan with one arc split (``from-p-1``, ``from-p-1:2``, ..., the arcs ranked by
        :func:`.warmstart.split_arcs`). Without it (and p > 1 the same for every leg),
        :meth:`solve` solves STPP_1 ... STPP_p-1 first, each continued so by the next:
        the result is the one ``auvplan sweep`` gives for p.
    """

    name = "stpp"

    def __init__(self, nlp: NlpResult | None = None, previous: StppResult | None = None):
        self.nlp = nlp
        self.previous = previous

    def solve(self, problem: Problem, settings: StppSettings | None = None,
              progress: Progress | None = None) -> StppResult:
        """Solve STPP_p, p = ``settings.switches`` (or ``leg_switches``).

        Parameters
        ----------
        problem : Problem
            Built from a mission (:meth:`Problem.from_mission`).
        settings : StppSettings, optional
            Defaults to the mission's ``stpp`` section.
        progress : callable, optional
            Called as ``progress(message)`` at each stage.

        Returns
        -------
        StppResult
        """
        settings = settings or problem.require_mission().stpp
        p = switches_of(settings)
        if isinstance(p, int) and p > 1 and self.previous is None:
            # the continuation of a sweep: STPP_1 ... STPP_p, each p's starts with the
            # plan of p - 1 among them, so that STPP_p is the sweep's (docs/methods.md,
            # "STPP_p")
            t0 = time.perf_counter()
            result = list(self.series(problem, range(1, p + 1), settings, progress))[-1]
            result.wall_time = time.perf_counter() - t0   # the whole continuation
            return result
        return next(iter(self.series(problem, [p], settings, progress)))

    def series(self, problem: Problem, switches: Iterable[Switches],
               settings: StppSettings | None = None, progress: Progress | None = None,
               known: dict | None = None) -> Iterator[StppResult]:
        """Solve STPP_p for several p, as :meth:`solve` would one after the other, with
        the starts of every p sharing the workers.

        The starts from the NLP's structure of every p (and its bang-bang variant) are
        queued from the beginning; the others (the ``from-p-1`` ones, or the perturbed
        variants where STPP_{p-1} did not converge) when STPP_{p-1} is done, ahead of
        the starts of larger p. Each start is deterministic, so every result is the one
        :meth:`solve` gives with ``previous`` the converged result for p - 1 (tested);
        the workers are just kept busy while the last starts of one p run.

        Parameters
        ----------
        problem : Problem
        switches : iterable of int or tuple of int
            The p, in the order the results are wanted (each p - 1 before p).
        settings : StppSettings, optional
            Defaults to the mission's ``stpp``; ``switches`` replaces its ``switches``.
        progress : callable, optional
        known : dict, optional
            p -> StppResult already available (e.g. read from a file): not solved,
            given back in its place, and the ``previous`` of p + 1 if it converged.

        Yields
        ------
        StppResult
            One per p, in order. ``wall_time`` is the time since the previous result
            (or the start): the times of a series add up to its wall time.
        """
        settings = settings or problem.require_mission().stpp
        known = dict(known or {})
        order = [int(np.squeeze(p)) if np.ndim(p) == 0
                 else tuple(int(q) for q in np.atleast_1d(p)) for p in switches]
        if all(p in known for p in order):
            yield from (known[p] for p in order)
            return
        yield from _Series(problem, settings, self.nlp, progress or quiet,
                           known).run(order, self.previous)


class _Series:
    """The STPP_p of several p, their starts scheduled on one pool of workers."""

    system: ArcSystem        # the vehicle's arcs, once the mission is known to be flyable
    structures: dict         # p -> the NLP's structure in p + 1 pieces
    scheduler: Scheduler

    def __init__(self, problem: Problem, settings: StppSettings, nlp: NlpResult | None,
                 progress: Progress, known: dict):
        self.t_last = time.perf_counter()   # the first result's time includes the NLP's
        _check_settings(problem, settings)
        self.problem, self.settings, self.say, self.known = problem, settings, progress, known
        self.nlp = nlp if nlp is not None else warm_start_nlp(problem, settings, progress)

    def run(self, order: list, previous: StppResult | None) -> Iterator[StppResult]:
        """The results in ``order``, each p continued from the converged p - 1."""
        nlp, problem, known = self.nlp, self.problem, self.known
        if nlp.status == "infeasible" and nlp.diagnosis:  # no plan can fly it: say why
            for p in order:
                yield known[p] if p in known else _infeasible(problem, p, self.settings,
                                                              nlp.diagnosis)
            return
        self.system = auv_system(problem)
        todo = [p for p in order if p not in known]
        # the dominated bound on the objective a T (minimum time only: with an energy
        # term the objective is not a time)
        bound = (DOMINATED_FACTOR * problem.time_weight * nlp.final_time
                 if nlp.converged and problem.is_time_optimal else None)
        cases = {p: _Case(p, StartTask(self.system, problem, p,
                                       case_settings(self.settings, p), self.settings.ramp,
                                       bound)) for p in todo}
        # the NLP's switching structure in p + 1 pieces for every p, one dynamic
        # programme
        self.structures = ws.segment_legs_for(
            nlp.time, nlp.control, problem.tau_min, problem.tau_max,
            {p: arcs_per_leg(problem, p) for p in todo}, nlp_leg_ends(nlp))
        n_starts = max(self.settings.starts, 1) * len(cases)
        tasks = {p: c.task for p, c in cases.items()}
        load()  # before the workers fork: each inherits Ipopt instead of loading it
        with ForkedPool(lambda item: _run_start(tasks, item), self.settings.jobs,
                        n_starts) as pool:
            self.scheduler = Scheduler(pool)
            for c in cases.values():
                self._push_independent(c)
            yield from self._results(order, cases, previous)

    def _push_independent(self, case: _Case) -> None:
        """The starts of a p that do not depend on p - 1: the NLP's structure and its
        bang-bang variant (the rest of the list is the splits of the plan of p - 1
        when it converges, the perturbed variants otherwise), and every start of a p
        that no plan of p - 1 can continue.
        """
        alone = starts_of(self.nlp, self.problem, case.p, case.task.settings, None,
                          self.structures[case.p])
        continued = min(leg_switches(self.problem, case.p)) >= 1
        self._push(case, alone[:1 + CONTINUED_VARIANTS] if continued else alone)

    def _push(self, case: _Case, starts: list[StppStart]) -> None:
        for rank, start in enumerate(starts):
            name = start.name
            if name in case.submitted and case.submitted[name].same_as(start):
                continue
            case.submitted[name] = start
            case.records.pop(name, None)
            # a p's splits of the previous plan first, best-ranked first; its other
            # starts farthest from a solution first (perturbed variants, the bang-bang
            # one, the NLP's structure: the long ones do not start last;
            # docs/performance.md, "The order of the starts")
            split = name.startswith("from-p-1")
            key = (case.p, 0 if split else 1, rank if split else -rank, name)
            self.scheduler.put(key, (case.p, start), (case, start))

    def _release(self, case: _Case, previous: StppResult | None) -> None:
        """The final start list of a case, once its previous result is known."""
        final = starts_of(self.nlp, self.problem, case.p, case.task.settings, previous,
                          self.structures[case.p])
        case.order = [s.name for s in final]
        self._push(case, final)

    def _results(self, order: list, cases: dict,
                 previous: StppResult | None) -> Iterator[StppResult]:
        index = 0  # order[index] is the next result to give
        while index < len(order):
            p = order[index]
            if p in self.known:
                result = self.known[p]
            else:
                case = cases[p]
                if case.order is None:
                    self._release(case, previous)
                if not case.complete():
                    self._collect()
                    continue
                result = _Finish(self, case).result(
                    [case.records[n] for n in case.order or ()])
            previous = result if result.converged else None
            self.t_last = time.perf_counter()
            index += 1
            yield result

    def _collect(self) -> None:
        """Wait for starts to finish and record those still wanted."""
        for (case, start), rec in self.scheduler.finished():
            if case.submitted.get(start.name) is start:
                case.records[start.name] = rec
                self.say(f"p = {case.p}, start {rec.name}: {rec.status}, T = "
                         f"{rec.final_time:.6f} s, {rec.iterations} iterations, "
                         f"{rec.wall_time:.1f} s")


class _Finish:
    """STPP_p's result from its starts' records: the best, its limits checked on a
    dense re-flight (solved again with more path samples where they are broken), the
    plan re-flown.
    """

    def __init__(self, series: _Series, case: _Case):
        self.series, self.case = series, case
        problem, settings = series.problem, case.task.settings
        self.problem, self.settings = problem, settings
        self.arcs = arcs_per_leg(problem, case.p)
        rated = np.any(np.isfinite(problem.rate_limit))
        self.sh = Shooting(series.system, problem.chi0, sum(self.arcs) - 1, settings.ramp,
                           Tolerances(settings.rtol, settings.atol),
                           initial=problem.initial_thrust if rated else None)

    def dense_violation(self, rec: StartRecord) -> float:
        """The largest violation of the state limits on a dense re-flight of a start's
        plan (:func:`auvplan.numerics.flight.dense_violation`,
        :data:`CHECK_POINTS_PER_ARC` per segment; 0 without limits, inf if the
        re-flight fails).
        """
        if not self.problem.path_limited:
            return 0.0
        sh = self.sh
        segments = [(d, ua, ub) for _, d, ua, ub in
                    sh.segments(sh.join(rec.durations, rec.thrusts, rec.ramps))]
        return dense_violation(self.problem, segments, sh.x0,
                               CHECK_POINTS_PER_ARC * len(segments), sh.rtol, sh.atol)[0]

    def best(self, records: list[StartRecord]) -> tuple[StartRecord, float]:
        """The winner and its dense violation of the state limits: state limits hold
        at the path samples; where the dense re-flight breaks them between samples,
        the best plan is solved again with twice the samples (the records grow by
        those solves).
        """
        converged = [r for r in records if r.converged]
        best = (best_converged(converged) if converged
                else min(records, key=lambda r: r.constraint_violation))
        samples = samples_of(self.settings, self.problem)
        broken = self.dense_violation(best)
        for _ in range(PATH_REFINEMENTS):
            if not best.converged or broken <= STATE_TOLERANCE["stpp"]:
                break
            samples *= 2
            self.series.say(f"p = {self.case.p}: the limits are broken by {broken:.1e} "
                            f"between the path samples; again with {samples} samples "
                            f"per arc")
            task = StartTask(self.series.system, self.problem, self.case.p,
                             self.settings.model_copy(update={"path_samples": samples}),
                             self.settings.ramp, None)
            rec = solve_start(task, StppStart(f"{best.name}+samples{samples}",
                                              best.durations, best.thrusts))
            records.append(rec)
            if not rec.converged:
                break
            best = rec
            broken = self.dense_violation(best)
        return best, broken

    def legs(self, z: np.ndarray, terminal_error: float) -> list[Leg]:
        """The :class:`~auvplan.methods.result.Leg` records of a plan: each leg ends
        after its last constant arc (a junction ramp after it belongs to the next leg);
        the waypoint misses from one re-flight
        (:func:`auvplan.numerics.flight.fly_legs`).
        """
        sh, arcs, problem = self.sh, self.arcs, self.problem
        segments = sh.segments(z)           # (start, duration, tau_a, tau_b)
        per_arc = 2 if (sh.initial is not None or sh.ramp > 0.0) else 1
        first = 1 if sh.initial is not None else 0      # the ramp from the initial thrust
        last_arcs = np.cumsum(arcs) - 1
        ends = [min(first + per_arc * int(a) + 1, len(segments)) for a in last_arcs]
        ends[-1] = len(segments)
        bounds = np.concatenate([[0.0], np.cumsum([seg[1] for seg in segments])])
        misses = np.full(len(arcs), np.nan)
        misses[-1] = terminal_error
        if len(arcs) > 1 and np.isfinite(terminal_error):
            states = fly_legs(problem.model, [seg[1:] for seg in segments], sh.x0, ends,
                              sh.rtol, sh.atol)
            misses[:-1] = problem.waypoint_miss(states[:-1])
        t = bounds[np.concatenate([[0], ends])]
        return [Leg(start=float(t[k]), duration=float(t[k + 1] - t[k]),
                    miss=float(misses[k]), switches=int(arcs[k] - 1))
                for k in range(len(arcs))]

    def result(self, records: list[StartRecord]) -> StppResult:
        """The result of the case from its starts' records."""
        problem, settings, sh = self.problem, self.settings, self.sh
        best, broken = self.best(records)
        z = sh.join(best.durations, best.thrusts, best.ramps)
        try:
            tt, xx, uu = sh.simulate(z)
            err = float(np.max(np.abs(xx[-1][:len(problem.chiT)] - problem.chiT)))
        except InvalidPoint:
            tt, xx = np.zeros(1), problem.chi0[None]
            uu, err = np.zeros((1, len(problem.tau_min))), float("inf")
        if not np.isfinite(err):
            broken = 0.0  # the terminal error reports the failed re-flight
        status = best.status if best.status != "dominated" else "not_converged"
        if status in CONVERGED and broken > STATE_TOLERANCE["stpp"]:
            status = "not_converged"   # never passed off as a plan that obeys the limits
        energy = (problem.energy(best.durations, best.thrusts)
                  if settings.ramp == 0 and best.ramps is None else float("nan"))
        mission = problem.require_mission()
        nlp = self.series.nlp
        return StppResult(
            status=status, final_time=best.final_time, switches=self.case.p,
            state_violation=broken, energy=energy, durations=np.asarray(best.durations),
            thrusts=np.asarray(best.thrusts), ramp=settings.ramp, ramps=best.ramps,
            terminal_error=err, time=tt, state=xx, control=uu,
            starts=[r.outcome() for r in records], legs=self.legs(z, err),
            initial_guess={"name": best.name, "durations": best.initial_durations,
                           "thrusts": best.initial_thrusts},
            iterations=best.iterations, terminal_multipliers=best.multipliers,
            nlp_final_time=nlp.final_time if nlp.converged else float("nan"),
            mission=mission, wall_time=time.perf_counter() - self.series.t_last,
            inputs=mission.inputs, options=self.options())

    def options(self) -> dict:
        """The solver options a result file records."""
        settings = self.settings
        exact = exact_hessian(settings, self.problem, settings.ramp)
        return {**{k: v for k, v in ipopt_options(settings, exact=exact).items()
                   if k not in ("print_level", "sb")},
                "rtol": settings.rtol, "atol": settings.atol,
                "search_rtol": settings.search_rtol, "search_tol": settings.search_tol,
                "starts": settings.starts, "seed": settings.seed}


def solve_stpp(mission: Mission, settings: StppSettings | None = None,
               nlp: NlpResult | None = None, previous: StppResult | None = None,
               progress: Progress | None = None) -> StppResult:
    """STPP_p of a mission: :meth:`StppMethod.solve` on its :class:`Problem`.

    Parameters
    ----------
    mission : Mission
    settings : StppSettings, optional
        Defaults to ``mission.stpp``; ``settings.switches`` is p.
    nlp, previous : optional
        As for :class:`StppMethod`.
    progress : callable, optional

    Returns
    -------
    StppResult
    """
    return StppMethod(nlp, previous).solve(Problem.from_mission(mission),
                                           settings or mission.stpp, progress)


def solve_series(mission: Mission, switches: Iterable[Switches],
                 settings: StppSettings | None = None, nlp: NlpResult | None = None,
                 previous: StppResult | None = None, progress: Progress | None = None,
                 known: dict | None = None) -> Iterator[StppResult]:
    """STPP_p of a mission for several p: :meth:`StppMethod.series`."""
    return StppMethod(nlp, previous).series(Problem.from_mission(mission), switches,
                                            settings or mission.stpp, progress, known)
