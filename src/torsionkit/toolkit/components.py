"""Drivetrain components: the building blocks of a model, SI inside.

Every component is a frozen dataclass validated by pydantic; values in model files may be SI
numbers or unit strings (see :mod:`torsionkit.toolkit.units`). Connections are made by name:
``upstream`` and ``downstream`` name inertias (or ``"ground"``). An element's relative angle is
``upstream − downstream``, referred to the upstream shaft, so a driving load winds it positively
and coasting winds it negatively. Components hold parameters only; the torque laws are in
:mod:`torsionkit.toolkit.laws` and the topology in :mod:`torsionkit.toolkit.topology`.
"""

from __future__ import annotations

import itertools
import math
from typing import Literal

from pydantic import Field, model_validator

from torsionkit.toolkit._base import component
from torsionkit.toolkit.fields import (
    Angle,
    Area,
    Damping,
    Density,
    FieldError,
    Length,
    LinearStiffness,
    NonNegativeTorque,
    PositiveLength,
    PositiveMass,
    PositiveRatio,
    PositiveStiffness,
    PositiveTorque,
    Ratio,
    Stiffness,
    quantity,
)
from torsionkit.toolkit.fields import Inertia as InertiaValue
from torsionkit.toolkit.plausibility import MAX_GEAR_NUMBER, MAX_TEETH, SMALLEST

GRAVITY = 9.80665
"""Standard gravity. [m/s²]"""

GROUND = "ground"
"""Name of the fixed reference (chassis and road frame); not a DOF."""

Name = str


@component
class Inertia:
    """A rotating inertia: one degree of freedom.

    Parameters
    ----------
    name : str
        DOF name, unique in the model.
    inertia : float
        Polar moment of inertia. [kg·m²] Zero makes a massless node, which is condensed.
    damping_to_ground : float
        Absolute (viscous) damping to the fixed frame. [N·m·s/rad]
    """

    type: Literal["inertia"] = "inertia"
    name: Name
    inertia: InertiaValue
    damping_to_ground: Damping = 0.0


@component
class Shaft:
    """A linear torsional spring-damper (shaft, half shaft, coupling).

    Parameters
    ----------
    name : str
        Element name.
    upstream, downstream : str
        Names of the connected inertias (or ``"ground"``).
    stiffness : float
        Torsional stiffness. [N·m/rad]
    damping : float
        Viscous damping. [N·m·s/rad]
    loss_factor : float
        Structural (hysteretic) damping, c = η·k/ω in the frequency domain. [-]
    joint_upstream, joint_downstream : CardanJoint or None
        A Cardan joint between the shaft's end and the inertia it joins there (a propshaft's
        joints); its kinematic excitation acts on the shaft's spring.
    """

    type: Literal["shaft"] = "shaft"
    name: Name
    upstream: Name
    downstream: Name
    stiffness: PositiveStiffness
    damping: Damping = 0.0
    loss_factor: Ratio = 0.0
    joint_upstream: CardanJoint | None = None
    joint_downstream: CardanJoint | None = None


@component
class IsolatorStage:
    """One stage of a multi-stage isolator; stages act in parallel.

    Parameters
    ----------
    stiffness : float
        Stage stiffness while engaged. [N·m/rad]
    engage_drive : float or None
        Relative angle at which the stage engages on the drive side (≥ 0); ``None``: the stage does
        not act on the drive side. [rad]
    engage_coast : float or None
        Relative angle at which the stage engages on the coast side (≤ 0); ``None``: the stage does
        not act on the coast side. [rad]
    hysteresis : float
        Total width of the torque-angle loop the stage adds while engaged (a friction torque of
        ± half this width). [N·m]
    """

    stiffness: PositiveStiffness
    engage_drive: Angle | None = None
    engage_coast: Angle | None = None
    hysteresis: NonNegativeTorque = 0.0

    @model_validator(mode="after")
    def _sides(self):
        if self.engage_drive is None and self.engage_coast is None:
            raise FieldError(
                "engage_drive",
                "a stage must engage on at least one side (engage_drive/engage_coast)",
            )
        if self.engage_drive is not None and self.engage_drive < 0.0:
            raise FieldError(
                "engage_drive", f"engage_drive must be ≥ 0 rad (got {self.engage_drive!r})"
            )
        if self.engage_coast is not None and self.engage_coast > 0.0:
            raise FieldError(
                "engage_coast", f"engage_coast must be ≤ 0 rad (got {self.engage_coast!r})"
            )
        return self


@component
class Isolator:
    """Multi-stage clutch-disc isolator (torsion damper) with hysteresis and stops.

    Parameters
    ----------
    name : str
        Element name.
    upstream, downstream : str
        Names of the connected inertias (engine side, transmission side).
    stages : tuple of IsolatorStage
        Stages in order of engagement; stage 1 usually acts from zero.
    stop_drive : float
        Relative angle of the drive-side stop (> 0). [rad]
    stop_coast : float
        Relative angle of the coast-side stop (< 0). [rad]
    stop_stiffness : float
        Stiffness of the stops beyond their angles, added to the engaged stages. [N·m/rad]
    damping : float
        Viscous damping of all stages together. [N·m·s/rad]
    """

    type: Literal["isolator"] = "isolator"
    name: Name
    upstream: Name
    downstream: Name
    stages: tuple[IsolatorStage, ...] = Field(min_length=1)
    stop_drive: Angle
    stop_coast: Angle
    stop_stiffness: PositiveStiffness
    damping: Damping = 0.0

    @model_validator(mode="after")
    def _order(self):
        if not self.stop_drive > 0.0:
            raise FieldError("stop_drive", f"stop_drive must be > 0 rad (got {self.stop_drive!r})")
        if not self.stop_coast < 0.0:
            raise FieldError("stop_coast", f"stop_coast must be < 0 rad (got {self.stop_coast!r})")
        _check_engagement_order(self.stages, "engage_drive", self.stop_drive, +1)
        _check_engagement_order(self.stages, "engage_coast", self.stop_coast, -1)
        return self


