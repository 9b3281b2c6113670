"""Compile every kernel once, for all the processes that use them.

numba compiles a kernel at its first call and keeps it in its on-disk cache (``cache=True``), so
a process compiles only what no process compiled before. On a cold cache, every process of a
pool would compile the same kernels at once. :func:`ensure_compiled` runs tiny cases of each
analysis that calls a kernel, which compiles each kernel with the signatures the analyses use,
and stamps the cache as complete (:mod:`torsionkit.toolkit.jit`). Once stamped, it only compares
file sizes and times (a few milliseconds, without importing numba).

The cases are in **stages**, each compiled by one process while it holds the stage's lock:

- ``base``: a quasi-static operating point and one engine cycle (the laws' and the engine's
  kernels, which every analysis calls);
- ``harmonic``: a harmonic-balance solution with Hill stability;
- ``simulator``: 5 ms of a coast and of a shift with the engine and controller, a
  prescribed-torque run and the engine alone;
- ``rattle``: a free gear's rattle under a prescribed shaft motion (its kernel takes the
  longest to compile, and needs none of the others).

Two processes run at once: one compiles base, harmonic and simulator in turn, the other rattle.
A caller that does not wait (``wait=False``: the study runner and the sweeps, before their
process pools start) goes on at once, and each job waits only for the stages it needs
(:func:`wait_for`): a simulation does not wait for the rattle kernels. ``make venv`` runs it
after installing, and waits::

    python -m torsionkit.nonlinear.warmup

Under ``NUMBA_DISABLE_JIT=1`` there is nothing to compile and it does nothing.
"""

from __future__ import annotations

import argparse
import atexit
import dataclasses
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from torsionkit.toolkit import jit

RPM = math.pi / 30

STAGES = ("base", "harmonic", "simulator", "rattle")
"""The stages of the warm-up cases."""

GROUPS: dict[str, tuple[str, ...]] = {
    "rattle": ("rattle",),
    "main": ("base", "harmonic", "simulator"),
}
"""The stages each warm-up process compiles, in turn (the rattle process starts first)."""


def _base_cases() -> None:
    """Solve a quasi-static operating point and run one engine cycle (laws, engine kernels)."""
    # deferred: the laws' and the engine's modules load their kernels
    from torsionkit.nonlinear.engine.model import CylinderControl, EngineModel
    from torsionkit.toolkit.assembly import assemble
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import StaticSolver, operating_point

    model = read_model("compact-fwd")
    StaticSolver(assemble(model, 3)).solve(operating_point("drive-3"))
    control = CylinderControl(60e3, 14.7, math.radians(-20.0), math.radians(50.0))
    EngineModel(model.engine).cylinder_cycle(control, 2000 * RPM)


def _simulator_cases() -> None:
    """Simulate 5 ms of a coast and of a shift, a prescribed-torque run and the engine alone."""
    # deferred: numpy loads with the cases only; the stamp check starts without it
    import numpy as np

    # deferred: the simulator's modules load its kernels
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.engine.model import EngineModel
    from torsionkit.nonlinear.engine.standalone import simulate_engine
    from torsionkit.nonlinear.timedomain.lowering import lower
    from torsionkit.nonlinear.timedomain.maneuvers import maneuver
    from torsionkit.nonlinear.timedomain.simulation import run_free, simulate
    from torsionkit.toolkit.assembly import assemble
    from torsionkit.toolkit.modelfile import read_model

    model = read_model("compact-fwd")
    for name in ("coast-isc-3", "shift-2-3"):
        simulate(model, dataclasses.replace(maneuver(name), duration=0.005))
    low = lower(assemble(model, 3))
    run_free(low, np.zeros(low.n), np.zeros(low.n), 0.001)
    engine = model.engine
    simulate_engine(EngineModel(engine), maps_for(engine), 0.005, initial_speed=800 * RPM)


def _harmonic_cases() -> None:
    """Solve a harmonic balance at one speed with Hill stability."""
    # deferred: the harmonic balance's modules load its kernels, in the warm-up's process only
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import operating_point

    hb = DrivetrainHB(read_model("compact-fwd"), operating_point("coast-3"), harmonics=4)
    hb.solve_at([1500 * RPM])  # the kernels of a sweep's points, and Hill's


