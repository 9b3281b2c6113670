"""The design-review report of a study: one builder per section, from result objects only.

Each section appears when its analysis exists in the study's result (``StudyResult``). The
builders only read the result: every derived quantity they show (the design comparison, the
flagged crossings' assessment, the excited orders, the free gears lifting off, the orbit
checks' bifurcation kinds, the isolator's trajectory) is carried by it. Variants are shown side
by side wherever it makes sense (same axes, same tables).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import platform
import re
import sys
import time
import unicodedata
from importlib import metadata

import numpy as np
import pandas as pd

from torsionkit import __version__
from torsionkit.nonlinear.verification import TOLERANCE as VERIFICATION_TOLERANCE
from torsionkit.reports import interactive
from torsionkit.reports import review_plots as plots
from torsionkit.reports.content import (
    Figure,
    Paragraph,
    Report,
    Section,
    Table,
    images_of,
)
from torsionkit.reports.validation_plots import validation_plot
from torsionkit.toolkit.modelfile import model_to_dict

RPM = math.pi / 30
DEG = math.pi / 180


MAX_ID = 100
"""Longest figure, table or section id, before the suffix of a changed one. [characters]"""

_UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]+")
_SAFE_ID = re.compile(r"[A-Za-z0-9_+](?:[A-Za-z0-9_.+-]*[A-Za-z0-9_+])?")


def file_id(text: str) -> str:
    """Return ``text`` made safe as a file name and an HTML anchor (figure, table, section ids).

    Ids hold variant, maneuver and operating-point names, which are the user's. The id keeps
    letters, digits and ``_ . + -``: accents are dropped (``Ö`` → ``O``), any other run of
    characters (``/``, spaces, other scripts, control characters) becomes ``-``, a run of dots
    one dot (no ``..``), and the id neither starts nor ends with ``.`` or ``-`` (no hidden files,
    nothing read as an option); it is cut to ``MAX_ID`` characters. An id that is safe already
    (at most ``MAX_ID`` + 9 characters) is returned as it is; a changed one gets ``-`` and the
    first 8 hexadecimal digits of the SHA-256 of ``text``, so that names that differ keep ids
    that differ, and the function applied twice gives what it gave once.

    Parameters
    ----------
    text : str
        The id as the report builds it, e.g. ``modes-<variant>-<operating point>``.

    Returns
    -------
    str
        The safe id: 1 to ``MAX_ID`` + 9 characters of ``[A-Za-z0-9_.+-]``, starting and
        ending with neither ``.`` nor ``-``.
    """
    if len(text) <= MAX_ID + 9 and _SAFE_ID.fullmatch(text) and ".." not in text:
        return text
    ascii_text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    safe = _UNSAFE.sub("-", ascii_text)
    safe = re.sub(r"\.{2,}", ".", safe)
    safe = re.sub(r"-{2,}", "-", safe).strip(".-")[:MAX_ID].rstrip(".-")
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{safe}-{digest}" if safe else digest


def _figure(id_: str, caption: str, made, spec_of=None) -> Figure:
    """Make a figure of (matplotlib figure, data); ``spec_of(data)`` gives its Plotly spec."""
    fig, data = made
    spec = spec_of(data) if spec_of is not None and not data.empty else None
    svg, raster = images_of(fig)
    return Figure(file_id(id_), caption, svg, data, spec, raster)


def _campbell_spec(data: pd.DataFrame) -> dict:
    frame = data.assign(curve="gear " + data["branch"] + ", mode " + data["mode"].astype(str))
    return interactive.spec(
        frame, "rpm", "frequency_hz", "curve", "engine speed [rpm]", "frequency [Hz]"
    )


def _orders_spec(data: pd.DataFrame) -> dict:
    frame = data.assign(amplitude_rpm=data["amplitude_si"] / RPM)
    return interactive.spec(
        frame, "rpm", "amplitude_rpm", "curve", "engine speed [rpm]", "input-shaft speed [rpm]"
    )


def _hb_spec(data: pd.DataFrame) -> dict:
    return interactive.spec(
        data, "rpm", "amplitude_rpm", "variant", "engine speed [rpm]", "input-shaft speed [rpm]"
    )


def _frf_spec(data: pd.DataFrame) -> dict:
    return interactive.spec(
        data,
        "frequency_hz",
        "input_shaft_speed_per_torque",
        "variant",
        "frequency [Hz]",
        "input-shaft speed per engine torque [rad/s/(N·m)]",
        log_x=True,
        log_y=True,
    )


def _time_spec(data: pd.DataFrame) -> dict:
    speeds = [c for c in ("crank_speed_rpm", "input_shaft_speed_rpm") if c in data.columns]
    frame = data.melt(["variant", "time_s"], speeds, var_name="signal", value_name="speed_rpm")
    frame["signal"] = frame["signal"].str.removesuffix("_speed_rpm")
    return interactive.spec(
        frame, "time_s", "speed_rpm", ["variant", "signal"], "time [s]", "speed [rpm]"
    )


def _safe_ids(section: Section) -> Section:
    """Return ``section`` with its id and the ids of its tables and figures made safe."""
    blocks = [
        dataclasses.replace(b, id=file_id(b.id)) if isinstance(b, Table | Figure) else b
        for b in section.blocks
    ]
    return Section(file_id(section.id), section.title, blocks, section.seconds)


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return "–"
    if isinstance(value, str):
        return value
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if not np.isfinite(value):
        return "–"
    return f"{value:.{digits}g}"


# ----------------------------------------------------------------------------------- sections
def cover(result) -> Section:
    """Build the verdict: every target per variant, and the flagged resonances with why."""
    rows, status, data = [], [], []
    for v in result.variants:
        for t in v.targets:
            unit, scale = _target_unit(t.target)
            rows.append(
                [
                    v.variant.name,
                    t.target.name,
                    f"{t.value * scale:.4g} {unit}",
                    f"{t.limit * scale:.4g} {unit}",
                    t.where,
                    "met" if t.passed else "NOT met",
                ]
            )
            status.append("pass" if t.passed else "fail")
            data.append(
                {
                    "variant": v.variant.name,
                    "target": t.target.name,
                    "value_si": t.value,
                    "limit_si": t.limit,
                    "where": t.where,
                    "passed": t.passed,
                }
            )
    blocks = [Paragraph(result.study.description or "")] if result.study.description else []
    blocks.append(
        Table(
            "targets",
            "Targets per variant",
            ["variant", "target", "value", "maximum", "where", "verdict"],
            rows,
            pd.DataFrame(data),
            status,
        )
    )
    blocks.extend(_missed(result))
    comparison = result.comparison
    if comparison:
        names = [v.variant.name for v in result.variants]
        rows_c, data_c = [], []
        for k, c in enumerate(comparison):
            unit, scale = _target_unit(result.variants[0].targets[k].target)
            cells, changes = [], []
            for x in c["variants"]:
                cell = f"{x['value_si'] * scale:.4g} {unit}"
                if x["spread_si"]:
                    lo, hi = x["spread_si"]
                    cell += f" ({lo * scale:.3g}–{hi * scale:.3g} over the runs)"
                elif c.get("single_run"):
                    cell += " (one run: no spread)"
                cells.append(cell)
            for x in c["variants"][1:]:
                text = f"{x['change']:+.1%}" if x["change"] is not None else "–"
                if x["separated"] is not None:
                    text += (
                        "; ranges apart" if x["separated"] else "; ranges overlap (not significant)"
                    )
                changes.append(text)
            rows_c.append([c["target"], *cells, *changes])
            data_c.append(
                {
                    "target": c["target"],
                    **{x["name"]: x["value_si"] for x in c["variants"]},
                    **{
                        f"{x['name']}_{end}": (x["spread_si"] or [None, None])[i]
                        for x in c["variants"]
                        for i, end in enumerate(("min", "max"))
                    },
                }
            )
        blocks.append(
            Table(
                "comparison",
                f"Design comparison: each target's value (and its range over an ensemble's runs), "
                f"and its change against {names[0]}",
                ["target", *names, *[f"{n} vs {names[0]}" for n in names[1:]]],
                rows_c,
                pd.DataFrame(data_c),
            )
        )
        single = [c["target"] for c in comparison if c.get("single_run")]
        if single:
            blocks.append(
                Paragraph(
                    "Caveat: "
                    + "; ".join(single)
                    + (" rests" if len(single) == 1 else " rest")
                    + " on a single simulated run per variant, without an ensemble. Rattle "
                    "depends on where each free gear starts in its lash and on the engine's "
                    "starting phase, so one run gives no spread: its change cannot be told "
                    "from run-to-run scatter. Give the maneuver start_speeds (an ensemble) to "
                    "compare ranges."
                )
            )
    flag_rows, flag_data = [], []
    for v in result.variants:
        for r in v.flagged.itertuples():
            flag_rows.append(
                [v.variant.name, f"{r.order:g}", f"{r.rpm:.0f}", f"{r.frequency_hz:.1f}", r.why]
            )
            flag_data.append(
                {
                    "variant": v.variant.name,
                    "order": r.order,
                    "rpm": r.rpm,
                    "frequency_hz": r.frequency_hz,
                    "why": r.why,
                }
            )
    if flag_rows:
        blocks.append(
            Table(
                "flagged",
                "Flagged resonances (linear screen) and why",
                ["variant", "order", "speed [rpm]", "mode [Hz]", "why"],
                flag_rows,
                pd.DataFrame(flag_data),
            )
        )
        blocks.append(_remedies(result))
    else:
        blocks.append(
            Paragraph(
                "No Campbell crossing of an excited order within the speed "
                "range exceeds the amplification threshold."
            )
        )
    blocks.extend(_stop_contact(result))
    for v in result.variants:
        for val in v.validations:
            word = "passes" if val.passed else "fails"
            blocks.append(
                Paragraph(
                    f"Validation of {v.variant.name} against {_short(val.test)} "
                    f"{word} ({sum(m.passed for m in val.metrics)} of "
                    f"{len(val.metrics)} metrics within tolerance)."
                )
            )
    return Section("verdict", "Verdict", blocks)


def _missed_rows(result):
    """Each missed target: (variant, target result, value, maximum with unit, margin text)."""
    for v in result.variants:
        for t in v.targets:
            if t.passed:
                continue
            unit, scale = _target_unit(t.target)
            over = f" ({t.margin:+.1%})" if t.margin is not None else ""
            value, limit = f"{_fmt(t.value * scale)} {unit}", f"{_fmt(t.limit * scale)} {unit}"
            yield v.variant.name, t, value, limit, over


def _missed(result) -> list:
    """Name each missed target: its value, its maximum and the margin over it."""
    lines = [
        f"{name}: {t.target.name} is {value} against a maximum of {limit}{over}, at {t.where}"
        for name, t, value, limit, over in _missed_rows(result)
    ]
    return [Paragraph("Targets missed: " + "; ".join(lines) + ".")] if lines else []


def missed_targets(result) -> list[str]:
    """Each missed target as ``variant: target value over maximum (margin)``, for the verdict."""
    return [
        f"{name}: {t.target.name} {value} over {limit}{over}"
        for name, t, value, limit, over in _missed_rows(result)
    ]


def _stop_contact(result) -> list:
    """Tabulate the stop contact found in the sweeps and runs (a finding), or say there is none."""
    rows, data = [], []
    for v in result.variants:
        for f in v.stop_findings():
            if f["analysis"] == "harmonic balance":
                spans = [
                    f"{side} {min(run):.0f}-{max(run):.0f} rpm"
                    if abs(run[1] - run[0]) >= 0.5
                    else f"{side} {run[0]:.0f} rpm"
                    for side in ("drive", "coast")
                    for run in f[f"{side}_rpm"]
                ]
                extent = f"{f['max_fraction']:.0%} of the period at {f['max_fraction_rpm']:.0f} rpm"
            else:
                spans = [f"{f['drive_impacts']} drive, {f['coast_impacts']} coast impacts"]
                extent = f"{f['time_at_stop_s']:.3g} s at the stops"
            rows.append(
                [
                    v.variant.name,
                    f"{f['analysis']}, {f['where']}",
                    f["element"],
                    "; ".join(spans),
                    extent,
                    f"{f['max_torque_nm']:.0f}",
                ]
            )
            data.append({"variant": v.variant.name, **{k: f[k] for k in f if k != "times_s"}})
    if not rows:
        names = sorted(
            {
                n
                for v in result.variants
                for t in (v.hb_stops, v.stop_impacts)
                for e in t.values()
                for n in e
            }
        )
        if not names:
            return []
        analyses = [
            label
            for label, present in (
                ("harmonic-balance sweep", any(v.hb_stops for v in result.variants)),
                ("simulated run", any(v.stop_impacts for v in result.variants)),
            )
            if present
        ]
        return [
            Paragraph(
                f"Stop contact: {', '.join(names)} "
                + ("stays off its" if len(names) == 1 else "stay off their")
                + f" stops in every {' and every '.join(analyses)}."
            )
        ]
    return [
        Table(
            "stop-contact",
            "Stop contact (a finding): elements beyond their stop angles, where the stop "
            "stiffness carries the torque; jumps and impacts follow",
            ["variant", "where", "element", "at the stops", "extent", "peak torque [N·m]"],
            rows,
            pd.DataFrame(data),
            ["fail"] * len(rows),
        )
    ]


def _remedies(result) -> Table:
    """Tabulate for each flagged resonance the speeds to avoid and the parameter moving it.

    The speeds to avoid are the mode's half-power band met by the order, the crossing speed
    × (1 ± ζ) (the excitation frequency is proportional to the speed). The element holding the
    largest share e of the mode's strain energy moves it most: a relative stiffness change
    Δk/k of that element shifts the frequency by about (e/2)·Δk/k (first-order sensitivity
    of ω² to k, mass-normalized modes).
    """
    rows, data = [], []
    for v in result.variants:
        for r in v.flagged.itertuples():
            energy = r.energy if isinstance(r.energy, dict) else {}
            element, share = max(energy.items(), key=lambda kv: kv[1], default=("–", 0.0))
            zeta = float(r.damping_ratio)
            low, high = r.rpm * (1.0 - zeta), r.rpm * (1.0 + zeta)
            rows.append(
                [
                    v.variant.name,
                    f"{r.order:g}",
                    f"{r.frequency_hz:.1f}",
                    f"{low:.0f}-{high:.0f}",
                    f"{element} ({share:.0%})",
                    f"{share / 2:.2f}",
                ]
            )
            data.append(
                {
                    "variant": v.variant.name,
                    "order": r.order,
                    "frequency_hz": r.frequency_hz,
                    "avoid_low_rpm": low,
                    "avoid_high_rpm": high,
                    "element": element,
                    "energy_share": share,
                    "frequency_per_stiffness": share / 2,
                }
            )
    return Table(
        "remedies",
        "What to do about each flagged resonance: the engine speeds to avoid (the mode's "
        "half-power band, crossing speed × (1 ± ζ)) and the element whose stiffness moves the "
        "mode most (its strain-energy share e; Δf/f ≈ (e/2)·Δk/k)",
        ["variant", "order", "mode [Hz]", "avoid [rpm]", "stiffness to change", "Δf/f per Δk/k"],
        rows,
        pd.DataFrame(data),
    )


def _short(path: str) -> str:
    return str(path).rsplit("/", 1)[-1]


def _target_unit(target) -> tuple[str, float]:
    if target.metric == "rattle_index":
        return "mW", 1e3
    if target.metric == "impacts_per_second":
        return "1/s", 1.0
    quantity = (target.output or "").rpartition(".")[2]
    return {"speed": ("rpm", 1 / RPM), "torque": ("N·m", 1.0), "angle": ("deg", 1 / DEG)}.get(
        quantity, ("", 1.0)
    )


def model_summary(result) -> Section:
    """Topology of each variant and the parameters that differ, with units."""
    blocks = []
    first = result.variants[0]
    blocks.append(
        _figure(
            "topology",
            f"Driven path of {first.model.name}: engine to the driven wheels in the default gear",
            plots.topology(first.summary),
        )
    )
    rows, data = [], []
    for c in first.summary["components"]:
        keys = list(_flat(c["parameters"]))
        for v in result.variants[1:]:
            for other in v.summary["components"]:
                if other["name"] == c["name"]:
                    keys += [k for k in _flat(other["parameters"]) if k not in keys]
        for key in keys:
            values = [_component_value(v.summary, c["name"], key) for v in result.variants]
            rows.append([c["name"], key, *[_fmt(x) for x in values]])
            data.append(
                {
                    "component": c["name"],
                    "parameter": key,
                    **{v.variant.name: x for v, x in zip(result.variants, values, strict=True)},
                }
            )
    names = [v.variant.name for v in result.variants]
    differ = [r for r in rows if len(set(r[2:])) > 1]
    blocks.append(
        Paragraph(
            "Variants: "
            + "; ".join(
                f"{v.variant.name} = {v.model.name}"
                + (f" ({v.variant.description})" if v.variant.description else "")
                for v in result.variants
            )
        )
    )
    if len(result.variants) > 1:
        blocks.append(
            Table(
                "parameters-differing",
                "Parameters that differ between variants (SI)",
                ["component", "parameter", *names],
                differ,
            )
        )
    blocks.append(
        Table(
            "parameters",
            "All component parameters (SI units in brackets)",
            ["component", "parameter", *names],
            rows,
            pd.DataFrame(data),
        )
    )
    return Section("model", "Appendix: model and parameters", blocks)


def _flat(params: dict, prefix: str = "") -> dict:
    """Flatten ``component_parameters`` into ``name [unit]`` → value."""
    out = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and set(value) == {"value", "unit"}:
            unit = value["unit"]
            label = f"{name} [{unit}]" if unit and unit != "-" else name
            out[label] = (
                value["value"] if not isinstance(value["value"], list) else str(value["value"])
            )
        elif isinstance(value, dict):
            out.update(_flat(value, name + "."))
        elif isinstance(value, list):
            for k, item in enumerate(value):
                if isinstance(item, dict):
                    out.update(_flat(item, f"{name}[{k + 1}]."))
                else:
                    out[f"{name}[{k + 1}]"] = item
        else:
            out[name] = value
    return out


def _component_value(summary: dict, component: str, key: str):
    for c in summary["components"]:
        if c["name"] == component:
            return _flat(c["parameters"]).get(key)
    return None


def operating_points(result) -> Section:
    """Quasi-static state of every nonlinear element at every operating point."""
    rows, data = [], []
    for v in result.variants:
        for name, state in v.operating.items():
            for e in state.elements:
                if e.kind not in ("isolator", "contact", "mesh", "drag"):
                    continue
                rows.append(
                    [
                        v.variant.name,
                        name,
                        e.name,
                        e.state,
                        f"{e.torque:.4g}",
                        f"{e.deflection / DEG:.4g}",
                        f"{e.stiffness:.4g}",
                    ]
                )
                data.append(
                    {
                        "variant": v.variant.name,
                        "op": name,
                        "element": e.name,
                        "state": e.state,
                        "torque_nm": e.torque,
                        "deflection_rad": e.deflection,
                        "stiffness_nm_rad": e.stiffness,
                    }
                )
    head = [
        Paragraph(
            "At each operating point the quasi-static state decides every nonlinear "
            "element's tangent: isolator stages engaged, mesh flank closed or in lash."
        )
    ]
    points = [
        Paragraph(
            ", ".join(
                f"{n}: gear {s.point.gear}, {s.point.engine_speed / RPM:.0f} rpm,"
                f" {s.engine_torque:.1f} N·m"
                for n, s in result.variants[0].operating.items()
            )
        )
    ]
    table = Table(
        "operating-points",
        "Element states per operating point",
        [
            "variant",
            "op",
            "element",
            "state",
            "torque [N·m]",
            "deflection [deg]",
            "stiffness [N·m/rad]",
        ],
        rows,
        pd.DataFrame(data),
    )
    return Section(
        "operating-points", "Appendix: element states per operating point", [*head, *points, table]
    )


def modes(result) -> Section:
    """Natural frequencies, damping and energy per operating point; mode shapes."""
    blocks, rows, data = [], [], []
    for v in result.variants:
        for op, modal in v.modes.items():
            for m in modal.modes:
                if m.rigid_body or m.frequency > 300:
                    continue
                top = (
                    max(m.strain_energy.items(), key=lambda kv: kv[1])
                    if m.strain_energy
                    else ("", 0)
                )
                rows.append(
                    [
                        v.variant.name,
                        op,
                        f"{m.frequency:.2f}",
                        f"{m.damping_ratio:.4f}",
                        f"{top[0]} ({top[1]:.0%})",
                    ]
                )
                data.append(
                    {
                        "variant": v.variant.name,
                        "op": op,
                        "frequency_hz": m.frequency,
                        "damping_ratio": m.damping_ratio,
                        "dominant_element": top[0],
                        "energy_share": top[1],
                    }
                )
    blocks.append(
        Table(
            "modes",
            "Flexible modes below 300 Hz",
            ["variant", "op", "frequency [Hz]", "damping ratio", "strain energy"],
            rows,
            pd.DataFrame(data),
        )
    )
    for v in result.variants:
        for op, modal in v.modes.items():  # every operating point of the study
            blocks.append(
                _figure(
                    f"modes-{v.variant.name}-{op}",
                    f"Mode shapes and energy distribution, {v.variant.name}, {op}",
                    plots.modes(modal, f"{v.variant.name}, {op}"),
                )
            )
    return Section("modes", "Modes", blocks)


def campbell(result) -> Section:
    """Campbell diagram per variant with the crossing table."""
    blocks = []
    for v in result.variants:
        if v.campbell is None:
            continue
        blocks.append(
            _figure(
                f"campbell-{v.variant.name}",
                f"Campbell diagram, {v.variant.name} (circles: flagged crossings)",
                plots.campbell(v.campbell, v.flagged, result.study.speed_range),
                _campbell_spec,
            )
        )
        table = v.campbell.crossings
        lo, hi = (x / RPM for x in result.study.speed_range)
        inside = table[(table.rpm >= lo) & (table.rpm <= hi)]
        rows = [
            [
                f"{r.gear} {r.condition}",
                f"{r.order:g}",
                f"{r.rpm:.0f}",
                f"{r.frequency_hz:.1f}",
                r.label,
                _fmt(r.q_factor, 3),
                _fmt(r.amplification, 3),
            ]
            for r in inside.itertuples()
        ]
        blocks.append(
            Table(
                f"crossings-{v.variant.name}",
                f"Crossings in range, {v.variant.name}",
                ["branch", "order", "speed [rpm]", "mode [Hz]", "mode label", "Q", "amplification"],
                rows,
                inside.drop(columns=["energy"], errors="ignore"),
            )
        )
    return Section("campbell", "Campbell diagram", blocks)


def frequency_response(result) -> Section:
    """Bode magnitude and transmissibility per operating point, variants overlaid."""
    blocks = []
    ops = list(dict.fromkeys(op for v in result.variants for op in v.frf))
    for op in ops:
        items = [(v.variant.name, v.frf[op]) for v in result.variants if op in v.frf]
        blocks.append(
            _figure(
                f"frf-{op}",
                f"Frequency response and transmissibility at {op}",
                plots.frf(items, op),
                _frf_spec,
            )
        )
    return Section("frequency-response", "Bode and transmissibility", blocks)


def linear_orders(result) -> Section:
    """Linear order response of the input shaft per operating point, variants overlaid."""
    blocks = []
    ops = list(dict.fromkeys(op for v in result.variants for op in v.orders))
    for op in ops:
        items = []
        for v in result.variants:
            resp = v.orders.get(op)
            if resp is None or "input_shaft" not in resp.outputs:
                continue
            # the firing order and twice it
            orders = [k for k in v.excited_orders[:2] if np.any(np.isclose(resp.orders, k))]
            if orders:
                items.append((v.variant.name, resp, orders))
        if items:
            blocks.append(
                _figure(
                    f"orders-{op}",
                    f"Linear order response of the input-shaft speed at {op} (0-peak)",
                    plots.linear_orders(items, "input_shaft", op),
                    _orders_spec,
                )
            )
    return Section("linear-orders", "Linear order response", blocks)


def harmonic_balance(result) -> Section:
    """Harmonic-balance response per order with stability and jumps, variants overlaid."""
    blocks = []
    ops = list(dict.fromkeys(op for v in result.variants for op in v.hb))
    rows = []
    for op in ops:
        items = [(v.variant.name, v.hb[op]) for v in result.variants if op in v.hb]
        for order in result.variants[0].excited_orders[:2]:  # the firing order, twice
            blocks.append(
                _figure(
                    f"hb-{op}" if order == 2 else f"hb-{op}-order-{order:g}",
                    f"Harmonic balance at {op}: input-shaft order {order:g} "
                    "(× unstable, dotted: jumps)",
                    plots.hb_response(items, "input_shaft", float(order), f"{op}, order {order:g}"),
                    _hb_spec,
                )
            )
        rows.extend(
            _sweep_row(v.variant.name, op, v.hb[op], v.hb_lifting.get(op, ()))
            for v in result.variants
            if op in v.hb
        )
    for v in result.variants:
        for w in v.hb_flagged:
            label = f"{w.label} (flagged)"
            rows.append(_sweep_row(v.variant.name, label, w.result, w.lifting))
    blocks.append(
        Table(
            "hb-summary",
            "Harmonic-balance sweeps. The free gears are held on their drag flank; where that "
            "flank would have to pull (contact margin below 0) they rattle, and the HB does not "
            "hold for them: the simulator's rattle metrics apply there",
            [
                "variant",
                "op",
                "points",
                "unstable points",
                "jumps [rpm]",
                "free gears losing contact",
            ],
            rows,
        )
    )
    blocks.extend(_free_gear_rattle(result))
    blocks.extend(_flagged_hb(result))
    return Section("harmonic-balance", "Harmonic balance per order", blocks)


def _free_gear_rattle(result) -> list:
    """Blocks for the free gears' rattle along the HB sweeps that ask for it."""
    ops = list(dict.fromkeys(op for v in result.variants for op in v.hb_rattle))
    if not ops:
        return []
    blocks = [
        Paragraph(
            "Free-gear rattle by harmonic balance: each free gear on the sweep's shaft motion, "
            "with the exact contact law, its periodic orbit solved by shooting where it has one "
            "(regime periodic, or on flank without impacts) or the mean over many periods where "
            "its rattle is irregular. The rattle index is the simulator's: impact kinetic "
            "energy per second. With two-way coupling the gears' synchronous mesh torques act "
            "back on the shafts, but not the irregular rest of that feedback; one-way coupling "
            "drives the gears by the shafts' motion with the gears held. Where the rattle is "
            "irregular the index is a mean and needs the simulator's rattle metrics beside it."
        )
    ]
    rows = []
    for op in ops:
        items = [(v.variant.name, v.hb_rattle[op]) for v in result.variants if op in v.hb_rattle]
        blocks.append(
            _figure(
                f"hb-rattle-{op}",
                f"Free-gear rattle index by harmonic balance at {op} (bars: irregular, range "
                "of 5-period means; dots: periodic orbits)",
                plots.free_gear_rattle(items, op),
            )
        )
        for name, fr in items:
            for mesh, row in fr.summary()["meshes"].items():
                regimes = "; ".join(
                    f"{regime} {sum(1 for o in fr.orbits[mesh] if o.regime == regime)}"
                    for regime in row["regimes_rpm"]
                )
                rows.append(
                    [
                        name,
                        op,
                        fr.coupling,
                        mesh,
                        _fmt(1e3 * row["rattle_index_min_w"], 3),
                        _fmt(1e3 * row["rattle_index_max_w"], 3),
                        f"{row['max_at_rpm']:.0f}",
                        regimes,
                    ]
                )
    blocks.append(
        Table(
            "hb-rattle",
            "Free-gear rattle by harmonic balance along the sweeps (points per regime)",
            [
                "variant",
                "op",
                "coupling",
                "mesh",
                "index min [mW]",
                "index max [mW]",
                "max at [rpm]",
                "points per regime",
            ],
            rows,
        )
    )
    return blocks