def _check_engagement_order(stages, side: str, stop: float, sign: int) -> None:
    previous, previous_index = None, None
    for index, stage in enumerate(stages, start=1):
        angle = getattr(stage, side)
        if angle is None:
            continue
        if previous is not None and sign * angle < sign * previous:
            raise FieldError(
                ("stages", index - 1, side),
                f"stage {index} {side} = {math.degrees(angle):.4g} deg engages before stage "
                f"{previous_index} ({math.degrees(previous):.4g} deg): stages must be listed in "
                "order of engagement",
            )
        if sign * angle >= sign * stop:
            raise FieldError(
                ("stages", index - 1, side),
                f"stage {index} {side} = {math.degrees(angle):.4g} deg lies beyond the stop "
                f"({math.degrees(stop):.4g} deg)",
            )
        previous, previous_index = angle, index


@component
class ArcSpringStage:
    """One stage of a dual-mass flywheel's arc springs; stages act in parallel.

    Parameters
    ----------
    stiffness : float
        Stage stiffness while engaged. [N·m/rad]
    engage_drive : float
        Relative angle at which the stage engages on the drive side (≥ 0). [rad]
    engage_coast : float
        Relative angle at which the stage engages on the coast side (≤ 0). [rad]
    """

    stiffness: PositiveStiffness
    engage_drive: Angle = 0.0
    engage_coast: Angle = 0.0

    @model_validator(mode="after")
    def _sides(self):
        if self.engage_drive < 0.0:
            raise FieldError(
                "engage_drive", f"engage_drive must be ≥ 0 rad (got {self.engage_drive!r})"
            )
        if self.engage_coast > 0.0:
            raise FieldError(
                "engage_coast", f"engage_coast must be ≤ 0 rad (got {self.engage_coast!r})"
            )
        return self


@component
class DualMassFlywheel:
    """The arc springs of a dual-mass flywheel between its primary and secondary flywheels.

    The primary (``upstream``, bolted to the crankshaft) and the secondary (``downstream``,
    carrying the clutch) are inertias of the model. Between them act the arc-spring stages, the
    stops and the friction of the arc springs on their channel: pressed outwards by their
    centrifugal force, they rub with the friction torque

        T_f(Ω) = T_0 + μ·m·r²·Ω²

    at primary speed Ω (T_0 the base friction, μ the friction coefficient, m the mass of the arc
    springs, r their pitch radius), so that the hysteresis loop, 2·T_f wide, widens with speed and
    the springs stick (lock up) once the torque fluctuation no longer overcomes T_f.

    Parameters
    ----------
    name : str
        Element name.
    upstream, downstream : str
        Names of the primary and the secondary flywheel inertias.
    stages : tuple of ArcSpringStage
        One or two stages in order of engagement; the first acts from zero on both sides.
    stop_drive : float
        Relative angle of the drive-side stop (> 0). [rad]
    stop_coast : float
        Relative angle of the coast-side stop (< 0). [rad]
    stop_stiffness : float
        Stiffness of the stops beyond their angles, added to the engaged stages. [N·m/rad]
    damping : float
        Viscous damping of the arc springs (grease). [N·m·s/rad]
    base_friction : float
        Friction torque T_0 at rest, half the loop width. [N·m]
    friction_coefficient : float
        Coefficient μ of the arc springs' friction on their channel. [-]
    spring_mass : float
        Mass m of all arc springs together. [kg]
    spring_radius : float
        Pitch radius r of the arc springs. [m]
    friction_speed : tuple of float
        Primary speeds of a friction table, as suppliers measure it, in place of the formula
        (then ``base_friction`` and the centrifugal fields stay 0). [rad/s]
    friction_torque : tuple of float
        The friction torque T_f, half the loop width, at each ``friction_speed``; linear between
        them, constant beyond. [N·m]
    """

    type: Literal["dual_mass_flywheel"] = "dual_mass_flywheel"
    name: Name
    upstream: Name
    downstream: Name
    stages: tuple[ArcSpringStage, ...] = Field(min_length=1, max_length=2)
    stop_drive: Angle
    stop_coast: Angle
    stop_stiffness: PositiveStiffness
    damping: Damping = 0.0
    base_friction: NonNegativeTorque = 0.0
    friction_coefficient: Ratio = 0.0
    spring_mass: quantity("mass", ge=0.0) = 0.0
    spring_radius: Length = 0.0
    friction_speed: tuple[quantity("angular speed", ge=0.0), ...] = ()
    friction_torque: tuple[NonNegativeTorque, ...] = ()

    @model_validator(mode="after")
    def _order(self):
        if not self.stop_drive > 0.0:
            raise FieldError("stop_drive", f"stop_drive must be > 0 rad (got {self.stop_drive!r})")
        if not self.stop_coast < 0.0:
            raise FieldError("stop_coast", f"stop_coast must be < 0 rad (got {self.stop_coast!r})")
        first = self.stages[0]
        for side in ("engage_drive", "engage_coast"):
            if getattr(first, side) != 0.0:
                raise FieldError(
                    ("stages", 0, side),
                    f"stage 1 {side} = {math.degrees(getattr(first, side)):.4g} deg: the first "
                    "arc-spring stage acts from zero on both sides",
                )
        _check_engagement_order(self.stages, "engage_drive", self.stop_drive, +1)
        _check_engagement_order(self.stages, "engage_coast", self.stop_coast, -1)
        if self.friction_speed or self.friction_torque:
            _check_table(
                self.friction_speed, self.friction_torque, "friction_speed", "friction_torque"
            )
            for name in ("base_friction", "friction_coefficient", "spring_mass", "spring_radius"):
                if getattr(self, name) != 0.0:
                    raise FieldError(
                        name,
                        f"{name} = {getattr(self, name)!r} beside a friction table: give the "
                        "friction either as friction_speed/friction_torque or by the formula",
                    )
        return self

    @property
    def centrifugal_friction(self) -> float:
        """The friction torque's growth with the square of the speed, μ·m·r². [N·m·s²/rad²]"""
        return self.friction_coefficient * self.spring_mass * self.spring_radius**2


