"""The harmonic balance and its time-domain verification run on the mounting asked for.

A study's mounting reaches its HB sweeps and verifications as it reaches its linear analyses.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from torsionkit.linear.linearization import linearize
from torsionkit.linear.modal import modal_analysis
from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
from torsionkit.nonlinear.verification import verify_point
from torsionkit.studies import runner
from torsionkit.toolkit.modelfile import read_model
from torsionkit.toolkit.operating_points import operating_point

SPEED = 2000 * RPM  # drive-3's speed, a node of the HB's operating grid


def _frequencies(lin) -> np.ndarray:
    return np.array([m.frequency for m in modal_analysis(lin).modes])


@pytest.fixture(scope="module")
def model():
    return read_model("compact-fwd")


@pytest.fixture(scope="module")
def problems(model):
    point = operating_point("drive-3")
    return {
        m: DrivetrainHB(model, point, harmonics=8, orders=(2.0,), mounts=m)
        for m in ("fixed", "flexible")
    }


@pytest.mark.parametrize("mounts", ["fixed", "flexible"])
def test_hb_assembles_the_drivetrain_on_the_mounts_asked_for(model, problems, mounts):
    hb = problems[mounts]
    assert hb.dt.mounts == mounts
    assert hb.point.mounts == mounts
    # Its linear structure at the point is the linear analysis' on the same mounts: the same
    # drivetrain and static state, so the modes agree to round-off (rtol 1e-9).
    ours = _frequencies(hb.structure(SPEED).lin)
    reference = _frequencies(linearize(model, "drive-3", mounts=mounts))
    np.testing.assert_allclose(ours, reference, rtol=1e-9, atol=1e-9)


def test_the_mounts_change_the_hbs_structure_and_response(problems):
    fixed = _frequencies(problems["fixed"].structure(SPEED).lin)
    flexible = _frequencies(problems["flexible"].structure(SPEED).lin)
    assert flexible.size == fixed.size + 1  # the powertrain's roll on its mounts
    # The 2nd order response moves by about 0.1 %, far above the HB's 1e-8 Newton tolerance.
    amp = {m: hb.solve_at([SPEED]).dof_speed("engine", 2.0)[0] for m, hb in problems.items()}
    assert abs(amp["flexible"] / amp["fixed"] - 1) > 3e-4


@pytest.mark.parametrize("mounts", ["fixed", "flexible"])
def test_verify_point_solves_the_hb_on_the_mounts_asked_for(model, problems, mounts):
    # 0.3 s of simulated time: only the HB side is compared here, the run just has to start
    v = verify_point(model, "drive-3", SPEED, 2.0, ("engine",), 8, 0.3, 0.2, mounts=mounts)
    expected = problems[mounts].solve_at([SPEED]).dof_speed("engine", 2.0)
    np.testing.assert_allclose(v.hb_amplitude, expected, rtol=1e-9)


@pytest.mark.parametrize("mounts", ["fixed", "flexible"])
def test_a_study_hb_job_sweeps_on_the_studys_mounts(mounts):
    # two points, four harmonics: enough to assemble and solve on the study's mounting
    result, _, _, _ = runner._hb_job(
        ("compact-fwd",), "drive-3", mounts, 4, 2, False, 1900 * RPM, SPEED
    )
    assert result.hb.dt.mounts == mounts


def test_a_study_verification_job_passes_the_studys_mounts(monkeypatch):
    seen = {}

    def record(model, op, speed, order, *, mounts=None):
        seen.update(op=op, mounts=mounts)
        return None

    monkeypatch.setattr(runner, "verify_point", record)
    runner._verify_job(("compact-fwd",), "drive-3", SPEED, 2.0, "fixed")
    assert seen == {"op": "drive-3", "mounts": "fixed"}


@pytest.mark.parametrize("mounts", ["fixed", "flexible"])
def test_the_hb_verb_sweeps_on_its_mounts_option(capsys, mounts):
    from torsionkit.cli.main import main  # deferred: as the CLI tests import it

    argv = ["hb", "compact-fwd", "--op", "drive-3", "--mounts", mounts, "--rpm", "1900:2000"]
    assert main([*argv, "--harmonics", "4", "--points", "2", "--no-stability", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mounts"] == mounts
