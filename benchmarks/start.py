"""Process start and cold start: the ``simulate`` process by phase, a cold against a warm screen.

1. ``torsionkit simulate compact-fwd --maneuver coast-isc-3`` (12 s simulated) as one process,
   by phase: the verb's imports, the compiled integrator (every ``integrate`` call), the rest of
   ``simulate()`` (set-up, controller, order tracking, collecting the records), writing the
   output folder, and the whole process as the shell sees it. Best of ``--repeats`` warm runs.
2. ``torsionkit screen compact-fwd-study`` with numba's cache deleted (cold), then again (warm),
   each a process of its own; ``cold / warm`` is the cost of compiling. The cold run includes
   whatever compiling it does itself (here: the warm-up it starts before its process pool).
   The trees alternate (cold, cold, warm, warm) so that both see the machine's load alike.

3. With ``--compile``: the warm-up's cases (every kernel the analyses call) on an empty numba
   cache, in one process, with numba's compile events: the compile time of each kernel, its
   signatures (a kernel compiled for more than one is compiled once per argument type), and the
   kernels the warm-up's stamp does not list (their cache is not checked as complete).

Both are measured for this tree's code and, with ``--base SRC`` (default ``/tmp/startbase/src``
if it exists: a worktree of the previous commit), for that code in the same run, each with its
own numba cache folder (``NUMBA_CACHE_DIR`` under a scratch folder), alternating.
"""

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1] / "src"

# The simulate verb, run in the process it is timed in: its phases from wrapped functions.
PHASES = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy, pandas, tqdm
import torsionkit.cli.main as cli
from torsionkit.nonlinear.timedomain import _kernels as sk
from torsionkit.nonlinear.timedomain import simulation as sim
from torsionkit.nonlinear.timedomain import maneuvers, rattle
from torsionkit.toolkit import assembly, laws, modelfile, outputs
imports = time.perf_counter() - t0
from torsionkit.nonlinear.signals import fourier
spent = {"kernel": 0.0, "simulate": 0.0, "write": 0.0, "tracking": 0.0}
integrate, simulate, atomic_folder = sk.integrate, sim.simulate, outputs.atomic_folder
feed = fourier.OrderTracker.feed

def timed_feed(self, *args):
    s = time.perf_counter()
    try:
        return feed(self, *args)
    finally:
        spent["tracking"] += time.perf_counter() - s

def timed_integrate(*args):
    s = time.perf_counter()
    try:
        return integrate(*args)
    finally:
        spent["kernel"] += time.perf_counter() - s

def timed_simulate(*args, **kwargs):
    s = time.perf_counter()
    try:
        return simulate(*args, **kwargs)
    finally:
        spent["simulate"] += time.perf_counter() - s

class TimedFolder:
    def __init__(self, *args, **kwargs):
        self.inner = atomic_folder(*args, **kwargs)
    def __enter__(self):
        self.start = time.perf_counter()
        return self.inner.__enter__()
    def __exit__(self, *exc):
        try:
            return self.inner.__exit__(*exc)
        finally:
            spent["write"] += time.perf_counter() - self.start

sk.integrate, sim.simulate, outputs.atomic_folder = timed_integrate, timed_simulate, TimedFolder
fourier.OrderTracker.feed = timed_feed
status = cli.main(sys.argv[1:])
spent["imports"] = imports
spent["in_process"] = time.perf_counter() - t0
spent["modules"] = sorted(m for m in ("control", "scipy.signal", "matplotlib") if m in sys.modules)
print("PHASES " + json.dumps(spent))
sys.exit(status)
"""


# The warm-up's cases on an empty numba cache, timing each compile of a torsionkit kernel.
COMPILES = r"""
import json, sys, time
from numba.core import event

spent, started = {}, {}

class Timer(event.Listener):
    def on_start(self, ev):
        started[id(ev.data["dispatcher"])] = time.perf_counter()

    def on_end(self, ev):
        d = ev.data["dispatcher"]
        if d.py_func.__module__.startswith("torsionkit"):
            key = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
            took = time.perf_counter() - started.pop(id(d), time.perf_counter())
            spent.setdefault(key, []).append(took)

event.register("numba:compile", Timer())
from torsionkit.nonlinear import warmup
from torsionkit.toolkit import jit

t0 = time.perf_counter()
warmup.run_cases()
total = time.perf_counter() - t0
stamped = {f"{d.py_func.__module__}.{d.py_func.__qualname__}"
           for d in jit.dispatchers(warmup._kernel_modules())}