@component
class PendulumAbsorber:
    """Centrifugal pendulum absorber: ``count`` pendulums on circular paths on a carrier.

    Each pendulum of mass m swings on a circular path of radius r whose centre is at radius R
    from the axis; at carrier speed Ω its small swings have the natural frequency n·Ω, tuned to
    the order n = √(R/r). Linearized (small swing φ about the path's lowest point), the
    pendulums are one inertia J_p = count·m·(R + r)² (the DOF ``name``, their angle about the
    axis, θ + r·φ/(R + r)) joined to the carrier by the element ``<name>.swing``, a spring of
    stiffness J_p·n²·Ω² (it scales with the square of the carrier's mean speed) and the viscous
    damping ``damping``.

    Parameters
    ----------
    name : str
        DOF name of the pendulums.
    carrier : str
        Name of the inertia that carries them (a dual-mass flywheel's secondary, a clutch).
    count : int
        Number of pendulums. [-]
    mass : float
        Mass of one pendulum. [kg]
    path_centre_radius : float
        Radius R of the centre of each pendulum's circular path. [m]
    path_radius : float
        Radius r of the path. [m]
    damping : float
        Viscous damping on the pendulums' angle relative to the carrier. [N·m·s/rad]
    """

    type: Literal["pendulum_absorber"] = "pendulum_absorber"
    name: Name
    carrier: Name
    count: int = Field(ge=1, le=16)
    mass: PositiveMass
    path_centre_radius: PositiveLength
    path_radius: PositiveLength
    damping: Damping = 0.0

    @property
    def tuning_order(self) -> float:
        """Order n = √(R/r) the pendulums are tuned to. [-]"""
        return math.sqrt(self.path_centre_radius / self.path_radius)

    @property
    def inertia(self) -> float:
        """Inertia of the pendulums about the axis, count·m·(R + r)². [kg·m²]"""
        return self.count * self.mass * (self.path_centre_radius + self.path_radius) ** 2


@component
class Backlash:
    """Backlash contact (after MSL ``ElastoBacklash``), e.g. a spline, with optional rigid bypass.

    Parameters
    ----------
    name : str
        Element name.
    upstream, downstream : str
        Names of the connected inertias.
    lash : float
        Total free play (the gap is ± lash/2). [rad]
    stiffness : float
        Contact stiffness acting on the penetration. [N·m/rad]
    damping : float
        Contact damping, acting only in contact. [N·m·s/rad]
    bypass : bool
        If true the element is replaced by a rigid lock (the paper's rigid bypass).
    """

    type: Literal["backlash"] = "backlash"
    name: Name
    upstream: Name
    downstream: Name
    lash: quantity("angle", ge=0.0)
    stiffness: PositiveStiffness
    damping: Damping = 0.0
    bypass: bool = False


@component
class GearPair:
    """A gear pair: rigid (a constraint) or a compliant mesh with backlash.

    Parameters
    ----------
    name : str
        Element name.
    drive, driven : str
        Names of the inertias carrying the driving and the driven gear.
    teeth_drive, teeth_driven : int or None
        Tooth counts; give both, or give ``ratio`` instead.
    ratio : float or None
        Speed ratio drive/driven relative to the housing (> 0). [-]
    pitch_radius_drive, pitch_radius_driven : float or None
        Pitch radii. [m] Required for a compliant mesh; one is derived from the other and the ratio.
    mesh : {"rigid", "compliant"}
        Rigid: a kinematic constraint. Compliant: a contact element along the line of action.
    mesh_stiffness : float or None
        Mesh stiffness along the line of action (compliant mesh). [N/m]
    damping_ratio : float
        Contact damping ratio on the mesh's own two-inertia mode, acting only in contact. [-]
    backlash : float
        Total backlash along the pitch circle (the gap is ± backlash/2). [m]
    external : bool
        External mesh (the driven gear turns the other way); false for an internal gear.
    housing : str or None
        The housing (reaction body) that carries the pair's bearings and takes its reaction
        torque; None: the powertrain housing (the model's first housing).
    axes : {"parallel", "crossed"}
        Parallel shafts (spur and helical gears): both gears react on the housing. Crossed
        shafts (a bevel or hypoid final drive): the housing is modelled by its rotation about the
        driven gear's axis, so only the driven gear's reaction reaches it; the drive gear's
        (about its own axis) is taken by the housing's mounts directly.
    """

    type: Literal["gear_pair"] = "gear_pair"
    name: Name
    drive: Name
    driven: Name
    teeth_drive: int | None = Field(default=None, gt=0, le=MAX_TEETH)
    teeth_driven: int | None = Field(default=None, gt=0, le=MAX_TEETH)
    ratio: PositiveRatio | None = None
    pitch_radius_drive: PositiveLength | None = None
    pitch_radius_driven: PositiveLength | None = None
    mesh: Literal["rigid", "compliant"] = "rigid"
    mesh_stiffness: LinearStiffness | None = None
    damping_ratio: Ratio = 0.0
    backlash: Length = 0.0
    external: bool = True
    housing: Name | None = None
    axes: Literal["parallel", "crossed"] = "parallel"

    @model_validator(mode="after")
    def _consistent(self):
        teeth = (self.teeth_drive, self.teeth_driven)
        if self.ratio is None and None in teeth:
            missing = "teeth_drive" if self.teeth_drive is None else "teeth_driven"
            raise FieldError(missing, "give teeth_drive and teeth_driven, or ratio")
        if self.ratio is not None and None not in teeth:
            from_teeth = self.teeth_driven / self.teeth_drive
            if abs(from_teeth - self.ratio) > 1e-9 * from_teeth:
                raise FieldError(
                    "ratio", f"ratio {self.ratio!r} contradicts the tooth counts ({from_teeth:.6g})"
                )
        if self.mesh == "compliant":
            if self.mesh_stiffness is None:
                raise FieldError("mesh_stiffness", "a compliant mesh needs mesh_stiffness [N/m]")
            if self.pitch_radius_drive is None and self.pitch_radius_driven is None:
                raise FieldError(
                    "pitch_radius_drive",
                    "a compliant mesh needs pitch_radius_drive or pitch_radius_driven",
                )
        return self

    @property
    def speed_ratio(self) -> float:
        """Speed ratio drive/driven relative to the housing. [-]"""
        if self.ratio is not None:
            return self.ratio
        return self.teeth_driven / self.teeth_drive

    @property
    def radii(self) -> tuple[float, float]:
        """Pitch radii (drive, driven), the missing one derived from the ratio. [m]"""
        i = self.speed_ratio
        r1, r2 = self.pitch_radius_drive, self.pitch_radius_driven
        if r1 is None and r2 is None:
            return (math.nan, math.nan)
        return (r1 if r1 is not None else r2 / i, r2 if r2 is not None else r1 * i)


