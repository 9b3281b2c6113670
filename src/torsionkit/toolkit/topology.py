"""Expand a model's components into DOFs and links for one configuration (gear, mounts).

A *link* is an element (a torque law on a relative coordinate) or a constraint (a rigid kinematic
relation). Links are made before the rotation senses of the DOFs are known; their coupling vector
over the physical DOFs is formed by :meth:`Link.coupling` once the senses are propagated.

Coordinates are absolute rotation angles, each positive in its DOF's drive sense. The sense
``d = ±1`` of a DOF relative to the housing (the crank's sense) flips across every external gear
mesh. A gear relation holds relative to the housing,
(θ_a − d_a·φ_h) = i·(θ_b − d_b·φ_h), so mesh reaction torques reach the mounts. A model may hold
several housings (reaction bodies); each geared link and drag names the one it reacts on
(``HOUSING``: the powertrain housing, the first). Every housing turns in the crank's sense
(d = +1). A crossed-axes pair (bevel, hypoid) relates the drive gear's absolute angle to the
driven gear's angle relative to its housing, θ_a = i·(θ_b − d_b·φ_h): the housing's coordinate
is its rotation about the driven axis, which only the driven gear's reaction reaches.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torsionkit.toolkit.components import (
    GROUND,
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
    PendulumAbsorber,
    Shaft,
    TorsionalDamper,
    Vehicle,
)
from torsionkit.toolkit.engine_spec import Engine
from torsionkit.toolkit.laws import (
    ContactLaw,
    DragLaw,
    DualMassTable,
    FrictionLaw,
    IsolatorTable,
    LinearLaw,
    PendulumLaw,
    TyreSlipLaw,
)
from torsionkit.toolkit.laws.slip import rolling_speed
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.sources import TorqueSource

HOUSING = "housing"
"""Reserved reference name: the housing DOF when there is one, else the ground."""


@dataclass(frozen=True)
class Dof:
    """A physical degree of freedom.

    Parameters
    ----------
    name : str
        DOF name.
    inertia : float
        Inertia. [kg·m²]
    damping_to_ground : float
        Absolute viscous damping. [N·m·s/rad]
    component : str
        The component it comes from.
    """

    name: str
    inertia: float
    damping_to_ground: float
    component: str


@dataclass(frozen=True)
class Link:
    """An element or a constraint between named DOFs, before senses are known.

    Parameters
    ----------
    name : str
        Element or constraint name.
    role : {"element", "constraint"}
        Torque law or rigid relation.
    kind : str
        Element kinds: ``spring``, ``isolator``, ``contact``, ``mesh``, ``drag``, ``mount``,
        ``tyre``, ``slip`` (a slipping tyre), ``friction`` (a clutch or synchronizer that may
        slip: simulator only).
        Constraint kinds: ``lock``, ``clutch``, ``sync``, ``bypass``, ``gear``, ``differential``,
        ``ground``, ``rolling``.
    nodes : tuple of str
        Upstream then downstream (a ``gear``: drive, driven; a ``differential``: case, left, right).
    component : str
        The component it comes from.
    ratio : float
        Gear ratio i: rotation of the first node per rotation of the second, relative to the
        housing. [-]
    external : bool
        True for an external gear mesh (the senses of the two nodes are opposite).
    law : object
        The element's law parameters (None for constraints).
    slave : str or None
        The DOF a constraint preferably eliminates.
    body : str
        The housing a geared link reacts on (``HOUSING``: the powertrain housing).
    crossed : bool
        Crossed-axes gear pair: only the driven gear's reaction reaches ``body``.
    """

    name: str
    role: str
    kind: str
    nodes: tuple[str, ...]
    component: str
    ratio: float = 1.0
    external: bool = False
    law: object = None
    slave: str | None = None
    body: str = HOUSING
    crossed: bool = False

    @property
    def geared(self) -> bool:
        """True for gear meshes and rigid gear pairs (relations relative to the housing)."""
        return self.kind in {"mesh", "gear"}

    def coupling(
        self, sense: dict[str, int], housing: str | None, housings: tuple[str, ...] = ()
    ) -> dict[str, float]:
        """Coefficients of the link's relative coordinate over physical DOF names.

        Parameters
        ----------
        sense : dict
            Sense ±1 of each DOF relative to the housing.
        housing : str or None
            Name of the powertrain housing DOF, or None when the housing is the ground.
        housings : tuple of str
            Names of every housing DOF (the powertrain housing first).
        """
        terms: dict[str, float] = {}

        def add(name: str, value: float) -> None:
            if name in (GROUND,) or value == 0.0:
                return
            if name == HOUSING and housing is None:
                return
            key = housing if name == HOUSING else name
            terms[key] = terms.get(key, 0.0) + value

        references = (HOUSING, *housings)

        if self.kind == "differential":
            case, left, right = self.nodes
            add(case, 1.0)
            add(left, -0.5)
            add(right, -0.5)
            return terms
        a = self.nodes[0]
        b = self.nodes[1] if len(self.nodes) > 1 else GROUND
        if self.geared:
            i = self.ratio
            add(a, 1.0)
            add(b, -i)
            add(self.body, i * sense[b] if self.crossed else -(sense[a] - i * sense[b]))
            return terms
        add(a, 1.0)
        # Relative to a housing: that body's angle in the sense of ``a`` (housings turn +1).
        add(b, -float(sense[a]) if b in references else -1.0)
        return terms


@dataclass(frozen=True)
class Topology:
    """DOFs and links of one configuration of a model.

    Parameters
    ----------
    gear : int, "neutral" or None
        The selected gear.
    mounts : {"fixed", "flexible"}
        Housing mounting.
    dofs : tuple of Dof
        Physical DOFs in model order.
    links : tuple of Link
        Elements and constraints.
    engine_dofs : tuple of str
        DOFs the prime mover acts on: the engine's cylinders (one name per cylinder), or the
        torque source's DOF when the model has no engine.
    housing : str or None
        Housing DOF name.
    vehicle : str or None
        Vehicle DOF name.
    grounded : tuple of str
        Housings held by fixed mounts.
    housings : tuple of str
        Every housing DOF, the powertrain housing (``housing``) first.
    """

    gear: int | str | None
    mounts: str
    dofs: tuple[Dof, ...]
    links: tuple[Link, ...]
    engine_dofs: tuple[str, ...] = ()
    housing: str | None = None
    vehicle: str | None = None
    grounded: tuple[str, ...] = field(default_factory=tuple)
    housings: tuple[str, ...] = field(default_factory=tuple)


def expand(
    model: VehicleModel,
    gear: int | str | None,
    mounts: str,
    *,
    slip: bool = False,
    slipping: frozenset[str] = frozenset(),
) -> Topology:
    """Expand ``model`` into DOFs and links with ``gear`` selected and the housing ``mounts``.

    A limited-slip differential is locked (its friction holds), or open when its name is in
    ``slipping`` (its side gears slip; the operating point applies its friction torque).

    With ``slip``, clutches and synchronizers are friction elements (the simulator's stick-slip
    state machine decides whether they hold) instead of rigid constraints, and every free gear is
    a coordinate of its own; ``gear`` then only names the configuration of the initial state.
    Assumes the model passed the field validation; reference errors surface in the assembly.
    """
    dofs: list[Dof] = []
    links: list[Link] = []
    engine_dofs: tuple[str, ...] = ()
    housings: list[str] = []
    vehicle_name: str | None = None
    grounded: list[str] = []

    for c in model.components:
        if isinstance(c, Inertia):
            dofs.append(Dof(c.name, c.inertia, c.damping_to_ground, c.name))
        elif isinstance(c, Engine):
            if c.cylinder_nodes is None:
                dofs.append(Dof(c.name, c.rigid_inertia, 0.0, c.name))
                engine_dofs = (c.name,) * c.cylinders
            else:
                engine_dofs = tuple(c.cylinder_nodes)
        elif isinstance(c, TorqueSource) and model.engine is None:
            engine_dofs = (c.dof,)
        elif isinstance(c, Housing):
            mount_name = f"{c.name}.mounts" if housings else "mounts"
            housings.append(c.name)
            dofs.append(Dof(c.name, c.inertia, 0.0, c.name))
            if mounts == "fixed":
                links.append(
                    Link(f"{c.name}.fixed", "constraint", "ground", (c.name,), c.name, slave=c.name)
                )
                grounded.append(c.name)
            else:
                law = LinearLaw(c.mount_stiffness, c.mount_damping)
                nodes = (c.name, c.mounted_on)
                links.append(Link(mount_name, "element", "mount", nodes, c.name, law=law))
        elif isinstance(c, Vehicle):
            vehicle_name = c.name
            dofs.append(Dof(c.name, c.inertia, 0.0, c.name))
            for wheel in c.wheels:
                if c.tyre == "kinematic":
                    links.append(
                        Link(
                            f"{wheel}.rolling",
                            "constraint",
                            "rolling",
                            (wheel, c.name),
                            c.name,
                            slave=wheel,
                        )
                    )
                elif c.tyre == "slip":
                    law = TyreSlipLaw(
                        c.tyre_slip_stiffness,
                        c.peak_friction * c.tyre_load,
                        c.rolling_radius,
                        rolling_speed(0.0, c.rolling_radius),  # referred to its speed later
                        c.slip_shape,
                        c.slip_curvature,
                    )
                    links.append(
                        Link(f"{wheel}.tyre", "element", "slip", (wheel, c.name), c.name, law=law)
                    )
                else:
                    law = LinearLaw(c.tyre_stiffness or 0.0, c.tyre_damping)
                    links.append(
                        Link(f"{wheel}.tyre", "element", "tyre", (wheel, c.name), c.name, law=law)
                    )
        elif isinstance(c, Shaft):
            law = LinearLaw(c.stiffness, c.damping, c.loss_factor)
            links.append(
                Link(c.name, "element", "spring", (c.upstream, c.downstream), c.name, law=law)
            )
        elif isinstance(c, TorsionalDamper):
            dofs.append(Dof(c.name, c.ring_inertia, 0.0, c.name))
            law = LinearLaw(c.stiffness, c.damping, c.loss_factor)
            nodes = (c.hub, c.name)
            links.append(Link(f"{c.name}.coupling", "element", "spring", nodes, c.name, law=law))
        elif isinstance(c, PendulumAbsorber):
            dofs.append(Dof(c.name, c.inertia, 0.0, c.name))
            law = PendulumLaw.from_component(c)
            nodes = (c.carrier, c.name)
            links.append(Link(f"{c.name}.swing", "element", "absorber", nodes, c.name, law=law))
        elif isinstance(c, Isolator | DualMassFlywheel):
            if isinstance(c, Isolator):
                law = IsolatorTable.from_component(c)
            else:
                law = DualMassTable.from_component(c)
            links.append(
                Link(c.name, "element", "isolator", (c.upstream, c.downstream), c.name, law=law)
            )
        elif isinstance(c, Backlash):
            if c.bypass:
                links.append(
                    Link(
                        c.name,
                        "constraint",
                        "bypass",
                        (c.upstream, c.downstream),
                        c.name,
                        slave=c.downstream,
                    )
                )
            else:
                law = ContactLaw(c.stiffness, c.damping, c.lash)
                links.append(
                    Link(c.name, "element", "contact", (c.upstream, c.downstream), c.name, law=law)
                )
        elif isinstance(c, GearPair):
            links.append(_gear_link(c.name, c, c.name, c.housing))
        elif isinstance(c, Gearbox):
            new_dofs, new_links = _expand_gearbox(c, gear, slip)
            dofs.extend(new_dofs)
            links.extend(new_links)
        elif isinstance(c, Drag):
            law = DragLaw(c.coulomb, c.viscous)
            links.append(Link(c.name, "element", "drag", (c.dof, c.relative_to), c.name, law=law))
        elif isinstance(c, Clutch):
            if slip:
                law = FrictionLaw(c.capacity, tuple(c.slip_speed), tuple(c.friction_ratio))
                links.append(
                    Link(c.name, "element", "friction", (c.upstream, c.downstream), c.name, law=law)
                )
            elif c.engaged:
                links.append(
                    Link(
                        c.name,
                        "constraint",
                        "clutch",
                        (c.upstream, c.downstream),
                        c.name,
                        slave=c.downstream,
                    )
                )
        elif isinstance(c, Differential):
            if c.kind == "open" or c.name in slipping:
                links.append(
                    Link(
                        c.name,
                        "constraint",
                        "differential",
                        (c.case, c.left, c.right),
                        c.name,
                        slave=c.case,
                    )
                )
            else:
                for side in (c.left, c.right):
                    links.append(
                        Link(
                            f"{c.name}.{side}",
                            "constraint",
                            "lock",
                            (c.case, side),
                            c.name,
                            slave=side,
                        )
                    )
    return Topology(
        gear=gear,
        mounts=mounts,
        dofs=tuple(dofs),
        links=tuple(links),
        engine_dofs=engine_dofs,
        housing=housings[0] if housings else None,
        vehicle=vehicle_name,
        grounded=tuple(grounded),
        housings=tuple(housings),
    )


def _gear_link(name: str, pair: GearPair, component: str, body: str | None = None) -> Link:
    i = pair.speed_ratio
    nodes = (pair.drive, pair.driven)
    reaction = {"body": body or HOUSING, "crossed": pair.axes == "crossed"}
    if pair.mesh == "rigid":
        return Link(
            name,
            "constraint",
            "gear",
            nodes,
            component,
            ratio=i,
            external=pair.external,
            slave=pair.driven,
            **reaction,
        )
    r_drive, _ = pair.radii
    law = ContactLaw(
        stiffness=pair.mesh_stiffness * r_drive**2,
        damping=0.0,
        lash=pair.backlash / r_drive,
        damping_ratio=pair.damping_ratio,
    )
    return Link(
        name,
        "element",
        "mesh",
        nodes,
        component,
        ratio=i,
        external=pair.external,
        law=law,
        **reaction,
    )


CONSTANT_MESH = "constant.mesh"
"""Name of the constant-mesh pair of a layshaft gearbox (input shaft to layshaft)."""


def gearbox_drive_shaft(box: Gearbox) -> str:
    """Return the shaft that carries the pairs' drive gears: the layshaft or the input shaft."""
    return box.layshaft if box.layout == "layshaft" else box.input_shaft