def _sweep_row(variant: str, label: str, hb, lifting: tuple[str, ...]) -> list[str]:
    """One row of the sweep summary: points, unstable points, jumps, free gears lifting off."""
    stable = [s for s in hb.stable if s is not None]
    return [
        variant,
        label,
        str(len(hb.speeds)),
        str(sum(1 for s in stable if not s)),
        ", ".join(f"{j / RPM:.0f}" for j in hb.jump_speeds) or "none",
        ", ".join(lifting) or "none",
    ]


def _flagged_hb(result) -> list:
    """Blocks for the flagged crossings by harmonic balance: HB windows against linear."""
    rows, data = [], []
    for v in result.variants:
        for a in v.flag_assessment:
            rows.append(
                [
                    v.variant.name,
                    a["op"],
                    f"{a['order']:g}",
                    f"{a['rpm']:.0f}",
                    _fmt(None if a["linear_peak_rad_s"] is None else a["linear_peak_rad_s"] / RPM),
                    _fmt(None if a["hb_peak_rad_s"] is None else a["hb_peak_rad_s"] / RPM),
                    _fmt(a["hb_peak_rpm"], 4) + (" (window edge)" if a["hb_peak_at_edge"] else ""),
                    _fmt(a["ratio"], 3),
                    str(a["unstable_points"]),
                    ", ".join(f"{j:.0f}" for j in a["jumps_rpm"]) or "none",
                ]
            )
            data.append({"variant": v.variant.name, **a})
    if not rows:
        return []
    blocks = [
        Paragraph(
            "Around each flagged crossing the harmonic balance is solved with every engine "
            "order exciting, the isolator's knees and hysteresis and the loaded contacts in, "
            "over a window of the flagged speed. HB/linear compares the peak of the flagged "
            "order at the input shaft with the linear order response's peak in the same "
            "window: above 1 the nonlinearity amplifies the resonance, below 1 it detunes or "
            "damps it (the linear model leaves the isolator's friction hysteresis out). A peak "
            "at the window's edge means no resonance peak is left inside the window."
        ),
        Table(
            "hb-flagged",
            "Flagged crossings by harmonic balance (input-shaft speed, 0-peak rpm)",
            [
                "variant",
                "op",
                "order",
                "flagged [rpm]",
                "linear peak",
                "HB peak",
                "HB peak at [rpm]",
                "HB/linear",
                "unstable points",
                "jumps [rpm]",
            ],
            rows,
            pd.DataFrame(data).drop(columns=["window_rpm", "jumps_rpm"]),
        ),
    ]
    keys = dict.fromkeys(
        (w.op, float(o)) for v in result.variants for w in v.hb_flagged for _, o, _ in w.points
    )
    for op, order in keys:
        items, colours = [], []
        for k, v in enumerate(result.variants):
            for w in v.hb_flagged:
                if w.op == op and any(o == order for _, o, _ in w.points):
                    label = f"{v.variant.name} ({w.low / RPM:.0f}-{w.high / RPM:.0f} rpm)"
                    items.append((label, w.result))
                    colours.append(k)
        blocks.append(
            _figure(
                f"hb-flagged-{op}-order-{order:g}",
                f"Harmonic balance around the flagged crossings of order {order:g} at {op} "
                "(input shaft; × unstable, dotted: jumps)",
                plots.hb_response(
                    items, "input_shaft", order, f"{op}, order {order:g}", colours=colours
                ),
                _hb_spec,
            )
        )
    return blocks