@component
class GearboxGear:
    """One gear of a gearbox: a fixed gear on one shaft meshing with a free gear on the other.

    In a two-shaft gearbox the pair joins the input and the output shaft; in a layshaft gearbox
    it joins the layshaft (drive) and the output shaft (driven). A direct gear of a layshaft
    gearbox has no pair: its synchronizer locks the input shaft to the output shaft (ratio 1).

    Parameters
    ----------
    number : int
        Gear number (1, 2, …) used to select it.
    teeth_drive, teeth_driven : int or None
        Tooth counts of the gear on the drive shaft (input shaft or layshaft) and on the output
        shaft; none for a direct gear.
    free : {"drive", "driven"} or None
        Which gear of the pair is free (idler) on its shaft: the drive gear or the driven gear;
        its synchronizer locks it when selected. None for a direct gear.
    free_inertia : float or None
        Inertia of the free gear (none for a direct gear). [kg·m²]
    mesh_stiffness, backlash, damping_ratio : float or None
        Overrides of the gearbox's mesh values. [N/m], [m], [-]
    direct : bool
        A direct gear (layshaft gearboxes): input locked to output when selected.
    """

    number: int = Field(gt=0, le=MAX_GEAR_NUMBER)
    teeth_drive: int | None = Field(default=None, gt=0, le=MAX_TEETH)
    teeth_driven: int | None = Field(default=None, gt=0, le=MAX_TEETH)
    free: Literal["drive", "driven"] | None = None
    free_inertia: quantity("inertia", gt=0.0) | None = None
    mesh_stiffness: LinearStiffness | None = None
    backlash: Length | None = None
    damping_ratio: Ratio | None = None
    direct: bool = False

    @model_validator(mode="after")
    def _pair(self):
        fields = ("teeth_drive", "teeth_driven", "free", "free_inertia")
        if self.direct:
            extra = ("mesh_stiffness", "backlash", "damping_ratio")
            given = [f for f in (*fields, *extra) if getattr(self, f) is not None]
            if given:
                raise FieldError(
                    given[0], f"a direct gear has no gear pair: remove {', '.join(given)}"
                )
            return self
        for f in fields:
            if getattr(self, f) is None:
                raise FieldError(f, f"gear {self.number} needs {f} (or direct = true)")
        return self

    @property
    def ratio(self) -> float:
        """Speed ratio of its pair, drive shaft/output (1 for a direct gear). [-]"""
        if self.direct:
            return 1.0
        return self.teeth_driven / self.teeth_drive


@component
class ConstantMesh:
    """The constant-mesh pair of a layshaft gearbox: input shaft to layshaft, always meshed.

    Parameters
    ----------
    teeth_drive, teeth_driven : int
        Tooth counts of the gear on the input shaft and of the gear on the layshaft.
    mesh_stiffness, backlash, damping_ratio : float or None
        Overrides of the gearbox's mesh values. [N/m], [m], [-]
    """

    teeth_drive: int = Field(gt=0, le=MAX_TEETH)
    teeth_driven: int = Field(gt=0, le=MAX_TEETH)
    mesh_stiffness: LinearStiffness | None = None
    backlash: Length | None = None
    damping_ratio: Ratio | None = None

    @property
    def ratio(self) -> float:
        """Speed ratio input/layshaft. [-]"""
        return self.teeth_driven / self.teeth_drive


