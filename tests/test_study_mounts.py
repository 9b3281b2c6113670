"""A study's mounting reaches its maneuvers' simulations, as it reaches its linear analyses."""

from __future__ import annotations

import pytest

from torsionkit.studies.runner import _simulate_job


@pytest.mark.parametrize("mounts", ["fixed", "flexible"])
def test_a_maneuver_job_simulates_with_the_studys_mounts(mounts):
    # 20 ms of the idle maneuver: enough to assemble and start the run on the study's mounting
    result, _, _ = _simulate_job(("compact-fwd",), "idle-neutral", 0.02, mounts)
    assert result.lowered.drivetrain.mounts == mounts
    assert result.to_dict()["mounts"] == mounts
