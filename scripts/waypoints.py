"""A mission through waypoints against the same legs flown stop and go.

    python scripts/waypoints.py [MISSION] [--switches P] [--out DIR] [--figure PNG]

MISSION (default ``configs/survey_lawnmower.yaml``) is planned in one NLP over its
legs (``auvplan nlp``, the default command, timed) and with STPP_P per leg from it;
then each leg alone, from rest at one waypoint to rest at the next (what chaining
single missions gives: the waypoint's free components as the plan's junction guesses,
:meth:`auvplan.model.problem.Problem.junctions`), each by the default NLP. Prints T per leg,
the totals and the saving; ``--figure`` writes the route figure (``auvplan plot``'s
plan view and depth profile) of the NLP and the STPP plan.
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", nargs="?", default=str(ROOT / "configs" /
                                                          "survey_lawnmower.yaml"))
    parser.add_argument("--switches", type=int, default=2)
    parser.add_argument("--out", help="directory of the result files")
    parser.add_argument("--figure", help="route figure (PNG)")
    args = parser.parse_args()
    from auvplan.config.loader import load_mission
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.methods.stpp.method import solve_stpp
    from auvplan.model.problem import Problem
    from auvplan.outputs.hdf5 import write_nlp, write_stpp

    out = Path(args.out or tempfile.mkdtemp(prefix="auvplan-waypoints-"))
    out.mkdir(parents=True, exist_ok=True)
    mission = load_mission(args.mission)
    t0 = time.perf_counter()
    nlp = solve_nlp(mission)
    t_nlp = time.perf_counter() - t0
    write_nlp(out / "nlp.h5", nlp)
    t0 = time.perf_counter()
    stpp = solve_stpp(mission, mission.stpp.model_copy(update={"switches": args.switches}),
                      nlp=nlp)
    t_stpp = time.perf_counter() - t0
    write_stpp(out / "stpp.h5", stpp)
    ends = Problem.from_mission(mission).junctions()
    alone = []
    for a, b in zip(ends[:-1], ends[1:]):
        leg = dataclasses.replace(mission, waypoints=(), initial_state=a[:12],
                                  final_state=b[:12])
        res = solve_nlp(leg)
        if not res.converged:
            raise SystemExit(f"a leg alone did not converge: {res.message}")
        alone.append(res.final_time)
    print(f"mission {mission.name}: {len(nlp.legs)} legs")
    print(f"{'leg':>3}  {'to':<22} {'NLP (s)':>9} {'STPP_' + str(args.switches):>9} "
          f"{'alone (s)':>10}")
    for k, (a, s, t) in enumerate(zip(nlp.legs, stpp.legs, alone)):
        end = ends[k + 1][:3]
        print(f"{k + 1:>3}  ({end[0]:g}, {end[1]:g}, {end[2]:g}) m{'':<8} {a.duration:9.3f} "
              f"{s.duration:9.3f} {t:10.3f}")
    total = sum(alone)
    print(f"total: NLP {nlp.final_time:.3f} s ({nlp.status}, N = {nlp.nodes}, "
          f"{t_nlp:.1f} s), STPP_{args.switches} per leg {stpp.final_time:.3f} s "
          f"({stpp.status}, {100 * (stpp.final_time / nlp.final_time - 1):+.2f} %, "
          f"{t_stpp:.1f} s), stop and go {total:.3f} s")
    print(f"saving against stop and go: NLP {100 * (1 - nlp.final_time / total):.1f} %, "
          f"STPP {100 * (1 - stpp.final_time / total):.1f} %")
    if args.figure:
        from auvplan.outputs.plots import plot_route

        fig = plot_route([nlp, stpp], None)
        fig.savefig(args.figure, dpi=60)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