def verification(result) -> Section:
    """Time-domain verification of the flagged resonances (HB against the simulator)."""
    rows, data, status = [], [], []
    for v in result.variants:
        reasons = {(op, round(sp, 6), k): why for op, sp, k, why in v.hb_checks}
        for ver in v.verifications:
            why = reasons.get((ver.op, round(ver.speed, 6), ver.order), "flagged crossing")
            for k, dof in enumerate(ver.dofs):
                diff = float(ver.difference[k])
                ok = bool(ver.confirmed()[k])
                rows.append(
                    [
                        v.variant.name,
                        why,
                        ver.op,
                        f"{ver.speed / RPM:.0f}",
                        f"{ver.order:g}",
                        dof,
                        f"{ver.hb_amplitude[k] / RPM:.4g}",
                        f"{ver.td_amplitude[k] / RPM:.4g}",
                        f"{diff:+.2%}",
                        _fmt(ver.stable),
                        "confirmed" if ok else "NOT confirmed",
                    ]
                )
                status.append("pass" if ok else "fail")
                data.append(
                    {
                        "variant": v.variant.name,
                        "why": why,
                        "op": ver.op,
                        "rpm": ver.speed / RPM,
                        "order": ver.order,
                        "dof": dof,
                        "hb_rad_s": ver.hb_amplitude[k],
                        "td_rad_s": ver.td_amplitude[k],
                        "difference": diff,
                        "stable": ver.stable,
                    }
                )
    blocks = [
        Paragraph(
            "At each flagged crossing the harmonic balance (the one order, viscous "
            "structural damping, Hill stability) and the compiled simulator run under the "
            "same prescribed torque: its mean plus the order at that speed and load. The "
            "simulated order amplitude is fitted after the transient. Confirmed: within "
            f"{VERIFICATION_TOLERANCE:.0%} and not unstable."
        ),
        Table(
            "verification",
            "HB against the time domain at the flagged points, jumps and unstable branches "
            "(0-peak rpm)",
            [
                "variant",
                "why",
                "op",
                "speed [rpm]",
                "order",
                "DOF",
                "HB",
                "time domain",
                "difference",
                "stable (Hill)",
                "verdict",
            ],
            rows,
            pd.DataFrame(data),
            status,
        ),
    ]
    blocks.extend(_orbit_checks(result))
    return Section("verification", "Time-domain verification of flagged resonances", blocks)


