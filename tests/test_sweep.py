"""Sweeps and designs of experiments: designs, resume, dask, failures, sensitivity."""

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from torsionkit.errors import ModelError
from torsionkit.studies import sweep as sw
from torsionkit.studies.study import number_unit, read_study

FAST = Path(__file__).parent / "data" / "studies" / "fast-study.toml"
RPM = math.pi / 30


def _spec(study, folder):
    from torsionkit.studies.study import resolve

    base = study.variant_named(study.sweep.base)
    points = tuple(
        (f"{p.op}@{p.speed / RPM:.0f}rpm/o{p.order:g}", p.op, p.speed, p.order, p.output)
        for p in study.sweep.point
    )
    return (
        sw.CaseSpec(resolve(base.model, folder), points, study.sweep.harmonics),
        dict(base.overrides),
    )


def test_designs_are_seeded_and_cover_the_ranges():
    study, _ = read_study(FAST)
    lhs = sw.design(study.sweep, 8)
    assert lhs.shape == (8, 2)
    pd.testing.assert_frame_equal(lhs, sw.design(study.sweep, 8))  # the seed fixes it
    # Latin hypercube: one sample in each of the 8 equal strata of every parameter
    for p in study.sweep.parameter:
        lo, _ = number_unit(p.low)
        hi, _ = number_unit(p.high)
        strata = np.floor((lhs[p.path] - lo) / (hi - lo) * 8).astype(int)
        assert sorted(strata) == list(range(8))
    grid = sw.design(study.sweep.model_copy(update={"method": "grid"}))
    assert len(grid) == 3 * 3  # levels per parameter
    mc = sw.design(study.sweep.model_copy(update={"method": "monte-carlo"}), 20)
    assert mc.shape == (20, 2)


def test_failing_case_is_recorded_and_the_others_go_on(tmp_path):
    study, folder = read_study(FAST)
    spec, base = _spec(study, folder)
    table = pd.DataFrame(
        {"isolator.stage[2].engage_coast": [-1.0, -5.0, -2.0]},  # -5 deg: before stage 3
        index=pd.RangeIndex(3, name="case"),
    )
    results = sw.run_sweep(
        spec,
        table,
        {"isolator.stage[2].engage_coast": "deg"},
        base,
        tmp_path,
        workers=1,
        progress=False,
    )
    assert list(results["error"] == "") == [True, False, True]
    assert "engages before stage 2" in results.loc[1, "error"]
    assert np.isfinite(results.loc[[0, 2], "coast-3@1973rpm/o2.hb_rad_s"]).all()


def test_sensitivity_of_a_known_relation():
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(40, 2))
    frame = pd.DataFrame(x, columns=["a", "b"])
    frame["m"] = 3.0 * frame["a"] + 0.0 * frame["b"]
    frame["error"] = ""
    sens = sw.sensitivity(frame, ["a", "b"]).set_index("parameter")
    # m depends on a alone, linearly: standardized coefficient 1 and 0, rank correlation 1
    assert sens.loc["a", "src"] == pytest.approx(1.0, abs=1e-12)
    assert sens.loc["b", "src"] == pytest.approx(0.0, abs=1e-12)
    assert sens.loc["a", "spearman"] == pytest.approx(1.0, abs=1e-12)


def _sweep_cmd(out, *extra):
    return [
        sys.executable,
        "-m",
        "torsionkit",
        "sweep",
        str(FAST),
        "-o",
        str(out),
        "--no-progress",
        *extra,
    ]


def _results(out):
    frame = pd.read_csv(out / "results.csv", index_col="case")
    return frame.drop(columns=["seconds"])