kernels = {f"{d.py_func.__module__}.{d.py_func.__qualname__}": [str(s) for s in d.signatures]
           for d in jit.dispatchers()}
print("COMPILES " + json.dumps({"total": total, "spent": spent, "stamped": sorted(stamped),
                                 "kernels": kernels}))
"""


def compile_report(src: Path, scratch: Path) -> None:
    """Print the compile time of each kernel on an empty numba cache, its signatures, the stamp."""
    cache = scratch / f"numba-compile-{abs(hash(str(src)))}"
    run = subprocess.run(
        [sys.executable, "-c", COMPILES],
        env=env_for(src, cache),
        capture_output=True,
        text=True,
        check=False,
    )
    if run.returncode != 0:
        raise SystemExit(f"compile report failed ({src}):\n{run.stderr[-3000:]}")
    line = next(x for x in run.stdout.splitlines() if x.startswith("COMPILES "))
    data = json.loads(line.removeprefix("COMPILES "))
    spent = {k: sum(v) for k, v in data["spent"].items()}
    print(
        f"\nwarm-up cases on an empty numba cache ({src}): {data['total']:.1f} s, "
        f"{sum(spent.values()):.1f} s compiling {len(spent)} kernels"
    )
    print("  slowest to compile (s, signatures):")
    for name in sorted(spent, key=spent.get, reverse=True)[:12]:
        print(f"    {spent[name]:6.2f}  {len(data['kernels'].get(name, []))}  {name}")
    several = {k: v for k, v in data["kernels"].items() if len(v) > 1}
    print(f"  kernels compiled for more than one signature: {len(several) or 'none'}")
    for name, signatures in sorted(several.items()):
        print(f"    {name}: {'; '.join(signatures)}")
    unlisted = sorted(set(data["kernels"]) - set(data["stamped"]))
    print(f"  kernels outside the warm-up's stamp: {', '.join(unlisted) or 'none'}")


def env_for(src: Path, numba_cache: Path) -> dict:
    """Return the environment of one tree's runs: its code, numba cache and toolkit cache.

    Each tree also has its folder of compiled bytecode (``PYTHONPYCACHEPREFIX``, kept when the
    numba cache is deleted), as an installed package has its ``.pyc`` files.
    """
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(numba_cache))
    env["TORSIONKIT_CACHE"] = str(numba_cache.with_name(numba_cache.name + "-toolkit"))
    env["PYTHONPYCACHEPREFIX"] = str(numba_cache.with_name(numba_cache.name + "-pycache"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def seed_toolkit_cache(numba_cache: Path) -> None:
    """Copy the controller maps already built into a tree's toolkit cache (cold = numba only)."""
    folder = numba_cache.with_name(numba_cache.name + "-toolkit")
    folder.mkdir(parents=True, exist_ok=True)
    home = Path(os.environ.get("TORSIONKIT_CACHE") or Path.home() / ".cache" / "torsionkit")
    for maps in home.glob("maps-*.json"):
        shutil.copy2(maps, folder / maps.name)


def simulate_phases(src: Path, numba_cache: Path, out: Path) -> dict:
    args = ["simulate", "compact-fwd", "--maneuver", "coast-isc-3", "-o", str(out)]
    t0 = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-c", PHASES, *args, "--no-progress"],
        env=env_for(src, numba_cache),
        capture_output=True,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - t0
    if run.returncode != 0:
        raise SystemExit(f"simulate failed ({src}):\n{run.stderr}")
    line = next(x for x in run.stdout.splitlines() if x.startswith("PHASES "))
    phases = json.loads(line.removeprefix("PHASES "))
    phases["process"] = wall
    phases["loop"] = phases["simulate"] - phases["kernel"]
    return phases


