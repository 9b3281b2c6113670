"""Summaries of models and drivetrains as plain data (for ``info`` and ``--json``) and as text."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from torsionkit.toolkit.assembly import Drivetrain
from torsionkit.toolkit.fields import field_kinds

_DISPLAY = {"angle": ("deg", 180.0 / math.pi), "angular speed": ("rpm", 30.0 / math.pi)}


def component_parameters(component) -> dict:
    """Parameters of a component as ``{field: {"value": SI value, "unit": SI unit}}``, nested."""
    kinds = field_kinds(type(component))
    out: dict = {}
    for f in dataclasses.fields(component):
        if f.name in ("type", "name"):
            continue
        value = getattr(component, f.name)
        if value is None:
            continue
        if dataclasses.is_dataclass(value):
            out[f.name] = component_parameters(value)
        elif isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
            out[f.name] = [component_parameters(v) for v in value]
        elif f.name in kinds:
            out[f.name] = {"value": _plain(value), "unit": kinds[f.name].label}
        else:
            out[f.name] = {"value": _plain(value), "unit": None}
    return out


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.floating):
        return float(value)
    return value


def drivetrain_summary(dt: Drivetrain) -> dict:
    """Everything ``torsionkit info`` shows, as JSON-ready data (SI, unit in each key or field)."""
    eliminated = {c.eliminated: c.name for c in dt.constraints if c.eliminated}
    model = dt.model
    return {
        "model": model.name,
        "description": model.description,
        "source": model.source,
        "license": model.license,
        "gear": dt.gear,
        "gears": [g.number for g in model.gearbox.gears] if model.gearbox else [],
        "gear_ratios": (
            {str(g.number): model.gearbox.overall_ratio(g.number) for g in model.gearbox.gears}
            if model.gearbox
            else {}
        ),
        "mounts": dt.mounts,
        "housings": list(dt.housings),
        "slipping_differentials": list(dt.slipping),
        "dofs": [
            {
                "name": d.name,
                "inertia_kgm2": d.inertia,
                "sense": int(s),
                "coordinate": d.name in dt.coordinates,
                "eliminated_by": eliminated.get(d.name),
                "component": d.component,
            }
            for d, s in zip(dt.dofs, dt.sense, strict=True)
        ],
        "coordinates": list(dt.coordinates),
        "massless": list(dt.massless),
        "elements": [
            {
                "name": e.name,
                "kind": e.kind,
                "upstream": e.upstream,
                "downstream": e.downstream,
                "ratio": e.ratio,
                "parameters": e.law.parameters(),
            }
            for e in dt.elements
        ],
        "constraints": [
            {"name": c.name, "kind": c.kind, "nodes": list(c.nodes), "eliminates": c.eliminated}
            for c in dt.constraints
        ],
        "components": [
            {"name": c.name, "type": c.type, "parameters": component_parameters(c)}
            for c in model.components
        ],
    }


def format_summary(summary: dict) -> str:
    """Human-readable text of :func:`drivetrain_summary`."""
    lines = [f"model      {summary['model']}", f"           {summary['description']}"]
    lines.append(f"source     {summary['source']}")
    lines.append(f"licence    {summary['license']}")
    gear = summary["gear"]
    gears = summary["gears"]
    if gears:
        lines.append(f"gear       {gear}   (gears {', '.join(map(str, gears))} or neutral)")
    lines.append(f"mounts     {summary['mounts']}")
    if len(summary.get("housings", ())) > 1:
        lines.append(f"housings   {', '.join(summary['housings'])} (the first: the powertrain)")
    lines.append("")
    lines.append(f"DOFs ({len(summary['dofs'])}, {len(summary['coordinates'])} independent)")
    lines.append(f"  {'name':<20} {'inertia [kg·m²]':>16} {'sense':>5}  role")
    for d in summary["dofs"]:
        role = "coordinate" if d["coordinate"] else f"eliminated by {d['eliminated_by']}"
        lines.append(f"  {d['name']:<20} {d['inertia_kgm2']:>16.6g} {d['sense']:>+5d}  {role}")
    if summary["massless"]:
        lines.append(f"  massless (condensed): {', '.join(summary['massless'])}")
    lines.append("")
    lines.append(f"elements ({len(summary['elements'])})")
    for e in summary["elements"]:
        params = ", ".join(f"{k} {_fmt(v)}" for k, v in e["parameters"].items())
        link = f"{e['upstream']} → {e['downstream']}"
        lines.append(f"  {e['name']:<20} {e['kind']:<9} {link:<34} {params}")
    lines.append("")
    lines.append(f"constraints ({len(summary['constraints'])})")
    for c in summary["constraints"]:
        eliminated = c["eliminates"] or "redundant"
        lines.append(
            f"  {c['name']:<26} {c['kind']:<13} {', '.join(c['nodes']):<40} eliminates {eliminated}"
        )
    lines.append("")
    lines.append("parameters (SI)")
    for c in summary["components"]:
        lines.append(f"  {c['name']} [{c['type']}]")
        lines.extend(_format_parameters(c["parameters"], indent=4))
    return "\n".join(lines)


def _format_parameters(params: dict, indent: int) -> list[str]:
    pad = " " * indent
    lines = []
    for key, value in params.items():
        if isinstance(value, list) and value and isinstance(value[0], dict):
            for k, item in enumerate(value, start=1):
                lines.append(f"{pad}{key}[{k}]")
                lines.extend(_format_parameters(item, indent + 2))
        elif isinstance(value, dict) and "value" in value:
            unit = value["unit"]
            text = f"{pad}{key:<24} {_fmt(value['value'])}"
            if unit and unit != "-":
                text += f" {unit}"
                display = _DISPLAY.get({"rad": "angle", "rad/s": "angular speed"}.get(unit, ""))
                if display and value["value"] is not None:
                    text += f"  ({_fmt(_scaled(value['value'], display[1]))} {display[0]})"
            lines.append(text)
        elif isinstance(value, dict):
            lines.append(f"{pad}{key}")
            lines.extend(_format_parameters(value, indent + 2))
    return lines


def _scaled(value, factor):
    if isinstance(value, list):
        return [None if v is None else v * factor for v in value]
    return value * factor


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if value is None:
        return "—"
    return str(value)
