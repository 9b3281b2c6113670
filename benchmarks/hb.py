"""Harmonic balance speed: the drivetrain continuation, time integration, clearance oscillator.

1. compact-fwd in coast-3, H = 32, all engine orders, 600-4000 rpm, about 200 points: wall time
   without and with Hill's stability at every point.
2. The same continuation with single-order (order 2) excitation against reaching the same
   steady states by time integration (the compiled simulator under the prescribed torque,
   1 s of transient and 0.3 s to fit the order): the time integration is run at 6 speeds and
   scaled to the HB's number of points; both measured in this run.
3. The Comparin-Singh clearance oscillator (ζ = 0.05, F_m = 0.1, F_a = 0.05), Ω 0.2-1.4, H = 15:
   points, wall time, with and without Hill's method.
4. The free-gear backlashes: compact-fwd in drive-3 (60 N·m), 600-4000 rpm, about 200 points,
   H = 32: the continuation, then the four free gears' rattle at every point by shooting on its
   shaft motion (one-way and two-way coupling; where the rattle is irregular, averaged until
   the standard error is 3 % of the mean, 20-60 periods), on the machine's cores and on one;
   against the full simulator on a dyno with its own engine run for 1 s of transient plus the
   fewest periods the HB averages an irregular rattle over (20: a lower bound of what reaching
   the same statistics takes), at 6 speeds, scaled to the sweep's points; both measured in
   this run.
"""

import dataclasses
import math
import time

import numpy as np

RPM = math.pi / 30


def drivetrain() -> None:
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_point import BUNDLED_POINTS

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
            f"({'with' if stability else 'without'} Hill stability); "
            f"turning points {len(res.jump_speeds)}, unstable points {unstable}, "
            f"AFT samples up to {res.branch.basis.samples}"
        )
    return hb


def versus_time_integration() -> None:
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.timedomain.lowering import lower, static_coordinates
    from torsionkit.nonlinear.timedomain.simulate import run_free
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_point import BUNDLED_POINTS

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
    from torsionkit.nonlinear.harmonic.basis import FourierBasis
    from torsionkit.nonlinear.harmonic.examples import clearance_oscillator, in_contact_start
    from torsionkit.nonlinear.harmonic.solve import continuation
    from torsionkit.nonlinear.harmonic.stability import hill_stability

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


def free_gears() -> None:
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.harmonic.free_gears import BLOCK, MIN_BLOCKS, free_gear_rattle
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.simulate import simulate
    from torsionkit.nonlinear.verification import held_speed_model
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_point import BUNDLED_POINTS

    model = read_model("compact-fwd")
    point = BUNDLED_POINTS["drive-3"]
    hb = DrivetrainHB(model, point, harmonics=32)
    warm = hb.sweep(2000 * RPM, 2010 * RPM, points=2, stability=False)
    free_gear_rattle(warm, coupling="one-way", sample=5, settle=2)  # compile the kernel
    start = time.perf_counter()
    res = hb.sweep(600 * RPM, 4000 * RPM, points=200, stability=False)
    wall_hb = time.perf_counter() - start
    n = len(res.branch.solutions)
    walls = {}
    for coupling, workers in (("one-way", None), ("one-way", 1), ("two-way", None)):
        rattle = free_gear_rattle(res, coupling=coupling, sample=60, workers=workers)
        label = coupling + (", 1 thread" if workers == 1 else "")
        walls[label] = rattle.wall_time
        orbits = [o for m in rattle.meshes for o in rattle.orbits[m]]
        regimes = [o.regime for o in orbits]
        total = wall_hb + rattle.wall_time
        print(
            f"compact-fwd drive-3, H = 32, 600-4000 rpm: {n} points, continuation {wall_hb:.2f} s "
            f"+ free-gear rattle ({label}) {rattle.wall_time:.2f} s = {total:.2f} s "
            "(target < 5 s); regimes over the 4 gears: "
            + ", ".join(f"{k} {regimes.count(k)}" for k in ("on flank", "periodic", "irregular"))
            + f"; periods averaged: mean {np.mean([o.periods for o in orbits]):.1f}"
        )
    held = held_speed_model(model)
    maps = maps_for(held.engine)
    speeds = np.linspace(700, 3900, 6) * RPM
    simulate(held, Maneuver("warm", 3, 2000 * RPM, 0.05, (0.0,), (0.4,)), maps=maps)
    wall_td = 0.0
    for speed in speeds:
        request = maps.request_for(speed, point.engine_torque)
        # transient + the fewest base periods (crank) the HB averages an irregular rattle over
        duration = 1.0 + MIN_BLOCKS * BLOCK * 2 * math.pi / speed
        man = Maneuver("held", 3, speed, duration, (0.0,), (request,))
        start = time.perf_counter()
        simulate(held, man, maps=maps)
        wall_td += time.perf_counter() - start
    wall_td = wall_td / len(speeds) * n
    for coupling, wall in walls.items():
        print(
            f"free gears ({coupling}): HB + shooting {wall_hb + wall:.1f} s, simulator for 1 s "
            f"+ {MIN_BLOCKS * BLOCK} periods per speed {wall_td:.0f} s (6 speeds scaled): ratio "
            f"{wall_td / (wall_hb + wall):.1f}x"
        )


if __name__ == "__main__":
    drivetrain()
    versus_time_integration()
    clearance()
    free_gears()
