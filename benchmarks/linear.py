"""Linear analysis speed: Campbell + order response over all gears, and the batched FRF.

1. compact-fwd, gears 1-5 in drive and coast plus neutral, 100 speeds each: Campbell diagram
   (modes, MAC tracking, crossings) plus the linear order response of every DOF at orders 2, 4, 6.
   The order response uses a fixed table of excitation harmonics (not the engine model): its
   values do not change the cost.
2. FRF over 2000 frequencies: batched solve vs one python-control call vs a per-frequency loop.
"""

import time

import control
import numpy as np

from torsionkit.linear import linearize
from torsionkit.linear.frequency import frequency_response, frequency_response_loop
from torsionkit.toolkit import read_model


def best_of(fn, repeats=5):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def campbell_and_orders() -> tuple[int, int]:
    from torsionkit.linear.campbell_diagram import campbell
    from torsionkit.linear.orders import order_response
    from torsionkit.linear.sweep import linear_sweep
    from torsionkit.nonlinear.engine.excitation import TorqueHarmonics

    model = read_model("compact-fwd")
    speeds = np.linspace(800, 6000, 100) * np.pi / 30
    result = campbell(model, speeds)
    engine = model.engine
    table = TorqueHarmonics(
        np.array([2.0, 4.0, 6.0]), np.array([60.0, 15.0, 4.0]), 0.0, np.array(engine.phases)
    )
    points = 0
    for branch in result.branches:
        torque = branch.engine_torque
        sweep = linear_sweep(model, branch.gear, torque, speeds)
        order_response(sweep, lambda w: table, None, list(sweep.reference.dof_names))
        points += len(speeds)
    return len(result.branches), points


def main() -> None:
    start = time.perf_counter()
    branches, points = campbell_and_orders()
    elapsed = time.perf_counter() - start
    print(
        f"Campbell + order response, compact-fwd: {branches} gear/condition branches, "
        f"{points} operating points: {elapsed:.3f} s (target < 1 s)"
    )
    lin = linearize(read_model("compact-fwd"), "drive-3", mounts="flexible")
    inputs, outputs = ["engine"], ["input_shaft", "isolator.torque"]
    f = np.geomspace(1.0, 5000.0, 2000)
    sys_ss = lin.to_statespace(inputs, outputs)
    batched = best_of(lambda: frequency_response(lin, inputs, outputs, f))
    loop = best_of(lambda: frequency_response_loop(lin, inputs, outputs, f), repeats=3)
    pyctrl = best_of(lambda: control.frequency_response(sys_ss, 2 * np.pi * f))
    print(f"compact-fwd drive-3, {len(lin.coordinates)} coordinates, 2000 frequencies")
    print(f"batched solve:              {batched * 1e3:8.2f} ms")
    print(f"python-control (1 call):    {pyctrl * 1e3:8.2f} ms   ratio {pyctrl / batched:6.1f}x")
    print(f"per-frequency solve loop:   {loop * 1e3:8.2f} ms   ratio {loop / batched:6.1f}x")


if __name__ == "__main__":
    main()
