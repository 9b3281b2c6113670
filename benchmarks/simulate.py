"""Simulator speed against the previous kernel, measured in the same run, and against scipy.

1. compact-fwd, coast-isc-3 (12 s simulated, warm caches): the compiled integration (the time
   inside the kernel's ``integrate`` calls), the whole ``simulate`` call, steps and rejected
   steps, for this tree and for a baseline commit (``--baseline``, default ``HEAD~1``: checked
   out into a temporary git worktree and run in a subprocess with its own numba cache), and the
   ratio, and the steps redone with their size cut to land on an event (every step attempt
   costs six right-hand-side evaluations). The whole ``torsionkit simulate`` process (imports,
   run, writing the outputs) of both.
2. shift-2-3 with clutch and synchronizer stick-slip, and the cost of the stick-slip topology.
3. The drivetrain of compact-fwd in 3rd gear driven by a prescribed coast torque plus order 2
   over 0.5 s, dry friction regularized (ε = 0.01 rad/s, so that scipy solves the same
   problem): our compiled integrator vs scipy ``solve_ivp`` (RK45) on the same right-hand side
   (``python_rhs``) at the same tolerances, with the end states' deviation to show matched
   accuracy: once with the compiled right-hand side called from Python, once in pure Python
   (NUMBA_DISABLE_JIT=1, in a subprocess over a shorter span scaled to 0.5 s), the baseline.
"""

import argparse
import contextlib
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

RPM = math.pi / 30
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def coast_figures() -> dict:
    """Run coast-isc-3 twice (the first warms the caches); return the second run's figures."""
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.timedomain import _kernels as sk
    from torsionkit.nonlinear.timedomain.maneuvers import BUNDLED_MANEUVERS
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    inside = [0.0]
    redone = [None]
    integrate = sk.integrate

    def timed(*args):
        start = time.perf_counter()
        out = integrate(*args)
        inside[0] += time.perf_counter() - start
        counters = args[-1].counters
        if counters.size > 4:  # a kernel that counts the steps redone to land on events
            redone[0] = (redone[0] or 0) + int(counters[4])
        return out

    sk.integrate = timed
    model = read_model("compact-fwd")
    maps = maps_for(model.engine)
    start = time.perf_counter()
    simulate(model, dataclasses.replace(BUNDLED_MANEUVERS["coast-isc-3"], duration=0.01), maps=maps)
    first = time.perf_counter() - start
    inside[0] = 0.0
    redone[0] = None
    run = simulate(model, "coast-isc-3", maps=maps)
    return {
        "first_call_s": first,
        "kernel_s": inside[0],
        "simulate_s": run.wall_time,
        "simulated_s": float(run.time[-1]),
        "steps": run.steps,
        "rejected": run.rejected_steps,
        "events": len(run.events),
        "redone": redone[0],
    }


def process_time(python: str, env: dict, out: Path) -> float:
    """Return the wall time of one ``torsionkit simulate`` process on coast-isc-3. [s]"""
    command = [python, "-m", "torsionkit", "simulate", "compact-fwd", "--maneuver", "coast-isc-3"]
    start = time.perf_counter()
    subprocess.run(
        [*command, "-o", str(out), "--no-progress"], env=env, check=True, capture_output=True
    )
    return time.perf_counter() - start


@contextlib.contextmanager
def baseline_tree(revision: str):
    """Check ``revision`` out into a temporary worktree; yield its ``src`` folder."""
    folder = Path(tempfile.mkdtemp(prefix="tk-baseline-"))
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(folder), revision],
        check=True,
        capture_output=True,
    )
    try:
        yield folder / "src"
    finally:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(folder)],
            check=False,
            capture_output=True,
        )


