"""STPP_p for p = 1..P on a mission, with and without an NLP result file.

    python scripts/stpp_sweep.py [MISSION] --from paper-nlp.h5 --max-switches 5

Prints, per p and per warm start: T, the gap to the NLP bound, starts converged, time
per solve (all starts) and the re-integrated terminal error.
"""
import argparse
import time

from auvplan.config.loader import load_mission, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import solve_stpp
from auvplan.outputs.hdf5 import read_nlp


def sweep(mission, nlp, label, max_p):
    rows, prev = [], None
    for p in range(1, max_p + 1):
        t0 = time.perf_counter()
        res = solve_stpp(mission, with_overrides(mission.stpp, switches=p), nlp=nlp,
                         previous=prev)
        rows.append((label, p, res, time.perf_counter() - t0))
        prev = res
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mission", nargs="?")
    ap.add_argument("--from", dest="from_nlp")
    ap.add_argument("--max-switches", type=int, default=5)
    args = ap.parse_args()
    mission = load_mission(args.mission)
    rows = []
    if args.from_nlp:
        nlp = read_nlp(args.from_nlp)
        rows += sweep(mission, nlp, f"--from (N = {nlp.nodes})", args.max_switches)
    t0 = time.perf_counter()
    internal = solve_nlp(mission, with_overrides(mission.nlp, refine=(mission.stpp.warm_nodes,)))
    t_nlp = time.perf_counter() - t0
    rows += sweep(mission, internal, f"internal NLP (N = {internal.nodes}, {t_nlp:.1f} s)",
                  args.max_switches)
    print("| warm start | p | T (s) | status | T / T_NLP | starts converged | time (s) "
          "| terminal error |")
    print("|---|---|---|---|---|---|---|---|")
    for label, p, r, wall in rows:
        print(f"| {label} | {p} | {r.final_time:.6f} | {r.status} | "
              f"{r.final_time / r.nlp_final_time:.4f} | {r.starts_converged}/{len(r.starts)} "
              f"| {wall:.1f} | {r.terminal_error:.1e} |")


if __name__ == "__main__":
    main()
