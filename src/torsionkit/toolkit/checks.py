"""Checks of a validated model that single fields cannot make: names, references, topology.

:func:`check_model` returns every problem found; it assembles the model in every gear (and
neutral) with fixed and flexible mounts, so a fault that shows in one configuration only is found.
A model beyond :data:`~torsionkit.toolkit.plausibility.MAX_DOFS` is refused before any assembly.
:func:`check` returns these errors alongside the warnings of values outside their plausible
ranges (:mod:`torsionkit.toolkit.plausibility`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

from torsionkit.errors import ConfigurationError, ModelError, Problem
from torsionkit.toolkit.assembly import assemble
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
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.plausibility import MAX_DOFS, plausibility_problems
from torsionkit.toolkit.sources import TorqueSource
from torsionkit.toolkit.topology import CONSTANT_MESH
from torsionkit.toolkit.wording import with_article

_SINGLETONS = (Engine, Gearbox, Vehicle, TorqueSource)
NOT_CONNECTED = "this inertia is not connected to anything"
"""The message of an inertia that no element names."""


@dataclass(frozen=True)
class Checked:
    """What :func:`check` found.

    Parameters
    ----------
    errors : list of Problem
        Problems that make the model invalid.
    warnings : list of Problem
        Values outside their plausible range (:data:`~torsionkit.toolkit.plausibility.RANGES`).
    """

    errors: list[Problem]
    warnings: list[Problem]


def check(model: VehicleModel, base_dir: Path | None = None) -> Checked:
    """Return the errors (:func:`check_model`) and the plausibility warnings of a model."""
    return Checked(check_model(model, base_dir), plausibility_problems(model))


DOF_KINDS = ("inertia", "vehicle", "housing", "pendulum_absorber", "torsional_damper")
"""Component types that add one DOF each."""


def count_dofs(components: list) -> int:
    """DOFs that the raw component tables of a model file create (before validation)."""
    dofs = 0
    for item in components:
        if not isinstance(item, dict):
            continue
        kind = item.get("type")
        rigid_engine = kind == "engine" and item.get("cylinder_nodes") is None
        if kind in DOF_KINDS or rigid_engine:
            dofs += 1
        elif kind == "gearbox":
            gears = item.get("gears", item.get("gear"))
            if isinstance(gears, list):
                dofs += sum(1 for g in gears if not (isinstance(g, dict) and g.get("direct")))
    return dofs


def dof_limit_problem(dofs: int) -> Problem:
    """Return the problem of a model with more than :data:`~.plausibility.MAX_DOFS` DOFs."""
    return Problem(
        "component",
        f"the model has {dofs} degrees of freedom: at most {MAX_DOFS} are supported, as the "
        "analyses' matrices grow with their square (docs/model-format.md, limits)",
    )


def dof_names(model: VehicleModel) -> list[str]:
    """Names of all DOFs the model's components create, in any configuration."""
    names: list[str] = []
    for c in model.components:
        if isinstance(c, Inertia | Vehicle | Housing | PendulumAbsorber | TorsionalDamper) or (
            isinstance(c, Engine) and c.cylinder_nodes is None
        ):
            names.append(c.name)
        elif isinstance(c, Gearbox):
            names.extend(f"gear{g.number}.free" for g in c.gears if not g.direct)
    return names


def _generated_names(c) -> list[str]:
    if isinstance(c, Housing):
        return [f"{c.name}.mounts"]
    if isinstance(c, PendulumAbsorber):
        return [f"{c.name}.swing"]
    if isinstance(c, TorsionalDamper):
        return [f"{c.name}.coupling"]
    if isinstance(c, Gearbox):
        out = [CONSTANT_MESH] if c.layout == "layshaft" else []
        for g in c.gears:
            if g.direct:
                out.append(f"gear{g.number}.sync")
                continue
            out += [
                f"gear{g.number}.free",
                f"gear{g.number}.mesh",
                f"gear{g.number}.sync",
                f"gear{g.number}.drag",
            ]
        return out
    return []


