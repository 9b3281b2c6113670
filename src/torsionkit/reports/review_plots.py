"""Figures of the design-review report, one function each; every one returns (figure, data).

``data`` is a :class:`pandas.DataFrame` of every number drawn (SI columns with units in their
names), written beside the report. Variants share colours across figures.
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import FancyBboxPatch

from torsionkit.reports.driven_path import driven_path, label_offsets
from torsionkit.toolkit.laws import IsolatorTable

RPM = math.pi / 30
DEG = math.pi / 180


def _fig(rows: int = 1, cols: int = 1, width: float = 7.5, height: float = 3.4):
    fig, axes = plt.subplots(rows, cols, figsize=(width, height), squeeze=False)
    return fig, axes


def _thin(*arrays, count: int = 2500):
    """Every k-th sample so that at most ``count`` remain (keeps figures light)."""
    step = max(1, arrays[0].size // count)
    return tuple(a[::step] for a in arrays)


def _colour(k: int) -> str:
    return f"C{k % 10}"


def topology(summary: dict):
    """Diagram of the driven path (:func:`~torsionkit.reports.driven_path.driven_path`).

    DOFs as boxes by their distance from the engine, parallel branches (the two half shafts
    and driven wheels) stacked; compliant elements in red, rigid relations dashed.
    """
    path = driven_path(summary)
    width = max(7.5, 0.75 * len(path.columns))
    fig, axes = _fig(
        width=width, height=1.2 + 0.75 * max((len(c) for c in path.columns), default=1)
    )
    ax = axes[0, 0]
    where = {
        name: (k, -1.1 * row)
        for k, column in enumerate(path.columns)
        for row, name in enumerate(column)
    }
    for name, (x, y) in where.items():
        ax.add_patch(_box(x, y))
        label = name.replace("_", "\n").replace(".", ".\n")
        longest = max(len(part) for part in label.split("\n"))
        ax.text(x, y, label, ha="center", va="center", fontsize=6.5 if longest <= 8 else 5.2)
    rows = []
    heights = label_offsets(path)
    for link in path.links:
        (x0, y0), (x1, y1) = where[link.upstream], where[link.downstream]
        style = (
            {"color": "C3", "lw": 1.4}
            if link.compliant
            else {"color": "0.5", "lw": 0.8, "ls": "--"}
        )
        ax.plot([x0 + 0.33, x1 - 0.33], [y0, y1], **style)
        if link.compliant:
            ax.text(
                0.5 * (x0 + x1),
                0.5 * (y0 + y1) + heights[link.name],
                link.name,
                ha="center",
                fontsize=6,
                color="C3",
            )
        rows.append(
            {
                "link": link.name,
                "compliant": link.compliant,
                "upstream": link.upstream,
                "downstream": link.downstream,
            }
        )
    lowest = min((y for _, y in where.values()), default=0.0)
    ax.set_xlim(-0.6, max(len(path.columns), 1) - 0.4)
    ax.set_ylim(lowest - 0.55, 0.75)
    ax.axis("off")
    gear = summary.get("gear")
    ax.set_title(
        f"{summary.get('model', '')}: driven path"
        + (f", gear {gear}" if gear is not None else "")
        + " (red: compliant elements; dashed: rigid relations)",
        fontsize=8,
    )
    return fig, pd.DataFrame(rows, columns=["link", "compliant", "upstream", "downstream"])


def _box(x: float, y: float = 0.0):
    return FancyBboxPatch(
        (x - 0.33, y - 0.3),
        0.66,
        0.6,
        boxstyle="round,pad=0.02",
        fc="#eef3f8",
        ec="#34577a",
        lw=0.8,
    )


def campbell(result, flagged: pd.DataFrame, speed_range):
    """Campbell diagram (:meth:`CampbellResult.plot`) with the data of the modes drawn."""
    fig, axes = _fig(height=3.8)
    result.plot(ax=axes[0, 0], speed_range=speed_range, flagged=flagged)
    top = axes[0, 0].get_ylim()[1]
    rows = [
        pd.DataFrame(
            {
                "branch": f"{branch.gear} {branch.condition}",
                "mode": m,
                "rpm": branch.speeds / RPM,
                "frequency_hz": branch.frequencies[:, m],
            }
        )
        for branch in result.branches
        for m in range(branch.frequencies.shape[1])
        if not branch.rigid[m] and np.nanmin(branch.frequencies[:, m]) <= top
    ]
    return fig, pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def modes(modal, title: str, below: float = 300.0, count: int = 5):
    """Mode shapes and strain energy side by side (:meth:`ModalResult.plot`), with their data.

    ``below`` [Hz] and ``count``: the flexible modes drawn, as the plot method takes them.
    """
    fig, axes = _fig(1, 2, width=7.5, height=3.2)
    modal.plot("shapes", ax=axes[0, 0], below=below, count=count)
    modal.plot("energy", ax=axes[0, 1], below=below, count=count)
    flexible = [m for m in modal.modes if not m.rigid_body and m.frequency < below][:count]
    names = [t.get_text() for t in axes[0, 0].get_xticklabels()]
    drawn = [line for line in axes[0, 0].get_lines() if not line.get_label().startswith("_")]
    rows = [  # the shapes as drawn, one line per mode
        {"mode_hz": m.frequency, "dof": n, "shape": float(x)}
        for m, line in zip(flexible, drawn, strict=True)
        for n, x in zip(names, line.get_ydata(), strict=True)
    ]
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig, pd.DataFrame(rows, columns=["mode_hz", "dof", "shape"])


def frf(variants: list, op: str):
    """Input-shaft speed per engine torque and the engine → input-shaft transmissibility."""
    fig, axes = _fig(1, 2, width=7.5, height=3.2)
    rows = []
    for k, (name, (response, trans)) in enumerate(variants):
        f = response.frequencies
        h = response.magnitude("input_shaft.speed", "engine")
        response.plot(
            ax=axes[0, 0], phase=False, outputs=["input_shaft.speed"], label=name, color=_colour(k)
        )
        axes[0, 1].loglog(f, np.abs(trans), color=_colour(k), lw=1, label=name)
        rows.append(
            pd.DataFrame(
                {
                    "variant": name,
                    "frequency_hz": f,
                    "input_shaft_speed_per_torque": h,
                    "transmissibility": np.abs(trans),
                }
            )
        )
    axes[0, 0].set_ylabel("|input-shaft speed / engine torque| [rad/s/(N·m)]", fontsize=7)
    axes[0, 1].set_ylabel("|transmissibility engine → input shaft| [-]", fontsize=7)
    for ax in axes[0]:
        ax.set_xlabel("frequency [Hz]")
        ax.grid(False, which="minor")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"frequency response at {op}", fontsize=9)
    fig.tight_layout()
    return fig, pd.concat(rows, ignore_index=True)


def linear_orders(items: list, output: str, title: str):
    """Linear order response of ``output`` per (variant, OrderResponse, orders), overlaid."""
    fig, axes = _fig()
    ax = axes[0, 0]
    rows = []
    for name, response, orders in items:
        response.plot(output, orders=orders, ax=ax, label=name)
        for order in orders:
            rows.append(
                pd.DataFrame(
                    {
                        "curve": f"{name} order {order:g}",
                        "rpm": response.speeds / RPM,
                        "amplitude_si": response.amplitude(output, order),
                    }
                )
            )
    ax.set_title(title, fontsize=9)
    return fig, pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def order_lines(curves: list, ylabel: str, title: str, log: bool = False):
    """Amplitude vs engine speed of several (label, rpm, amplitude, style) curves."""
    fig, axes = _fig()
    ax = axes[0, 0]
    rows = []
    for k, (label, speed, amp, style) in enumerate(curves):
        (ax.semilogy if log else ax.plot)(
            speed / RPM, amp, style or "-", color=_colour(k), lw=1.1, ms=2.5, label=label
        )
        rows.append(pd.DataFrame({"curve": label, "rpm": speed / RPM, "amplitude_si": amp}))
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return fig, pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def hb_response(results: list, dof: str, order: float, title: str, colours=None):
    """Harmonic-balance order amplitude vs speed, unstable points marked, jumps as lines.

    ``colours`` gives a colour index per result (default: one each).
    """
    fig, axes = _fig()
    ax = axes[0, 0]
    rows = []
    for i, (name, hb) in enumerate(results):
        k = colours[i] if colours is not None else i
        rpm = hb.speeds / RPM
        amp = hb.dof_speed(dof, order) / RPM
        stable = np.array([s is not False for s in hb.stable])
        ax.plot(rpm, amp, color=_colour(k), lw=1.1, label=f"{name}")
        if (~stable).any():
            ax.plot(
                rpm[~stable], amp[~stable], "x", color=_colour(k), ms=4, label=f"{name}: unstable"
            )
        for jump in hb.jump_speeds:
            ax.axvline(jump / RPM, color=_colour(k), ls=":", lw=0.8)
        rows.append(
            pd.DataFrame({"variant": name, "rpm": rpm, "amplitude_rpm": amp, "stable": stable})
        )
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel(f"{dof} order {order:g} [rpm, 0-peak]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return fig, pd.concat(rows, ignore_index=True)


def free_gear_rattle(results: list, title: str):
    """Free-gear rattle index vs speed per variant and free gear (the HB sweep's shooting)."""
    fig, axes = _fig()
    ax = axes[0, 0]
    rows = []
    styles = ("-", "--", ":", "-.")
    for i, (name, fr) in enumerate(results):
        rpm = fr.speeds / RPM
        for k, mesh in enumerate(fr.meshes):
            orbits = fr.orbits[mesh]
            index = 1e3 * fr.rattle_index(mesh)
            ax.plot(rpm, index, styles[k % 4], color=_colour(i), lw=1.0, label=f"{name} {mesh}")
            lo = np.array([1e3 * o.rattle_range[0] for o in orbits])
            hi = np.array([1e3 * o.rattle_range[1] for o in orbits])
            regime = np.array([o.regime for o in orbits])
            irr = regime == "irregular"
            if irr.any():
                ax.vlines(rpm[irr], lo[irr], hi[irr], color=_colour(i), lw=0.4, alpha=0.6)
            per = regime == "periodic"
            if per.any():
                ax.plot(rpm[per], index[per], "o", ms=2.5, color=_colour(i))
            rows.append(
                pd.DataFrame(
                    {
                        "variant": name,
                        "mesh": mesh,
                        "rpm": rpm,
                        "rattle_index_mw": index,
                        "range_low_mw": lo,
                        "range_high_mw": hi,
                        "regime": regime,
                    }
                )
            )
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("free-gear rattle index [mW]")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    return fig, pd.concat(rows, ignore_index=True)


def engine_torque(state, title: str):
    """Crank torque over the cycle and its harmonics (the paper's Fig. 2)."""
    fig, axes = _fig(1, 2, width=7.5, height=3.0)
    frame = state.to_dataframe()
    angle_col = next(c for c in frame.columns if "angle" in c)
    torque_cols = [c for c in frame.columns if "torque" in c]
    for k, col in enumerate(torque_cols[:3]):
        axes[0, 0].plot(frame[angle_col], frame[col], lw=0.9, color=_colour(k), label=col)
    axes[0, 0].set_xlabel(angle_col)
    axes[0, 0].set_ylabel("torque [N·m]")
    axes[0, 0].legend(fontsize=6)
    axes[0, 0].grid(True, alpha=0.3)
    orders = np.arange(1, len(state.total_harmonics) + 1) / 2.0
    amps = np.abs(state.total_harmonics)
    keep = orders <= 12
    axes[0, 1].bar(orders[keep], amps[keep], width=0.35, color="C0")
    axes[0, 1].set_xlabel("engine order [-]")
    axes[0, 1].set_ylabel("crank torque harmonic [N·m, 0-peak]")
    axes[0, 1].grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    harmonics = pd.DataFrame({"order": orders, "amplitude_nm": amps})
    return fig, harmonics


def time_signals(results: list, title: str):
    """Engine and input-shaft speed vs time of one maneuver for each variant."""
    fig, axes = _fig(height=3.2)
    ax = axes[0, 0]
    rows = []
    for k, (name, sim) in enumerate(results):
        t, crank = _thin(sim.time, sim.crank_speed / RPM)
        ax.plot(t, crank, color=_colour(k), lw=0.8, label=f"{name}: crank")
        row = {"variant": name, "time_s": t, "crank_speed_rpm": crank}
        if "input_shaft" in sim.lowered.drivetrain.dof_names:
            (shaft,) = _thin(sim.dof_speed("input_shaft") / RPM)
            ax.plot(
                t, shaft, color=_colour(k), lw=0.6, alpha=0.6, ls="--", label=f"{name}: input shaft"
            )
            row["input_shaft_speed_rpm"] = shaft
        rows.append(pd.DataFrame(row))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [rpm]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return fig, pd.concat(rows, ignore_index=True)


def torsion_curves(variants: list, trajectories: list, title: str):
    """Isolator torsion curves of the variants (elastic ± friction) with run trajectories."""
    fig, axes = _fig(height=3.4)
    ax = axes[0, 0]
    rows = []
    for k, (name, isolator) in enumerate(variants):
        table = IsolatorTable.from_component(isolator)
        angle = np.linspace(isolator.stop_coast * 1.05, isolator.stop_drive * 1.02, 800)
        elastic = table.elastic_torque(angle)
        fric = table.friction_torque(angle)
        ax.plot(angle / DEG, elastic + fric, color=_colour(k), lw=1.0, label=f"{name}")
        ax.plot(angle / DEG, elastic - fric, color=_colour(k), lw=1.0)
        rows.append(
            pd.DataFrame(
                {
                    "variant": name,
                    "angle_deg": angle / DEG,
                    "loading_nm": elastic + fric,
                    "unloading_nm": elastic - fric,
                }
            )
        )
    for k, (_name, angle, torque) in enumerate(trajectories):
        a, t = _thin(angle / DEG, torque, count=1500)
        ax.plot(a, t, lw=0.5, color=_colour(k), alpha=0.5)
    ax.set_xlim(-9, 14)
    ax.set_ylim(-80, 180)
    ax.set_xlabel("isolator angle [deg]")
    ax.set_ylabel("isolator torque [N·m]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return fig, pd.concat(rows, ignore_index=True)


def rattle_bars(table: pd.DataFrame, title: str):
    """Rattle index per element, maneuver and variant (the paper's Fig. 16)."""
    fig, axes = _fig(height=3.4)
    ax = axes[0, 0]
    groups = list(dict.fromkeys(zip(table["maneuver"], table["element"], strict=True)))
    variants = list(dict.fromkeys(table["variant"]))
    width = 0.8 / max(1, len(variants))
    for k, v in enumerate(variants):
        values = [
            float(
                table[(table.variant == v) & (table.maneuver == m) & (table.element == e)][
                    "rattle_index_w"
                ].sum()
            )
            for m, e in groups
        ]
        ax.bar(
            np.arange(len(groups)) + k * width,
            np.array(values) * 1e3,
            width,
            color=_colour(k),
            label=v,
        )
    ax.set_xticks(np.arange(len(groups)) + 0.4 - width / 2)
    ax.set_xticklabels([f"{m}\n{e}" for m, e in groups], rotation=90, fontsize=5.5)
    ax.set_ylabel("rattle index [mW]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig, table