@component
class Gearbox:
    """A manual gearbox described once with all its gears; ``gear`` selects the topology.

    With gear g selected, g's free gear is locked to its shaft by its synchronizer; every other free
    gear turns on its shaft with drag and meshes with backlash (it may rattle).

    ``layout = "two_shaft"``: every gear pair joins the input and the output shaft.
    ``layout = "layshaft"`` (countershaft): the input and output shafts are coaxial; the
    constant-mesh pair drives the layshaft from the input shaft, each gear pair joins the
    layshaft to the output shaft (overall ratio i_c·i_g), and a direct gear locks the input
    shaft to the output shaft (ratio 1).

    Parameters
    ----------
    name : str
        Component name.
    input_shaft, output_shaft : str
        Names of the shaft inertias (with their fixed gears and hubs).
    center_distance : float
        Shaft centre distance (input/output axis to the layshaft's in a layshaft gearbox); pitch
        radii are a/(1+i) and a·i/(1+i). [m]
    gears : tuple of GearboxGear
        The forward gears.
    mesh : {"compliant", "rigid"}
        Mesh model of every gear.
    mesh_stiffness : float
        Mesh stiffness along the line of action. [N/m]
    backlash : float
        Total backlash along the pitch circle. [m]
    damping_ratio : float
        Contact damping ratio on each mesh's own two-inertia mode. [-]
    free_gear_drag_coulomb : float
        Coulomb drag of a free gear on its shaft. [N·m]
    free_gear_drag_viscous : float
        Viscous drag of a free gear on its shaft. [N·m·s/rad]
    synchronizer_capacity : float or None
        Friction torque of a synchronizer cone while it synchronizes its free gear, referred to
        the free gear's shaft; needed by maneuvers that shift gears. [N·m]
    housing : str or None
        The housing (reaction body) of the gearbox; None: the powertrain housing.
    layout : {"two_shaft", "layshaft"}
        Two-shaft or layshaft (countershaft) gearbox.
    layshaft : str or None
        Name of the layshaft inertia (with its fixed gears) of a layshaft gearbox.
    constant_mesh : ConstantMesh or None
        The input-to-layshaft pair of a layshaft gearbox.
    """

    type: Literal["gearbox"] = "gearbox"
    name: Name
    input_shaft: Name
    output_shaft: Name
    center_distance: PositiveLength
    gears: tuple[GearboxGear, ...] = Field(min_length=1)
    mesh: Literal["rigid", "compliant"] = "compliant"
    mesh_stiffness: LinearStiffness | None = None
    backlash: Length = 0.0
    damping_ratio: Ratio = 0.0
    free_gear_drag_coulomb: NonNegativeTorque = 0.0
    free_gear_drag_viscous: Damping = 0.0
    synchronizer_capacity: PositiveTorque | None = None
    housing: Name | None = None
    layout: Literal["two_shaft", "layshaft"] = "two_shaft"
    layshaft: Name | None = None
    constant_mesh: ConstantMesh | None = None

    @model_validator(mode="after")
    def _gears(self):
        if self.layout == "layshaft":
            for field in ("layshaft", "constant_mesh"):
                if getattr(self, field) is None:
                    raise FieldError(field, f"a layshaft gearbox needs {field}")
        else:
            for field in ("layshaft", "constant_mesh"):
                if getattr(self, field) is not None:
                    raise FieldError(field, f'{field} needs layout = "layshaft"')
        direct = [k for k, g in enumerate(self.gears) if g.direct]
        if direct and self.layout != "layshaft":
            raise FieldError(
                ("gears", direct[0], "direct"),
                'a direct gear needs a layshaft gearbox (layout = "layshaft")',
            )
        if len(direct) > 1:
            raise FieldError(("gears", direct[1], "direct"), "a gearbox has one direct gear")
        numbers = [g.number for g in self.gears]
        duplicates = sorted({n for n in numbers if numbers.count(n) > 1})
        if duplicates:
            second = [k for k, n in enumerate(numbers) if n == duplicates[0]][1]
            raise FieldError(
                ("gears", second, "number"), f"gear numbers must be unique, repeated: {duplicates}"
            )
        for k, g in enumerate(self.gears):
            if g.direct:
                continue
            radius = self.center_distance * min(1.0, g.ratio) / (1.0 + g.ratio)
            if not radius >= SMALLEST:
                raise FieldError(
                    ("gears", k, "teeth_driven"),
                    f"gear {g.number}: a pitch radius of {radius:.3g} m (from center_distance and "
                    f"the ratio {g.ratio:.3g}) is no machine's",
                )
        if self.mesh == "compliant" and self.mesh_stiffness is None:
            missing = [g.number for g in self.gears if g.mesh_stiffness is None and not g.direct]
            if self.constant_mesh is not None and self.constant_mesh.mesh_stiffness is None:
                raise FieldError(
                    "mesh_stiffness", "a compliant constant mesh needs mesh_stiffness [N/m]"
                )
            if missing:
                raise FieldError(
                    "mesh_stiffness", f"compliant meshes need mesh_stiffness (gears {missing})"
                )
        return self

    def gear(self, number: int) -> GearboxGear:
        """Return the gear with this number; raise ``KeyError`` if there is none."""
        for g in self.gears:
            if g.number == number:
                return g
        raise KeyError(number)

    def overall_ratio(self, number: int) -> float:
        """Speed ratio input/output of gear ``number`` (i_c·i_g in a layshaft gearbox). [-]"""
        g = self.gear(number)
        if g.direct:
            return 1.0
        if self.constant_mesh is not None:
            return self.constant_mesh.ratio * g.ratio
        return g.ratio


@component
class Drag:
    """Coulomb plus viscous drag of an inertia, to the housing or relative to another inertia.

    Parameters
    ----------
    name : str
        Element name.
    dof : str
        The inertia that suffers the drag.
    coulomb : float
        Coulomb drag torque magnitude. [N·m]
    viscous : float
        Viscous drag coefficient. [N·m·s/rad]
    relative_to : str
        ``"housing"`` (the default: the powertrain housing), ``"ground"``, the name of a housing
        or the name of an inertia.
    """

    type: Literal["drag"] = "drag"
    name: Name
    dof: Name
    coulomb: NonNegativeTorque = 0.0
    viscous: Damping = 0.0
    relative_to: Name = "housing"


