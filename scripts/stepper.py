"""Benchmark: STPP's integrations with SciPy's DOP853 stepped from Python against the
same method stepped in C (auvplan/dop853.c), side by side in one process.

    python scripts/stepper.py [--p 3] [missions ...]      (default: configs/suite)

For each mission: its default NLP (solved once), then every start of STPP_p solved
one after another in this process, once with each stepper (the right-hand side is the
same compiled CasADi kernel in both; only the stepping differs). Prints per mission
and stepper the wall time of the starts, their Ipopt iterations and the best T, and
the relative change of every start's T between the two (the steppers agree to
rounding, and Ipopt's path may amplify rounding: docs/performance.md).
"""
import argparse
import glob
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from auvplan.config.loader import load_mission, with_overrides  # noqa: E402
from auvplan.methods.nlp.method import solve_nlp  # noqa: E402
from auvplan.methods.stpp import method as M  # noqa: E402
from auvplan.methods.stpp import warmstart as ws  # noqa: E402
from auvplan.model.legs import arcs_per_leg  # noqa: E402
from auvplan.model.problem import Problem  # noqa: E402
from auvplan.numerics import dop853  # noqa: E402


def starts_of(mission, nlp, p):
    """(problem, settings, bound, starts) of STPP_p as
    :class:`auvplan.methods.stpp.method.StppMethod` builds them without a previous plan.
    """
    settings = M.case_settings(with_overrides(mission.stpp, jobs=1), p)
    problem = Problem.from_mission(mission)
    structure = ws.segment_legs(nlp.time, nlp.control, problem.tau_min, problem.tau_max,
                                arcs_per_leg(problem, p), M.nlp_leg_ends(nlp))
    starts = M.starts_of(nlp, problem, p, settings, None, structure)
    bound = M.DOMINATED_FACTOR * problem.time_weight * nlp.final_time
    return problem, settings, bound, starts


def run(system, problem, settings, bound, p, starts):
    task = M.StartTask(system, problem, p, settings, settings.ramp, bound)
    t0 = time.perf_counter()
    records = [M.solve_start(task, s) for s in starts]
    return time.perf_counter() - t0, records


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("missions", nargs="*")
    ap.add_argument("--p", type=int, default=3)
    args = ap.parse_args()
    files = args.missions or sorted(glob.glob("configs/suite/*.yaml"))
    print("| mission | stepper | wall (s) | iterations | best T (s) | largest T change |")
    print("|---|---|---|---|---|---|")
    totals = {"scipy": 0.0, "c": 0.0}
    for f in files:
        mission = load_mission(f)
        nlp = solve_nlp(mission, mission.nlp)
        problem, settings, bound, starts = starts_of(mission, nlp, args.p)
        compiled = M.auv_system(problem)
        scipy_side = M.auv_system(problem)
        scipy_side.integrate_arc = dop853._Dop853Fallback(scipy_side._arc)
        scipy_side.integrate_ramp = dop853._Dop853Fallback(scipy_side._ramp)
        run(compiled, problem, settings, bound, args.p, starts[:1])  # load the kernels
        out = {}
        for name, system in (("scipy", scipy_side), ("c", compiled)):
            out[name] = run(system, problem, settings, bound, args.p, starts)
            totals[name] += out[name][0]
        change = max(abs(a.final_time - b.final_time) / b.final_time
                     for a, b in zip(out["c"][1], out["scipy"][1], strict=True))
        for name in ("scipy", "c"):
            wall, recs = out[name]
            best = min(r.final_time for r in recs if r.converged)
            print(f"| {mission.name} | {name} | {wall:.2f} | "
                  f"{sum(r.iterations for r in recs)} | {best:.6f} | "
                  f"{change:.1e} |", flush=True)
    print(f"\ntotal: SciPy-stepped {totals['scipy']:.1f} s, C-stepped {totals['c']:.1f} s "
          f"({totals['c'] / totals['scipy']:.2f} x)")


if __name__ == "__main__":
    main()
