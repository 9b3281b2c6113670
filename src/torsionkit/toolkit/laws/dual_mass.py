"""Dual-mass flywheel: arc-spring stages and stops with friction that grows with the speed.

The elastic law is the multi-stage isolator's (:mod:`~torsionkit.toolkit.laws.isolator`): the
arc-spring stages, the stops and the viscous damping, the first stage acting from zero on both
sides. The arc springs' friction on their channel, pressed by their centrifugal force, is

    T_f(Ω) = T_0 + μ·m·r²·Ω²

at the primary's speed Ω [rad/s]; it acts at every angle, as the first stage's dry friction, with
the loop width 2·T_f. A table is the isolator's at one speed: :meth:`DualMassTable.at_speed`
gives it at another, which the harmonic balance does at every engine speed of a branch and the
simulator once per firing interval (from the primary's speed at that instant). The packed row is
the isolator's; its first stage's loop width slot (:data:`LOOP_WIDTH`) holds 2·T_f(Ω).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.toolkit.components import DualMassFlywheel
from torsionkit.toolkit.laws.isolator import STAGE, IsolatorTable
from torsionkit.toolkit.laws.pendulum import PendulumLaw
from torsionkit.toolkit.laws.slip import TyreSlipLaw

LOOP_WIDTH = STAGE + 3
"""Slot of the first stage's loop width in the packed row: 2·T_f(Ω). [N·m]"""


def friction_torque(speed: ArrayLike, base: float, centrifugal: float) -> NDArray:
    """Return the arc springs' friction torque T_0 + μ·m·r²·Ω², half the loop width. [N·m]

    Parameters
    ----------
    speed : array_like
        Speed Ω of the primary flywheel. [rad/s]
    base : float
        Friction torque at rest T_0. [N·m]
    centrifugal : float
        Its growth with the square of the speed, μ·m·r². [N·m·s²/rad²]
    """
    return base + centrifugal * np.square(np.asarray(speed, float))


@dataclass(frozen=True)
class DualMassTable(IsolatorTable):
    """A dual-mass flywheel lowered to arrays: the isolator's at the primary speed ``speed``.

    Parameters
    ----------
    base_friction : float
        Friction torque at rest T_0. [N·m]
    centrifugal_friction : float
        Growth of the friction torque with the square of the speed, μ·m·r². [N·m·s²/rad²]
    speed : float
        Primary speed at which ``hysteresis`` holds the friction. [rad/s]
    friction_speeds, friction_torques : ndarray
        A table of the friction torque [N·m] against primary speed [rad/s] in place of the
        formula (empty: the formula); linear between its points, constant beyond.

    The other fields are :class:`~torsionkit.toolkit.laws.isolator.IsolatorTable`'s; its
    ``hysteresis`` is 2·T_f(speed) on the first stage and zero on the others.
    """

    base_friction: float = 0.0
    centrifugal_friction: float = 0.0
    speed: float = 0.0
    friction_speeds: NDArray = field(default_factory=lambda: np.zeros(0))
    friction_torques: NDArray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def from_component(cls, dmf: DualMassFlywheel, speed: float = 0.0) -> DualMassTable:
        """Lower a :class:`~torsionkit.toolkit.components.DualMassFlywheel` at ``speed`` [rad/s]."""
        n = len(dmf.stages)
        table = cls(
            stiffness=np.array([s.stiffness for s in dmf.stages], float),
            engage_drive=np.array([s.engage_drive for s in dmf.stages], float),
            engage_coast=np.array([s.engage_coast for s in dmf.stages], float),
            hysteresis=np.zeros(n),
            stop_drive=dmf.stop_drive,
            stop_coast=dmf.stop_coast,
            stop_stiffness=dmf.stop_stiffness,
            damping=dmf.damping,
            base_friction=dmf.base_friction,
            centrifugal_friction=dmf.centrifugal_friction,
            friction_speeds=np.array(dmf.friction_speed, float),
            friction_torques=np.array(dmf.friction_torque, float),
        )
        return table.at_speed(speed)

    def friction(self, speed: ArrayLike) -> NDArray:
        """Friction torque T_f at primary speed ``speed`` [rad/s], half the loop width. [N·m]"""
        if self.friction_speeds.size:
            return np.interp(np.abs(speed), self.friction_speeds, self.friction_torques)
        return friction_torque(speed, self.base_friction, self.centrifugal_friction)

    def at_speed(self, speed: float) -> DualMassTable:
        """Return the table whose friction is that at primary speed ``speed`` [rad/s]."""
        loop = np.zeros(self.stiffness.size)
        loop[0] = 2.0 * float(self.friction(speed))
        return dataclasses.replace(self, hysteresis=loop, speed=float(speed))

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {
            **super().parameters(),
            "base_friction_Nm": self.base_friction,
            "centrifugal_friction_Nms2_per_rad2": self.centrifugal_friction,
            "speed_rad_s": self.speed,
            "friction_speed_rad_s": self.friction_speeds.tolist(),
            "friction_torque_Nm": self.friction_torques.tolist(),
        }


def speed_dependent(law) -> bool:
    """Return whether ``law`` depends on the speed of its element's upstream DOF.

    A dual-mass flywheel's friction, a pendulum absorber's tuning, a slip tyre's rolling speed
    (its upstream DOF is the wheel).
    """
    return isinstance(law, DualMassTable | PendulumLaw | TyreSlipLaw)


def at_speed(law, speed: float):
    """Return ``law`` at primary speed ``speed`` [rad/s]: a speed-dependent law's, else itself."""
    return law.at_speed(speed) if speed_dependent(law) else law
