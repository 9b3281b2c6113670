"""Harmonic balance speed: the drivetrain continuation, time integration, clearance oscillator.

1. compact-fwd in coast-3, H = 32, all engine orders, 600-4000 rpm, about 200 points: wall time
   without and with Hill's stability at every point.
2. The same continuation with single-order (order 2) excitation against reaching the same
   steady states by time integration (the compiled simulator under the prescribed torque,
   1 s of transient and 0.3 s to fit the order): the time integration is run at 6 speeds and
   scaled to the HB's number of points; both measured in this run.
3. The Comparin-Singh clearance oscillator (ζ = 0.05, F_m = 0.1, F_a = 0.05), Ω 0.2-1.4, H = 15:
   points, wall time, with and without Hill's method.
"""

import dataclasses
import math
import time

import numpy as np

RPM = math.pi / 30


def drivetrain() -> None:
    from torsionkit.linear.operating_point import BUNDLED_POINTS
    from torsionkit.nonlinear.hb_drivetrain import DrivetrainHB
    from torsionkit.toolkit import read_model

    model = read_model("compact-fwd")
    point = BUNDLED_POINTS["coast-3"]
    hb = DrivetrainHB(model, point, harmonics=32)
    hb.sweep(1500 * RPM, 1510 * RPM, points=2, stability=False)  # excitation grid warm-up
    for stability in (False, True):
        start = time.perf_counter()
        res = hb.sweep(600 * RPM, 4000 * RPM, points=200, stability=stability)
        wall = time.perf_counter() - start
        unstable = int(np.sum(res.stable == False))  # noqa: E712 - object array of bools
        print(
            f"compact-fwd coast-3, H = 32, orders {hb.orders.min():g}-{hb.orders.max():g}, "
            f"600-4000 rpm: {len(res.branch.solutions)} points in {wall:.2f} s "
            f"({'with' if stability else 'without'} Hill stability; target < 5 s); "
            f"turning points {len(res.jump_speeds)}, unstable points {unstable}, "
            f"AFT samples up to {res.branch.basis.samples}"
        )
    return hb


def versus_time_integration() -> None:
    from torsionkit.linear.operating_point import BUNDLED_POINTS
    from torsionkit.nonlinear.hb_drivetrain import DrivetrainHB
    from torsionkit.nonlinear.lowering import lower, static_coordinates
    from torsionkit.nonlinear.simulate import run_free
    from torsionkit.toolkit import read_model

    model = read_model("compact-fwd")
    point = BUNDLED_POINTS["coast-3"]
    hb = DrivetrainHB(model, point, harmonics=32, orders=(2.0,), structural="viscous")
    start = time.perf_counter()
    res = hb.sweep(600 * RPM, 4000 * RPM, points=200, stability=False)
    wall_hb = time.perf_counter() - start
    n_points = len(res.branch.solutions)
    low = lower(hb.dt)
    force = hb.dt.transform.T @ hb.dt.engine_input()
    run_free(low, *static_coordinates(low, hb.solver.solve(point)), 0.01, force)  # compile
    speeds = np.linspace(700, 3900, 6) * RPM
    start = time.perf_counter()
    for speed in speeds:
        state = hb.solver.solve(dataclasses.replace(point, engine_speed=speed))
        q0, v0 = static_coordinates(low, state)
        h = hb.excitation(speed)
        c = h.total()[int(np.flatnonzero(np.isclose(h.orders, 2.0))[0])]
        run_free(low, q0, v0, 1.3, force, (point.engine_torque, abs(c), 2 * speed, np.angle(c)))
    wall_td = (time.perf_counter() - start) / len(speeds) * n_points
    print(
        f"order-2 excitation, {n_points} points: HB {wall_hb:.2f} s, time integration to the "
        f"same steady states {wall_td:.0f} s (6 speeds scaled): ratio {wall_td / wall_hb:.0f}x "
        "(target ≥ 20x)"
    )


def clearance() -> None:
    from torsionkit.nonlinear.hb_basis import FourierBasis
    from torsionkit.nonlinear.hb_examples import clearance_oscillator, in_contact_start
    from torsionkit.nonlinear.hb_solve import continuation
    from torsionkit.nonlinear.hb_stability import hill_stability

    zeta, fm, fa = 0.05, 0.1, 0.05
    problem = clearance_oscillator(zeta, fm, fa)
    basis = FourierBasis(15, 1024)
    y0 = in_contact_start(zeta, fm, fa, 0.2, basis.size)
    for stability in (None, hill_stability):
        start = time.perf_counter()
        branch = continuation(
            problem, basis, y0, 0.2, 1.4, 0.003, max_step=0.003, stability=stability
        )
        wall = time.perf_counter() - start
        print(
            f"clearance oscillator Ω 0.2-1.4, H = 15: {len(branch.solutions)} points in "
            f"{wall:.2f} s ({'with' if stability else 'without'} Hill stability), folds at "
            + ", ".join(f"{f:.4f}" for f in branch.folds)
        )


if __name__ == "__main__":
    drivetrain()
    versus_time_integration()
    clearance()