def _orbit_checks(result) -> list:
    """Blocks for the unstable branches started on their orbit in the simulator."""
    rows, data, status = [], [], []
    for v in result.variants:
        for check in v.orbit_checks:
            op, low, high, d = check.op, check.low, check.high, check.departure
            span = f"{low / RPM:.0f}-{high / RPM:.0f}"
            if d is None:
                rows.append([v.variant.name, op, span, "–", "–", "–", "–", "–", "not checked"])
                status.append("fail")
                data.append({"variant": v.variant.name, "op": op, "low_rpm": low / RPM})
                continue
            ok = d.stable is False and d.departed
            rows.append(
                [
                    v.variant.name,
                    op,
                    span,
                    f"{d.speed / RPM:.0f}",
                    f"{abs(d.multiplier):.4g} ({check.kind})",
                    f"{d.growth_hill:.3g}",
                    _fmt(d.growth_td, 3),
                    _fmt(d.departed),
                    "confirmed unstable" if ok else "NOT confirmed",
                ]
            )
            status.append("pass" if ok else "fail")
            data.append(
                {
                    "variant": v.variant.name,
                    "op": op,
                    "low_rpm": low / RPM,
                    "high_rpm": high / RPM,
                    "rpm": d.speed / RPM,
                    "multiplier_abs": abs(d.multiplier),
                    "growth_hill_per_s": d.growth_hill,
                    "growth_td_per_s": d.growth_td,
                    "departed": d.departed,
                    "settled_rad": d.settled,
                }
            )
    if not rows:
        return []
    return [
        Paragraph(
            "Each run of points that Hill's method marks unstable is checked by starting the "
            "simulator on the unstable orbit (a single-order harmonic balance of the firing "
            "order over the run) under the same torque. A run from rest "
            "is no such test: it may settle on another attractor. Confirmed unstable: the "
            "distance from the orbit grows tenfold; its rate is compared with Hill's "
            "ln|μ|/T."
        ),
        Table(
            "orbit-checks",
            "Unstable branches started on their orbit",
            [
                "variant",
                "op",
                "unstable [rpm]",
                "started at [rpm]",
                "|μ| (kind)",
                "growth by Hill [1/s]",
                "growth in time [1/s]",
                "left the orbit",
                "verdict",
            ],
            rows,
            pd.DataFrame(data),
            status,
        ),
    ]


