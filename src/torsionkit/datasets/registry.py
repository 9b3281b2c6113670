"""Registry of the bundled models and readers of their reference data (SI on load)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ModelError, Problem

_DATA = Path(str(files("torsionkit.datasets") / "data"))


@dataclass(frozen=True)
class BundledModel:
    """A bundled model and its provenance.

    Parameters
    ----------
    name : str
        Name to use wherever a model path is accepted.
    path : str
        Model file, relative to the package's data folder.
    description : str
        What it is.
    source : str
        Where its values come from.
    license : str
        Licence of its data.
    """

    name: str
    path: str
    description: str
    source: str
    license: str

    @property
    def file(self) -> Path:
        """Absolute path of the model file."""
        return _DATA / self.path


BUNDLED: dict[str, BundledModel] = {
    b.name: b
    for b in (
        BundledModel(
            "compact-fwd",
            "vehicles/compact-fwd.toml",
            "Reference compact FWD car, 1.6 L I4 SI, original three-stage isolator",
            "torsionkit reference vehicle (values typical of the class, not one real car)",
            "CC0-1.0",
        ),
        BundledModel(
            "compact-fwd-modified",
            "vehicles/compact-fwd-modified.toml",
            "compact-fwd with the modified isolator: coast-side stage 2 at -2.0 deg (paper §6)",
            "torsionkit reference vehicle",
            "CC0-1.0",
        ),
        BundledModel(
            "compact-fwd-dmf",
            "vehicles/compact-fwd-dmf.toml",
            "compact-fwd with a dual-mass flywheel in place of the flywheel and clutch isolator",
            "torsionkit bundled vehicle (values typical of the class, not one real car)",
            "CC0-1.0",
        ),
        BundledModel(
            "compact-fwd-dmf-cpa",
            "vehicles/compact-fwd-dmf-cpa.toml",
            "compact-fwd-dmf with a centrifugal pendulum absorber on the secondary (order 2.05)",
            "torsionkit bundled vehicle (values typical of the class, not one real car)",
            "CC0-1.0",
        ),
        BundledModel(
            "rwd-sedan-i6d",
            "vehicles/rwd-sedan-i6d.toml",
            "RWD sedan, 3.0 L I6 turbo diesel, 6-speed layshaft manual, limited-slip rear axle",
            "torsionkit bundled vehicle (values typical of the class, not one real car)",
            "CC0-1.0",
        ),
        BundledModel(
            "friswell-5",
            "cases/friswell_5/model.toml",
            "Free-free chain of 5 inertias, reference natural frequencies and forced responses",
            "Friswell et al., Dynamics of Rotating Machines (2010), Ex. 9.7.1; openTorsion 0.3.2",
            "textbook example; reference values from the openTorsion test suite (MIT)",
        ),
        BundledModel(
            "mwm-6cyl",
            "cases/mwm_6cyl_diesel/model.toml",
            "MWM six-cylinder diesel crankshaft with measured pressure and published torque curves",
            "Mendes, Meirelles & Zampieri, Proc. IMechE K 222 (2008); digitized by openTorsion",
            "MIT (openTorsion), see LICENSE.openTorsion",
        ),
    )
}


def bundled_model_path(name: str) -> Path:
    """Path of the bundled model ``name``; raise ModelError naming the known ones."""
    try:
        return BUNDLED[name].file
    except KeyError:
        known = ", ".join(BUNDLED)
        raise ModelError(
            name, [Problem("", f"no such file, and not a bundled model name (bundled: {known})")]
        ) from None


def bundled_model_files() -> dict[str, Path]:
    """Return name → model file of every bundled model (the ``torsionkit.models`` entry point)."""
    return {name: b.file for name, b in BUNDLED.items()}


def _read_pairs(path: Path, separator: str, header: bool) -> NDArray:
    data = np.loadtxt(path, delimiter=separator, skiprows=1 if header else 0, ndmin=2)
    return data


def read_mwm_pressure_curve() -> tuple[NDArray, NDArray]:
    """Read the MWM normalized cylinder pressure curve.

    Returns
    -------
    angle : ndarray
        Crank angle over the 720° cycle, firing TDC at 2π (360°). [rad]
    pressure : ndarray
        Normalized pressure; its peak is 15.2 (multiply by peak/15.2). [-]
    """
    data = _read_pairs(_DATA / "cases/mwm_6cyl_diesel/pressure_data.csv", ";", header=False)
    return np.deg2rad(data[:, 0]), data[:, 1]


def read_mwm_peak_pressure() -> tuple[NDArray, NDArray]:
    """Read the MWM peak cylinder pressure vs engine speed.

    Returns
    -------
    speed : ndarray
        Engine speed. [rad/s]
    peak : ndarray
        Peak cylinder pressure. [Pa]
    """
    data = _read_pairs(_DATA / "cases/mwm_6cyl_diesel/peak_data.csv", ";", header=False)
    return data[:, 0] * np.pi / 30.0, data[:, 1] * 1e6


def read_mwm_vibratory_torque(figure: int) -> tuple[NDArray, NDArray]:
    """Read a digitized published vibratory-torque curve of the MWM case.

    Parameters
    ----------
    figure : {31, 32}
        Paper figure: 31, shaft between cylinder 6 and the flywheel; 32, between the crank pulley
        and the gear train.

    Returns
    -------
    speed : ndarray
        Engine speed. [rad/s]
    torque : ndarray
        Vibratory torque (sum over orders of the harmonic magnitudes). [N·m]
    """
    if figure not in (31, 32):
        raise ValueError(f"figure must be 31 or 32 (got {figure!r})")
    path = _DATA / f"cases/mwm_6cyl_diesel/vibratory_torque_fig{figure}.csv"
    data = _read_pairs(path, ",", header=True)
    return data[:, 0] * np.pi / 30.0, data[:, 1]


def read_friswell_reference() -> dict:
    """Read the friswell-5 reference results (frequencies [Hz], forced responses, SI)."""
    return json.loads((_DATA / "cases/friswell_5/reference.json").read_text(encoding="utf-8"))
