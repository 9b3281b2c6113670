"""A study's validation against a time history compares the run of the study's maneuver job."""

from __future__ import annotations

from pathlib import Path

import pytest

from torsionkit.datasets.readers import read_test_data, write_test_data
from torsionkit.datasets.synthetic import measurement_from_simulation
from torsionkit.datasets.validation import validate
from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.timedomain.simulation import simulate
from torsionkit.studies.runner import _reused_runs, _simulate_job, _validation_plan
from torsionkit.studies.study import read_study
from torsionkit.toolkit import read_model

# A short run-up in 3rd through part of the drive-3 range: enough speed bins for the order cuts
# at a fraction of the bundled run-up's simulation time.
SHORT_RUNUP = """\
name = "short-runup"
gear = 3
initial_speed = "2000 rpm"
duration = "0.6 s"

[request]
time = ["0 s", "0.6 s"]
value = [0.8, 0.8]
"""


@pytest.fixture(scope="module")
def study_folder(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("study")
    (folder / "short-runup.toml").write_text(SHORT_RUNUP, encoding="utf-8")
    run = simulate(read_model("compact-fwd"), str(folder / "short-runup.toml"))
    data = measurement_from_simulation(run, seed=1, metadata={"maneuver": "short-runup.toml"})
    write_test_data(data, folder / "short-runup.csv")
    (folder / "study.toml").write_text(
        'name = "s"\n'
        '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n'
        '[[maneuver]]\nname = "short-runup"\n'
        '[[validation]]\nvariant = "a"\ntest = "short-runup.csv"\norders = [2.0, 4.0]\n',
        encoding="utf-8",
    )
    return folder


def test_the_validation_of_a_studys_maneuver_reuses_its_run_with_the_same_metrics(study_folder):
    study, folder = read_study(study_folder / "study.toml")
    plan = _validation_plan(study, folder)
    assert [chosen for _, _, chosen in plan] == ["short-runup"]
    track = _reused_runs(plan)[("a", "short-runup")]
    run, _, _ = _simulate_job(
        ("compact-fwd", {}, "a"), str(folder / "short-runup.toml"), None, study.mounts, None, track
    )
    # the job's own order tracking stays (the report's figures take the first signal after the
    # crank at the firing order)
    plain, _, _ = _simulate_job(
        ("compact-fwd", {}, "a"), str(folder / "short-runup.toml"), None, study.mounts
    )
    assert set(plain.orders) <= set(run.orders)
    first = [next(k for k in r.orders if k[1] == 2.0 and k[0] != "crank") for r in (run, plain)]
    assert first[0] == first[1]
    data = plan[0][1]
    model = read_model("compact-fwd")
    fresh = validate(model, data, orders=(2.0, 4.0), mounts=study.mounts)
    reused = validate(model, data, orders=(2.0, 4.0), mounts=study.mounts, simulation=run)
    # one model, one maneuver, the same mounting and settings: the same integration, so the
    # metrics agree exactly (the order tracking only reads the accepted steps)
    assert [(m.item, m.metric) for m in reused.metrics] == [
        (m.item, m.metric) for m in fresh.metrics
    ]
    assert len(fresh.metrics) == 14  # 2 speeds x (mean + 2 orders x 3 cut metrics)
    assert [m.value for m in reused.metrics] == [m.value for m in fresh.metrics]
    assert reused.notes == fresh.notes


def test_a_given_run_without_the_signals_the_validation_needs_is_refused(study_folder):
    data = read_test_data(study_folder / "short-runup.csv")
    run = simulate(read_model("compact-fwd"), str(study_folder / "short-runup.toml"))
    with pytest.raises(ConfigurationError, match=r"tracked no .*@housing"):
        validate(read_model("compact-fwd"), data, simulation=run)
