"""The closed-loop miss against the thrust reserve (README, docs/performance.md): the
paper mission planned with thrust_reserve 0, 0.05, 0.1, 0.2 (NLP by the default
command, then STPP_3 from it), each plan flown on the same 200 vehicles (spread 0.2),
open loop and with its LQR; and a thruster vehicle in a current (the 8-thruster
survey, 0.1 m/s across, known to 0.05 m/s).

    python scripts/flying.py [--samples 200] [--json out.json]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def plan(mission, p=3):
    from auvplan.config.loader import with_overrides
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.methods.stpp.method import solve_stpp

    nlp = solve_nlp(mission, mission.nlp, first_level_only=True)
    return solve_stpp(mission, with_overrides(mission.stpp, switches=p), nlp=nlp)


def row(name, result, samples, how):
    from auvplan.analysis.montecarlo import fly

    t0 = time.perf_counter()
    r = fly([result], samples, how)[0]
    return {"case": name, "T": result.final_time, "status": result.status,
            "wall": time.perf_counter() - t0,
            **{f"{m}_{k}": s["position"][k] for m, s in r.modes().items()
               for k in ("median", "p99")},
            "saturation_median": r.closed_loop["saturation"]["median"]}


def main():
    from auvplan.analysis.montecarlo import Perturbation
    from auvplan.config.loader import load_mission

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    base = load_mission()
    for reserve in (0.0, 0.05, 0.1, 0.2):
        mission = dataclasses.replace(base, thrust_reserve=reserve)
        rows.append(row(f"paper, reserve {reserve:g}", plan(mission), args.samples,
                        Perturbation(0.2)))
        print(rows[-1], flush=True)
    survey = load_mission(ROOT / "configs" / "octo_survey_limited.yaml")
    import numpy as np

    for reserve in (0.0, 0.1):
        mission = dataclasses.replace(survey, current=np.array([0.0, 0.1, 0.0]),
                                      thrust_reserve=reserve)
        rows.append(row(f"octo survey, current 0.1 m/s, reserve {reserve:g}",
                        plan(mission, p=3), args.samples,
                        Perturbation(0.2, current_spread=0.05)))
        print(rows[-1], flush=True)
    print("| case | T (s) | open loop median / p99 (m) | closed loop median / p99 (m) | "
          "saturated (median) | flights (s) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['T']:.3f} | {r['open_loop_median']:.3f} / "
              f"{r['open_loop_p99']:.3f} | {r['closed_loop_median']:.4f} / "
              f"{r['closed_loop_p99']:.4f} | {r['saturation_median']:.2f} | {r['wall']:.1f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