def engine(result) -> Section:
    """Engine torque over the cycle and its harmonics (the paper's Fig. 2)."""
    v = result.variants[0]
    s = result.study
    title = f"{v.model.name}: {s.engine_speed / RPM:.0f} rpm, request {s.engine_load:g}"
    blocks = [
        _figure(
            "engine",
            f"Crank torque and its harmonics, {title}",
            plots.engine_torque(v.engine, title),
        ),
        Paragraph(
            f"Brake torque {v.engine.brake_torque:.1f} N·m, IMEP "
            f"{v.engine.mean_imep / 1e5:.2f} bar."
        ),
    ]
    return Section("engine", "Engine torque and harmonics", blocks)


_MANEUVER_SECTIONS = {
    "idle-neutral": ("idle", "Idle (Figs. 8, 12)"),
    "coast-idle-3": ("coasting", "Coasting into idle control (Fig. 10)"),
    "coast-isc-3": ("coasting", "Coasting with idle speed control (Fig. 10)"),
    "runup-3": ("drive", "Drive sweep (Figs. 9, 14)"),
    "drive-sweep-3": ("drive", "Drive sweep (Figs. 9, 14)"),
}


def maneuvers(result) -> list[Section]:
    """One section per simulated maneuver: speeds vs time and rattle per element."""
    out = []
    names = list(dict.fromkeys(m.name for m in result.study.maneuver))
    for name in names:
        sid, title = _MANEUVER_SECTIONS.get(name, (f"maneuver-{name}", f"Maneuver {name}"))
        items = [
            (v.variant.name, v.simulations[name]) for v in result.variants if name in v.simulations
        ]
        blocks = [
            _figure(
                f"time-{name}",
                f"Engine and input-shaft speed, {name}",
                plots.time_signals(items, name),
                _time_spec,
            )
        ]
        rows = []
        runs = 1
        for v in result.variants:
            for element, summary in v.rattle.get(name, {}).items():
                runs = summary.get("runs", 1)
                worst = max(summary["rattle_index_by_phase"].values(), default=0.0)
                spread = (
                    f"{summary['rattle_index_min'] * 1e3:.3f}-"
                    f"{summary['rattle_index_max'] * 1e3:.3f}"
                )
                rows.append(
                    [
                        v.variant.name,
                        element,
                        f"{summary['impacts']:.0f}",
                        f"{summary['rattle_index'] * 1e3:.3f}",
                        spread,
                        f"{worst * 1e3:.3f}",
                    ]
                )
        what = f"mean of {runs} runs from different start speeds" if runs > 1 else "one run"
        blocks.append(
            Table(
                f"rattle-{name}",
                f"Rattle per element in {name} ({what})",
                [
                    "variant",
                    "element",
                    "impacts",
                    "rattle index [mW]",
                    "range over runs [mW]",
                    "worst phase [mW]",
                ],
                rows,
            )
        )
        if any(name in v.simulations for v in result.variants) and sid == "drive":
            curves, key = [], None
            for v in result.variants:
                sim = v.simulations.get(name)
                if sim is None:
                    continue
                firing = v.excited_orders[0]
                found = next((k for k in sim.orders if k[1] == firing and k[0] != "crank"), None)
                if found:
                    key, tr = found, sim.orders[found]
                    curves.append(
                        (f"{v.variant.name}: {key[0]}", tr.speed, tr.amplitude / RPM, ".")
                    )
            if curves:
                blocks.append(
                    _figure(
                        f"orders-{name}",
                        f"Order {key[1]:g} of the {key[0]} speed over the "
                        f"run, {name} (on-the-fly crank-angle Fourier, 0-peak)",
                        plots.order_lines(curves, f"order-{key[1]:g} speed [rpm, 0-peak]", name),
                    )
                )
        out.append(Section(f"{sid}-{name}", title, blocks))
    return out