def _references(c) -> list[tuple[str, str]]:
    """(field, referenced name) pairs of a component."""
    if isinstance(c, Shaft | Isolator | DualMassFlywheel | Backlash | Clutch):
        return [("upstream", c.upstream), ("downstream", c.downstream)]
    if isinstance(c, GearPair):
        return [("drive", c.drive), ("driven", c.driven)]
    if isinstance(c, PendulumAbsorber):
        return [("carrier", c.carrier)]
    if isinstance(c, TorsionalDamper):
        return [("hub", c.hub)]
    if isinstance(c, Gearbox):
        shafts = [("input_shaft", c.input_shaft), ("output_shaft", c.output_shaft)]
        return shafts + ([("layshaft", c.layshaft)] if c.layshaft is not None else [])
    if isinstance(c, Drag):
        return [("dof", c.dof), ("relative_to", c.relative_to)]
    if isinstance(c, Differential):
        return [("case", c.case), ("left", c.left), ("right", c.right)]
    if isinstance(c, Vehicle):
        return [(f"wheels[{k}]", w) for k, w in enumerate(c.wheels, start=1)]
    if isinstance(c, TorqueSource):
        return [("dof", c.dof)]
    if isinstance(c, Engine) and c.cylinder_nodes is not None:
        return [(f"cylinder_nodes[{k}]", w) for k, w in enumerate(c.cylinder_nodes, start=1)]
    return []


def check_model(model: VehicleModel, base_dir: Path | None = None) -> list[Problem]:
    """Return every problem of a field-validated model (empty list: the model is sound)."""
    problems = static_problems(model, base_dir)
    if problems:
        return problems
    return _configuration_problems(model)


def static_problems(model: VehicleModel, base_dir: Path | None = None) -> list[Problem]:
    """Return the problems found without assembling: names, references, self-connections, files."""
    dofs = len(dof_names(model))
    if dofs > MAX_DOFS:
        return [dof_limit_problem(dofs)]
    problems: list[Problem] = []
    problems += _name_problems(model)
    problems += _singleton_problems(model)
    problems += _source_problems(model)
    problems += _reference_problems(model)
    problems += _housing_problems(model)
    problems += _self_connections(model)
    problems += _file_problems(model, base_dir)
    return problems


def _name_problems(model: VehicleModel) -> list[Problem]:
    seen: dict[str, str] = {}
    problems = []
    for index, c in enumerate(model.components, start=1):
        for name in [c.name, *_generated_names(c)]:
            if name in (GROUND, "housing") and not isinstance(c, Housing):
                problems.append(
                    Problem(f"component '{c.name}' > name", f"{name!r} is a reserved name", name)
                )
            elif name in seen:
                problems.append(
                    Problem(
                        f"component '{c.name}' > name",
                        f"duplicate name: component[{index}] ({c.type}) has the name of "
                        f"{seen[name]}",
                        name,
                    )
                )
            else:
                seen[name] = f"component[{index}] ({c.type}) '{c.name}'"
    return problems


def _singleton_problems(model: VehicleModel) -> list[Problem]:
    problems = []
    for cls in _SINGLETONS:
        found = model.of_type(cls)
        if len(found) > 1:
            problems.append(
                Problem(
                    f"component '{found[1].name}'",
                    f"a model holds at most one {found[0].type.replace('_', ' ')} "
                    f"(also: '{found[0].name}')",
                )
            )
    return problems


def _source_problems(model: VehicleModel) -> list[Problem]:
    """Return the problems of a torque source: on a reference, or beside an engine."""
    source, engine = model.torque_source, model.engine
    if source is not None and source.dof in (GROUND, "housing"):
        return [
            Problem(
                f"component '{source.name}' > dof",
                "a torque source acts on an inertia, not on a reference",
                source.dof,
            )
        ]
    if source is None or engine is None:
        return []
    return [
        Problem(
            f"component '{source.name}'",
            f"a torque source drives a model without an engine; this model has the engine "
            f"'{engine.name}' (give its excitation in the engine component instead)",
        )
    ]


def _reference_problems(model: VehicleModel) -> list[Problem]:
    dofs = set(dof_names(model))
    has_housing = bool(model.of_type(Housing))
    referenced: set[str] = set()
    problems = []
    for c in model.components:
        for field, target in _references(c):
            referenced.add(target)
            ok = target in dofs or target == GROUND
            if target == "housing" and (has_housing or isinstance(c, Drag)):
                ok = True
            if not ok:
                problems.append(
                    Problem(
                        f"component '{c.name}' > {field}",
                        f"no DOF of that name (DOFs: {', '.join(sorted(dofs)) or 'none'}; "
                        "or 'ground')",
                        target,
                    )
                )
    engine = model.engine
    if engine is not None and engine.cylinder_nodes is None:
        referenced.add(engine.name)
    box = model.gearbox
    if box is not None:
        referenced.update(f"gear{g.number}.free" for g in box.gears if not g.direct)
    vehicle = model.of_type(Vehicle)
    housing = model.of_type(Housing)
    referenced.update(c.name for c in (*vehicle, *housing))
    for c in model.of_type(Inertia):
        if c.name not in referenced:
            problems.append(Problem(f"component '{c.name}'", NOT_CONNECTED))
    return problems


