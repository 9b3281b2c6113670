"""Campbell diagrams: natural frequencies vs engine speed per gear and condition, with crossings.

For each gear and operating condition (drive or coast torque, or neutral), the drivetrain is
linearized at every speed of the grid (its quasi-static state changes with the road load), the
undamped modes are computed in one batched eigen-solve, and modes keep their identity across
speeds by the modal assurance criterion (mass-weighted MAC, optimal assignment). A crossing of
mode r with engine order k is where f_r(n) = k·n/60; it is reported with the speed, where the
mode's strain energy sits, and the linear amplification there: the largest speed transmissibility
|H_dof/H_engine| from the engine to another DOF under engine torque (above 1, that DOF fluctuates
more than the engine: the paper's transmission-resonance overshoot), and the modal Q = 1/(2ζ).
Damping ratios in the Campbell diagram are modal estimates φᵀCφ/(2ω) of mass-normalized
undamped modes; ``modes`` gives exact complex eigenvalues at one point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from torsionkit.errors import ConfigurationError
from torsionkit.linear.frequency import frequency_response
from torsionkit.linear.linearization import LinearBuilder, flexible_mode_ratios
from torsionkit.linear.sweep import linear_sweep
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.display import Summary, shows_summary
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.operating_points import OperatingPoint, StaticSolver
from torsionkit.toolkit.units import si_values

RPM = np.pi / 30.0

#: Default operating conditions: mean engine torque [N·m] (the reference vehicle's drive-3 and
# coast-3).
DEFAULT_CONDITIONS = {"drive": 60.0, "coast": -25.0}


@dataclass(frozen=True, eq=False)
class CampbellBranch:
    """Tracked modes of one gear and condition over engine speed.

    Parameters
    ----------
    gear : int, "neutral" or None
        Selected gear.
    condition : str
        ``drive``, ``coast`` or ``neutral`` (or a user-named condition).
    engine_torque : float or None
        Mean engine torque of the condition (None: balances the drag). [N·m]
    speeds : ndarray
        Engine speeds. [rad/s]
    frequencies : ndarray
        Undamped natural frequency per speed and tracked mode, shape (speeds, modes). [Hz]
    damping_ratios : ndarray
        Modal damping estimate per speed and mode. [-]
    energy : ndarray
        Strain-energy fraction per speed, element and mode, shape (speeds, elements, modes). [-]
    elements : tuple of str
        Element names of the energy axis.
    labels : tuple of str
        Per mode: its dominant element (largest mean strain energy) or ``rigid body``.
    rigid : ndarray
        Per mode: True for rigid-body modes.
    """

    gear: int | str | None
    condition: str
    engine_torque: float | None
    speeds: NDArray
    frequencies: NDArray
    damping_ratios: NDArray
    energy: NDArray
    elements: tuple[str, ...]
    labels: tuple[str, ...]
    rigid: NDArray


@shows_summary
@dataclass(frozen=True, eq=False)
class CampbellResult:
    """A Campbell diagram of a model: branches per gear and condition, orders, crossings.

    Parameters
    ----------
    model : str
        Model name.
    mounts : str
        Housing mounting.
    orders : ndarray
        Engine orders drawn and searched for crossings. [-]
    branches : tuple of CampbellBranch
        One per gear and condition.
    crossings : pandas.DataFrame
        One row per crossing: gear, condition, mode, label, order, rpm, frequency_hz,
        damping_ratio, q_factor, energy (top elements with fractions), amplification (speed
        transmissibility from the engine) and amplification_dof.
    """

    model: str
    mounts: str
    orders: NDArray
    branches: tuple[CampbellBranch, ...]
    crossings: pd.DataFrame

    def overview(self) -> Summary:
        """Return the branches (gear, condition), speed range, orders and crossings."""
        rows = [("orders", ", ".join(f"{o:g}" for o in self.orders)), ("mounts", self.mounts)]
        for b in self.branches:
            flexible = [lab for lab, rigid in zip(b.labels, b.rigid, strict=True) if not rigid]
            rows.append(
                (
                    f"gear {b.gear}, {b.condition}",
                    f"{b.speeds[0] * 30 / np.pi:.0f}-{b.speeds[-1] * 30 / np.pi:.0f} rpm, "
                    f"{len(flexible)} modes",
                )
            )
        rows.append(("crossings", str(len(self.crossings))))
        return Summary(f"Campbell diagram of {self.model}", rows, self.crossings)

    def plot(self, ax=None, speed_range=None, flagged=None):
        """Draw the diagram (:func:`torsionkit.reports.linear_plots.campbell`); return the axis.

        Order lines of :attr:`orders`; the frequency axis up to the modes they meet in
        ``speed_range`` [rad/s] (default: the branches' speeds); ``flagged`` crossings
        (``rpm``, ``frequency_hz``) circled.
        """
        from torsionkit.reports import linear_plots

        return linear_plots.campbell(self, ax=ax, speed_range=speed_range, flagged=flagged)

    def to_xarray(self):
        """Return the branches as an ``xarray.Dataset`` over (branch, speed, mode).

        Variables ``frequency`` [Hz] and ``damping_ratio`` [-] (NaN where a branch has fewer
        modes), coordinates ``speed`` [rad/s] with ``rpm``, ``branch`` (``"gear 3 drive"``)
        with its ``gear`` and ``condition``, ``label`` per branch and mode.
        """
        # deferred: xarray loads only for this export
        import xarray as xr

        speeds = self.branches[0].speeds
        modes = max(b.frequencies.shape[1] for b in self.branches)
        shape = (len(self.branches), speeds.size, modes)
        frequency = np.full(shape, np.nan)
        damping = np.full(shape, np.nan)
        labels = np.full((len(self.branches), modes), "", dtype=object)
        for k, b in enumerate(self.branches):
            m = b.frequencies.shape[1]
            frequency[k, :, :m] = b.frequencies
            damping[k, :, :m] = b.damping_ratios
            labels[k, :m] = b.labels
        return xr.Dataset(
            {
                "frequency": (("branch", "speed", "mode"), frequency, {"units": "Hz"}),
                "damping_ratio": (("branch", "speed", "mode"), damping, {"units": "1"}),
            },
            coords={
                "branch": [f"gear {b.gear} {b.condition}" for b in self.branches],
                "gear": ("branch", [str(b.gear) for b in self.branches]),
                "condition": ("branch", [b.condition for b in self.branches]),
                "speed": ("speed", speeds, {"units": "rad/s"}),
                "rpm": ("speed", speeds * 30 / np.pi, {"units": "rpm"}),
                "mode": np.arange(1, modes + 1),
                "label": (("branch", "mode"), labels),
            },
            attrs={"model": self.model, "mounts": self.mounts, "orders": list(self.orders)},
        )

    def to_dataframe(self) -> pd.DataFrame:
        """Return the branches as a long table (the crossings are in :attr:`crossings`).

        One row per branch, speed and mode: gear, condition, rpm, mode_index (the branch's
        mode order), mode label, rigid_body, frequency_hz.
        """
        rows = []
        for b in self.branches:
            for r in range(b.frequencies.shape[1]):
                rows.append(
                    pd.DataFrame(
                        {
                            "gear": str(b.gear),
                            "condition": b.condition,
                            "rpm": b.speeds / RPM,
                            "mode_index": r,
                            "mode": b.labels[r],
                            "rigid_body": bool(b.rigid[r]),
                            "frequency_hz": b.frequencies[:, r],
                        }
                    )
                )
        return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()

    def to_dict(self) -> dict:
        """JSON-ready data: branches (rpm, frequencies per mode) and the crossing table."""
        return {
            "model": self.model,
            "mounts": self.mounts,
            "orders": self.orders.tolist(),
            "branches": [
                {
                    "gear": b.gear,
                    "condition": b.condition,
                    "engine_torque_nm": b.engine_torque,
                    "rpm": (b.speeds / RPM).tolist(),
                    "modes": [
                        {
                            "label": b.labels[r],
                            "rigid_body": bool(b.rigid[r]),
                            "frequency_hz": b.frequencies[:, r].tolist(),
                        }
                        for r in range(b.frequencies.shape[1])
                    ],
                }
                for b in self.branches
            ],
            "crossings": self.crossings.to_dict(orient="records"),
        }


def default_orders(model: VehicleModel, half_orders: bool = False) -> NDArray:
    """Return the firing order and its multiples up to 3× (with half orders on request)."""
    engine = model.engine
    if engine is None:
        raise ConfigurationError("the model has no engine: give the orders")
    firing = engine.cylinders / 2.0
    orders = [firing * k for k in (1, 2, 3)]
    if half_orders:
        orders = sorted(set(orders) | {0.5 * k for k in range(1, int(2 * orders[-1]) + 1)})
    return np.array(orders, float)


def campbell(
    model: VehicleModel,
    speeds: NDArray,
    *,
    gears: list | None = None,
    conditions: dict[str, float] | None = None,
    orders: NDArray | None = None,
    mounts: str | None = None,
    rigid_tolerance: float = 1e-3,
) -> CampbellResult:
    """Campbell diagram of ``model`` over ``speeds`` [rad/s].

    Parameters
    ----------
    model : VehicleModel
        The model.
    speeds : ndarray
        Engine speeds. [rad/s]
    gears : list, optional
        Gears to analyse; default every gear of the gearbox, plus neutral.
    conditions : dict, optional
        Condition name → mean engine torque [N·m] for the gears; default drive +60, coast −25.
        Neutral is always analysed with the torque that balances the drag.
    orders : ndarray, optional
        Engine orders (default: :func:`default_orders`).
    mounts : {"fixed", "flexible"}, optional
        Housing mounting (default: the model's).
    rigid_tolerance : float
        Modes below this frequency are rigid-body modes. [Hz]
    """
    speeds = si_values(speeds, "angular speed", "speeds")
    conditions = DEFAULT_CONDITIONS if conditions is None else conditions
    orders = default_orders(model) if orders is None else np.asarray(orders, float)
    box = model.gearbox
    if gears is None:
        gears = [*(g.number for g in box.gears), "neutral"] if box else [None]
    cases = []
    for gear in gears:
        if gear == "neutral" or gear is None:
            cases.append((gear, "neutral" if gear == "neutral" else "linear", None))
        else:
            cases.extend((gear, name, torque) for name, torque in conditions.items())
    branches, rows = [], []
    resolved_mounts = mounts or model.mounts
    for gear, condition, torque in cases:
        branch, states, builder = _branch(
            model, gear, condition, torque, speeds, mounts, rigid_tolerance
        )
        branches.append(branch)
        rows.extend(_crossings(branch, states, builder, orders))
    columns = [
        "gear",
        "condition",
        "mode",
        "label",
        "order",
        "rpm",
        "frequency_hz",
        "damping_ratio",
        "q_factor",
        "energy",
        "amplification",
        "amplification_dof",
    ]
    table = pd.DataFrame(rows, columns=columns)
    return CampbellResult(model.name, resolved_mounts, orders, tuple(branches), table)


def _branch(model, gear, condition, torque, speeds, mounts, rigid_tolerance):
    dt = assemble(model, gear, mounts)
    if dt.engine_dofs:
        sweep = linear_sweep(model, gear, torque, speeds, mounts)
        builder, stiffness, damping = sweep.builder, sweep.stiffness, sweep.damping
        k_e = sweep.statics.stiffness
        states = sweep
    else:  # no engine, no operating point: the same linear model at every speed
        builder = LinearBuilder(dt)
        lin = builder.build(None)
        stiffness = np.broadcast_to(lin.stiffness, (len(speeds), *lin.stiffness.shape))
        damping = np.broadcast_to(lin.damping, (len(speeds), *lin.damping.shape))
        k_e = np.broadcast_to(builder.tangents(None)[0], (len(speeds), len(dt.elements)))
        states = None
    chol = np.linalg.cholesky(builder.mass)
    inv = np.linalg.inv(chol)
    reduced = inv @ stiffness @ inv.T
    _, vectors = np.linalg.eigh(reduced)
    vectors = _track(vectors)
    w2 = np.einsum("sim,sij,sjm->sm", vectors, reduced, vectors)
    scale = max(float(np.abs(w2).max(initial=0.0)), 1.0)
    w2 = np.where(np.abs(w2) < 1e-12 * scale, 0.0, w2)
    omega = np.sqrt(np.clip(w2, 0.0, None))
    shapes = np.einsum("ij,sjm->sim", inv.T, vectors)  # mass-normalized, (S, n, modes)
    modal_c = np.einsum("sim,sij,sjm->sm", shapes, damping, shapes)
    zeta = np.where(omega > 0, modal_c / (2 * np.where(omega > 0, omega, 1.0)), 0.0)
    zeta = zeta + flexible_mode_ratios(model.damping, omega)
    g = np.array([dt.reduced_coupling(e) for e in dt.elements])
    strain = k_e[:, :, None] * np.einsum("ei,sim->sem", g, shapes) ** 2
    total = strain.sum(axis=1, keepdims=True)
    energy = np.divide(strain, total, out=np.zeros_like(strain), where=total > 0)
    freq = omega / (2 * np.pi)
    rigid = np.all(freq < rigid_tolerance, axis=0)
    names = tuple(e.name for e in dt.elements)
    labels = tuple(
        "rigid body" if rigid[r] else names[int(np.argmax(energy[:, :, r].mean(axis=0)))]
        for r in range(freq.shape[1])
    )
    branch = CampbellBranch(
        gear, condition, torque, speeds, freq, zeta, energy, names, labels, rigid
    )
    return branch, states, builder


def _track(vectors: NDArray) -> NDArray:
    """Reorder modes along speed so that each column keeps its identity (MAC assignment)."""
    out = vectors.copy()
    for s in range(1, out.shape[0]):
        mac = (out[s - 1].T @ out[s]) ** 2  # mass-normalized shapes: MAC in the rotated basis
        _, columns = linear_sum_assignment(-mac)
        out[s] = out[s][:, columns]
        signs = np.sign(np.einsum("im,im->m", out[s - 1], out[s]))
        out[s] *= np.where(signs == 0, 1.0, signs)
    return out


def _crossings(branch: CampbellBranch, states, builder: LinearBuilder, orders) -> list[dict]:
    rows = []
    rpm = branch.speeds / RPM
    for r in range(branch.frequencies.shape[1]):
        if branch.rigid[r]:
            continue
        f = branch.frequencies[:, r]
        for order in orders:
            d = f - order * rpm / 60.0
            for s in np.flatnonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0):
                t = d[s] / (d[s] - d[s + 1])
                rpm_c = rpm[s] + t * (rpm[s + 1] - rpm[s])
                near = s if t < 0.5 else s + 1
                energy = branch.energy[near, :, r]
                top = np.argsort(energy)[::-1][:3]
                state = None if states is None else _state_at(states, near)
                amp, dof = _amplification(builder, state, order * rpm_c / 60.0)
                rows.append(
                    {
                        "gear": branch.gear,
                        "condition": branch.condition,
                        "mode": r + 1,
                        "label": branch.labels[r],
                        "order": float(order),
                        "rpm": float(rpm_c),
                        "frequency_hz": float(order * rpm_c / 60.0),
                        "damping_ratio": float(branch.damping_ratios[near, r]),
                        "q_factor": _q(branch.damping_ratios[near, r]),
                        "energy": {
                            branch.elements[e]: float(energy[e]) for e in top if energy[e] > 0.01
                        },
                        "amplification": amp,
                        "amplification_dof": dof,
                    }
                )
    return rows


def _state_at(sweep, index: int):
    """Return the operating state at one speed of a sweep (for a crossing's response)."""
    statics = sweep.statics
    point = OperatingPoint(
        "crossing",
        statics.drivetrain.gear,
        float(statics.engine_speed[index]),
        float(statics.engine_torque[index]),
    )
    return StaticSolver(statics.drivetrain).solve(point)


def _q(zeta: float) -> float | None:
    return float(1.0 / (2.0 * zeta)) if zeta > 0 else None


def _amplification(builder: LinearBuilder, state, frequency: float):
    """Largest speed transmissibility |H_dof(ω)/H_engine(ω)| over the other DOFs, and its DOF."""
    dt = builder.drivetrain
    if not dt.engine_dofs:
        return None, None
    lin = builder.build(state)
    engine = dt.engine_dofs[0]
    engine_row = lin.physical[dt.dof_index(engine)]
    # DOFs that move rigidly with the engine (e.g. through the locked clutch) are not "other".
    others = [
        d
        for d in dt.dof_names
        if d not in dt.engine_dofs
        and not np.allclose(lin.physical[dt.dof_index(d)], engine_row, atol=1e-12)
    ]
    outputs = [f"{engine}.speed"] + [f"{d}.speed" for d in others]
    fr = frequency_response(lin, ["engine"], outputs, np.array([frequency]))
    response = np.abs(fr.response[:, 0, 0])
    ratio = response[1:] / max(response[0], 1e-300)
    i = int(np.argmax(ratio))
    return float(ratio[i]), others[i]