def _rattle_cases() -> None:
    """Follow a free gear's rattle (1st gear's, in 3rd) under a prescribed shaft motion."""
    # deferred: numpy loads with the cases only; the stamp check starts without it
    import numpy as np

    # deferred: the rattle kernels load in the warm-up's process only
    from torsionkit.nonlinear.harmonic.free_gears import (
        free_gear_plants,
        harmonic_motion,
        rattle_orbit,
    )
    from torsionkit.toolkit.assembly import assemble
    from torsionkit.toolkit.modelfile import read_model

    (plant,) = free_gear_plants(assemble(read_model("compact-fwd"), 3), ["gear1.mesh"])
    p = np.zeros(4, complex)
    p[1] = 2e-4  # order 2 of the shaft's speed at 1500 rpm [rad]
    motion = harmonic_motion(plant, 1500 * RPM, p, np.zeros(4, complex), 50.0, 150.0)
    rattle_orbit(plant, motion, np.zeros(2), settle=2, sample=8)


_CASES: dict[str, Callable[[], None]] = {
    "base": _base_cases,
    "simulator": _simulator_cases,
    "harmonic": _harmonic_cases,
    "rattle": _rattle_cases,
}


@dataclass(frozen=True)
class WarmUp:
    """What a call of :func:`ensure_compiled` did.

    Parameters
    ----------
    started : tuple of str
        Stages whose compilation it started (empty: the stamp held, or others compile them).
    seconds : float
        Its wall time (up to its return; with ``wait=False`` the stages go on after it). [s]
    """

    started: tuple[str, ...]
    seconds: float

    @property
    def built(self) -> bool:
        """Whether it compiled (or started compiling) anything."""
        return bool(self.started)


def _kernel_modules() -> list:
    """Import every module that defines cached kernels; return them."""
    # deferred: the kernels' modules load numba; the stamp check runs without them
    from torsionkit.nonlinear.engine import _kernels as engine_kernels
    from torsionkit.nonlinear.harmonic import _floquet_kernels, _rattle_kernels, basis
    from torsionkit.nonlinear.harmonic import laws as hb_laws
    from torsionkit.nonlinear.timedomain import _kernels as sim_kernels
    from torsionkit.toolkit.laws import (
        cardan,
        contact,
        drag,
        friction,
        friction_sign,
        hysteresis,
        isolator,
        linear,
        slip,
    )
    from torsionkit.toolkit.laws import point as law_point

    return [
        cardan,
        contact,
        drag,
        friction,
        friction_sign,
        hysteresis,
        isolator,
        linear,
        slip,
        law_point,
        engine_kernels,
        sim_kernels,
        hb_laws,
        basis,
        _floquet_kernels,
        _rattle_kernels,
    ]


def run_cases(stages: tuple[str, ...] = STAGES) -> None:
    """Run the warm-up cases of ``stages`` in this process (compiling what is not cached)."""
    for stage in stages:
        _CASES[stage]()


def _jit_disabled() -> bool:
    return os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0")


def wait_for(*stages: str) -> None:
    """Wait until the kernels of ``stages`` are compiled, if a warm-up is compiling them now."""
    jit.wait_for(*stages)


def compiling(stage: str) -> bool:
    """Return whether a warm-up is compiling the kernels of ``stage`` now."""
    return jit.busy(stage)


def stamp_if_complete() -> bool:
    """Stamp the cache as complete once every stage is compiled; return whether it is stamped."""
    with jit.building_lock():
        if any(jit.busy(stage) or not jit.is_done(stage) for stage in STAGES):
            return False
        jit.write_stamp(jit.dispatchers(_kernel_modules()))
    return True


_RUNNING: list[subprocess.Popen] = []
"""The warm-up processes this process started (reaped as they end)."""


def _reap() -> None:
    """Collect the warm-up processes that have ended (the others go on on their own)."""
    _RUNNING[:] = [proc for proc in _RUNNING if proc.poll() is None]


atexit.register(_reap)


