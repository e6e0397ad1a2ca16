"""Run the NLP refinement chain on a mission and print the time per stage and level.

    python scripts/nlp_chain.py [MISSION] --refine 100,400,1000,4000

Peak memory: run it under ``/usr/bin/time -v`` (maximum resident set size), or read
the ``peak_rss_mb`` column (this process, from ``resource.getrusage``).
"""
import argparse
import json
import resource
import time

from auvplan.config.loader import load_mission, with_overrides
from auvplan.methods.nlp.method import solve_nlp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mission", nargs="?")
    ap.add_argument("--refine", default="100,400,1000,4000")
    ap.add_argument("--json", help="write the table as JSON here")
    ap.add_argument("--solver", choices=("casadi", "casadi-map", "ipopt"))
    args = ap.parse_args()
    mission = load_mission(args.mission)
    refine = tuple(int(n) for n in args.refine.split(","))
    t0 = time.perf_counter()
    rss = []

    def progress(msg):
        rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
        print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", flush=True)

    result = solve_nlp(mission, with_overrides(mission.nlp, refine=refine, solver=args.solver),
                       progress=progress)
    stages = ("build", "nl_write", "import", "setup", "ipopt", "load", "total")
    print("\n| N | status | T (s) | iterations | " + " | ".join(stages) + " |")
    print("|---" * (4 + len(stages)) + "|")
    rows = []
    for lvl in result.levels:
        print(f"| {lvl.nodes} | {lvl.status} | {lvl.final_time:.6f} | {lvl.iterations}"
              f" (all starts {lvl.iterations_total}) | "
              + " | ".join(f"{lvl.times.get(s, 0):.1f}" for s in stages) + " |")
        rows.append({"nodes": lvl.nodes, "status": lvl.status, "T": lvl.final_time,
                     "iterations": lvl.iterations, "times": lvl.times})
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nwall {result.wall_time:.1f} s, peak RSS {peak:.0f} MB, final T "
          f"{result.final_time:.6f} s ({result.status})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"levels": rows, "wall": result.wall_time, "peak_rss_mb": peak}, fh,
                      indent=1)


if __name__ == "__main__":
    main()