def _box_pair(box: Gearbox, name: str, drive: str, driven: str, spec) -> GearPair:
    """Return the :class:`GearPair` ``name`` of ``box`` from ``spec`` (a gear, a constant mesh).

    Its teeth, pitch radii from the box's centre distance, its own mesh values or the box's.
    """
    i = spec.ratio

    def own(field: str):
        value = getattr(spec, field)
        return value if value is not None else getattr(box, field)

    return GearPair(
        name=name,
        drive=drive,
        driven=driven,
        teeth_drive=spec.teeth_drive,
        teeth_driven=spec.teeth_driven,
        pitch_radius_drive=box.center_distance / (1.0 + i),
        pitch_radius_driven=box.center_distance * i / (1.0 + i),
        mesh=box.mesh,
        mesh_stiffness=own("mesh_stiffness"),
        damping_ratio=own("damping_ratio"),
        backlash=own("backlash"),
        external=True,
    )


def gearbox_constant_mesh(box: Gearbox) -> GearPair:
    """Return the constant-mesh :class:`GearPair` of a layshaft gearbox (input to layshaft)."""
    return _box_pair(box, CONSTANT_MESH, box.input_shaft, box.layshaft, box.constant_mesh)


def gearbox_gear_pair(box: Gearbox, number: int) -> GearPair:
    """Return the :class:`GearPair` of gear ``number`` of ``box`` (free gear ``gear<n>.free``).

    Raises ``ValueError`` for a direct gear, which has no pair.
    """
    g = box.gear(number)
    if g.direct:
        raise ValueError(f"gear {number} of {box.name!r} is direct: it has no gear pair")
    free = f"gear{g.number}.free"
    shaft = gearbox_drive_shaft(box)
    drive, driven = (shaft, free) if g.free == "driven" else (free, box.output_shaft)
    return _box_pair(box, f"gear{g.number}.mesh", drive, driven, g)


