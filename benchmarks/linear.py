"""FRF over 2000 frequencies: batched solve vs one python-control call vs a per-frequency loop."""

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


def main() -> None:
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