def versus_baseline(revision: str) -> None:
    with baseline_tree(revision) as src:
        env = dict(os.environ, PYTHONPATH=str(src))
        code = (
            f"import sys, json; sys.path.insert(0, {str(HERE)!r}); import simulate as b; "
            "print(json.dumps(b.coast_figures()))"
        )
        old = json.loads(
            subprocess.run(
                [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
            ).stdout.splitlines()[-1]
        )
        new = coast_figures()
        with tempfile.TemporaryDirectory() as tmp:
            # warm both trees' caches for the command line, then time one process each
            process_time(sys.executable, env, Path(tmp) / "old")
            process_time(sys.executable, os.environ.copy(), Path(tmp) / "new")
            old["process_s"] = process_time(sys.executable, env, Path(tmp) / "old")
            new["process_s"] = process_time(sys.executable, os.environ.copy(), Path(tmp) / "new")
    print(f"coast-isc-3, {new['simulated_s']:.1f} s simulated; baseline {revision} | this tree:")
    for key, label in (
        ("kernel_s", "compiled integration [s]"),
        ("simulate_s", "simulate() call [s]"),
        ("process_s", "torsionkit simulate process [s]"),
    ):
        print(f"  {label:34s} {old[key]:7.2f} | {new[key]:7.2f}   ratio {old[key] / new[key]:.2f}x")
    for key in ("steps", "rejected", "events", "redone"):
        print(f"  {key:34s} {_count(old.get(key)):>7s} | {_count(new.get(key)):>7s}")
    print(
        f"  first call (JIT or cache load) [s] {old['first_call_s']:7.2f} | "
        f"{new['first_call_s']:7.2f}"
    )


def _count(value) -> str:
    """Return a count as text, n/a for a figure the kernel does not report."""
    return "n/a" if value is None else str(value)


def case():
    """Return the 0.5 s comparison case: drivetrain, initial state, forcing, tolerances."""
    from torsionkit.nonlinear.timedomain import _kernels as sk
    from torsionkit.nonlinear.timedomain.lowering import lower, static_coordinates
    from torsionkit.nonlinear.timedomain.simulation import Tolerances
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import solve_operating_point

    state = solve_operating_point(read_model("compact-fwd"), "gear=3,rpm=1500,torque=-25")
    dt = state.drivetrain
    low = lower(dt, friction_regularization=sk.V_EPS)
    q0, v0 = static_coordinates(low, state)
    force = dt.transform.T @ dt.engine_input()
    forcing = (-25.0, 40.0, 2 * 1500 * RPM, 0.0)  # mean coast torque plus order 2
    tol = Tolerances(rtol=1e-6, atol_angle=1e-8, atol_speed=1e-6, max_step=2e-4)
    return low, q0, v0, force, forcing, tol


def scipy_run(span: float):
    """Run scipy RK45 over ``span`` on the case; return (wall time, solution)."""
    from torsionkit.nonlinear.timedomain.simulation import python_rhs

    low, q0, v0, force, forcing, tol = case()
    n = low.n
    atol = np.concatenate([np.full(n, tol.atol_angle), np.full(n, tol.atol_speed)])
    start = time.perf_counter()
    sol = solve_ivp(
        python_rhs(low, force, forcing),
        (0, span),
        np.concatenate([q0, v0]),
        method="RK45",
        rtol=tol.rtol,
        atol=atol,
        max_step=tol.max_step,
    )
    return time.perf_counter() - start, sol


def versus_scipy() -> None:
    from torsionkit.nonlinear.timedomain.simulation import run_free

    low, q0, v0, force, forcing, tol = case()
    n = low.n
    run_free(low, q0, v0, 0.01, force, forcing, tol)  # compile
    ours = run_free(low, q0, v0, 0.5, force, forcing, tol)
    scipy_run(0.001)  # compile the right-hand side's call path
    wall, ref = scipy_run(0.5)
    deviation = np.abs(np.concatenate([ours.coordinates[-1], ours.speeds[-1]]) - ref.y[:, -1])
    rel = deviation[n:].max() / np.abs(ref.y[n:, -1]).max()
    print(
        f"0.5 s, compact-fwd in 3rd gear under coast torque + order 2: ours "
        f"{ours.wall_time:.3f} s ({ours.steps} steps), scipy RK45 with the compiled right-hand "
        f"side {wall:.2f} s ({ref.t.size} steps): ratio {wall / ours.wall_time:.0f}x; "
        f"end-state speed deviation {rel:.1e} of the largest speed"
    )
    span = 0.02
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    code = (
        f"import sys; sys.path.insert(0, {str(HERE)!r}); import simulate as b; "
        f"print(b.scipy_run({span})[0])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    python_wall = float(out.stdout) * (0.5 / span)
    print(
        f"scipy RK45 with the same right-hand side in pure Python (NUMBA_DISABLE_JIT=1, "
        f"{span} s scaled to 0.5 s): {python_wall:.0f} s: ratio "
        f"{python_wall / ours.wall_time:.0f}x (target ≥ 400x)"
    )


def shift() -> None:
    """shift-2-3 with clutch and synchronizer stick-slip, and the cost of the stick-slip topology.

    The same 1 s in 3rd gear (request 0.5 from 2000 rpm) in the locked topology and in the
    stick-slip topology with clutch and synchronizer stuck (constraints solved at every
    evaluation), measured in one run.
    """
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    model = read_model("compact-fwd")
    maps = maps_for(model.engine)
    run = simulate(model, "shift-2-3", maps=maps)
    slips = sum(int(np.sum(run.friction_events(n)[:, 1] == -2)) for n in run.lowered.friction_names)
    print(
        f"shift-2-3: {run.time[-1]:.2f} s simulated in {run.wall_time:.2f} s wall, "
        f"{run.steps} steps, {run.rejected_steps} rejected, {slips} breakaways/releases"
    )
    drive = Maneuver("drive-3", 3, 2000 * RPM, 1.0, (0.0,), (0.5,))
    simulate(model, dataclasses.replace(drive, duration=0.01), maps=maps, slip=True)
    locked = simulate(model, drive, maps=maps)
    slip = simulate(model, drive, maps=maps, slip=True)
    print(
        f"1 s in 3rd: locked {locked.wall_time:.2f} s ({locked.steps} steps), stick-slip "
        f"topology {slip.wall_time:.2f} s ({slip.steps} steps): ratio "
        f"{slip.wall_time / locked.wall_time:.2f}"
    )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default="HEAD~1", help="git revision of the baseline")
    args = parser.parse_args()
    versus_baseline(args.baseline)
    shift()
    versus_scipy()