@component
class Clutch:
    """A friction clutch: locked while the transmitted torque is below its capacity, else slipping.

    Parameters
    ----------
    name : str
        Element name.
    upstream, downstream : str
        Names of the connected inertias.
    capacity : float
        Static torque capacity at full clamp. [N·m]
    slip_speed : tuple of float
        Slip speeds of the friction table (increasing, from 0). [rad/s]
    friction_ratio : tuple of float
        Dynamic over static friction coefficient at each slip speed. [-]
    engaged : bool
        Clamped (true) or released (false).
    """

    type: Literal["clutch"] = "clutch"
    name: Name
    upstream: Name
    downstream: Name
    capacity: PositiveTorque
    slip_speed: tuple[quantity("angular speed", ge=0.0), ...] = (0.0,)
    friction_ratio: tuple[Ratio, ...] = (1.0,)
    engaged: bool = True

    @model_validator(mode="after")
    def _table(self):
        _check_table(self.slip_speed, self.friction_ratio, "slip_speed", "friction_ratio")
        return self


def _check_table(x, y, x_name: str, y_name: str) -> None:
    if len(x) != len(y):
        raise FieldError(
            y_name, f"{x_name} and {y_name} must have the same length ({len(x)} ≠ {len(y)})"
        )
    if len(x) == 0:
        raise FieldError(x_name, f"{x_name} must not be empty")
    for k, (a, b) in enumerate(itertools.pairwise(x), start=1):
        if not b > a:
            raise FieldError((x_name, k), f"{x_name} must increase strictly ({a!r} then {b!r})")


@component
class Differential:
    """Differential: θ_case = (θ_left + θ_right)/2 relative to the housing (open) or all locked.

    A limited-slip differential holds its side gears together by friction (a preloaded clutch
    pack, or the gear friction of a torque-sensing differential) up to the capacity
    C = T_preload + (b − 1)/(b + 1)·|T_case|, with b the torque-bias ratio: the side torques then
    obey T_high/T_low ≤ b (with no preload). While the torque difference |T_left − T_right| that
    holding them together needs stays within C, it turns locked; beyond, its side gears slip
    and it is open with the difference held at C.

    Parameters
    ----------
    name : str
        Component name.
    case : str
        Inertia of the case with its ring gear.
    left, right : str
        Inertias of the side gears.
    kind : {"open", "locked", "limited_slip"}
        Open (massless spiders), locked (case and both sides turn together) or limited-slip.
    preload : float
        Friction torque between the side gears at no load (limited-slip). [N·m]
    bias_ratio : float
        Torque-bias ratio b ≥ 1, the largest ratio of the side torques the friction holds at no
        preload (limited-slip; 1: no torque-sensing share). [-]
    """

    type: Literal["differential"] = "differential"
    name: Name
    case: Name
    left: Name
    right: Name
    kind: Literal["open", "locked", "limited_slip"] = "open"
    preload: NonNegativeTorque = 0.0
    bias_ratio: PositiveRatio = 1.0

    @model_validator(mode="after")
    def _limited_slip(self):
        if self.kind != "limited_slip":
            for field, neutral in (("preload", 0.0), ("bias_ratio", 1.0)):
                if getattr(self, field) != neutral:
                    raise FieldError(field, f'{field} needs kind = "limited_slip"')
            return self
        if self.bias_ratio < 1.0:
            raise FieldError("bias_ratio", f"bias_ratio must be ≥ 1 (got {self.bias_ratio!r})")
        if self.preload == 0.0 and self.bias_ratio == 1.0:
            raise FieldError(
                "bias_ratio",
                "a limited-slip differential needs preload > 0 or bias_ratio > 1 (else it is open)",
            )
        return self

    def capacity(self, case_torque: float) -> float:
        """Friction capacity C = T_preload + (b − 1)/(b + 1)·|T_case| at a case torque. [N·m]"""
        b = self.bias_ratio
        return self.preload + (b - 1.0) / (b + 1.0) * abs(case_torque)


