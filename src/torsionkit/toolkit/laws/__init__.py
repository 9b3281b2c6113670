"""Element laws: each law type defined once, compiled, and used by every analysis.

A law is a torque as a function of its element's relative angle δ (upstream − downstream,
referred to the upstream shaft) [rad] and relative speed δ̇ [rad/s]; the torque is positive when
it resists a positive δ, i.e. it acts as −τ on the upstream side. Each law type is one module:

- a compiled **point function** ``point(delta, rate, p)`` returning (τ, ∂τ/∂δ, ∂τ/∂δ̇) from the
  element's packed parameter row ``p``;
- its **parameters** as a frozen dataclass with ``kind`` (a :class:`LawKind`), ``pack(eps)``
  giving the row, and its **quasi-static state** (``deflection(torque)``, ``state(...)``).

:func:`~torsionkit.toolkit.laws.point.law_point` dispatches on the kind; the static solver and the
linearization use it through :func:`evaluate` and :func:`tangent`, the harmonic balance and the
simulator call it in their compiled loops. Adding a law type is one module like these plus its
:class:`LawKind` member and its branch in ``law_point`` (docs/element-laws.md shows how).

The point functions are declared with :func:`torsionkit.toolkit.jit.njit`: importing the laws
(reading a model, assembling it) does not load numba; the first call of a kernel does, and installs
the check of the kernels' on-disk cache: a damaged entry is compiled again instead of failing
(:func:`~torsionkit.toolkit.jit.guard_cache`).
"""

from torsionkit.toolkit.laws.contact import ContactLaw
from torsionkit.toolkit.laws.drag import DragLaw
from torsionkit.toolkit.laws.dual_mass import DualMassTable, at_speed, speed_dependent
from torsionkit.toolkit.laws.friction import FrictionLaw
from torsionkit.toolkit.laws.hysteresis import IsolatorHysteresis
from torsionkit.toolkit.laws.isolator import BeyondStopError, IsolatorTable
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind
from torsionkit.toolkit.laws.linear import LinearLaw
from torsionkit.toolkit.laws.pendulum import PendulumLaw
from torsionkit.toolkit.laws.point import evaluate, law_point, tangent
from torsionkit.toolkit.laws.slip import TyreSlipLaw

LAWS = (
    LinearLaw,
    ContactLaw,
    IsolatorTable,
    DragLaw,
    FrictionLaw,
    IsolatorHysteresis,
    TyreSlipLaw,
)
"""Every law type, in :class:`LawKind` order."""

__all__ = [
    "LAWS",
    "N_PARAMS",
    "BeyondStopError",
    "ContactLaw",
    "DragLaw",
    "DualMassTable",
    "FrictionLaw",
    "IsolatorHysteresis",
    "IsolatorTable",
    "LawKind",
    "LinearLaw",
    "PendulumLaw",
    "TyreSlipLaw",
    "at_speed",
    "evaluate",
    "law_point",
    "speed_dependent",
    "tangent",
]