def _start(group: str, fds: list[int]) -> subprocess.Popen:
    """Start the process that compiles ``group``'s stages, holding their claimed locks."""
    env = dict(os.environ)  # the same torsionkit as this process, wherever it was found
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(jit.PACKAGE.parent), env.get("PYTHONPATH", "")) if p
    )
    stages = GROUPS[group]
    command = [sys.executable, "-m", "torsionkit.nonlinear.warmup", "--stages", ",".join(stages)]
    command += ["--locks", ",".join(str(fd) for fd in fds)]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, env=env, pass_fds=fds)
    for fd in fds:  # the child holds the locks now, through its copies
        os.close(fd)
    _reap()
    _RUNNING.append(proc)
    return proc


def ensure_compiled(progress: Callable[[str], None] | None = None, *, wait: bool = True) -> WarmUp:
    """Compile every kernel unless the stamp says it is done (see the module docstring).

    Starts one process per group of stages not being compiled by another process now. With
    ``wait`` it returns when they are done (a failed one is an error: :class:`RuntimeError`);
    without, at once: :func:`wait_for` then waits for a stage (a failed one leaves its kernels
    to be compiled by the processes that call them, as without a warm-up). ``progress`` is
    told when compiling starts.
    """
    t0 = time.perf_counter()
    if _jit_disabled() or jit.stamp_holds():
        return WarmUp((), time.perf_counter() - t0)
    started: list[str] = []
    procs = []
    with jit.building_lock():
        if jit.stamp_holds():
            return WarmUp((), time.perf_counter() - t0)
        for group, stages in GROUPS.items():
            fds = [jit.claim(stage) for stage in stages]
            if any(fd is None for fd in fds):  # another process compiles it: wait for that one
                for fd in fds:
                    if fd is not None:
                        jit.release(fd)
                continue
            for stage in stages:
                jit.mark_done(stage, False)
            if not started and progress is not None:
                progress("compiling the kernels once for all processes (numba cache)")
            procs.append((group, _start(group, fds)))
            started.extend(stages)
    if wait:
        wait_for(*STAGES)
        failed = [f"{g} (exit status {p.wait()})" for g, p in procs if p.wait() != 0]
        if failed:
            raise RuntimeError(f"the warm-up cases failed: {', '.join(failed)}")
        stamp_if_complete()
    return WarmUp(tuple(started), time.perf_counter() - t0)


def _compile_stages(stages: tuple[str, ...], fds: list[int]) -> None:
    """Run ``stages`` in order, releasing each one's lock (``fds``) once its kernels are done."""
    locks = dict(zip(stages, fds, strict=False))
    try:
        for stage in stages:
            _CASES[stage]()
            jit.mark_done(stage)
            if stage in locks:
                jit.release(locks.pop(stage))
    finally:
        for fd in locks.values():
            jit.release(fd)
    stamp_if_complete()


def main(argv: list[str] | None = None) -> int:
    """``python -m torsionkit.nonlinear.warmup``: compile every kernel once; exit 0 when done."""
    parser = argparse.ArgumentParser(
        prog="python -m torsionkit.nonlinear.warmup", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--force", action="store_true", help="warm up even if the stamp holds")
    parser.add_argument("--stages", help=argparse.SUPPRESS)  # a warm-up process's own stages
    parser.add_argument("--locks", help=argparse.SUPPRESS)  # and the locks it holds for them
    args = parser.parse_args(argv)
    if args.stages:
        fds = [int(fd) for fd in args.locks.split(",")] if args.locks else []
        _compile_stages(tuple(args.stages.split(",")), fds)
        return 0
    if _jit_disabled():
        print("NUMBA_DISABLE_JIT is set: nothing to compile")
        return 0
    if args.force:
        jit.forget_stamp()
    if jit.stamp_holds():
        print("kernels already compiled and cached")
        return 0
    print("compiling the kernels (numba cache)", flush=True)
    done = ensure_compiled()
    if not jit.stamp_holds():
        print("the kernels' cache is not complete (see the messages above)", file=sys.stderr)
        return 1
    print(f"kernels compiled and cached in {done.seconds:.1f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
