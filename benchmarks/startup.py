"""How fast the command line and the package start: import, ``--version``, ``info``.

Each command runs as a process of its own, best of ``--repeats``, for this tree's code and,
with ``--base SRC`` (a source folder of the previous commit, e.g. a worktree's ``src``), for
that code in the same run, alternating so that both see the machine's load alike. Each tree
has its own toolkit cache folder (``TORSIONKIT_CACHE``), warmed by one run first: the times are
those of a user's second and later starts.

    python benchmarks/startup.py --base /tmp/base/src
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1] / "src"

COMMANDS = {
    "import torsionkit": ["-c", "import torsionkit"],
    "torsionkit --version": ["-m", "torsionkit", "--version"],
    "torsionkit info compact-fwd": ["-m", "torsionkit", "info", "compact-fwd"],
    "import torsionkit.linear": ["-c", "import torsionkit.linear"],
}


def _time(src: Path, args: list[str], cache: Path) -> float:
    env = {**os.environ, "PYTHONPATH": str(src), "TORSIONKIT_CACHE": str(cache)}
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", type=Path, help="source folder of the previous commit")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    trees = {"this tree": HERE}
    if args.base is not None:
        trees["base"] = args.base
    with tempfile.TemporaryDirectory() as scratch:
        caches = {name: Path(scratch) / name.replace(" ", "-") for name in trees}
        for name, src in trees.items():  # warm the caches (pint's definitions, the stamp)
            for command in COMMANDS.values():
                _time(src, command, caches[name])
        best = {(n, c): float("inf") for n in trees for c in COMMANDS}
        for _ in range(args.repeats):
            for command, argv in COMMANDS.items():
                for name, src in trees.items():
                    best[name, command] = min(best[name, command], _time(src, argv, caches[name]))
    width = max(len(c) for c in COMMANDS)
    header = "".join(f"{name:>12}" for name in trees)
    print(
        f"{'best of ' + str(args.repeats) + ' [s]':<{width}}{header}"
        + ("   base/this" if len(trees) > 1 else "")
    )
    for command in COMMANDS:
        row = "".join(f"{best[name, command]:12.3f}" for name in trees)
        if len(trees) > 1:
            row += f"{best['base', command] / best['this tree', command]:12.2f}"
        print(f"{command:<{width}}{row}")


if __name__ == "__main__":
    main()
