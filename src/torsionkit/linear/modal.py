"""Modes of a linear model: frequencies, damping, shapes in physical DOFs, modal energy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.linalg import eig, eigh

from torsionkit.errors import ConfigurationError
from torsionkit.linear.linearization import LinearModel, where
from torsionkit.toolkit.display import Summary, shows_summary


@shows_summary
@dataclass(frozen=True)
class Mode:
    """One mode.

    Parameters
    ----------
    frequency : float
        Undamped natural frequency. [Hz]
    damped_frequency : float
        Damped natural frequency. [Hz]
    damping_ratio : float
        Damping ratio (from the damped eigenvalue). [-]
    rigid_body : bool
        True for a zero-frequency (rigid-body) mode.
    shape : dict
        Shape per physical DOF, normalized to a largest magnitude of 1. [rad/rad]
    kinetic_energy : dict
        Fraction of the modal kinetic energy per physical inertia (sums to 1). [-]
    strain_energy : dict
        Fraction of the modal strain energy per element (sums to 1; empty for rigid-body). [-]
    """

    frequency: float
    damped_frequency: float
    damping_ratio: float
    rigid_body: bool
    shape: dict
    kinetic_energy: dict
    strain_energy: dict

    def overview(self) -> Summary:
        """Return the mode's frequency, damping and where its strain energy is."""
        energy = sorted(self.strain_energy.items(), key=lambda kv: -kv[1])[:3]
        rows = [
            ("frequency", f"{self.frequency:.4g} Hz (damped {self.damped_frequency:.4g} Hz)"),
            ("damping ratio", f"{self.damping_ratio:.3g}"),
            ("strain energy", ", ".join(f"{k} {v:.0%}" for k, v in energy) or "-"),
        ]
        return Summary("Rigid-body mode" if self.rigid_body else "Mode", rows)


@shows_summary
@dataclass(frozen=True, eq=False)
class ModalResult:
    """Modes of a linear model at its operating point.

    Parameters
    ----------
    model : LinearModel
        The linear model.
    modes : tuple of Mode
        Modes by increasing undamped frequency; rigid-body modes first.
    decoupled : tuple of str
        Physical DOFs that move only in rigid-body modes of their own (e.g. free gears in lash,
        drag-coupled only).
    """

    model: LinearModel
    modes: tuple[Mode, ...]
    decoupled: tuple[str, ...]

    def overview(self) -> Summary:
        """Return the operating point and the flexible modes."""
        flexible = [m for m in self.modes if not m.rigid_body]
        rows = [
            ("operating point", where(self.model)),
            ("modes", f"{len(flexible)} flexible, {len(self.modes) - len(flexible)} rigid-body"),
        ]
        for i, m in enumerate(flexible):
            top = max(m.strain_energy, key=m.strain_energy.get) if m.strain_energy else "-"
            rows.append(
                (f"mode {i + 1}", f"{m.frequency:.4g} Hz, ζ = {m.damping_ratio:.3g}, in {top}")
            )
        return Summary(f"Modes of {self.model.drivetrain.model.name}", rows)

    def plot(self, kind: str = "shapes", ax=None, **options):
        """Draw the mode shapes (``kind="shapes"``) or their strain energy (``"energy"``).

        Drawn by :mod:`torsionkit.reports.linear_plots` (options ``below`` [Hz], ``count``);
        returns the axis.
        """
        # deferred: the figures load matplotlib; the analysis needs none of it
        from torsionkit.reports import linear_plots

        drawers = {"shapes": linear_plots.mode_shapes, "energy": linear_plots.modal_energy}
        if kind not in drawers:
            raise ConfigurationError(f"unknown plot {kind!r}; choose from {', '.join(drawers)}")
        return drawers[kind](self, ax=ax, **options)

    @property
    def frequencies(self) -> NDArray:
        """Undamped natural frequencies of all modes. [Hz]"""
        return np.array([m.frequency for m in self.modes])

    def to_dataframe(self) -> pd.DataFrame:
        """One row per mode: frequency [Hz], damped frequency [Hz], damping ratio, rigid body."""
        return pd.DataFrame(
            {
                "frequency_hz": [m.frequency for m in self.modes],
                "damped_frequency_hz": [m.damped_frequency for m in self.modes],
                "damping_ratio": [m.damping_ratio for m in self.modes],
                "rigid_body": [m.rigid_body for m in self.modes],
            }
        )

    def to_dict(self) -> dict:
        """JSON-ready data: operating point and modes with shape and energy by name."""
        state = self.model.state
        dt = self.model.drivetrain
        return {
            "model": dt.model.name,
            "operating_point": None if state is None else state.point.name,
            "gear": dt.gear,
            "mounts": dt.mounts,
            "decoupled": list(self.decoupled),
            "modes": [
                {
                    "frequency_hz": m.frequency,
                    "damped_frequency_hz": m.damped_frequency,
                    "damping_ratio": m.damping_ratio,
                    "rigid_body": m.rigid_body,
                    "shape": m.shape,
                    "energy": m.strain_energy,
                    "kinetic_energy": m.kinetic_energy,
                }
                for m in self.modes
            ],
        }


