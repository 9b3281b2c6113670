"""How a run of the compiled integrator ended, with what it means and what to do."""

from __future__ import annotations

from enum import IntEnum

from torsionkit.nonlinear.timedomain import _kernels as sk


class RunStatus(IntEnum):
    """Status of one call of the compiled integrator (the kernel's codes)."""

    END = sk.END
    CRANK_TARGET = sk.CRANK_TARGET
    BUFFER_FULL = sk.BUFFER_FULL
    DIVERGED = sk.DIVERGED
    STEP_UNDERFLOW = sk.STEP_UNDERFLOW

    @property
    def ok(self) -> bool:
        """True when the run may go on or has ended normally."""
        return self >= 0

    @property
    def message(self) -> str:
        """What happened, and for a fault what to do about it."""
        return _MESSAGES[self]


_MESSAGES = {
    RunStatus.END: "reached the end time",
    RunStatus.CRANK_TARGET: "reached the crank-angle target",
    RunStatus.BUFFER_FULL: "record buffer full",
    RunStatus.DIVERGED: (
        "the state became non-finite or non-physical (divergence); check the named element's "
        "parameters (a stiffness, damping or inertia far from its class) or tighten the tolerances"
    ),
    RunStatus.STEP_UNDERFLOW: (
        "the step size underflowed (stiffness or a discontinuity the integrator cannot pass); "
        "check the named element for a stiffness out of proportion to its inertias, or loosen "
        "the tolerances"
    ),
}
