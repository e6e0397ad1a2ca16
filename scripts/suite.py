"""The mission suite benchmark: the default NLP command on every mission of
``configs/suite/`` (and, with ``--stpp``, STPP_p from its result), one table.

Per mission: T, the automatic grid levels, the cold start that won, Ipopt iterations
per level, wall time of the NLP (YAML to HDF5), h |lambda| of the last grid, the
DOP853 flight error of the NLP control, and with ``--stpp 1-6`` for every p what
``auvplan sweep`` (and ``auvplan stpp -p P --from NLP``, the same continuation) gives,
each p's solve timed on its own: T, status, its starts converged / dominated /
capped (at max_iter) / other, the Ipopt iterations of all its starts, the wall time,
and whether T_NLP <= T_STPP (1 + slack). With ``--rtol R`` every STPP_p is solved
again at rtol R (atol scaled with it) and the relative change of T is reported. Run it
alone on the machine: the times are wall times.

    python scripts/suite.py                      # NLP only
    python scripts/suite.py --stpp 1-6 --rtol 1e-10 --json suite.json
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

from auvplan.analysis.verify import verify  # noqa: E402
from auvplan.batch.sweep import plan_beating  # noqa: E402
from auvplan.config.loader import load_mission, with_overrides  # noqa: E402
from auvplan.methods.nlp.method import solve_nlp  # noqa: E402
from auvplan.methods.stpp.method import solve_series  # noqa: E402
from auvplan.outputs.hdf5 import write_nlp  # noqa: E402


def _starts(res) -> dict:
    """Counts of a result's starts by how they ended."""
    out = {"converged": 0, "dominated": 0, "capped": 0, "other": 0}
    for s in res.starts:
        if s.status in ("optimal", "acceptable"):
            out["converged"] += 1
        elif s.status == "dominated":
            out["dominated"] += 1
        elif s.ipopt_status == "Maximum_Iterations_Exceeded":
            out["capped"] += 1
        else:
            out["other"] += 1
    return out


def run(path: Path, switches, outdir: Path, rtol=None) -> dict:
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
    series = list(solve_series(mission, switches, mission.stpp, nlp=nlp))
    other = {}
    if rtol is not None:   # the same series with every arc integrated to rtol
        st = with_overrides(mission.stpp, rtol=rtol,
                            atol=mission.stpp.atol * rtol / mission.stpp.rtol,
                            search_rtol=max(mission.stpp.search_rtol, rtol))
        other = {p: r for p, r in zip(switches, solve_series(mission, switches, st,
                                                                 nlp=nlp))}
    for p, res in zip(switches, series):
        cell = {"final_time": res.final_time if res.converged else None,
                "status": res.status, "wall_time": round(res.wall_time, 2),
                "iterations": sum(s.iterations for s in res.starts),
                "starts": _starts(res),
                "acceptable": [s.name for s in res.starts if s.status == "acceptable"],
                "reasons": [s.reason for s in res.starts if getattr(s, "reason", "")],
                "nlp_not_above": bool(res.converged and plan_beating(nlp, [res]) is None)}
        if p in other:
            o = other[p]
            cell["rtol_change"] = (abs(o.final_time / res.final_time - 1)
                                   if o.converged and res.converged else None)
        row["stpp"][p] = cell
    return row


def _switches(text: str) -> list:
    out = []
    for part in filter(None, text.split(",")):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*", help="mission files (default: configs/suite)")
    ap.add_argument("--stpp", default="", help="switch counts, e.g. 2,3,4 or 1-6")
    ap.add_argument("--rtol", type=float, help="solve every STPP_p again at this rtol")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args(argv)
    files = [Path(m) for m in args.missions] or sorted((ROOT / "configs/suite").glob("*.yaml"))
    switches = _switches(args.stpp)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for f in files:
            row = run(f, switches, Path(tmp), args.rtol)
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
    print(f"\ntotal NLP wall time {total:.1f} s over {len(rows)} missions, longest "
          f"{max(r['wall_time'] for r in rows):.1f} s")
    if switches:
        print("\n| mission | p | T (s) | status | starts conv / dom / capped / other | "
              "iterations | wall (s) |" + (" T change at rtol (rel) |" if args.rtol else ""))
        print("|---|---|---|---|---|---|---|" + ("---|" if args.rtol else ""))
        cells = []
        for r in rows:
            for p, c in r.get("stpp", {}).items():
                cells.append(c)
                T = f"{c['final_time']:.6f}" if c["final_time"] is not None else "-"
                st = c["starts"]
                line = (f"| {r['mission']} | {p} | {T} | {c['status']} | {st['converged']} / "
                        f"{st['dominated']} / {st['capped']} / {st['other']} | "
                        f"{c['iterations']} | {c['wall_time']:.2f} |")
                if args.rtol:
                    ch = c.get("rtol_change")
                    line += f" {ch:.1e} |" if ch is not None else " - |"
                print(line)
        walls = [c["wall_time"] for c in cells]
        print(f"\nSTPP: {len(cells)} solves, total {sum(walls):.1f} s, longest "
              f"{max(walls):.2f} s, {sum(w > 2 for w in walls)} over 2 s; starts capped "
              f"{sum(c['starts']['capped'] for c in cells)}, acceptable "
              f"{sum(len(c['acceptable']) for c in cells)}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
