"""Harmonic balance speed: the drivetrain continuation, time integration, clearance oscillator.

1. compact-fwd in coast-3, H = 32, all engine orders, 600-4000 rpm, about 200 points: wall time
   without stability, with the Floquet multipliers at every point by the monodromy (the
   default) and by Hill's method (``stability_method="hill"``, the previous default), each the
   best of 3 runs; the stability's cost per point and the ratio of the two sweeps.
2. The same continuation with single-order (order 2) excitation against reaching the same
   steady states by time integration (the compiled simulator under the prescribed torque,
   1 s of transient and 0.3 s to fit the order): the time integration is run at 6 speeds and
   scaled to the HB's number of points; both measured in this run.
3. The Comparin-Singh clearance oscillator (ζ = 0.05, F_m = 0.1, F_a = 0.05), Ω 0.2-1.4, H = 15:
   points, wall time, without stability, with the monodromy and with Hill's method (its
   defaults, on the solution's basis, and with the law derivatives' jumps located at 4096
   samples); each stability's cost per point and its ratio to the monodromy's.
4. The free-gear backlashes: compact-fwd in drive-3 (60 N·m), 600-4000 rpm, about 200 points,
   H = 32: the continuation, then the four free gears' rattle at every point by shooting on its
   shaft motion (one-way and two-way coupling; where the rattle is irregular, averaged until
   the standard error is 3 % of the mean, 20-60 periods), on the machine's cores and on one;
   against the full simulator on a dyno with its own engine run for 1 s of transient plus the
   fewest periods the HB averages an irregular rattle over (20: a lower bound of what reaching
   the same statistics takes), at 6 speeds, scaled to the sweep's points; both measured in
   this run.

``--baseline DIR``: also run parts 1 and 3 with an earlier torsionkit's sources (``DIR/src``,
e.g. a git worktree of an earlier commit) in a subprocess, without and with its stability (its
``sweep(stability=True)``, Hill's method before the monodromy), and print the ratios of this
tree's timings to those. ``--only stability`` runs parts 1 and 3 only.
"""

import dataclasses
import functools
import math
import time

import numpy as np

RPM = math.pi / 30


def _best(run, repeat: int = 3):
    """Return the best wall and CPU times of ``repeat`` calls of ``run`` [s], the last result.

    The CPU time (this process's) is the less sensitive to other loads on the machine.
    """
    best, cpu, out = math.inf, math.inf, None
    for _ in range(repeat):
        start, clock = time.perf_counter(), time.process_time()
        out = run()
        best = min(best, time.perf_counter() - start)
        cpu = min(cpu, time.process_time() - clock)
    return (best, cpu), out


def _methods():
    """Return the stability methods of this tree's sweep: (label, keyword arguments)."""
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB

    if "stability_method" in DrivetrainHB.sweep.__code__.co_varnames:
        return [
            ("none", {"stability": False}),
            ("monodromy", {"stability": True, "stability_method": "monodromy"}),
            ("hill", {"stability": True, "stability_method": "hill"}),
        ]
    return [("none", {"stability": False}), ("hill", {"stability": True})]


def drivetrain_walls() -> dict:
    """Best-of-3 wall times of the coast-3 sweep per stability method, and its points. [s]"""
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    model = read_model("compact-fwd")
    point = BUNDLED_POINTS["coast-3"]
    hb = DrivetrainHB(model, point, harmonics=32)
    hb.sweep(600 * RPM, 4000 * RPM, points=200, stability=False)  # excitation grid warm-up
    out = {}
    for label, options in _methods():
        (wall, cpu), res = _best(lambda o=options: hb.sweep(600 * RPM, 4000 * RPM, points=200, **o))
        unstable = int(np.sum(res.stable == False))  # noqa: E712 - object array of bools
        out[label] = {
            "wall": wall,
            "cpu": cpu,
            "points": len(res.branch.solutions),
            "unstable": unstable,
            "folds": len(res.jump_speeds),
            "samples": res.branch.basis.samples,
            "orders": [float(hb.orders.min()), float(hb.orders.max())],
        }
    return out


def clearance_walls() -> dict:
    """Best-of-3 wall times of the clearance oscillator's sweep per stability method. [s]"""
    from torsionkit.nonlinear.harmonic import stability as st
    from torsionkit.nonlinear.harmonic.basis import FourierBasis
    from torsionkit.nonlinear.harmonic.examples import clearance_oscillator, in_contact_start
    from torsionkit.nonlinear.harmonic.solve import continuation

    zeta, fm, fa = 0.05, 0.1, 0.05
    problem = clearance_oscillator(zeta, fm, fa)
    basis = FourierBasis(15, 1024)
    y0 = in_contact_start(zeta, fm, fa, 0.2, basis.size)
    methods = [("none", None), ("hill", st.hill_stability)]
    if hasattr(st, "monodromy_stability"):
        methods.insert(1, ("monodromy", st.monodromy_stability))
    if hasattr(st, "HILL_HARMONICS"):  # Hill's on the solution's own basis as well
        own = functools.partial(st.hill_stability, harmonics=15, samples=0)
        methods.append(("hill on the solution's basis", own))
    if "locate_jumps" in st.hill_selection.__code__.co_varnames:  # fewer samples, jumps located

        def located(problem, basis, solution):
            mu = st.hill_selection(problem, basis, solution, samples=4096, locate_jumps=True)
            return bool(np.all(np.abs(mu.multipliers) <= 1 + 1e-6)), mu.multipliers

        methods.append(("hill with the jumps located at 4096 samples", located))
    out = {}
    for label, stability in methods:
        (wall, cpu), branch = _best(
            lambda s=stability: continuation(
                problem, basis, y0, 0.2, 1.4, 0.003, max_step=0.003, stability=s
            )
        )
        out[label] = {
            "wall": wall,
            "cpu": cpu,
            "points": len(branch.solutions),
            "folds": branch.folds,
        }
    return out


