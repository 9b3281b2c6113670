"""Screening speed: isolator variants screened linearly and by harmonic balance at 3 points.

The bundled study's sweep (coast-side stage 2 of the isolator: engagement angle and stiffness,
Latin hypercube) evaluated at its 3 points (coast-3 at the isolator-mode crossing 1973 rpm and at
1500 rpm, drive-3 at 2190 rpm; order 2): per case a linearization, modes and the linear order
response, and the harmonic-balance solution with Hill stability, at each point.

1. 1000 variants on 2 worker processes (the target case): wall time.
2. The speed-up of 2 workers over 1, measured on the first 200 of the same cases in this run.
"""

import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from torsionkit.cli.main import main


def run(out: Path, samples: int, workers: int) -> float:
    t0 = time.perf_counter()
    args = ["sweep", "compact-fwd-study", "--samples", str(samples), "--workers", str(workers)]
    status = main([*args, "-o", str(out), "--no-progress"])
    assert status == 0
    return time.perf_counter() - t0


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        run(Path(tmp) / "warm", 2, 1)  # load the compiled kernels' cache and the engine maps
        one = run(Path(tmp) / "one", 200, 1)
        two = run(Path(tmp) / "two", 200, 2)
        full = run(Path(tmp) / "full", 1000, 2)
    print(
        f"200 variants × 3 points: 1 worker {one:.1f} s, 2 workers {two:.1f} s: "
        f"speed-up {one / two:.2f}"
    )
    print(
        f"1000 variants × 3 points (linear + HB with stability) on 2 workers: {full:.1f} s "
        f"({full / 1000 * 1e3:.0f} ms per variant)"
    )