def _housing_problems(model: VehicleModel) -> list[Problem]:
    """Fields that name a reaction body must name a housing of the model."""
    housings = [c.name for c in model.of_type(Housing)]
    known = ", ".join(housings) or "none"
    problems = []
    for c in model.components:
        fields = []
        if isinstance(c, GearPair | Gearbox) and c.housing is not None:
            fields.append(("housing", c.housing))
        if isinstance(c, Housing) and c.mounted_on != GROUND:
            fields.append(("mounted_on", c.mounted_on))
        for field, target in fields:
            if target not in housings:
                problems.append(
                    Problem(
                        f"component '{c.name}' > {field}",
                        f"no housing of that name (housings: {known})",
                        target,
                    )
                )
            elif target == c.name:
                problems.append(
                    Problem(
                        f"component '{c.name}' > {field}", "a housing cannot hold itself", target
                    )
                )
    return problems + _mounting_cycles(model)


def _mounting_cycles(model: VehicleModel) -> list[Problem]:
    """Housings mounted on each other in a ring: no chain of mounts reaches the ground."""
    mounted_on = {c.name: c.mounted_on for c in model.of_type(Housing)}
    problems, reported = [], set()
    for start in mounted_on:
        chain, body = [], start
        while body in mounted_on and body not in chain:
            chain.append(body)
            body = mounted_on[body]
        ring = chain[chain.index(body) :] if body in chain else []
        if len(ring) > 1 and body not in reported:  # one on itself is reported above
            reported.update(ring)
            problems.append(
                Problem(
                    f"component '{body}' > mounted_on",
                    "housings mounted on each other in a ring ("
                    + " on ".join([*ring, body])
                    + "): one of them must be mounted on the ground",
                    mounted_on[body],
                )
            )
    return problems


def _self_connections(model: VehicleModel) -> list[Problem]:
    """Elements whose two ends are one node, and lists naming one node twice."""
    problems = []
    for c in model.components:
        refs = _references(c)
        if isinstance(c, Engine | Vehicle):
            seen: dict[str, str] = {}
            for field, target in refs:
                if isinstance(c, Vehicle) and target in seen:
                    problems.append(
                        Problem(
                            f"component '{c.name}' > {field}",
                            f"the wheel {target!r} is listed twice (also {seen[target]})",
                            target,
                        )
                    )
                seen.setdefault(target, field)
            continue
        for (field_a, a), (field_b, b) in itertools.combinations(refs, 2):
            if a == b:
                problems.append(
                    Problem(
                        f"component '{c.name}' > {field_b}",
                        f"{field_a} and {field_b} are both {a!r}: {with_article(c.type)} "
                        "cannot connect a node to itself",
                        b,
                    )
                )
    return problems


def _file_problems(model: VehicleModel, base_dir: Path | None) -> list[Problem]:
    source = model.torque_source
    problems = []
    file = source.torque_file if source is not None else None
    if file is not None and base_dir is not None and not (base_dir / file).is_file():
        problems.append(Problem(f"component '{source.name}' > torque_file", "file not found", file))
    engine = model.engine
    if engine is None or engine.excitation is None or base_dir is None:
        return problems
    for field in ("curve_file", "peak_file"):
        name = getattr(engine.excitation, field)
        if not (base_dir / name).is_file():
            problems.append(
                Problem(f"component '{engine.name}' > excitation > {field}", "file not found", name)
            )
    return problems


def _configuration_problems(model: VehicleModel) -> list[Problem]:
    box = model.gearbox
    gears: list = ["neutral", *(g.number for g in box.gears)] if box else [None]
    numbers = [g.number for g in box.gears] if box else []
    if box is not None and model.gear not in (None, "neutral", *numbers):
        return [Problem("gear", f"no such gear in '{box.name}'", model.gear)]
    if box is None and model.gear not in (None, "neutral"):
        return [Problem("gear", "the model has no gearbox", model.gear)]
    problems: list[Problem] = []
    seen: set[str] = set()
    for gear in gears:
        for mounts in ("fixed", "flexible"):
            try:
                assemble(model, gear, mounts)
            except ModelError as exc:
                for p in exc.problems:
                    where = f"gear {gear}, mounts {mounts}" if box else f"mounts {mounts}"
                    key = p.format()
                    if key not in seen:
                        seen.add(key)
                        problems.append(Problem(p.field, f"{p.message} [{where}]", p.value))
            except ConfigurationError as exc:
                problems.append(Problem("", str(exc)))
    return problems