def isolator_curves(result) -> Section:
    """Torsion curves of each variant's isolator with the run trajectories (Figs. 11, 15)."""
    variants, trajectories = [], []
    for v in result.variants:
        iso = next((c for c in v.model.components if getattr(c, "type", "") == "isolator"), None)
        if iso is None:
            continue
        variants.append((v.variant.name, iso))
        path = v.isolator_trajectory
        if path is not None:  # every fifth output step drawn
            trajectories.append((v.variant.name, path.angle[::5], path.torque[::5]))
    blocks = [
        _figure(
            "isolator",
            "Isolator torsion curves (loading and unloading branches); "
            "dots: the first maneuver's trajectory on the elastic curve",
            plots.torsion_curves(variants, trajectories, "isolator"),
        )
    ]
    return Section("isolator", "Isolator torsion curves (Figs. 11, 15)", blocks)


def rattle(result) -> Section:
    """Rattle index per element, maneuver and variant (Fig. 16)."""
    rows = []
    for v in result.variants:
        for man, elements in v.rattle.items():
            for element, s in elements.items():
                rows.append(
                    {
                        "variant": v.variant.name,
                        "maneuver": man,
                        "element": element,
                        "impacts": s["impacts"],
                        "rattle_index_w": s["rattle_index"],
                    }
                )
    table = pd.DataFrame(rows)
    blocks = [
        _figure(
            "rattle",
            "Rattle index per element and maneuver, variants side by side",
            plots.rattle_bars(table, "rattle index (mean impact kinetic-energy rate)"),
        )
    ]
    return Section("rattle", "Rattle metrics per gear and design (Fig. 16)", blocks)


