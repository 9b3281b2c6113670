"""Parameter overrides of a base model: ``{"isolator.stage[2].engage_coast": "-2.0 deg"}``.

A path is ``<component name>.<field>``, with ``[i]`` (1-based, as in model-file messages) to
pick an entry of a list field such as an isolator's stages, and further ``.<field>`` for nested
tables (``engine.valves.intake_diameter``). Values are SI numbers or unit strings, as in a model
file; the changed model is validated as a whole, so an override that breaks a rule (a stage
engaging before the previous one) is reported like a bad model file.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path

from torsionkit.errors import ModelError, Problem
from torsionkit.toolkit import model as model_module
from torsionkit.toolkit.modelfile import model_from_dict, read_toml, resolve_model_path
from torsionkit.toolkit.wording import with_article

_STEP = re.compile(r"^(?P<name>[A-Za-z_][A-Za-z0-9_\-]*)(?:\[(?P<index>\d+)\])?$")
_LISTS = {"stage": "stages", "gear": "gears"}


def parse_path(path: str) -> tuple[str, list[tuple[str, int | None]]]:
    """Split an override path into its component name and (field, index) steps."""
    component, sep, rest = path.partition(".")
    if not sep or not component or not rest:
        raise ValueError(f"override {path!r}: use <component>.<field>[.<field>...]")
    steps = []
    for part in rest.split("."):
        match = _STEP.match(part)
        if match is None:
            raise ValueError(f"override {path!r}: cannot read {part!r} as field or field[i]")
        index = match.group("index")
        steps.append((match.group("name"), int(index) if index else None))
    return component, steps


def _component_fields(component_type: str, nested: list[str]) -> set[str] | None:
    """Field names of a component type (or of its nested table along ``nested``)."""
    for cls in model_module.Component.__args__[0].__args__:
        default = cls.model_fields.get("type") if hasattr(cls, "model_fields") else None
        if default is None:
            fields = getattr(cls, "__pydantic_fields__", {})
            default = fields.get("type")
        if default is not None and default.default == component_type:
            fields = getattr(cls, "__pydantic_fields__", {})
            current = cls
            for name in nested:
                info = fields.get(_LISTS.get(name, name)) or fields.get(name)
                if info is None:
                    return None
                inner = _inner_type(info.annotation)
                if inner is None:
                    return None
                current = inner
                fields = getattr(current, "__pydantic_fields__", {})
            return set(fields) | {k for k, v in _LISTS.items() if v in fields}
    return None


def _inner_type(annotation):
    args = getattr(annotation, "__args__", ())
    for arg in (annotation, *args):
        if hasattr(arg, "__pydantic_fields__"):
            return arg
        for sub in getattr(arg, "__args__", ()):
            if hasattr(sub, "__pydantic_fields__"):
                return sub
    return None


def apply_overrides(model_ref: str, overrides: dict[str, object], source: str = "") -> object:
    """Read ``model_ref`` (file or bundled name) with ``overrides`` applied; return the model.

    Raises
    ------
    ModelError
        An unknown component or field, a list index out of range, or a changed model that is not
        valid; each names the override path and value.
    """
    file = resolve_model_path(model_ref)
    data = copy.deepcopy(read_toml(file, shown=str(model_ref)))
    shown = source or f"{model_ref} with overrides"
    problems = []
    components = data.get("component", [])
    for path, value in overrides.items():
        where = f"override {path!r}"
        # component names may hold dots (``input_shaft.drag``): the longest matching prefix
        names = sorted((str(c.get("name", "")) for c in components), key=len, reverse=True)
        prefix = next((n for n in names if path.startswith(n + ".")), None)
        try:
            if prefix is not None:
                _, steps = parse_path("x." + path[len(prefix) + 1 :])
                name = prefix
            else:
                name, steps = parse_path(path)
        except ValueError as exc:
            problems.append(Problem(where, str(exc), value))
            continue
        target = next((c for c in components if c.get("name") == name), None)
        if target is None:
            known = [c.get("name") for c in components]
            problems.append(Problem(where, f"no component {name!r}; components: {known}", value))
            continue
        node = target
        nested: list[str] = []
        ok = True
        for k, (field, index) in enumerate(steps):
            allowed = _component_fields(target.get("type", ""), nested)
            if allowed is not None and field not in allowed:
                problems.append(
                    Problem(
                        where,
                        f"no field {field!r} in {with_article(str(target.get('type')))} "
                        f"(fields: {sorted(allowed - {'type'})})",
                        value,
                    )
                )
                ok = False
                break
            last = k == len(steps) - 1
            if index is not None:
                entries = node.get(field)
                if not isinstance(entries, list) or not 1 <= index <= len(entries):
                    count = len(entries) if isinstance(entries, list) else 0
                    problems.append(
                        Problem(where, f"{field}[{index}] out of range ({count} entries)", value)
                    )
                    ok = False
                    break
                if last:
                    entries[index - 1] = value
                else:
                    node = entries[index - 1]
            elif last:
                node[field] = value
            else:
                node = node.setdefault(field, {})
            nested.append(field)
        if not ok:
            continue
    if problems:
        raise ModelError(shown, problems)
    return model_from_dict(data, source=shown, base_dir=Path(file).parent)
