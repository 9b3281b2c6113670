"""A simulated run as test data: the channels a test bench would log, without a sensor model.

:func:`run_as_test_data` turns a simulation result
(:class:`~torsionkit.nonlinear.timedomain.simulation.SimulationResult`) into a time history in
the test-data nomenclature (docs/test-data.md): ``time`` [s], ``engine_speed`` (the crank
relative to the block, as a block-mounted encoder sees it) [rad/s], ``<dof>_speed`` [rad/s]
per other degree of freedom and ``<element>_torque`` [N·m] per friction element of a run with
them (clutch, synchronizers). :func:`write_run` writes it in any test-data format, MDF4
(``.mf4``) for the measurement viewers test engineers use, with the model, maneuver and run as
metadata; every such file reads back with :func:`~torsionkit.datasets.readers.read_test_data`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from torsionkit.datasets.channels import normalize
from torsionkit.datasets.readers import write_test_data
from torsionkit.datasets.testdata import TestData
from torsionkit.errors import ConfigurationError


def run_as_test_data(
    result,
    *,
    signals: list[str] | None = None,
    maneuver: str | None = None,
) -> TestData:
    """Return the run's speeds (and friction torques) as a time history.

    Parameters
    ----------
    result : SimulationResult
        The run.
    signals : list of str, optional
        Degrees of freedom whose speed is a channel (default: every one).
    maneuver : str, optional
        The maneuver's name, for the metadata.

    Raises
    ------
    ConfigurationError
        An unknown degree of freedom, or a run without steps.
    """
    dt = result.lowered.drivetrain
    names = list(dt.dof_names) if signals is None else list(signals)
    for name in names:
        dt.dof_index(name)  # an unknown name is a clear error
    time = np.asarray(result.time, dtype=float)
    if time.size < 2:
        raise ConfigurationError("the run has fewer than two steps: nothing to export")
    keep = np.concatenate([[True], np.diff(time) > 0])  # one sample per instant
    table: dict[str, np.ndarray] = {"time": time[keep]}
    units: dict[str, str | None] = {"time": "s"}
    if np.any(result.lowered.engine_row):
        table["engine_speed"] = np.asarray(result.crank_speed, dtype=float)[keep]
        units["engine_speed"] = "rad/s"
    for name in names:
        channel = f"{normalize(name)}_speed"
        if channel in table:  # the crank's DOF: engine_speed is its speed relative to the block
            continue
        table[channel] = result.dof_speed(name)[keep]
        units[channel] = "rad/s"
    for k, name in enumerate(result.lowered.friction_names):
        channel = f"{normalize(name)}_torque"
        table[channel] = result.friction_torque[keep, k]
        units[channel] = "N*m"
    meta = {
        "kind": "time-history",
        "provenance": "simulated by torsionkit (model channels, no sensor model)",
        "model": dt.model.name,
        "gear": str(dt.gear),
        "mounts": dt.mounts,
        "status": result.status,
        "steps": str(result.steps),
    }
    if maneuver is not None:
        meta["maneuver"] = maneuver
    return TestData(
        "time-history", pd.DataFrame(table), units, meta, f"simulation of {dt.model.name}"
    )


def write_run(result, path: str | Path, **options) -> Path:
    """Write the run (:func:`run_as_test_data`) in the format its file name says, atomically.

    ``options`` go to :func:`run_as_test_data` (``signals``, ``maneuver``).
    """
    return write_test_data(run_as_test_data(result, **options), path)