def validation(result) -> Section:
    """Build the validation metrics and overlays per validation entry."""
    blocks = []
    for v in result.variants:
        for k, val in enumerate(v.validations):
            rows = [
                [
                    m.item,
                    m.metric,
                    f"{m.value:.4g} {m.unit}",
                    f"{m.tolerance:.4g}",
                    "pass" if m.passed else "FAIL",
                ]
                for m in val.metrics
            ]
            blocks.append(
                Table(
                    f"validation-{v.variant.name}-{k}",
                    f"{v.variant.name} vs {_short(val.test)} ({val.kind})",
                    ["item", "metric", "value", "tolerance", "result"],
                    rows,
                    val.to_dataframe(),
                    ["pass" if m.passed else "fail" for m in val.metrics],
                )
            )
            blocks += [Paragraph("Note: " + n) for n in val.notes]
            fig = validation_plot(val)
            rows_data = [
                pd.DataFrame(
                    {"curve": o.name, "x_test": pd.Series(o.x_test), "y_test": pd.Series(o.y_test)}
                )
                for o in val.overlays
            ]
            svg, raster = images_of(fig)
            blocks.append(
                Figure(
                    f"validation-{v.variant.name}-{k}-overlays",
                    f"Test (black) and model (red), {v.variant.name}",
                    svg,
                    pd.concat(rows_data, ignore_index=True),
                    raster=raster,
                )
            )
    return Section("validation", "Validation against test data", blocks)