@component
class Vehicle:
    """Vehicle mass with road loads, carried by its wheels; adds the DOF ``name``.

    The vehicle DOF is the wheels' rolling angle x/r_w with inertia m·r_w². Kinematic tyres lock
    every wheel to it (the paper's model); compliant tyres join each wheel to it by a spring-damper;
    slip tyres join each wheel to it by its longitudinal slip, so the wheels and the vehicle mass
    are separate DOFs. A slip tyre transmits r_w·F(s) with s = (ω_w·r_w − v)/v the longitudinal
    slip and F Pacejka's magic formula D·sin(C·atan(B·s − E·(B·s − atan(B·s)))), D = μ·F_z and
    B = C_x/(C·D) (so that dF/ds = C_x at zero slip; see
    :class:`~torsionkit.toolkit.laws.TyreSlipLaw`, regularized below 1 m/s). Linearized at an
    operating point of small steady slip it is a viscous damper of C_x·r_w²/v per wheel (in wheel
    rotation: τ = r_w·C_x·(ω_w − v/r_w)/(v/r_w)); the operating point gives each wheel's steady
    slip, the root of r_w·F(s) = τ, and the damper at that slip, r_w²·F′(s)/v, which the linear
    analyses and the harmonic balance take; the simulator evaluates the magic formula.

    Parameters
    ----------
    name : str
        DOF name of the vehicle.
    mass : float
        Vehicle mass with driver. [kg]
    rolling_radius : float
        Dynamic rolling radius of the tyres. [m]
    rolling_resistance : float
        Rolling-resistance coefficient. [-]
    drag_area : float
        Aerodynamic drag area Cd·A. [m²]
    air_density : float
        Air density. [kg/m³]
    grade : float
        Road grade as an angle, positive uphill. [rad]
    wheels : tuple of str
        Inertias of the wheels (hub, brake, tyre), driven or not.
    tyre : {"kinematic", "compliant", "slip"}
        Tyre model.
    tyre_stiffness : float
        Rotational stiffness of one tyre (compliant tyres). [N·m/rad]
    tyre_damping : float
        Rotational damping of one tyre (compliant tyres). [N·m·s/rad]
    slip_stiffness : float
        Longitudinal slip stiffness C_x = dF/ds at zero slip of one tyre (slip tyres; typically
        10-20 times its wheel load). [N per unit slip]
    normalized_slip_stiffness : float, optional
        The slip stiffness given per wheel load instead, C_x/F_z (typically 10-20). [-]
    peak_friction : float
        Peak friction coefficient μ of the tyre on the road, D = μ·F_z (slip tyres). [-]
    wheel_load : float, optional
        Vertical load F_z of one tyre (slip tyres); default the vehicle's weight m·g shared
        equally by the wheels. [N]
    slip_shape : float
        Shape factor C of the magic formula (1.65 is typical of longitudinal force). [-]
    slip_curvature : float
        Curvature factor E of the magic formula (≤ 1). [-]
    """

    type: Literal["vehicle"] = "vehicle"
    name: Name = "vehicle"
    mass: PositiveMass
    rolling_radius: PositiveLength
    rolling_resistance: Ratio = 0.0
    drag_area: Area = 0.0
    air_density: Density = 1.2
    grade: Angle = 0.0
    wheels: tuple[Name, ...] = Field(min_length=1)
    tyre: Literal["kinematic", "compliant", "slip"] = "kinematic"
    tyre_stiffness: Stiffness | None = None
    tyre_damping: Damping = 0.0
    slip_stiffness: quantity("force", gt=0.0) | None = None
    normalized_slip_stiffness: PositiveRatio | None = None
    peak_friction: PositiveRatio = 1.0
    wheel_load: quantity("force", gt=0.0) | None = None
    slip_shape: PositiveRatio = 1.65
    slip_curvature: quantity("dimensionless", le=1.0) = 0.0

    @model_validator(mode="after")
    def _tyre(self):
        if self.tyre == "compliant" and not self.tyre_stiffness:
            raise FieldError("tyre_stiffness", "compliant tyres need tyre_stiffness > 0 [N·m/rad]")
        given = (self.slip_stiffness is not None) + (self.normalized_slip_stiffness is not None)
        if self.tyre == "slip" and given == 0:
            raise FieldError(
                "slip_stiffness",
                "slip tyres need slip_stiffness > 0 [N] (or normalized_slip_stiffness [-])",
            )
        if given == 2:
            raise FieldError(
                "normalized_slip_stiffness",
                "give slip_stiffness [N] or normalized_slip_stiffness [-], not both",
            )
        return self

    @property
    def tyre_slip_stiffness(self) -> float:
        """Slip stiffness C_x of one tyre: ``slip_stiffness`` or the normalized one · F_z. [N]"""
        if self.slip_stiffness is not None:
            return self.slip_stiffness
        return (self.normalized_slip_stiffness or 0.0) * self.tyre_load

    @property
    def tyre_load(self) -> float:
        """Vertical load of one tyre F_z: ``wheel_load`` or m·g shared by the wheels. [N]"""
        if self.wheel_load is not None:
            return self.wheel_load
        return self.mass * GRAVITY / len(self.wheels)

    @property
    def inertia(self) -> float:
        """Rotational inertia of the vehicle mass at the wheels, m·r_w². [kg·m²]"""
        return self.mass * self.rolling_radius**2


@component
class ModelDamping:
    """Damping given for the whole drivetrain, added to the explicit dampers in the linear model.

    The linear model's damping matrix at an operating point is the explicit dampers' C plus
    modal damping M·Φ·diag(2ζ_r·ω_r)·Φᵀ·M over the undamped flexible modes of (M, K) at that point
    (Φ mass-normalized, rigid-body modes undamped) plus Rayleigh damping α·M + β·K. The mode r of
    a mass-normalized shape φ_r then has the damping ratio φ_rᵀ·C·φ_r/(2ω_r) = (that of the
    explicit dampers) + ζ_r + α/(2ω_r) + β·ω_r/2.

    Parameters
    ----------
    modal_ratio : float or tuple of float
        Modal damping ratio ζ of every flexible mode, or one per flexible mode in order of
        increasing natural frequency (the last one applies to every higher mode). [-]
    rayleigh_mass : float
        Mass-proportional coefficient α of α·M + β·K. [1/s]
    rayleigh_stiffness : float
        Stiffness-proportional coefficient β of α·M + β·K (on the tangent stiffness at the
        operating point). [s]
    """

    modal_ratio: Ratio | tuple[Ratio, ...] = 0.0
    rayleigh_mass: quantity("inverse time", ge=0.0) = 0.0
    rayleigh_stiffness: quantity("time", ge=0.0) = 0.0

    @model_validator(mode="after")
    def _ratios(self):
        if isinstance(self.modal_ratio, tuple) and not self.modal_ratio:
            raise FieldError("modal_ratio", "modal_ratio must hold at least one ratio")
        return self

    def ratios(self, count: int) -> tuple[float, ...]:
        """Modal damping ratios of ``count`` flexible modes in order of frequency. [-]"""
        given = self.modal_ratio if isinstance(self.modal_ratio, tuple) else (self.modal_ratio,)
        return tuple(given[min(r, len(given) - 1)] for r in range(count))


