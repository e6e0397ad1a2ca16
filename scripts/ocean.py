"""The ocean examples of configs/ (README, "In the ocean"): each mission's NLP as
``auvplan nlp`` solves it, which cold start won and what every start reached, and the
picture docs/img/ocean-routes.png (the routes over the currents' arrows, the seabeds'
contours and the keep-out zones).

    python scripts/ocean.py [--out DIR [--reuse]] [--figure docs/img/ocean-routes.png]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

MISSIONS = ("eddy_crossing", "tidal_slack", "tidal_flood", "seamount_pass", "pier_pilings")


def main(argv=None):
    from auvplan.config.loader import load_mission
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.outputs.hdf5 import write_nlp
    from auvplan.outputs.plots import draw_ocean, figure

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="directory of the result files")
    parser.add_argument("--reuse", action="store_true",
                        help="draw the result files already in --out")
    parser.add_argument("--figure", type=Path, default=ROOT / "docs" / "img" /
                        "ocean-routes.png")
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="auvplan-ocean-"))
    out.mkdir(parents=True, exist_ok=True)
    print("| mission | T (s) | N | winning start | the starts' T (s) |")
    print("|---|---|---|---|---|")
    results = {}
    for name in MISSIONS:
        path = out / f"{name}-nlp.h5"
        if args.reuse and path.exists():
            from auvplan.outputs.hdf5 import read_result

            result = read_result(path)
        else:
            result = solve_nlp(load_mission(ROOT / "configs" / f"{name}.yaml"))
            write_nlp(path, result)
        results[name] = result
        first = result.levels[0]
        starts = ", ".join(f"{s.name} {s.final_time:.2f}" + ("" if s.status in (
            "optimal", "acceptable") else f" ({s.status})") for s in first.starts)
        print(f"| {name} | {result.final_time:.3f} | {result.levels[-1].nodes} | "
              f"{result.start} | {starts} |", flush=True)
    fig = figure(figsize=(13, 9))
    axes = fig.subplots(2, 3).ravel()
    for ax, name in zip(axes, MISSIONS):
        result = results[name]
        ax.plot(result.state[:, 1], result.state[:, 0], lw=1.6, color="tab:blue")
        ax.plot(result.state[[0, -1], 1], result.state[[0, -1], 0], "ks", ms=5)
        draw_ocean(ax, None, result)
        ax.set_title(f"{name}: T = {result.final_time:.2f} s", fontsize=10)
        ax.set_xlabel("y, east (m)")
        ax.set_ylabel("x, north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[-1].set_visible(False)
    fig.suptitle("NLP routes in the ocean examples of configs/ (plan view, north up)")
    fig.savefig(args.figure, dpi=80)
    print(args.figure)


if __name__ == "__main__":
    main()
