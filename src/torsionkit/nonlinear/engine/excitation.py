"""Engine torque excitation as harmonics of the crank angle (orders 0.5, 1, 1.5, … over 720°).

Convention: one cylinder's torque over its 720° cycle (firing TDC at 0) is
T(θ) = T₀ + Σ_k Re(T_k·e^{i k θ}), with T_k complex and |T_k| the 0-peak amplitude. Cylinder j,
firing at φ_j, contributes T_k·e^{−i k φ_j} to order k.

Sources with one interface, :class:`TorqueHarmonics`:

- a measured cylinder pressure trace (e.g. the MWM data): gas torque (p − p_crankcase)·A·x′ plus
  the oscillating-mass inertia torque −m·x′·x″·ω² at constant speed;
- a table of harmonics (order, amplitude, phase) for one cylinder;
- the crank-angle resolved engine model (:mod:`torsionkit.nonlinear.engine.model`, through
  :func:`torsionkit.linear.orders.engine_harmonics`).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError, ModelError, Problem
from torsionkit.nonlinear.engine.crank import piston_lever, piston_lever_derivative
from torsionkit.toolkit.engine_spec import Engine

SAMPLES = 7200
"""Crank-angle samples over 720° for the Fourier transform (0.1° steps)."""


@dataclass(frozen=True)
class TorqueHarmonics:
    """Torque harmonics of one cylinder and the firing phases of all.

    Parameters
    ----------
    orders : ndarray
        Engine orders (multiples of 0.5). [-]
    coefficients : ndarray
        Complex 0-peak coefficient T_k of each order for one cylinder (firing TDC at 0). [N·m]
    mean : float
        Mean torque of one cylinder. [N·m]
    phases : ndarray
        Firing-TDC crank angle of each cylinder. [rad]
    gas : ndarray or None
        Complex coefficient G_k of each order of one cylinder's gas torque alone (the part the
        cylinders' ``scaling`` acts on). [N·m]
    scaling : ndarray or None
        Factor s_j on each cylinder's gas torque (cylinder-to-cylinder variation): cylinder j
        contributes (T_k + (s_j − 1)·G_k)·e^{−ikφ_j}; None: all equal. [-]
    """

    orders: NDArray
    coefficients: NDArray
    mean: float
    phases: NDArray
    gas: NDArray | None = None
    scaling: NDArray | None = None

    def per_cylinder(self) -> NDArray:
        """Complex coefficient of each order for each cylinder, shape (orders, cylinders). [N·m]"""
        own = np.broadcast_to(self.coefficients[:, None], (self.orders.size, self.phases.size))
        if self.gas is not None and self.scaling is not None:
            own = own + self.gas[:, None] * (np.asarray(self.scaling, float) - 1.0)[None, :]
        return own * np.exp(-1j * np.outer(self.orders, self.phases))

    def total(self) -> NDArray:
        """Complex coefficient of each order of the summed torque of a rigid crankshaft. [N·m]"""
        return self.per_cylinder().sum(axis=1)

    def amplitude(self, order: float) -> float:
        """0-peak amplitude of one cylinder's torque at ``order``. [N·m]"""
        return float(abs(self.coefficients[self._index(order)]))

    def _index(self, order: float) -> int:
        hits = np.flatnonzero(np.isclose(self.orders, order))
        if hits.size == 0:
            raise ConfigurationError(f"order {order} is not among {self.orders.tolist()}")
        return int(hits[0])


def harmonics_of_trace(
    torque: NDArray,
    phases: NDArray,
    max_order: float = 12.0,
    gas: NDArray | None = None,
    scaling=None,
) -> TorqueHarmonics:
    """Harmonics of one cylinder's torque sampled uniformly over 720° from firing TDC.

    Parameters
    ----------
    torque : ndarray
        One cylinder's torque at N uniform angles over [0, 4π). [N·m]
    phases : ndarray
        Firing-TDC crank angle of each cylinder. [rad]
    max_order : float
        Highest order kept. [-]
    gas : ndarray, optional
        The gas part of ``torque`` at the same angles, which ``scaling`` acts on. [N·m]
    scaling : sequence of float, optional
        Factor on each cylinder's gas torque (an engine's ``gas_scaling``). [-]
    """
    n = torque.size
    spectrum = np.fft.rfft(torque) / n
    m_max = round(2 * max_order)
    if m_max >= n // 2:
        raise ConfigurationError(f"{n} samples cannot resolve order {max_order}")
    m = np.arange(1, m_max + 1)
    varied = gas is not None and scaling is not None and np.any(np.asarray(scaling) != 1.0)
    return TorqueHarmonics(
        orders=m / 2.0,
        coefficients=2.0 * spectrum[m],
        mean=float(spectrum[0].real),
        phases=np.asarray(phases, float),
        gas=2.0 * (np.fft.rfft(gas) / n)[m] if varied else None,
        scaling=np.asarray(scaling, float) if varied else None,
    )