@component
class Housing:
    """A reaction body on its mounts: one rotation about the axis of the shafts it carries.

    A model may hold several: the powertrain (engine block with the gearbox or transaxle
    housing, rolling about the crank axis), a rear axle carrier on the subframe (pitching about
    the wheel axis), a transfer case. The first housing in the model is the powertrain housing:
    the engine reacts on it, and so does every gear pair, gearbox and drag that names no other.
    ``mounts = "fixed"`` in the model or operating point grounds every housing; ``"flexible"`` puts
    each on its mounts (the element ``mounts`` of the powertrain housing, ``<name>.mounts`` of
    the others).

    Parameters
    ----------
    name : str
        DOF name, ``"housing"`` by default.
    inertia : float
        Inertia about its axis (roll inertia of the powertrain). [kg·m²]
    mount_stiffness : float
        Rotational stiffness of the mounts about that axis. [N·m/rad]
    mount_damping_ratio : float
        Damping ratio of the body's mode on its mounts, c = 2ζ√(kJ). [-]
    mounted_on : str
        What the mounts hold on to: ``"ground"`` (the body shell or subframe, the default) or
        the name of another housing.
    """

    type: Literal["housing"] = "housing"
    name: Name = "housing"
    inertia: quantity("inertia", gt=0.0)
    mount_stiffness: PositiveStiffness
    mount_damping_ratio: Ratio = 0.0
    mounted_on: Name = GROUND

    @property
    def mount_damping(self) -> float:
        """Viscous mount damping from the damping ratio. [N·m·s/rad]"""
        return 2.0 * self.mount_damping_ratio * math.sqrt(self.mount_stiffness * self.inertia)


@component
class TorsionalDamper:
    """Crankshaft torsional vibration damper: a ring inertia on a hub (the crank nose).

    The ring is the DOF ``name``; the element ``<name>.coupling`` joins it to ``hub`` through the
    rubber's stiffness and damping (a rubber damper, tuned near √(k/J_ring)) or through the
    silicone oil's viscous coefficient alone (a viscous damper: ``stiffness`` 0).

    Parameters
    ----------
    name : str
        DOF name of the ring.
    hub : str
        Name of the inertia that carries the damper (the crank nose, pulley).
    ring_inertia : float
        Inertia of the ring (seismic mass). [kg·m²]
    stiffness : float
        Torsional stiffness of the rubber; 0 for a viscous damper. [N·m/rad]
    damping : float
        Viscous damping between ring and hub. [N·m·s/rad]
    loss_factor : float
        Structural (hysteretic) damping of the rubber, c = η·k/ω in the frequency domain. [-]
    """

    type: Literal["torsional_damper"] = "torsional_damper"
    name: Name
    hub: Name
    ring_inertia: InertiaValue
    stiffness: Stiffness = 0.0
    damping: Damping = 0.0
    loss_factor: Ratio = 0.0

    @model_validator(mode="after")
    def _coupled(self):
        if not self.ring_inertia > 0.0:
            raise FieldError("ring_inertia", "the damper's ring needs an inertia > 0")
        if self.stiffness < 0.0:
            raise FieldError("stiffness", "the rubber's stiffness must be >= 0")
        if self.stiffness == 0.0 and not self.damping > 0.0:
            raise FieldError(
                "damping",
                "a viscous damper (stiffness 0) needs a viscous coefficient damping > 0",
            )
        return self

    @property
    def tuning_frequency(self) -> float:
        """Natural frequency of the ring on the held hub, √(k/J_ring). [rad/s]"""
        return math.sqrt(self.stiffness / self.ring_inertia)


@component
class CardanJoint:
    """A Cardan (Hooke) joint at one end of a shaft: a kinematic second-order excitation.

    The shaft's end turns at φ = θ + s(θ − ψ) with θ the angle of the inertia the joint joins
    the shaft to and s(x) = atan(t·sin 2x/(1 − t·cos 2x)), t = tan²(β/2): the output speed ratio
    cos β/(1 − sin²β·sin²θ′) of a joint bent by β (θ′ its input yoke's angle from the plane of
    the bend), with mean 1 and a fluctuation at twice the shaft speed (see
    :mod:`torsionkit.toolkit.laws.cardan`). The shaft's spring acts on φ_up − φ_down. The joints
    of one shaft are taken to bend in one plane; two equal joints with their yokes on the shaft
    in phase (equal ``phase``) cancel, 90° apart they add.

    Parameters
    ----------
    working_angle : float
        Working (bend) angle β of the joint (0 < β ≤ 45°). [rad]
    phase : float
        Angle ψ of the shaft at which its own yoke of this joint lies in the plane of the bend.
        [rad]
    """

    working_angle: Angle
    phase: Angle = 0.0

    @model_validator(mode="after")
    def _bend(self):
        if not 0.0 < self.working_angle <= math.pi / 4.0:
            raise FieldError(
                "working_angle",
                f"working_angle must lie in (0, 45] deg (got {math.degrees(self.working_angle):.4g}"
                " deg)",
            )
        return self


__all__ = [
    "GROUND",
    "ArcSpringStage",
    "Backlash",
    "CardanJoint",
    "Clutch",
    "ConstantMesh",
    "Differential",
    "Drag",
    "DualMassFlywheel",
    "GearPair",
    "Gearbox",
    "GearboxGear",
    "Housing",
    "Inertia",
    "Isolator",
    "IsolatorStage",
    "ModelDamping",
    "PendulumAbsorber",
    "Shaft",
    "TorsionalDamper",
    "Vehicle",
]
