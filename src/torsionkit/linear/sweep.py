"""Linear models of one drivetrain over a speed sweep, assembled in batched form.

One :class:`~torsionkit.toolkit.operating_points.StaticSweep` gives every element's tangent at every
speed; :func:`linear_sweep` turns them into stacked K and C (speed on the first axis), which the
Campbell diagram and the linear order response consume without rebuilding anything per speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.linear.linearization import LinearBuilder, LinearModel, added_damping
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.operating_points import OperatingPoint, StaticSolver, StaticSweep
from torsionkit.toolkit.units import si_values


@dataclass(frozen=True, eq=False)
class LinearSweep:
    """Stacked linear models over engine speed.

    Parameters
    ----------
    builder : LinearBuilder
        The builder of the drivetrain (outer products, mass matrix).
    statics : StaticSweep
        The quasi-static states.
    reference : LinearModel
        The model at the first speed (names, inputs, output rows).
    stiffness, damping, structural : ndarray
        Shape (speeds, n, n). [N·m/rad], [N·m·s/rad], [N·m/rad]
    """

    builder: LinearBuilder
    statics: StaticSweep
    reference: LinearModel
    stiffness: NDArray
    damping: NDArray
    structural: NDArray

    @property
    def speeds(self) -> NDArray:
        """Engine speeds. [rad/s]"""
        return self.statics.engine_speed

    @property
    def mass(self) -> NDArray:
        """Mass matrix (the same at every speed). [kg·m²]"""
        return self.builder.mass

    def element_tangents(self, name: str) -> tuple[NDArray, NDArray, float]:
        """Stiffness [N·m/rad] and damping [N·m·s/rad] over speed, and loss factor [-]."""
        names = self.builder.names
        k = names.index(name)
        return self.statics.stiffness[:, k], self.statics.damping[:, k], float(self.builder.loss[k])


def linear_sweep(
    model: VehicleModel,
    gear,
    engine_torque: float | None,
    speeds: NDArray,
    mounts: str | None = None,
) -> LinearSweep:
    """Linear models of ``model`` in ``gear`` at ``engine_torque`` [N·m] over ``speeds`` [rad/s].

    ``engine_torque`` None balances the drag. Models with massless coordinates are not supported
    here (their condensation changes with the tangents); use :func:`linearize` per point.
    """
    dt = assemble(model, gear, mounts)
    if dt.massless:
        raise ConfigurationError(
            f"speed sweeps of models with massless coordinates are not supported: "
            f"{', '.join(dt.massless)}"
        )
    builder = LinearBuilder(dt)
    speeds = si_values(speeds, "angular speed", "speeds")
    statics = StaticSolver(dt).sweep(speeds, engine_torque)
    stiffness = builder.stiffness(statics.stiffness)
    damping = builder.damping(statics.damping, statics.vehicle_speed())
    if model.damping is not None:  # the model's modal and Rayleigh damping, at each speed's K
        damping = damping + np.array(
            [added_damping(builder.mass, k, model.damping) for k in stiffness]
        )
    structural = builder.stiffness(statics.stiffness * builder.loss)
    point = OperatingPoint("sweep", gear, float(statics.engine_speed[0]), engine_torque)
    reference = builder.build(StaticSolver(dt).solve(point))
    return LinearSweep(builder, statics, reference, stiffness, damping, structural)
