"""Simulated runs as test data: MDF4 written by the toolkit, read back by ``read_test_data``."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import torsionkit as tk
from torsionkit.datasets.simulated import run_as_test_data, write_run
from torsionkit.errors import ConfigurationError


@pytest.fixture(scope="module")
def run():
    model = tk.read_model("compact-fwd")
    man = dataclasses.replace(tk.maneuver("shift-2-3"), duration=0.05)  # with its clutch
    return tk.simulate(model, man), man


@pytest.mark.parametrize("suffix", [".mf4", ".csv"])
def test_a_run_reads_back_exactly_with_units_and_metadata(tmp_path, run, suffix):
    result, man = run
    path = write_run(result, tmp_path / f"run{suffix}", maneuver=man.name)
    data = tk.read_test_data(path)
    assert data.kind == "time-history"
    assert data.metadata["maneuver"] == "shift-2-3"
    assert data.metadata["model"] == "compact-fwd"
    assert data.units["engine_speed"] == "rad/s"
    assert data.units["clutch_torque"] == "N*m"
    # MDF4 stores float64 samples: the channels come back to the bit; the CSV writer's
    # decimal text to 1e-12 relative (17 significant digits round-trip exactly, but the reader
    # converts units through a factor)
    rtol = 0.0 if suffix == ".mf4" else 1e-12
    np.testing.assert_allclose(data["time"], result.time, rtol=rtol)
    np.testing.assert_allclose(data["engine_speed"], result.crank_speed, rtol=rtol)
    np.testing.assert_allclose(
        data["input_shaft_speed"], result.dof_speed("input_shaft"), rtol=rtol
    )
    k = result.lowered.friction_names.index("clutch")
    np.testing.assert_allclose(data["clutch_torque"], result.friction_torque[:, k], rtol=rtol)


def test_engine_speed_is_the_crank_relative_to_the_block(run):
    result, _ = run
    data = run_as_test_data(result)
    np.testing.assert_array_equal(
        data.table["engine_speed"], result.speeds @ result.lowered.engine_row
    )
    assert list(data.table.columns).count("engine_speed") == 1


def test_an_unknown_signal_is_refused(run):
    result, _ = run
    with pytest.raises(ConfigurationError, match="no_such_dof"):
        run_as_test_data(result, signals=["no_such_dof"])


def test_simulate_writes_the_run_as_mdf4_on_request(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "simulate",
            "compact-fwd",
            "--maneuver",
            "coast-idle-3",
            "--duration",
            "0.02",
            "--signals",
            "engine,input_shaft",
            "--mdf",
            "--no-progress",
            "-o",
            str(tmp_path / "run"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    data = tk.read_test_data(tmp_path / "run" / "signals.mf4")
    speeds = [c for c in data.channels if c.endswith("_speed")]
    assert speeds == ["engine_speed", "input_shaft_speed"]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert data.metadata["steps"] == str(summary["steps"])
