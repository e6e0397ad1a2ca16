"""Start-up time of the command line, a git revision beside the working tree, in one
run: the import of ``auvplan.cli`` (``python -X importtime``) and the wall time of
``auvplan --help`` and ``auvplan nlp --help``, medians of ``--repeat`` runs each,
interleaved so that both see the same machine.

    python scripts/cli_startup.py --base REV [--repeat 15]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _import_ms(path: str) -> float:
    r = subprocess.run([sys.executable, "-X", "importtime", "-c", "import auvplan.cli"],
                       capture_output=True, text=True, env={**os.environ, "PYTHONPATH": path})
    line = [ln for ln in r.stderr.splitlines() if ln.rstrip().endswith("| auvplan.cli")][-1]
    return int(line.split("|")[1]) / 1000


def _wall_ms(path: str, args) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "auvplan", *args], capture_output=True, check=True,
                   env={**os.environ, "PYTHONPATH": path})
    return 1000 * (time.perf_counter() - t0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="git revision to compare with")
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = str(Path(tmp) / "base")
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", base,
                        args.base], check=True)
        try:
            trees = {f"{args.base}": base, "working tree": str(ROOT)}
            rows = {name: {"import": [], "--help": [], "nlp --help": []} for name in trees}
            for _ in range(args.repeat):
                for name, path in trees.items():
                    rows[name]["import"].append(_import_ms(path))
                    rows[name]["--help"].append(_wall_ms(path, ["--help"]))
                    rows[name]["nlp --help"].append(_wall_ms(path, ["nlp", "--help"]))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", base],
                           check=False)
    print(f"medians of {args.repeat} runs, ms")
    print(f"{'tree':<16} {'import auvplan.cli':>18} {'auvplan --help':>15} "
          f"{'auvplan nlp --help':>19}")
    for name, r in rows.items():
        print(f"{name:<16} {statistics.median(r['import']):18.1f} "
              f"{statistics.median(r['--help']):15.0f} {statistics.median(r['nlp --help']):19.0f}")


if __name__ == "__main__":
    main()