def test_killed_sweep_resumes_without_recomputing(tmp_path):
    whole = tmp_path / "whole"
    subprocess.run(_sweep_cmd(whole, "--workers", "1"), check=True, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        _sweep_cmd(killed, "--workers", "1"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list((killed / "cases").glob("*.parquet"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = {p.name: p.stat().st_mtime_ns for p in (killed / "cases").glob("*.parquet")}
    assert 2 <= len(done) < 6  # killed mid-way
    assert not (killed / "results.csv").exists()
    subprocess.run(_sweep_cmd(killed, "--workers", "1"), check=True, capture_output=True)
    after = {p.name: p.stat().st_mtime_ns for p in (killed / "cases").glob("*.parquet")}
    assert len(after) == 6
    for name, mtime in done.items():
        assert after[name] == mtime  # finished cases were not recomputed
    pd.testing.assert_frame_equal(_results(killed), _results(whole))


def test_dask_local_cluster_gives_the_process_pool_results(tmp_path):
    pool, dask = tmp_path / "pool", tmp_path / "dask"
    subprocess.run(_sweep_cmd(pool, "--workers", "2"), check=True, capture_output=True)
    out = subprocess.run(
        _sweep_cmd(dask, "--workers", "2", "--dask", "local"),
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    pd.testing.assert_frame_equal(_results(pool), _results(dask))
    import json

    meta = json.loads((dask / "sweep.json").read_text())
    assert meta["executor"] == "dask-local"
    assert meta["cases"] == 6
    assert meta["failed"] == 0


BAD = {
    "unknown parameter": (
        "[sweep]\nbase = 'a'\n[[sweep.parameter]]\npath = 'isolator.stage[2].engage_cost'\n"
        "low = '-3 deg'\nhigh = '-1 deg'\n[[sweep.point]]\nop = 'coast-3'\nspeed = '1500 rpm'\n",
        "sweep > parameter[1]",
        "engage_cost",
    ),
    "unknown signal": (
        "[[target]]\nname = 't'\nmetric = 'order_amplitude'\noutput = 'input_shaft.sped'\n"
        "order = 2\nop = 'drive-3'\nmaximum = '1 rpm'\n",
        "target[1] > output",
        "input_shaft.sped",
    ),
    "empty operating grid": ("operating_points = []\n", "study", "operating grid is empty"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_studies_fail_before_any_computation(tmp_path, case):
    extra, where, what = BAD[case]
    variant = '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n'
    text = 'name = "bad"\n' + (extra + variant if not extra.startswith("[") else variant + extra)
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelError) as info:
        read_study(path)
    message = str(info.value)
    assert where in message
    assert what in message
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "sweep", str(path), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "o").exists()


def test_bundled_study_end_to_end_with_fast_settings(tmp_path):
    import json

    out = tmp_path / "screen"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "screen",
            "compact-fwd-study",
            "--fast",
            "-o",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [v["name"] for v in summary["variants"]] == ["original", "modified"]
    for v in summary["variants"]:
        assert len(v["targets"]) == 3
        assert all(isinstance(t["passed"], bool) and t["where"] for t in v["targets"])
        assert v["flagged"]
        assert all(f["why"] for f in v["flagged"])
        assert isinstance(v["passed"], bool)
    validations = summary["variants"][0]["validations"]
    assert [(x["test"], x["passed"]) for x in validations] == [("compact-fwd-runup-3.csv.gz", True)]
    assert validations[0]["metrics_passed"] == validations[0]["metrics"] > 0
    # Harmonic balance on the flagged conditions: every flagged crossing with an operating
    # point of its gear and load sign has its window, excited by all orders, and its HB peak
    # is taken inside the window.
    for v in summary["variants"]:
        assessed = v["flagged_harmonic_balance"]
        flags = {
            (f["order"], round(f["rpm"], 6))
            for f in v["flagged"]
            if f["gear"] == "3" and f["condition"] in ("drive", "coast")
        }
        assert {(a["order"], round(a["rpm"], 6)) for a in assessed} == flags
        for a in assessed:
            lo, hi = a["window_rpm"]
            assert lo <= a["rpm"] <= hi
            assert lo <= a["hb_peak_rpm"] <= hi
            assert a["ratio"] == pytest.approx(a["hb_peak_rad_s"] / a["linear_peak_rad_s"])
    # the design comparison: one row per target, the baseline's change zero
    assert [c["target"] for c in summary["comparison"]] == [
        t["name"] for t in summary["variants"][0]["targets"]
    ]
    assert all(c["variants"][0]["change"] in (0.0, None) for c in summary["comparison"])
    # Free-gear rattle along the coast-3 sweep (the study asks for it there only): each free
    # gear's index range over the sweep, its maximum's speed inside the range, every point in
    # one regime.
    for v in summary["variants"]:
        rattle = v["free_gear_rattle_by_hb"]
        assert list(rattle) == ["coast-3"]
        sweep = rattle["coast-3"]
        assert sweep["coupling"] == "one-way"
        assert set(sweep["meshes"]) == {"gear1.mesh", "gear2.mesh", "gear4.mesh", "gear5.mesh"}
        for m in sweep["meshes"].values():
            assert 0 < m["rattle_index_min_w"] <= m["rattle_index_mean_w"]
            assert m["rattle_index_mean_w"] <= m["rattle_index_max_w"]
            assert 800 <= m["max_at_rpm"] <= 4500 * 1.03
            assert set(m["regimes_rpm"]) <= {"on flank", "periodic", "irregular"}
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "Free-gear rattle by harmonic balance along the sweeps" in page
    assert "Flagged crossings by harmonic balance" in page
    assert 'id="verification"' in page
    assert 'id="rattle"' in page
    assert (out / "report.pdf").stat().st_size > 10_000


def test_jumps_and_unstable_branches_are_listed_for_verification():
    from types import SimpleNamespace

    from torsionkit.studies.runner import hb_points

    speeds = np.linspace(100.0, 300.0, 21)
    stable = [True] * 10 + [False] * 4 + [True] * 7  # one unstable run from 200 rad/s
    fake = SimpleNamespace(
        speeds=speeds, stable=np.array(stable, dtype=object), jump_speeds=[150.0, 151.0, 250.0]
    )
    points = hb_points({"coast-3": fake}, 2.0, spacing=5.0)
    # the second jump is within 5 rad/s of the first; the unstable run starts at 200 rad/s
    assert [(p[1], p[3]) for p in points] == [
        (150.0, "jump (turning point)"),
        (250.0, "jump (turning point)"),
        (200.0, "unstable branch (Hill)"),
    ]
    assert all(p[0] == "coast-3" and p[2] == 2.0 for p in points)


def test_flag_windows_are_merged_per_operating_point_and_clipped():
    from torsionkit.studies.runner import flag_windows

    points = [
        ("drive-3", 1000 * RPM, 4.0, "a"),
        ("drive-3", 2000 * RPM, 2.0, "b"),
        ("coast-3", 1900 * RPM, 2.0, "c"),
        ("drive-3", 1100 * RPM, 4.0, "d"),
    ]
    windows = flag_windows(points, 0.15, 800 * RPM, 2200 * RPM)
    got = [
        (op, round(a / RPM, 6), round(b / RPM, 6), [w for _, _, w in pts])
        for op, a, b, pts in windows
    ]
    # ±15 %: 850-1150 and 935-1265 overlap and merge; 1700-2300 is clipped to the range's end
    assert got == [
        ("drive-3", 850.0, 1265.0, ["a", "d"]),
        ("drive-3", 1700.0, 2200.0, ["b"]),
        ("coast-3", 1615.0, 2185.0, ["c"]),
    ]


def test_design_comparison_says_whether_ensemble_ranges_separate():
    from types import SimpleNamespace

    from torsionkit.studies.runner import TargetResult, compare_targets

    target = SimpleNamespace(name="rattle", maneuver="coast-idle-3")

    def variant(name, value, spread):
        return SimpleNamespace(
            variant=SimpleNamespace(name=name),
            targets=[TargetResult(target, value, 0.5, "", True, spread)],
        )

    base = variant("original", 2.5e-3, (2.3e-3, 2.8e-3))
    apart = variant("modified", 1.6e-3, (1.3e-3, 1.9e-3))
    overlapping = variant("other", 2.2e-3, (1.9e-3, 2.4e-3))
    single = variant("single", 2.0e-3, None)
    rows = compare_targets([base, apart, overlapping, single])[0]["variants"]
    assert [r["separated"] for r in rows] == [None, True, False, None]
    assert rows[1]["change"] == pytest.approx(1.6 / 2.5 - 1)
    assert compare_targets([base]) == []
    # a simulated target that a variant took from one run has no spread to judge its change by
    assert compare_targets([base, single])[0]["single_run"] is True
    assert compare_targets([base, apart])[0]["single_run"] is False


def test_screen_verifies_jumps_and_unstable_branches_in_time():
    # The pipeline on a study whose harmonic balance jumps (the modified isolator with a worn
    # damper at coast-3, all engine orders, H = 16): its turning points (near 2028 and
    # 2070 rpm) are verified in time, and its run of Hill-unstable points is started on its
    # orbit in the simulator, which leaves it at Hill's rate (within 15 %, as in
    # tests/test_hb.py's worn-damper test).
    from torsionkit.reports.content import Table
    from torsionkit.reports.review import build_report
    from torsionkit.studies.runner import run_study

    study, folder = read_study(FAST.parent / "worn-damper-study.toml")
    result = run_study(study, folder, workers=2)
    (v,) = result.variants
    jumps = sorted(j / RPM for j in v.hb["coast-3"].jump_speeds)
    assert len(jumps) == 2
    assert jumps == pytest.approx([2028, 2070], abs=10)
    assert any(why == "jump (turning point)" for _, _, _, why in v.hb_checks)
    (check,) = v.orbit_checks
    assert check.op == "coast-3"
    assert jumps[0] - 5 <= check.low / RPM <= check.high / RPM <= jumps[1] + 5
    assert check.kind in ("fold", "period doubling", "Neimark-Sacker")
    departure = check.departure
    assert departure.stable is False
    assert departure.departed
    assert departure.growth_td == pytest.approx(departure.growth_hill, rel=0.15)
    report = build_report(result, command="test")
    section = next(s for s in report.sections if s.id == "verification")
    table = next(b for b in section.blocks if isinstance(b, Table) and b.id == "orbit-checks")
    assert [row[-1] for row in table.rows] == ["confirmed unstable"]


def test_flag_assessment_of_a_window_holding_two_flags():
    # Two flags in one merged window: each gets the HB peak of its own order inside the window
    # and the linear peak of that order in the same window (the HB and linear grids differ).
    from types import SimpleNamespace

    from torsionkit.studies.runner import FlaggedHB, flag_assessment

    hb_speeds = np.array([90.0, 100.0, 110.0, 120.0, 130.0])
    hb_amp = {2.0: np.array([1.0, 3.0, 2.0, 1.0, 0.5]), 4.0: np.array([0.1, 0.2, 0.3, 0.5, 0.4])}
    result = SimpleNamespace(
        speeds=hb_speeds,
        stable=np.array([True, True, False, True, True], dtype=object),
        jump_speeds=[],
        dof_speed=lambda dof, order: hb_amp[order],
    )
    lin_speeds = np.linspace(80.0, 140.0, 7)  # 80, 90, ..., 140
    lin_amp = {2.0: np.array([9, 8, 7, 6, 5, 4, 3.0]), 4.0: np.array([1, 2, 3, 4, 5, 6, 7.0])}
    response = SimpleNamespace(
        outputs=["input_shaft"],
        speeds=lin_speeds,
        amplitude=lambda dof, order: lin_amp[order],
    )
    window = FlaggedHB("drive-3", 90.0, 130.0, ((100.0, 2.0, "a"), (120.0, 4.0, "b")), result)
    r = SimpleNamespace(hb_flagged=[window], orders={"drive-3": response})
    first, second = flag_assessment(r)
    assert (first["hb_peak_rad_s"], first["hb_peak_rpm"] * RPM) == (3.0, pytest.approx(100.0))
    assert first["linear_peak_rad_s"] == 8.0  # 90-130: 8, 7, 6, 5, 4
    assert first["hb_peak_at_edge"] is False
    assert (second["hb_peak_rad_s"], second["hb_peak_rpm"] * RPM) == (0.5, pytest.approx(120.0))
    assert second["linear_peak_rad_s"] == 6.0  # 90-130: 2, 3, 4, 5, 6
    assert first["unstable_points"] == second["unstable_points"] == 1


def test_study_results_are_frozen_json_ready_and_picklable():
    # The result objects are data: frozen, their summary JSON-ready, and they survive a pickle
    # (as results handed between processes must).
    import dataclasses
    import json
    import pickle
    from types import SimpleNamespace

    from torsionkit.studies.runner import StudyResult, TargetResult, VariantResult, compare_targets

    study, folder = read_study(FAST)
    target = study.target[0]

    def variant(spec, value):
        met = TargetResult(target, value, target.limit(), "somewhere", value <= target.limit())
        return VariantResult(spec, SimpleNamespace(name=spec.model), targets=(met,))

    variants = tuple(variant(s, (0.5 + k) * target.limit()) for k, s in enumerate(study.variant))
    result = StudyResult(study, folder, variants, 1.0, tuple(compare_targets(variants)))
    summary = result.to_dict()
    assert json.loads(json.dumps(summary)) == summary
    assert [v["passed"] for v in summary["variants"]] == [True, False]
    assert summary["passed"] is result.passed is False
    assert summary["comparison"][0]["variants"][-1]["change"] == pytest.approx(2.0)
    assert pickle.loads(pickle.dumps(result)).to_dict() == summary
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.variants[0].targets = ()
    table = result.to_dataframe()
    assert list(table["passed"]) == [v["targets"][0]["passed"] for v in summary["variants"]]
    assert list(table["value_si"]) == [v["targets"][0]["value_si"] for v in summary["variants"]]


def _failing_table(n=2):
    # engaging stage 2 at -5 deg, before stage 3: every case fails at once, in the model check
    return pd.DataFrame(
        {"isolator.stage[2].engage_coast": [-5.0] * n}, index=pd.RangeIndex(n, name="case")
    )


def test_a_checkpoint_of_other_settings_is_refused_by_what_changed(tmp_path):
    import dataclasses

    from torsionkit.errors import ConfigurationError

    study, folder = read_study(FAST)
    spec, base = _spec(study, folder)
    units = {"isolator.stage[2].engage_coast": "deg"}
    sw.run_sweep(spec, _failing_table(), units, base, tmp_path, workers=1, progress=False)
    other = dataclasses.replace(spec, harmonics=spec.harmonics + 2)
    with pytest.raises(ConfigurationError, match=r"harmonics changed.*--restart"):
        sw.run_sweep(other, _failing_table(), units, base, tmp_path, workers=1, progress=False)
    with pytest.raises(ConfigurationError, match="design_sha256 changed"):
        sw.run_sweep(spec, _failing_table(3), units, base, tmp_path, workers=1, progress=False)
    again = sw.run_sweep(
        other, _failing_table(3), units, base, tmp_path, workers=1, progress=False, restart=True
    )
    assert len(again) == 3
    assert len(list((tmp_path / "cases").glob("*.parquet"))) == 3


def test_an_empty_or_damaged_checkpoint_is_computed_again(tmp_path):
    study, folder = read_study(FAST)
    spec, base = _spec(study, folder)
    units = {"isolator.stage[2].engage_coast": "deg"}
    sw.run_sweep(spec, _failing_table(), units, base, tmp_path, workers=1, progress=False)
    first = tmp_path / "cases" / "case-00000.parquet"
    second = tmp_path / "cases" / "case-00001.parquet"
    first.write_bytes(b"")
    second.write_bytes(b"PAR1 not a parquet file")
    results = sw.run_sweep(spec, _failing_table(), units, base, tmp_path, workers=1, progress=False)
    assert list(results.index) == [0, 1]
    assert all("engages before stage" in e for e in results["error"])
    assert first.stat().st_size > 100
    assert second.stat().st_size > 100


_ORPHANS = """
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
from torsionkit.studies.workers import die_with_parent

pool = ProcessPoolExecutor(2, initializer=die_with_parent)
futures = [pool.submit(time.sleep, 600) for _ in range(2)]
time.sleep(1.0)
print(" ".join(str(p) for p in pool._processes), flush=True)
time.sleep(600)
"""


def test_pool_workers_end_when_their_parent_is_killed(tmp_path):
    script = tmp_path / "orphans.py"
    script.write_text(_ORPHANS)
    parent = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, cwd=tmp_path
    )
    workers = [int(p) for p in parent.stdout.readline().split()]
    assert len(workers) == 2
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.time() + 10
    alive = workers
    while alive and time.time() < deadline:
        time.sleep(0.1)
        alive = [p for p in workers if _running(p)]
    assert alive == []


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split()[2] != "Z"
    except FileNotFoundError:
        return False