def _expand_gearbox(
    box: Gearbox, gear: int | str | None, slip: bool = False
) -> tuple[list[Dof], list[Link]]:
    dofs: list[Dof] = []
    links: list[Link] = []
    if box.layout == "layshaft":
        pair = gearbox_constant_mesh(box)
        links.append(_gear_link(pair.name, pair, box.name, box.housing))
    for g in box.gears:
        if g.direct:
            links.extend(_direct_gear_links(box, g.number, gear, slip))
            continue
        free = f"gear{g.number}.free"
        shaft = gearbox_drive_shaft(box) if g.free == "drive" else box.output_shaft
        dofs.append(Dof(free, g.free_inertia, 0.0, box.name))
        pair = gearbox_gear_pair(box, g.number)
        links.append(_gear_link(pair.name, pair, box.name, box.housing))
        if slip:
            # The synchronizer cone (capacity while synchronizing; the simulator holds the dog
            # engaged once the gear is synchronized) in parallel with the free gear's drag.
            law = FrictionLaw(box.synchronizer_capacity or 0.0)
            links.append(
                Link(
                    f"gear{g.number}.sync", "element", "friction", (shaft, free), box.name, law=law
                )
            )
        if gear == g.number and not slip:
            links.append(
                Link(
                    f"gear{g.number}.sync",
                    "constraint",
                    "sync",
                    (shaft, free),
                    box.name,
                    slave=free,
                )
            )
        else:
            law = DragLaw(box.free_gear_drag_coulomb, box.free_gear_drag_viscous)
            links.append(
                Link(f"gear{g.number}.drag", "element", "drag", (free, shaft), box.name, law=law)
            )
    return dofs, links


def _direct_gear_links(box: Gearbox, number: int, gear, slip: bool) -> list[Link]:
    """Return the direct gear's synchronizer link between the input and the output shaft."""
    nodes = (box.input_shaft, box.output_shaft)
    name = f"gear{number}.sync"
    if slip:
        law = FrictionLaw(box.synchronizer_capacity or 0.0)
        return [Link(name, "element", "friction", nodes, box.name, law=law)]
    if gear == number:
        return [Link(name, "constraint", "sync", nodes, box.name, slave=box.output_shaft)]
    return []