def screen(src: Path, numba_cache: Path, out: Path) -> tuple[float, float, int]:
    """Run a screen; return its wall time, CPU time and the kernels its processes compiled.

    The CPU time is its processes' (user and system, those it waited for: its pool's workers
    and the warm-up's processes). numba's cache log (``NUMBA_DEBUG_CACHE``) says "data saved"
    for each kernel compiled; the warm-up's own processes are silent, so the count is of the
    kernels the screen's processes compiled themselves.
    """
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    run = subprocess.run(
        [sys.executable, "-m", "torsionkit", "screen", "compact-fwd-study", "-o", str(out)],
        env=dict(env_for(src, numba_cache), NUMBA_DEBUG_CACHE="1"),
        capture_output=True,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    if run.returncode != 0:
        raise SystemExit(f"screen failed ({src}):\n{run.stderr[-3000:]}")
    return wall, cpu, run.stdout.count("data saved to")


def _row(label: str, new: float, old: float | None) -> str:
    ratio = f"   {old / new:5.2f}x faster" if old else ""
    before = f"{old:8.2f} s" if old is not None else " " * 10
    return f"  {label:<34} {before}  {new:8.2f} s{ratio}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default_base = Path("/tmp/startbase/src")
    parser.add_argument(
        "--base",
        type=Path,
        default=default_base if default_base.is_dir() else None,
        help="src folder of the code to compare against (default /tmp/startbase/src)",
    )
    parser.add_argument("--repeats", type=int, default=2, help="warm simulate runs per tree")
    parser.add_argument("--no-screen", action="store_true", help="skip the cold/warm screen")
    parser.add_argument("--rounds", type=int, default=1, help="cold/warm screen pairs per tree")
    parser.add_argument(
        "--compile", action="store_true", help="compile times per kernel (this tree) and exit"
    )
    args = parser.parse_args()
    if args.compile:
        with tempfile.TemporaryDirectory(prefix="tk-compile-") as tmp:
            compile_report(HERE, Path(tmp))
        return
    trees = {"new": HERE}
    if args.base is not None:
        trees["old"] = args.base.resolve()
    with tempfile.TemporaryDirectory(prefix="tk-start-") as tmp:
        scratch = Path(tmp)
        caches = {name: scratch / f"numba-{name}" for name in trees}
        for cache in caches.values():
            seed_toolkit_cache(cache)
        screens: dict[str, list] = {name: [] for name in trees}  # per round: cold, warm
        for k in range(0 if args.no_screen else args.rounds):
            rows = dict.fromkeys(trees, ())
            for phase in ("cold", "warm"):  # the trees alternate: both see the machine's load
                for name, src in trees.items():
                    if phase == "cold":
                        shutil.rmtree(caches[name], ignore_errors=True)  # no compiled kernels
                    took = screen(src, caches[name], scratch / f"screen-{name}-{phase}-{k}")
                    rows[name] += took
                    load = os.getloadavg()[0]  # other processes on the machine count too
                    print(
                        f"screen ({name}, {phase}): {took[0]:.1f} s, CPU {took[1]:.1f} s, "
                        f"load {load:.1f}",
                        flush=True,
                    )
            for name in trees:
                screens[name].append(rows[name])
        best: dict[str, dict] = {}
        for name, src in trees.items():  # load (or compile) the kernels once, uncounted
            simulate_phases(src, caches[name], scratch / f"sim-{name}")
        for k in range(args.repeats):
            for name, src in trees.items():
                p = simulate_phases(src, caches[name], scratch / f"sim-{name}-{k}")
                if name not in best or p["process"] < best[name]["process"]:
                    best[name] = p
    new, old = best["new"], best.get("old")
    print("\nsimulate compact-fwd --maneuver coast-isc-3 (12 s simulated), best of warm runs:")
    print(f"  {'phase':<34} {'old' if old else '':>10}  {'new':>10}")
    for key, label in (
        ("process", "whole process"),
        ("imports", "imports of the verb"),
        ("kernel", "compiled integrator"),
        ("loop", "simulate() besides the integrator"),
        ("tracking", "  of which order tracking"),
        ("write", "writing the output folder"),
    ):
        print(_row(label, new[key], old[key] if old else None))
    none = "none of control, scipy.signal, matplotlib"
    print(f"  modules loaded (new): {new['modules'] or none}")
    if old:
        print(f"  modules loaded (old): {old['modules'] or none}")
    if not args.no_screen:
        print("\nscreen compact-fwd-study, numba cache deleted (cold) then again (warm):")
        for k in range(args.rounds):
            for name in trees:
                cold, cold_cpu, cold_built, warm, warm_cpu, warm_built = screens[name][k]
                print(
                    f"  {name}: cold {cold:6.1f} s, warm {warm:6.1f} s, cold/warm {cold / warm:.2f}"
                    f" (CPU {cold_cpu:.0f} s / {warm_cpu:.0f} s = {cold_cpu / warm_cpu:.2f}); "
                    f"kernels compiled by its own processes: cold {cold_built}, warm {warm_built}"
                )
            if "old" in trees:
                new_k, old_k = screens["new"][k], screens["old"][k]
                print(
                    f"  cold new/old {new_k[0] / old_k[0]:.2f} (CPU {new_k[1] / old_k[1]:.2f}), "
                    f"warm new/old {new_k[3] / old_k[3]:.2f} (CPU {new_k[4] / old_k[4]:.2f})"
                )


if __name__ == "__main__":
    main()