def cylinder_torque_parts(
    engine: Engine, theta: NDArray, pressure: NDArray, speed: float
) -> tuple[NDArray, NDArray]:
    """Gas and oscillating-inertia torque of one cylinder at its local crank angles.

    Parameters
    ----------
    engine : Engine
        Geometry (with pin offset) and oscillating mass.
    theta : ndarray
        The cylinder's crank angle from its firing TDC. [rad]
    pressure : ndarray
        Cylinder pressure (absolute) at those angles. [Pa]
    speed : float
        Constant crank speed. [rad/s]

    Returns
    -------
    gas, inertia : ndarray
        (p − p_crankcase)·A·x′ and −m·x′·x″·ω². [N·m]
    """
    r, lam, e = engine.crank_radius, engine.rod_ratio, engine.pin_offset
    lever = piston_lever(theta, r, lam, e)
    gas = (pressure - engine.crankcase_pressure) * 0.25 * np.pi * engine.bore**2 * lever
    inertia = (
        -engine.oscillating_mass * lever * piston_lever_derivative(theta, r, lam, e) * speed**2
    )
    return gas, inertia


def cylinder_torque(engine: Engine, theta: NDArray, pressure: NDArray, speed: float) -> NDArray:
    """Torque of one cylinder: gas plus oscillating inertia (cylinder_torque_parts). [N·m]"""
    gas, inertia = cylinder_torque_parts(engine, theta, pressure, speed)
    return gas + inertia


def crank_torque_parts(
    engine: Engine, theta: NDArray, pressures: NDArray, speed: float
) -> tuple[NDArray, NDArray]:
    """Gas and inertia torque of all cylinders on the crank at crank angles ``theta`` [rad].

    ``pressures`` [Pa] has one row per cylinder, sampled at ``theta`` (cylinder j at its local
    angle θ − φ_j). Returns the summed gas torque (each cylinder's by its ``gas_scaling``) and
    inertia torque. [N·m]
    """
    gas = np.zeros_like(np.asarray(theta, float))
    inertia = np.zeros_like(gas)
    cylinders = zip(engine.phases, pressures, engine.gas_scaling, strict=True)
    for phase, pressure, scale in cylinders:
        g, i = cylinder_torque_parts(engine, np.mod(theta - phase, 4 * np.pi), pressure, speed)
        gas += scale * g
        inertia += i
    return gas, inertia


@dataclass(frozen=True)
class PressureTraceData:
    """A pressure trace read from its files (SI).

    Parameters
    ----------
    angle : ndarray
        Crank angle from firing TDC, increasing over 720°. [rad]
    curve : ndarray
        Normalized pressure curve (divide by ``curve_peak``). [-]
    curve_peak : float
        Normalizing constant of the curve. [-]
    peak_speed : ndarray
        Speeds of the peak-pressure table. [rad/s]
    peak_pressure : ndarray
        Peak cylinder pressure at each speed. [Pa]
    """

    angle: NDArray
    curve: NDArray
    curve_peak: float
    peak_speed: NDArray
    peak_pressure: NDArray

    def pressure(self, theta: NDArray, speed: float) -> NDArray:
        """Cylinder pressure at crank angles ``theta`` [rad] and ``speed`` [rad/s]. [Pa]"""
        peak = np.interp(speed, self.peak_speed, self.peak_pressure)
        wrapped = np.mod(theta - self.angle[0], 4 * np.pi) + self.angle[0]
        curve = np.interp(wrapped, self.angle, self.curve, period=4 * np.pi)
        return curve / self.curve_peak * peak


