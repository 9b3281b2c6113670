"""Assemble a model into a :class:`Drivetrain`: named DOFs, elements and eliminated constraints.

Rigid relations (locked synchronizers, bypassed backlash, engaged clutches, rigid gears, the
differential, kinematic tyres, fixed mounts) are linear constraints C·θ = 0 on the physical
angles. They are eliminated by a transformation θ = T·q onto independent coordinates q, each of
which is one of the physical DOFs (a constraint eliminates its preferred *slave*). Because gear
relations hold relative to the housing, Tᵀ carries mesh reaction torques to the mounts. The mass
matrix is never inverted: reduced coordinates without inertia are reported as ``massless`` and
condensed by the analyses.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError, ModelError, Problem
from torsionkit.toolkit.components import GROUND
from torsionkit.toolkit.laws import ContactLaw, at_speed, speed_dependent
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.topology import HOUSING, Dof, Link, Topology, expand

_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class Element:
    """An element of an assembled drivetrain: a torque law on one relative coordinate.

    Parameters
    ----------
    name : str
        Element name.
    kind : str
        ``spring``, ``isolator``, ``contact``, ``mesh``, ``drag``, ``mount`` or ``tyre``.
    component : str
        The component it comes from.
    upstream, downstream : str
        Connected DOF names (``"ground"``/``"housing"`` for references).
    coupling : ndarray
        Relative coordinate δ = coupling · θ over the physical DOFs, referred to the upstream
        side; the element torque τ acts as the generalized force −coupling·τ. [rad/rad]
    law : object
        Law parameters (``LinearLaw``, ``IsolatorTable``, ``ContactLaw``, ``DragLaw``).
    ratio : float
        Gear ratio of a mesh (1 otherwise). [-]
    """

    name: str
    kind: str
    component: str
    upstream: str
    downstream: str
    coupling: NDArray
    law: object
    ratio: float = 1.0


@dataclass(frozen=True, eq=False)
class Constraint:
    """A rigid relation coefficients · θ = 0 that the assembly eliminated.

    Parameters
    ----------
    name : str
        Constraint name.
    kind : str
        ``lock``, ``clutch``, ``sync``, ``bypass``, ``gear``, ``differential``, ``ground`` or
        ``rolling``.
    component : str
        The component it comes from.
    nodes : tuple of str
        The DOFs it relates.
    coefficients : ndarray
        Coefficients over the physical DOFs.
    eliminated : str or None
        The physical DOF it eliminated (None when it was redundant).
    """

    name: str
    kind: str
    component: str
    nodes: tuple[str, ...]
    coefficients: NDArray
    eliminated: str | None


@dataclass(frozen=True, eq=False)
class Drivetrain:
    """A model assembled for one configuration; all results are given in its physical DOFs.

    Parameters
    ----------
    model : VehicleModel
        The model it was assembled from.
    gear : int, "neutral" or None
        Selected gear.
    mounts : {"fixed", "flexible"}
        Housing mounting.
    dofs : tuple of Dof
        Physical DOFs.
    sense : ndarray
        Rotation sense of each physical DOF relative to the housing (±1).
    elements : tuple of Element
        Elements with their coupling vectors.
    constraints : tuple of Constraint
        Eliminated constraints.
    coordinates : tuple of str
        Independent coordinates, each the name of a physical DOF.
    transform : ndarray
        θ = transform · q, shape (n_dofs, n_coordinates). [rad/rad]
    engine_dofs : tuple of str
        DOF each engine cylinder acts on; without an engine, the torque source's DOF (the
        prime mover: the speed reference of the operating points, the input ``engine``).
    housing, vehicle : str or None
        Names of the powertrain housing (the engine's reaction body) and vehicle DOFs.
    slip : bool
        Clutches and synchronizers are friction elements (the simulator's stick-slip topology)
        rather than rigid constraints.
    housings : tuple of str
        Every housing (reaction body) DOF, the powertrain housing first.
    slipping : tuple of str
        Limited-slip differentials assembled open (their side gears slip); the others are locked.
    """

    model: VehicleModel
    gear: int | str | None
    mounts: str
    dofs: tuple[Dof, ...]
    sense: NDArray
    elements: tuple[Element, ...]
    constraints: tuple[Constraint, ...]
    coordinates: tuple[str, ...]
    transform: NDArray
    engine_dofs: tuple[str, ...]
    housing: str | None
    vehicle: str | None
    slip: bool = False
    housings: tuple[str, ...] = ()
    slipping: tuple[str, ...] = ()

    @cached_property
    def dof_names(self) -> tuple[str, ...]:
        """Names of the physical DOFs, in order."""
        return tuple(d.name for d in self.dofs)

    def dof_index(self, name: str) -> int:
        """Index of the physical DOF ``name``; raise ConfigurationError listing the DOFs."""
        try:
            return self.dof_names.index(name)
        except ValueError:
            raise ConfigurationError(
                f"no DOF named {name!r}; DOFs: {', '.join(self.dof_names)}"
            ) from None

    def housing_relative_row(self, name: str) -> NDArray:
        """Row r over the coordinates with r·q = angle of DOF ``name`` relative to the housing.

        θ_name − sense·θ_housing, in the DOF's own rotation sense (what a sensor mounted on the
        housing measures); the absolute angle when the housing is fixed or absent. [-]
        """
        i = self.dof_index(name)
        row = self.transform[i].copy()
        if self.housing is not None and self.housing in self.dof_names:
            row -= self.sense[i] * self.transform[self.dof_index(self.housing)]
        return row

    def element(self, name: str) -> Element:
        """Return the element called ``name``; raise ConfigurationError listing the elements."""
        for e in self.elements:
            if e.name == name:
                return e
        raise ConfigurationError(
            f"no element named {name!r} in gear {self.gear}; elements: "
            + ", ".join(e.name for e in self.elements)
        )

    def at_speeds(self, speeds: NDArray) -> Drivetrain:
        """Return the drivetrain with its speed-dependent laws at the mean speeds ``speeds``.

        A law that depends on its carrier's speed (a dual-mass flywheel's arc-spring friction)
        takes the speed of its upstream DOF; the other laws are kept.

        Parameters
        ----------
        speeds : ndarray
            Mean speed of every physical DOF (an operating state's ``speeds``). [rad/s]
        """
        elements = tuple(
            dataclasses.replace(e, law=at_speed(e.law, float(speeds[self.dof_index(e.upstream)])))
            if speed_dependent(e.law)
            else e
            for e in self.elements
        )
        return dataclasses.replace(self, elements=elements)

    @cached_property
    def inertias(self) -> NDArray:
        """Inertia of each physical DOF. [kg·m²]"""
        return np.array([d.inertia for d in self.dofs], float)

    @cached_property
    def mass_matrix(self) -> NDArray:
        """Reduced mass matrix Tᵀ·diag(J)·T. [kg·m²]"""
        t = self.transform
        return t.T @ (self.inertias[:, None] * t)

    @cached_property
    def massless(self) -> tuple[str, ...]:
        """Independent coordinates that carry no inertia (to be condensed)."""
        diag = np.diag(self.mass_matrix)
        scale = max(float(diag.max(initial=0.0)), 1.0)
        return tuple(n for n, m in zip(self.coordinates, diag, strict=True) if m <= _TOL * scale)

    def reduced_coupling(self, element: Element | str) -> NDArray:
        """Coupling vector of an element over the independent coordinates."""
        e = self.element(element) if isinstance(element, str) else element
        return e.coupling @ self.transform

    def engine_input(self, cylinder: int | None = None) -> NDArray:
        """Generalized force over physical DOFs of a unit engine torque (with housing reaction).

        Parameters
        ----------
        cylinder : int, optional
            Cylinder number (1-based) for a flexible crankshaft; None: all cylinders together,
            each carrying 1/n of the torque.
        """
        if not self.engine_dofs:
            raise ConfigurationError("the model has no engine")
        f = np.zeros(len(self.dofs))
        cylinders = range(len(self.engine_dofs)) if cylinder is None else [cylinder - 1]
        share = 1.0 / len(cylinders)
        for k in cylinders:
            i = self.dof_index(self.engine_dofs[k])
            f[i] += share
            if self.housing is not None:
                f[self.dof_index(self.housing)] -= share * self.sense[i]
        return f

    def effective_inertia(self, name: str, exclude: tuple[str, ...] = ()) -> float:
        """Inertia of the rigid group moving with DOF ``name``, referred to it. [kg·m²].

        The housings are held fixed. Computed as 1/(t·M⁻¹·tᵀ) over the coordinates with inertia,
        where t is the DOF's row of the transformation.
        """
        row = self.transform[self.dof_index(name)]
        keep = [
            j
            for j, c in enumerate(self.coordinates)
            if c not in self.massless and c not in self.housings and c not in exclude
        ]
        t = row[keep]
        if not np.any(np.abs(t) > _TOL):
            return 0.0
        m = self.mass_matrix[np.ix_(keep, keep)]
        return float(1.0 / (t @ np.linalg.solve(m, t)))


def assemble(
    model: VehicleModel,
    gear: int | str | None = None,
    mounts: str | None = None,
    *,
    source: str | None = None,
    slip: bool = False,
    slipping: frozenset[str] | tuple[str, ...] = (),
) -> Drivetrain:
    """Assemble ``model`` with ``gear`` selected and the housing ``mounts`` (model defaults).

    ``slipping`` names the limited-slip differentials to assemble open (side gears slipping);
    the others are locked. :func:`~torsionkit.toolkit.operating_points.solve_operating_point`
    decides it from the friction capacity at the operating point.

    Raises
    ------
    ConfigurationError
        Unknown gear or mounting.
    ModelError
        The topology is invalid (unresolved names, inconsistent gear senses, over-constrained
        or unconnected DOFs, parts with no inertia), with every problem found.
    """
    gear, mounts = _configuration(model, gear, mounts)
    slipping = frozenset(slipping)
    topo = expand(model, gear, mounts, slip=slip, slipping=slipping)
    problems = _reference_problems(topo)
    if problems:
        raise ModelError(source or model.name, problems)
    sense, sense_problems = _propagate_senses(topo)
    if sense_problems:
        raise ModelError(source or model.name, sense_problems)
    dt = dataclasses.replace(
        _build(model, topo, sense, source or model.name), slipping=tuple(sorted(slipping))
    )
    if slip:
        # Contact damping derives from each contact's two-inertia mode; take it from the locked
        # configuration of ``gear`` so that a stuck clutch and synchronizer reproduce it exactly.
        locked = assemble(model, gear, mounts, source=source, slipping=slipping)
        locked = {e.name: e.law for e in locked.elements}
        dt = Drivetrain(
            **{
                **{f: getattr(dt, f) for f in dt.__dataclass_fields__},
                "elements": tuple(
                    dataclasses.replace(e, law=locked[e.name])
                    if isinstance(e.law, ContactLaw) and e.name in locked
                    else e
                    for e in dt.elements
                ),
            }
        )
    return dt


def _configuration(model: VehicleModel, gear, mounts) -> tuple[int | str | None, str]:
    gear = model.gear if gear is None else gear
    mounts = model.mounts if mounts is None else mounts
    if mounts not in ("fixed", "flexible"):
        raise ConfigurationError(f"mounts must be 'fixed' or 'flexible' (got {mounts!r})")
    box = model.gearbox
    if box is None:
        if gear not in (None, "neutral"):
            raise ConfigurationError(
                f"model {model.name!r} has no gearbox; gear {gear!r} is invalid"
            )
        return None, mounts
    if isinstance(gear, str) and gear != "neutral":
        try:
            gear = int(gear)
        except ValueError:
            raise ConfigurationError(
                f"gear must be a gear number or 'neutral' (got {gear!r})"
            ) from None
    numbers = [g.number for g in box.gears]
    if gear is None:
        gear = "neutral"
    if gear != "neutral" and gear not in numbers:
        raise ConfigurationError(
            f"gear {gear!r} does not exist; gears of {box.name!r}: {numbers} or 'neutral'"
        )
    return gear, mounts


def _reference_problems(topo: Topology) -> list[Problem]:
    names = {d.name for d in topo.dofs}
    problems = []
    for link in topo.links:
        if link.geared and link.body != HOUSING and link.body not in topo.housings:
            problems.append(
                Problem(
                    f"component '{link.component}'",
                    f"{link.name!r} reacts on {link.body!r}, which is not a housing (housings: "
                    f"{', '.join(topo.housings) or 'none'})",
                    link.body,
                )
            )
        for node in link.nodes:
            if node == GROUND or (node == HOUSING and link.kind == "drag"):
                continue
            if node == HOUSING and topo.housing is not None:
                continue
            if node not in names:
                problems.append(
                    Problem(
                        f"component '{link.component}'",
                        f"{link.name!r} refers to {node!r}, which is not a DOF (known: "
                        f"{', '.join(sorted(names))}, ground)",
                        node,
                    )
                )
    for k, node in enumerate(topo.engine_dofs, start=1):
        if node not in names:
            problems.append(
                Problem(
                    "component 'engine' > cylinder_nodes", f"cylinder {k}: no DOF {node!r}", node
                )
            )
    return problems


def _propagate_senses(topo: Topology) -> tuple[dict[str, int], list[Problem]]:
    names = [d.name for d in topo.dofs]
    neighbours: dict[str, list[tuple[str, int, Link]]] = {n: [] for n in names}
    for link in topo.links:
        nodes = [n for n in link.nodes if n in neighbours and n not in topo.housings]
        if (
            link.kind in ("drag", "mount")
            and len(link.nodes) > 1
            and link.nodes[1] in (HOUSING, GROUND, *topo.housings)
        ):
            continue
        flip = -1 if (link.geared and link.external) else 1
        for a in nodes:
            for b in nodes:
                if a != b:
                    sign = flip if link.geared else 1
                    neighbours[a].append((b, sign, link))
    sense: dict[str, int] = dict.fromkeys(topo.housings, 1)
    starts = [n for n in topo.engine_dofs if n in neighbours] + names
    problems = []
    for start in starts:
        if start in sense:
            continue
        sense[start] = 1
        queue = deque([start])
        while queue:
            a = queue.popleft()
            for b, sign, link in neighbours[a]:
                want = sense[a] * sign
                if b not in sense:
                    sense[b] = want
                    queue.append(b)
                elif sense[b] != want:
                    problems.append(
                        Problem(
                            f"component '{link.component}'",
                            f"{link.name!r}: inconsistent rotation senses around a loop through "
                            f"{a!r} and {b!r} (check external/internal gear meshes)",
                        )
                    )
    return sense, problems[:1] if problems else []


def _build(model: VehicleModel, topo: Topology, sense: dict[str, int], source: str) -> Drivetrain:
    names = [d.name for d in topo.dofs]
    index = {n: i for i, n in enumerate(names)}
    n = len(names)

    def vector(link: Link) -> NDArray:
        v = np.zeros(n)
        for name, value in link.coupling(sense, topo.housing, topo.housings).items():
            v[index[name]] += value
        return v

    constraint_links = [lk for lk in topo.links if lk.role == "constraint"]
    rows = [vector(lk) for lk in constraint_links]
    slaves = [index.get(lk.slave) if lk.slave else None for lk in constraint_links]
    protected = {index[x] for x in (*topo.engine_dofs, *topo.housings, topo.vehicle) if x in index}
    pivots, transform, independent = _eliminate(rows, slaves, protected, n)

    constraints = tuple(
        Constraint(lk.name, lk.kind, lk.component, lk.nodes, row, None if p is None else names[p])
        for lk, row, p in zip(constraint_links, rows, pivots, strict=True)
    )
    problems = _locked_problems(names, transform, topo.grounded, constraints)
    problems += _connectivity_problems(topo, names, transform, independent, index, vector)
    if problems:
        raise ModelError(source, problems)

    elements_raw = [lk for lk in topo.links if lk.role == "element"]
    drivetrain = Drivetrain(
        model=model,
        gear=topo.gear,
        mounts=topo.mounts,
        dofs=topo.dofs,
        sense=np.array([sense[x] for x in names], float),
        elements=tuple(
            Element(
                lk.name,
                lk.kind,
                lk.component,
                lk.nodes[0],
                lk.nodes[1] if len(lk.nodes) > 1 else GROUND,
                vector(lk),
                lk.law,
                lk.ratio,
            )
            for lk in elements_raw
        ),
        constraints=constraints,
        coordinates=tuple(names[j] for j in independent),
        transform=transform,
        engine_dofs=topo.engine_dofs,
        housing=topo.housing,
        vehicle=topo.vehicle,
        slip=any(lk.kind == "friction" for lk in elements_raw),
        housings=topo.housings,
    )
    return _resolve_contact_damping(drivetrain)


def _eliminate(rows, slaves, protected, n):
    """Reduced row echelon elimination preferring each constraint's slave as its pivot."""
    a = np.array(rows, float).reshape(len(rows), n)
    pivots: list[int | None] = []
    used: set[int] = set()
    for r in range(a.shape[0]):
        row = a[r]
        scale = float(np.abs(row).max(initial=0.0))
        if scale <= _TOL:
            pivots.append(None)
            continue
        candidates = [j for j in range(n) if j not in used and abs(row[j]) > 1e-9 * scale]
        if not candidates:
            pivots.append(None)
            continue
        slave = slaves[r]
        if slave in candidates:
            p = slave
        else:
            free = [j for j in candidates if j not in protected] or candidates
            p = max(free, key=lambda j: abs(row[j]))
        a[r] = row / row[p]
        for s in range(a.shape[0]):
            if s != r and a[s, p] != 0.0:
                a[s] -= a[s, p] * a[r]
        pivots.append(p)
        used.add(p)
    independent = [j for j in range(n) if j not in used]
    transform = np.zeros((n, len(independent)))
    for k, j in enumerate(independent):
        transform[j, k] = 1.0
    for r, p in enumerate(pivots):
        if p is not None:
            transform[p] = -a[r, independent]
    transform[np.abs(transform) < 1e-14] = 0.0
    return pivots, transform, independent


def _locked_problems(names, transform, grounded, constraints) -> list[Problem]:
    problems = []
    for i, name in enumerate(names):
        if name in grounded:
            continue
        if not np.any(np.abs(transform[i]) > _TOL):
            culprits = [c.name for c in constraints if abs(c.coefficients[i]) > 0.0]
            problems.append(
                Problem(
                    f"DOF '{name}'",
                    "over-constrained: the rigid constraints lock it to the ground "
                    f"(inconsistent gear ratios or two gears engaged?) via {', '.join(culprits)}",
                )
            )
    return problems


def _connectivity_problems(topo, names, transform, independent, index, vector) -> list[Problem]:
    """Every group of coordinates joined by elements must carry inertia and reach the rest."""
    m = len(independent)
    parent = list(range(m))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for link in topo.links:
        if link.role != "element":
            continue
        touched = np.flatnonzero(np.abs(vector(link) @ transform) > _TOL)
        for j in touched[1:]:
            parent[find(j)] = find(touched[0])
    inertia = np.array([d.inertia for d in topo.dofs])
    mass = np.diag(transform.T @ (inertia[:, None] * transform))
    groups: dict[int, list[int]] = {}
    for j in range(m):
        groups.setdefault(find(j), []).append(j)
    problems = []
    for members in groups.values():
        if mass[members].sum() <= 0.0:
            listed = ", ".join(names[independent[j]] for j in members)
            problems.append(
                Problem(
                    f"DOFs {listed}",
                    "this part of the drivetrain has no inertia at all (springs joining massless "
                    "nodes only): give one of them an inertia or connect it to one",
                )
            )
    return problems


def _resolve_contact_damping(dt: Drivetrain) -> Drivetrain:
    """Set mesh and contact damping from their damping ratio on their own two-inertia mode."""
    changed = []
    for e in dt.elements:
        law = e.law
        if isinstance(law, ContactLaw) and law.damping_ratio is not None:
            j_up = dt.effective_inertia(e.upstream) if e.upstream in dt.dof_names else 0.0
            j_down = dt.effective_inertia(e.downstream) if e.downstream in dt.dof_names else 0.0
            j_down_ref = j_down / e.ratio**2
            j_eq = j_up * j_down_ref / (j_up + j_down_ref) if j_up and j_down_ref else 0.0
            damping = 2.0 * law.damping_ratio * np.sqrt(law.stiffness * j_eq)
            law = ContactLaw(law.stiffness, float(damping), law.lash, law.damping_ratio)
            e = Element(
                e.name, e.kind, e.component, e.upstream, e.downstream, e.coupling, law, e.ratio
            )
        changed.append(e)
    return Drivetrain(
        **{**{f: getattr(dt, f) for f in dt.__dataclass_fields__}, "elements": tuple(changed)}
    )
