"""Centrifugal pendulum absorber, linearized: a spring whose stiffness scales with speed².

Pendulums of total inertia J_p = N·m·(R + r)² about the axis, tuned to the order n = √(R/r),
swing at n·Ω on a carrier turning at Ω: in the pendulums' angle about the axis they are the
inertia J_p on a spring of stiffness k(Ω) = J_p·n²·Ω² to the carrier (see
:class:`~torsionkit.toolkit.components.PendulumAbsorber`). The law is the linear spring-damper's
(:mod:`~torsionkit.toolkit.laws.linear`, the same row) at one carrier speed;
:meth:`PendulumLaw.at_speed` gives it at another.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from torsionkit.toolkit.components import PendulumAbsorber
from torsionkit.toolkit.laws.linear import LinearLaw


def tuned_stiffness(inertia: float, order: float, speed: float) -> float:
    """Return the pendulums' centrifugal stiffness J_p·n²·Ω². [N·m/rad]

    Parameters
    ----------
    inertia : float
        Pendulums' inertia about the axis J_p. [kg·m²]
    order : float
        Tuning order n. [-]
    speed : float
        Carrier speed Ω. [rad/s]
    """
    return inertia * order**2 * speed**2


@dataclass(frozen=True)
class PendulumLaw(LinearLaw):
    """A pendulum absorber's linearized law at carrier speed ``speed``.

    Parameters
    ----------
    inertia : float
        Pendulums' inertia about the axis J_p. [kg·m²]
    order : float
        Tuning order n. [-]
    speed : float
        Carrier speed at which ``stiffness`` is J_p·n²·Ω². [rad/s]

    ``stiffness`` [N·m/rad] and ``damping`` [N·m·s/rad] are :class:`LinearLaw`'s.
    """

    inertia: float = 0.0
    order: float = 1.0
    speed: float = 0.0

    @classmethod
    def from_component(cls, absorber: PendulumAbsorber, speed: float = 0.0) -> PendulumLaw:
        """Lower a :class:`~torsionkit.toolkit.components.PendulumAbsorber` at ``speed`` [rad/s]."""
        law = cls(
            stiffness=0.0,
            damping=absorber.damping,
            inertia=absorber.inertia,
            order=absorber.tuning_order,
        )
        return law.at_speed(speed)

    def at_speed(self, speed: float) -> PendulumLaw:
        """Return the law at carrier speed ``speed`` [rad/s]."""
        stiffness = tuned_stiffness(self.inertia, self.order, float(speed))
        return dataclasses.replace(self, stiffness=stiffness, speed=float(speed))

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {
            **super().parameters(),
            "inertia_kgm2": self.inertia,
            "tuning_order": self.order,
            "speed_rad_s": self.speed,
        }