def modal_analysis(lin: LinearModel, rigid_tolerance: float = 1e-3) -> ModalResult:
    """Compute the modes of ``lin``.

    Parameters
    ----------
    lin : LinearModel
        The linear model.
    rigid_tolerance : float
        Modes below this undamped frequency are rigid-body modes. [Hz]
    """
    m, k = lin.mass, lin.stiffness
    w2, phi = eigh(k, m)
    scale = max(float(np.abs(w2).max(initial=0.0)), 1.0)
    w2 = np.where(np.abs(w2) < 1e-12 * scale, 0.0, w2)
    freq = np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
    damped = _damped_eigenvalues(lin, phi)
    dt = lin.drivetrain
    physical = lin.physical @ phi
    j = _physical_inertias(lin)
    modes = []
    for r in range(len(freq)):
        shape_phys = physical[:, r]
        peak = shape_phys[np.argmax(np.abs(shape_phys))]
        shape_phys = shape_phys / peak if peak != 0 else shape_phys
        kinetic = j * shape_phys**2
        kinetic = kinetic / kinetic.sum() if kinetic.sum() > 0 else kinetic
        strain = {}
        for e in dt.elements:
            ke, _, _ = lin.element_tangent(e.name)
            strain[e.name] = ke * float(e.coupling @ shape_phys) ** 2
        total = sum(strain.values())
        rigid = freq[r] < rigid_tolerance
        strain = {} if rigid or total <= 0 else {n: v / total for n, v in strain.items() if v > 0}
        lam = damped[r]
        wn = abs(lam)
        zeta = float(-lam.real / wn) if wn > 0 and not rigid else 0.0
        modes.append(
            Mode(
                frequency=float(freq[r]),
                damped_frequency=0.0 if rigid else float(abs(lam.imag) / (2 * np.pi)),
                damping_ratio=zeta,
                rigid_body=bool(rigid),
                shape={n: float(v) for n, v in zip(dt.dof_names, shape_phys, strict=True)},
                kinetic_energy={n: float(v) for n, v in zip(dt.dof_names, kinetic, strict=True)},
                strain_energy=strain,
            )
        )
    decoupled = _decoupled(lin, modes)
    return ModalResult(lin, tuple(modes), decoupled)


def _physical_inertias(lin: LinearModel) -> NDArray:
    # Physical inertias including the engine's oscillating share, from the reduced mass matrix
    # diagonal of each coordinate's own DOF where it is a coordinate.
    dt = lin.drivetrain
    j = dt.inertias.copy()
    m_red = dt.mass_matrix
    for k_idx, name in enumerate(lin.coordinates):
        i = dt.dof_index(name)
        extra = (
            lin.mass[k_idx, k_idx] - (lin.condensation.T @ m_red @ lin.condensation)[k_idx, k_idx]
        )
        j[i] += extra
    return j


def _damped_eigenvalues(lin: LinearModel, phi: NDArray) -> NDArray:
    """One damped eigenvalue per undamped mode, paired by the modal assurance criterion."""
    n = lin.mass.shape[0]
    a = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(lin.mass, lin.stiffness), -np.linalg.solve(lin.mass, lin.damping)],
        ]
    )
    lam, vec = eig(a)
    shapes = vec[:n]
    out = np.zeros(n, complex)
    used: set[int] = set()
    order = np.argsort(np.abs(lam))
    for r in range(n):
        best, best_mac = None, -1.0
        for idx in order:
            if idx in used or lam[idx].imag < -1e-9:
                continue
            v = shapes[:, idx]
            mac = abs(np.vdot(phi[:, r], v)) ** 2 / (
                np.vdot(phi[:, r], phi[:, r]).real * np.vdot(v, v).real + 1e-300
            )
            if mac > best_mac + 1e-9:
                best, best_mac = idx, mac
        if best is None:
            continue
        used.add(best)
        out[r] = lam[best]
    return out


def _decoupled(lin: LinearModel, modes) -> tuple[str, ...]:
    names = []
    engine = set(lin.drivetrain.engine_dofs)
    for m in modes:
        if not m.rigid_body:
            continue
        support = [n for n, v in m.shape.items() if abs(v) > 1e-9]
        if support and not engine.intersection(support) and len(support) <= 2:
            names.extend(support)
    return tuple(dict.fromkeys(names))


def mac(a: NDArray, b: NDArray) -> float:
    """Modal assurance criterion of two shapes. [-]"""
    return float(abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real))
