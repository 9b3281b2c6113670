"""The model description: a named set of components with the default configuration.

A :class:`VehicleModel` is what a model file holds. It does not know DOF indices; the topology
for a configuration (selected gear, mounts) is made by :func:`torsionkit.toolkit.assemble`.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from torsionkit.toolkit._base import component
from torsionkit.toolkit.components import (
    Backlash,
    Clutch,
    Differential,
    Drag,
    DualMassFlywheel,
    Gearbox,
    GearPair,
    Housing,
    Inertia,
    Isolator,
    ModelDamping,
    PendulumAbsorber,
    Shaft,
    TorsionalDamper,
    Vehicle,
)
from torsionkit.toolkit.display import Summary, shows_summary
from torsionkit.toolkit.engine_spec import Engine
from torsionkit.toolkit.sources import TorqueSource

Component = Annotated[
    Inertia
    | Shaft
    | Isolator
    | DualMassFlywheel
    | PendulumAbsorber
    | TorsionalDamper
    | Backlash
    | GearPair
    | Gearbox
    | Drag
    | Clutch
    | Differential
    | Vehicle
    | Housing
    | Engine
    | TorqueSource,
    Field(discriminator="type"),
]
"""Any component of a model file, told apart by its ``type`` field."""

COMPONENT_TYPES: tuple[str, ...] = (
    "inertia",
    "shaft",
    "isolator",
    "dual_mass_flywheel",
    "pendulum_absorber",
    "torsional_damper",
    "backlash",
    "gear_pair",
    "gearbox",
    "drag",
    "clutch",
    "differential",
    "vehicle",
    "housing",
    "engine",
    "torque_source",
)

Gear = int | Literal["neutral"]
Mounts = Literal["fixed", "flexible"]


@shows_summary
@component
class VehicleModel:
    """A drivetrain model: components connected by name, and its default configuration.

    Parameters
    ----------
    name : str
        Model name.
    description : str
        What the model is.
    source : str
        Where its values come from.
    license : str
        Licence of the data.
    gear : int, "neutral" or None
        Default selected gear of the gearbox (None when there is no gearbox).
    mounts : {"fixed", "flexible"}
        Default mounting of the housing.
    damping : ModelDamping or None
        Modal and Rayleigh damping added to the explicit dampers in the linear model.
    components : tuple of Component
        The components.
    """

    name: str = Field(min_length=1)
    description: str = ""
    source: str = ""
    license: str = ""
    gear: Gear | None = None
    mounts: Mounts = "flexible"
    damping: ModelDamping | None = None
    components: tuple[Component, ...] = Field(min_length=1)

    def overview(self) -> Summary:
        """Return the name, description and the components by type."""
        kinds: dict[str, int] = {}
        for c in self.components:
            kinds[c.type] = kinds.get(c.type, 0) + 1
        rows = [
            ("description", self.description or "-"),
            ("components", ", ".join(f"{n} {k}" for k, n in kinds.items())),
            ("default", f"gear {self.gear}, mounts {self.mounts}"),
            ("source", self.source or "-"),
        ]
        return Summary(f"Vehicle model {self.name}", rows)

    def component(self, name: str):
        """Return the component called ``name``; raise ``KeyError`` if there is none."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def of_type(self, cls) -> tuple:
        """Return the components that are instances of ``cls``, in file order."""
        return tuple(c for c in self.components if isinstance(c, cls))

    @property
    def engine(self) -> Engine | None:
        """The engine component, if any."""
        engines = self.of_type(Engine)
        return engines[0] if engines else None

    @property
    def torque_source(self) -> TorqueSource | None:
        """The torque source, if any."""
        sources = self.of_type(TorqueSource)
        return sources[0] if sources else None

    @property
    def gearbox(self) -> Gearbox | None:
        """The gearbox component, if any."""
        boxes = self.of_type(Gearbox)
        return boxes[0] if boxes else None