def _baseline(directory: str) -> dict:
    """Parts 1 and 3 run with the sources in ``directory``/src, in a subprocess."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=os.path.join(directory, "src"))
    done = subprocess.run(
        [sys.executable, __file__, "--walls"], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def drivetrain(walls: dict, baseline: dict | None = None) -> None:
    for label, w in walls.items():
        what = "without stability" if label == "none" else f"stability by {label} at every point"
        print(
            f"compact-fwd coast-3, H = 32, orders {w['orders'][0]:g}-{w['orders'][1]:g}, "
            f"600-4000 rpm: {w['points']} points in {w['wall']:.2f} s, CPU {w['cpu']:.2f} s "
            f"({what}; best of 3); "
            f"turning points {w['folds']}, unstable points {w['unstable']}, "
            f"AFT samples up to {w['samples']}"
        )
    if "monodromy" in walls:
        n = walls["none"]["points"]
        cost = {
            k: (walls[k]["wall"] - walls["none"]["wall"]) / n * 1e3 for k in ("monodromy", "hill")
        }
        print(
            f"coast-3 sweep with stability: monodromy {walls['monodromy']['wall']:.2f} s "
            f"(target <= 2.5 s), Hill {walls['hill']['wall']:.2f} s: "
            f"{walls['hill']['wall'] / walls['monodromy']['wall']:.1f}x (CPU "
            f"{walls['hill']['cpu'] / walls['monodromy']['cpu']:.1f}x); the stability's cost "
            f"per point {cost['monodromy']:.2f} ms against {cost['hill']:.2f} ms"
        )
    if baseline is not None:
        old = baseline["drivetrain"]
        print(
            f"against the baseline tree: without stability {old['none']['wall']:.2f} s -> "
            f"{walls['none']['wall']:.2f} s ({old['none']['wall'] / walls['none']['wall']:.2f}x); "
            f"with stability {old['hill']['wall']:.2f} s -> {walls['monodromy']['wall']:.2f} s "
            f"({old['hill']['wall'] / walls['monodromy']['wall']:.1f}x; CPU "
            f"{old['hill'].get('cpu', math.nan) / walls['monodromy']['cpu']:.1f}x)"
        )


def versus_time_integration() -> None:
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.timedomain.lowering import lower, static_coordinates
    from torsionkit.nonlinear.timedomain.simulation import run_free
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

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


def clearance(walls: dict, baseline: dict | None = None) -> None:
    for label, w in walls.items():
        what = "without stability" if label == "none" else f"with {label} at every point"
        print(
            f"clearance oscillator Ω 0.2-1.4, H = 15: {w['points']} points in {w['wall']:.2f} s, "
            f"CPU {w['cpu']:.2f} s ({what}; best of 3), folds at "
            + ", ".join(f"{f:.4f}" for f in w["folds"])
        )
    if "monodromy" in walls:
        n = walls["none"]["points"]
        for label, w in walls.items():
            if label in ("none", "monodromy"):
                continue
            text = []
            for kind in ("wall", "cpu"):  # CPU: the less sensitive to the machine's load
                base = walls["none"][kind]
                mono = (walls["monodromy"][kind] - base) / n * 1e3
                cost = (w[kind] - base) / n * 1e3
                text.append(f"{kind} {cost:.1f} ms against {mono:.1f} ms ({cost / mono:.1f}x)")
            print(
                f"clearance oscillator stability per point, {label} against the monodromy: "
                + "; ".join(text)
            )
    if baseline is not None:
        old = baseline["clearance"]
        new = walls.get("monodromy", walls["hill"])
        print(
            f"against the baseline tree: without stability {old['none']['wall']:.2f} s -> "
            f"{walls['none']['wall']:.2f} s; with stability {old['hill']['wall']:.2f} s -> "
            f"{new['wall']:.2f} s ({old['hill']['wall'] / new['wall']:.1f}x)"
        )


def free_gears() -> None:
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.harmonic.free_gears import BLOCK, MIN_BLOCKS, free_gear_rattle
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.nonlinear.verification import held_speed_model
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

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
    import argparse
    import json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="an earlier torsionkit source tree to compare with")
    parser.add_argument("--only", choices=["stability"], help="run parts 1 and 3 only")
    parser.add_argument("--walls", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.walls:  # the baseline's subprocess: its timings as one JSON line
        print(json.dumps({"drivetrain": drivetrain_walls(), "clearance": clearance_walls()}))
    else:
        old = _baseline(args.baseline) if args.baseline else None
        drivetrain(drivetrain_walls(), old)
        if args.only is None:
            versus_time_integration()
        clearance(clearance_walls(), old)
        if args.only is None:
            free_gears()
