"""The mission suite benchmark: the default NLP command on every mission of
``configs/suite/`` (and, with ``--stpp``, STPP_p from its result), one table.

Per mission: T, the automatic grid levels, the cold start that won, Ipopt iterations
per level, wall time of the NLP (YAML to HDF5), h |lambda| of the last grid, the
DOP853 flight error of the NLP control, and with ``--stpp 2,3,4`` the STPP times and
whether T_NLP <= T_STPP (1 + slack). Run it alone on the machine: the times are wall
times.

    python scripts/suite.py                      # NLP only
    python scripts/suite.py --stpp 2,3,4 --json suite.json
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from auvplan.config import load_mission, with_overrides  # noqa: E402
from auvplan.io import write_nlp  # noqa: E402
from auvplan.nlp.method import solve_nlp  # noqa: E402
from auvplan.stpp.method import solve_stpp  # noqa: E402
from auvplan.sweep import plan_beating  # noqa: E402
from auvplan.verify import verify  # noqa: E402


def run(path: Path, switches, outdir: Path) -> dict:
    mission = load_mission(path)
    t0 = time.perf_counter()
    nlp = solve_nlp(mission)
    write_nlp(outdir / f"{mission.name}-nlp.h5", nlp)
    wall = time.perf_counter() - t0
    row = {"mission": mission.name, "vehicle": mission.vehicle.name, "status": nlp.status,
           "final_time": nlp.final_time if nlp.converged else None,
           "levels": [lv.nodes for lv in nlp.levels],
           "iterations": [lv.iterations for lv in nlp.levels], "start": nlp.start,
           "wall_time": round(wall, 1), "warnings": nlp.warnings}
    if not nlp.converged:
        return row
    last = nlp.levels[-1]
    row.update(h_lambda=round(2 * last.step_ratio, 3), time_error=last.time_error,
               flight_error=verify(nlp).terminal_error, stpp={})
    for p in switches:
        t0 = time.perf_counter()
        res = solve_stpp(mission, with_overrides(mission.stpp, switches=p), nlp=nlp)
        row["stpp"][p] = {"final_time": res.final_time if res.converged else None,
                          "status": res.status, "wall_time": round(time.perf_counter() - t0, 1),
                          "nlp_not_above": bool(res.converged
                                                and plan_beating(nlp, [res]) is None)}
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*", help="mission files (default: configs/suite)")
    ap.add_argument("--stpp", default="", help="switch counts, e.g. 2,3,4")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args(argv)
    files = [Path(m) for m in args.missions] or sorted((ROOT / "configs/suite").glob("*.yaml"))
    switches = [int(p) for p in args.stpp.split(",") if p]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for f in files:
            row = run(f, switches, Path(tmp))
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    head = ("| mission | vehicle | status | T (s) | levels N | start | iterations | wall (s) "
            "| h lambda | flight error |" + "".join(f" STPP_{p} (s) |" for p in switches))
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for r in rows:
        T = f"{r['final_time']:.4f}" if r["final_time"] is not None else "-"
        cells = [r["mission"], r["vehicle"], r["status"], T,
                 ", ".join(map(str, r["levels"])), r["start"],
                 ", ".join(map(str, r["iterations"])), f"{r['wall_time']:.1f}",
                 f"{r.get('h_lambda', float('nan')):.2f}",
                 f"{r.get('flight_error', float('nan')):.1e}"]
        for p in switches:
            s = r.get("stpp", {}).get(p)
            cells.append("-" if not s or s["final_time"] is None else
                         f"{s['final_time']:.4f}" + ("" if s["nlp_not_above"] else " (!)"))
        print("| " + " | ".join(cells) + " |")
    total = sum(r["wall_time"] for r in rows)
    print(f"\ntotal NLP wall time {total:.1f} s over {len(rows)} missions")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