def reproducibility(result, command: str) -> Section:
    """Versions, model and study hashes, the command line, wall time per analysis."""
    rows = [["torsionkit", __version__], ["python", platform.python_version()]]
    for pkg in (
        "numpy",
        "scipy",
        "control",
        "pandas",
        "matplotlib",
        "numba",
        "pydantic",
        "pint",
        "cvxpy",
        "jinja2",
        "weasyprint",
    ):
        try:
            rows.append([pkg, metadata.version(pkg)])
        except metadata.PackageNotFoundError:
            rows.append([pkg, "not installed"])
    hashes = []
    for v in result.variants:
        text = json.dumps(model_to_dict(v.model), sort_keys=True, default=str)
        hashes.append(
            [v.variant.name, v.model.name, hashlib.sha256(text.encode()).hexdigest()[:16]]
        )
    return Section(
        "reproducibility",
        "Appendix: reproducibility",
        [
            Paragraph(f"Command: {command}"),
            Paragraph(
                f"Study: {result.study.name}; study file hash {_study_hash(result)}. Wall times "
                "per analysis are in timings.json beside the report (they vary run to run)."
            ),
            Table("versions", "Toolkit and dependency versions", ["package", "version"], rows),
            Table(
                "model-hashes",
                "Model hashes (SHA-256 of the model's content, first 16 hex)",
                ["variant", "model", "hash"],
                hashes,
            ),
        ],
    )


def _study_hash(result) -> str:
    text = json.dumps(result.study.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def build_report(result, command: str = "") -> Report:
    """Assemble every section whose analysis exists; time each (printed by the CLI).

    The findings first (the verdict, the design comparison, the flagged resonances and what
    to do about them), then the figures by analysis level (engine excitation, linear, harmonic
    balance, time-domain verification, maneuvers, validation), then the appendix (model
    parameters, element states per operating point, reproducibility).
    """
    builders = [cover]
    first = result.variants[0]
    if first.engine is not None:
        builders.append(engine)
    if first.modes:
        builders.append(modes)
    if first.campbell is not None:
        builders.append(campbell)
    if first.frf:
        builders.append(frequency_response)
    if first.orders:
        builders.append(linear_orders)
    if first.hb:
        builders.append(harmonic_balance)
    if any(v.verifications for v in result.variants):
        builders.append(verification)
    sections = []
    for build in builders:
        t0 = time.perf_counter()
        section = build(result)
        sections.append(_with_time(section, time.perf_counter() - t0))
    if first.simulations:
        t0 = time.perf_counter()
        made = maneuvers(result)
        share = (time.perf_counter() - t0) / max(1, len(made))
        sections += [_with_time(s, share) for s in made]
        for build in (isolator_curves, rattle):
            t0 = time.perf_counter()
            sections.append(_with_time(build(result), time.perf_counter() - t0))
    if any(v.validations for v in result.variants):
        t0 = time.perf_counter()
        sections.append(_with_time(validation(result), time.perf_counter() - t0))
    # the appendix: every parameter, every element state, the versions
    appendix = [model_summary, operating_points] if first.operating else [model_summary]
    for build in appendix:
        t0 = time.perf_counter()
        sections.append(_with_time(build(result), time.perf_counter() - t0))
    sections.append(reproducibility(result, command or " ".join(sys.argv)))
    passed = result.passed
    met = sum(t.passed for v in result.variants for t in v.targets)
    total = sum(len(v.targets) for v in result.variants)
    missed = missed_targets(result)
    stops = sum(len(v.stop_findings()) for v in result.variants)
    verdict = (
        f"{'All' if passed else 'Not all'} targets met: {met} of {total}"
        + (f" (missed: {'; '.join(missed)})" if missed else "")
        + f"; {sum(len(v.flagged) for v in result.variants)} flagged resonances"
        + (f"; stop contact in {stops} analyses" if stops else "")
    )
    subtitle = " vs ".join(f"{v.variant.name} ({v.model.name})" for v in result.variants)
    sections = [_safe_ids(s) for s in sections]
    return Report(result.study.name, subtitle, verdict, passed, sections)


def _with_time(section: Section, seconds: float) -> Section:
    return Section(section.id, section.title, section.blocks, seconds)
