"""The shafts of an assembled drivetrain that carry Cardan joints, with what the analyses need.

A shaft with a joint at an end acts on φ_up − φ_down, each end φ = θ + s(θ − ψ) leading the
inertia it joins by the joint's kinematic lead (:mod:`torsionkit.toolkit.laws.cardan`). The
linear analyses keep the shaft's spring on θ_up − θ_down and take the lead as a kinematic
excitation; the simulator adds its exact torques.
"""

from __future__ import annotations

from dataclasses import dataclass

from torsionkit.errors import ConfigurationError
from torsionkit.toolkit.assembly import Drivetrain
from torsionkit.toolkit.components import GROUND, Shaft
from torsionkit.toolkit.laws.cardan import lead_parameter


@dataclass(frozen=True)
class CardanShaft:
    """A shaft element with a Cardan joint at one end or both.

    Parameters
    ----------
    element : str
        The shaft element's name.
    upstream, downstream : str
        The inertias it joins.
    stiffness : float
        Shaft stiffness. [N·m/rad]
    damping : float
        Shaft viscous damping. [N·m·s/rad]
    working_angles : tuple of float
        Working angle β of the joint at the upstream and at the downstream end (0: none). [rad]
    phases : tuple of float
        Phase ψ of each joint's yoke on the shaft (upstream end, downstream end). [rad]
    """

    element: str
    upstream: str
    downstream: str
    stiffness: float
    damping: float
    working_angles: tuple[float, float]
    phases: tuple[float, float]

    @property
    def leads(self) -> tuple[float, float]:
        """Lead parameter t = tan²(β/2) of the joint at each end (0: none). [-]"""
        return tuple(lead_parameter(b) for b in self.working_angles)


def cardan_shafts(dt: Drivetrain) -> tuple[CardanShaft, ...]:
    """Return the shafts of ``dt`` that carry Cardan joints, in element order.

    Raises
    ------
    ConfigurationError
        A joint on a shaft end held by the ground (the joint would turn nothing).
    """
    shafts = {c.name: c for c in dt.model.components if isinstance(c, Shaft)}
    out = []
    for e in dt.elements:
        c = shafts.get(e.component)
        if c is None or e.name != c.name:
            continue
        joints = (c.joint_upstream, c.joint_downstream)
        if joints == (None, None):
            continue
        for joint, node, end in zip(
            joints, (e.upstream, e.downstream), ("upstream", "downstream"), strict=True
        ):
            if joint is not None and node == GROUND:
                raise ConfigurationError(
                    f"shaft {c.name!r}: joint_{end} joins the shaft to the ground; a Cardan joint "
                    "needs a turning inertia at its end"
                )
        out.append(
            CardanShaft(
                e.name,
                e.upstream,
                e.downstream,
                c.stiffness,
                c.damping,
                tuple(0.0 if j is None else j.working_angle for j in joints),
                tuple(0.0 if j is None else j.phase for j in joints),
            )
        )
    return tuple(out)


__all__ = ["CardanShaft", "cardan_shafts"]