def read_pressure_trace(engine: Engine, base_dir: Path) -> PressureTraceData:
    """Read an engine's pressure-trace files (curve in deg, peak table in rpm and MPa)."""
    spec = engine.excitation
    if spec is None:
        raise ConfigurationError(f"engine {engine.name!r} has no pressure trace")
    curve = _read_two_columns(base_dir / spec.curve_file, "crank angle [deg]", "pressure [-]")
    peaks = _read_two_columns(base_dir / spec.peak_file, "engine speed [rpm]", "peak [MPa]")
    angle = np.deg2rad(curve[:, 0]) - spec.firing_tdc
    span = np.deg2rad(curve[-1, 0] - curve[0, 0])
    if not np.isclose(span, 4 * np.pi, atol=np.deg2rad(2.0)):
        raise ModelError(
            str(base_dir / spec.curve_file),
            [
                Problem(
                    "crank angle",
                    "the pressure trace must span 720 deg",
                    f"{np.degrees(span):.4g} deg",
                )
            ],
        )
    return PressureTraceData(
        angle=angle,
        curve=curve[:, 1],
        curve_peak=spec.curve_peak,
        peak_speed=peaks[:, 0] * np.pi / 30.0,
        peak_pressure=peaks[:, 1] * 1e6,
    )


def _read_two_columns(path: Path, x_name: str, y_name: str) -> NDArray:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError(str(path), [Problem("", f"cannot read: {exc.strerror}")]) from None
    rows = []
    for number, row in enumerate(csv.reader(text.splitlines(), delimiter=";"), start=1):
        if not row or not "".join(row).strip():
            continue
        try:
            rows.append([float(row[0]), float(row[1])])
        except (ValueError, IndexError):
            raise ModelError(
                str(path),
                [Problem(f"row {number}", f"expected '{x_name}; {y_name}'", ";".join(row))],
            ) from None
    data = np.array(rows)
    if data.shape[0] < 2 or np.any(np.diff(data[:, 0]) <= 0):
        bad = int(np.argmax(np.diff(data[:, 0]) <= 0)) + 2 if data.shape[0] >= 2 else 1
        raise ModelError(str(path), [Problem(f"row {bad}", f"{x_name} must increase strictly")])
    return data


def trace_harmonics(
    engine: Engine, trace: PressureTraceData, speed: float, max_order: float = 12.0
) -> TorqueHarmonics:
    """Torque harmonics of a pressure-trace engine at ``speed`` [rad/s] (gas + inertia)."""
    theta = np.linspace(0.0, 4 * np.pi, SAMPLES, endpoint=False)
    gas, inertia = cylinder_torque_parts(engine, theta, trace.pressure(theta, speed), speed)
    phases = np.array(engine.phases)
    return harmonics_of_trace(gas + inertia, phases, max_order, gas, engine.gas_scaling)


def read_harmonics_table(path: Path, engine: Engine) -> TorqueHarmonics:
    """Read one cylinder's harmonics from CSV columns ``order, amplitude [N*m], phase [deg]``."""
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ModelError(str(path), [Problem("", f"cannot read as CSV: {exc}")]) from None
    table.columns = [c.strip() for c in table.columns]
    need = ["order", "amplitude [N*m]", "phase [deg]"]
    missing = [c for c in need if c not in table.columns]
    if missing:
        raise ModelError(
            str(path), [Problem("header", f"missing column(s) {missing}", list(table.columns))]
        )
    orders = table["order"].to_numpy(float)
    if np.any(np.abs(orders * 2 - np.round(orders * 2)) > 1e-9) or np.any(orders <= 0):
        raise ModelError(str(path), [Problem("order", "orders must be positive multiples of 0.5")])
    coefficients = table["amplitude [N*m]"].to_numpy(float) * np.exp(
        1j * np.deg2rad(table["phase [deg]"].to_numpy(float))
    )
    # A table does not split gas from inertia torque: the variation scales its torque whole.
    varied = engine.cylinder_scaling is not None
    return TorqueHarmonics(
        orders,
        coefficients,
        0.0,
        np.array(engine.phases),
        gas=coefficients if varied else None,
        scaling=np.array(engine.gas_scaling) if varied else None,
    )
