"""How fast the command line and the package start: import, ``--version``, ``info``, ``check``.

Each command runs as a process of its own, best of ``--repeats``, for this tree's code and,
with ``--base SRC`` (a source folder of the previous commit, e.g. a worktree's ``src``), for
that code in the same run, alternating so that both see the machine's load alike. Each tree
has its own toolkit cache folder (``TORSIONKIT_CACHE``) and its own folder of compiled bytecode
(``PYTHONPYCACHEPREFIX``, as an installed package has its ``.pyc`` files), warmed by one run
first: the times are those of a user's second and later starts. Besides the wall time of each
process it prints the CPU time (user and system) of the best one, which a loaded machine
inflates less, and which numerical libraries ``info`` loaded.

    python benchmarks/startup.py --base /tmp/base/src
"""

import argparse
import json
import os
import resource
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
    "torsionkit check compact-fwd": ["-m", "torsionkit", "check", "compact-fwd"],
    "torsionkit examples": ["-m", "torsionkit", "examples"],
    "import torsionkit.linear": ["-c", "import torsionkit.linear"],
}

HEAVY = ("numba", "pint", "scipy", "pandas", "pydantic")
LOADED = (
    "import json, sys, runpy; sys.argv = ['torsionkit', 'info', 'compact-fwd']\n"
    "try:\n    runpy.run_module('torsionkit', run_name='__main__')\n"
    "except SystemExit:\n    pass\n"
    f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]), file=sys.stderr)"
)


def _env(src: Path, cache: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "TORSIONKIT_CACHE": str(cache)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(cache.with_name(cache.name + "-pycache"))
    return env


def _time(src: Path, args: list[str], cache: Path) -> tuple[float, float]:
    """Run one process; return its wall time and its CPU time (user and system). [s]"""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, *args], env=_env(src, cache), check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime


def _loaded(src: Path, cache: Path) -> list[str]:
    """Return the numerical libraries that ``torsionkit info compact-fwd`` loads."""
    done = subprocess.run(
        [sys.executable, "-c", LOADED],
        env=_env(src, cache),
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(done.stderr.strip().splitlines()[-1])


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
        best = {(n, c): (float("inf"), 0.0) for n in trees for c in COMMANDS}
        for _ in range(args.repeats):
            for command, argv in COMMANDS.items():
                for name, src in trees.items():
                    best[name, command] = min(best[name, command], _time(src, argv, caches[name]))
        loaded = {name: _loaded(src, caches[name]) for name, src in trees.items()}
    width = max(len(c) for c in COMMANDS)
    header = "".join(f"{name + ' wall':>16}{'CPU':>8}" for name in trees)
    print(
        f"{'best of ' + str(args.repeats) + ' [s]':<{width}}{header}"
        + ("   base/this (wall, CPU)" if len(trees) > 1 else "")
    )
    for command in COMMANDS:
        row = "".join(f"{best[n, command][0]:16.3f}{best[n, command][1]:8.3f}" for n in trees)
        if len(trees) > 1:
            old, new = best["base", command], best["this tree", command]
            row += f"{old[0] / new[0]:11.2f}{old[1] / max(new[1], 1e-3):7.2f}"
        print(f"{command:<{width}}{row}")
    for name in trees:
        print(f"info compact-fwd loads ({name}): {', '.join(loaded[name]) or 'none'} of {HEAVY}")


if __name__ == "__main__":
    main()
