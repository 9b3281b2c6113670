"""Cost of the dual-mass flywheel and the pendulum absorber against the single-mass vehicle.

1. The harmonic balance at drive-3 (H = 32, all engine orders) solved at 10 speeds of
   1200-4000 rpm, without stability, for compact-fwd (single-mass flywheel, clutch isolator),
   compact-fwd-dmf and compact-fwd-dmf-cpa: time per point and the ratio to compact-fwd.
2. The simulator on the drive-sweep-3 maneuver for 1 s, compact-fwd against compact-fwd-dmf
   (the absorber is linearized and not simulated): time per simulated second and the ratio.
3. The isolation study's designs screened end to end (``screen --fast``): the wall time.

Each timing is the best of 3 runs, after one warm-up run (numba caches, excitation grid).
"""

import dataclasses
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RPM = math.pi / 30
TARGET = 1.5  # HB time per point of the DMF (+ CPA) against the single-mass model [-]
DESIGNS = 2  # variants of compact-fwd-isolation-study
MODELS = ("compact-fwd", "compact-fwd-dmf", "compact-fwd-dmf-cpa")


def _best(run, repeat: int = 3) -> float:
    """Return the best wall time of ``repeat`` calls of ``run`` after one warm-up call. [s]"""
    run()
    best = math.inf
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def harmonic_balance() -> dict:
    """Seconds per HB point at drive-3, per model."""
    # deferred: the harmonic balance's laws are numba-compiled, loaded only when measured
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    speeds = list(np.linspace(1200, 4000, 10) * RPM)
    out = {}
    for name in MODELS:
        hb = DrivetrainHB(read_model(name), BUNDLED_POINTS["drive-3"], harmonics=32)
        out[name] = _best(lambda hb=hb: hb.solve_at(speeds, stability=False)) / len(speeds)
    return out


def simulator() -> dict:
    """Seconds per simulated second of drive-sweep-3, per simulated model."""
    # deferred: the simulator's kernels are numba-compiled, loaded only when measured
    from torsionkit.nonlinear.timedomain.maneuvers import maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    short = dataclasses.replace(maneuver("drive-sweep-3"), duration=1.0)
    out = {}
    for name in MODELS[:2]:
        model = read_model(name)
        out[name] = _best(lambda m=model: simulate(m, short), repeat=2)
    return out


def screening() -> float:
    """Wall time of ``torsionkit screen compact-fwd-isolation-study --fast``. [s]"""
    with tempfile.TemporaryDirectory() as folder:
        cmd = [sys.executable, "-m", "torsionkit", "screen", "compact-fwd-isolation-study"]
        start = time.perf_counter()
        out = ["--fast", "--quiet", "-o", str(Path(folder) / "out")]
        subprocess.run([*cmd, *out], check=True, stdout=subprocess.DEVNULL)  # its summary: not ours
        return time.perf_counter() - start


def main() -> None:
    """Print the measurements and the ratios to compact-fwd."""
    hb = harmonic_balance()
    for name, seconds in hb.items():
        ratio = seconds / hb["compact-fwd"]
        verdict = (
            ""
            if name == "compact-fwd"
            else f"  target ≤ {TARGET:g}×: " + ("met" if ratio <= TARGET else "not met")
        )
        print(
            f"HB drive-3, H = 32: {name:20s} {1e3 * seconds:8.1f} ms/point  ({ratio:.2f}×){verdict}"
        )
    sim = simulator()
    for name, seconds in sim.items():
        ratio = seconds / sim["compact-fwd"]
        print(f"simulate 1 s:       {name:20s} {seconds:8.2f} s        ({ratio:.2f}×)")
    wall = screening()
    print(
        f"screen compact-fwd-isolation-study --fast: {wall:.1f} s for {DESIGNS} designs "
        f"({wall / DESIGNS:.1f} s per design)"
    )


if __name__ == "__main__":
    main()
