"""Engine right-hand side in the compiled kernels: one simulated second at 2000 rpm.

Prints the first kernel call (JIT compile, or loading numba's on-disk cache) apart, the compiled
wall time per simulated second, and the same simulation in pure Python (the kernels under
NUMBA_DISABLE_JIT=1, in a subprocess, over a shorter span scaled to one second), with the ratio.
"""

import json
import os
import subprocess
import sys
import tempfile

SCRIPT = """
import json, math, sys, time
from torsionkit.toolkit import read_model
from torsionkit.nonlinear.engine.controller import ControllerMaps
from torsionkit.nonlinear.engine.model import EngineModel
from torsionkit.nonlinear.engine.standalone import simulate_engine
maps = ControllerMaps.load(sys.argv[1])
duration = float(sys.argv[2])
model = EngineModel(read_model("compact-fwd").engine)
w = 2000 * math.pi / 30
load = maps.torque(w, 0.5)
def go(span):
    return simulate_engine(model, maps, span, initial_speed=w, request=lambda t, om: 0.5,
                           load=lambda t, om: load)
start = time.perf_counter()
go(0.005)
warmup = time.perf_counter() - start
start = time.perf_counter()
run = go(duration)
print(json.dumps({"wall": time.perf_counter() - start, "steps": int(run.time.size),
                  "simulated": float(run.time[-1]), "warmup": warmup}))
"""


def run(maps_path: str, duration: float, jit: bool) -> dict:
    env = dict(os.environ)
    if not jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, maps_path, str(duration)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def main() -> None:
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.toolkit import read_model

    maps = maps_for(read_model("compact-fwd").engine)
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "maps.json")
        maps.save(path)
        compiled = min((run(path, 1.0, jit=True) for _ in range(3)), key=lambda r: r["wall"])
        python = run(path, 0.02, jit=False)
    per_second = compiled["wall"] / compiled["simulated"]
    per_second_python = python["wall"] / python["simulated"]
    print(f"first kernel call in a process (JIT compile or cache load): {compiled['warmup']:.2f} s")
    print(
        f"compiled: {compiled['simulated']:.3f} s simulated at 2000 rpm in "
        f"{compiled['wall']:.4f} s wall ({compiled['steps']} steps of 1 deg): "
        f"{per_second:.4f} s per simulated second (target < 0.1 s)"
    )
    print(
        f"pure Python (NUMBA_DISABLE_JIT=1): {python['simulated']:.4f} s simulated in "
        f"{python['wall']:.2f} s: {per_second_python:.1f} s per simulated second"
    )
    print(f"ratio pure Python / compiled: {per_second_python / per_second:.0f}x")


if __name__ == "__main__":
    main()
