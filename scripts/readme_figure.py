"""The README's worked example, again: the paper mission's NLP and STPP_3 (the commands
and the printed lines the README quotes), and its picture, docs/img/paper-stpp3.png.

    python scripts/readme_figure.py [--out DIR]

The result files go to DIR (default: a temporary directory); the picture is the one
``auvplan plot`` draws, saved small enough for the README.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = (["nlp", "-q"], ["stpp", "--switches", "3", "--from", "paper-nlp.h5", "-q"],
            ["verify", "paper-stpp3.h5"], ["show", "paper-stpp3.h5"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="directory of the result files")
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="auvplan-readme-"))
    out.mkdir(parents=True, exist_ok=True)
    for cmd in COMMANDS:
        print(f"$ auvplan {' '.join(cmd)}", flush=True)
        subprocess.run([sys.executable, "-m", "auvplan", *cmd], cwd=out, check=True)
    from auvplan.outputs.hdf5 import read_result
    from auvplan.outputs.plots import plot_results

    fig = plot_results([read_result(out / "paper-stpp3.h5"),
                        read_result(out / "paper-nlp.h5")], None)
    target = ROOT / "docs" / "img" / "paper-stpp3.png"
    fig.savefig(target, dpi=45)
    print(f"picture: {target}")


if __name__ == "__main__":
    main()
