"""Stop contact of isolators and dual-mass flywheels: found in HB sweeps and simulated runs."""

import math

import numpy as np
import pytest

from torsionkit.nonlinear.stops import (
    entries,
    hb_stops,
    period_fractions,
    simulation_stops,
    stop_lines,
)
from torsionkit.toolkit import assemble, model_from_dict
from torsionkit.toolkit.operating_points import BUNDLED_POINTS

DEG = math.pi / 180.0
RPM = math.pi / 30.0


@pytest.mark.parametrize("level", [0.0, 0.5, -0.8])
def test_period_fraction_of_a_sinusoid_is_the_closed_form(level):
    # δ = δ0 + A·sin τ over one period: the fraction above δ0 + s·A is arccos(s)/π, below
    # δ0 − s·A as well. Sampled at N instants the fraction is exact to 2/N (two crossings).
    n, delta0, amplitude = 1024, 0.1, 0.02
    delta = delta0 + amplitude * np.sin(2 * np.pi * np.arange(n) / n)
    stop = delta0 + abs(level) * amplitude
    drive, coast = period_fractions(delta, stop, 2 * delta0 - stop)
    assert drive == pytest.approx(math.acos(abs(level)) / math.pi, abs=2 / n)
    assert coast == pytest.approx(math.acos(abs(level)) / math.pi, abs=2 / n)
    assert period_fractions(delta, delta0 + 1.01 * amplitude, delta0 - 1.01 * amplitude) == (0, 0)


def test_entries_of_a_sinusoid_at_the_closed_form_times():
    # δ = A·sin(2π f t) against stops at ±A/2: entries at (1/12 + k)/f (drive) and
    # (7/12 + k)/f (coast), interpolated linearly: exact to O(Δt²·ω²·A) in angle, here
    # below 1e-6 of the period with 2000 samples per period.
    f, amplitude = 5.0, 0.1
    t = np.linspace(0.0, 1.0, 10001)
    times, sides, spans = entries(t, amplitude * np.sin(2 * np.pi * f * t), 0.05, -0.05)
    expected = np.sort(np.concatenate([(np.arange(5) + 1 / 12) / f, (np.arange(5) + 7 / 12) / f]))
    np.testing.assert_allclose(times, expected, atol=1e-6 / f)
    np.testing.assert_array_equal(sides, np.tile([1, -1], 5))
    assert all(t[s].size > 0 for s in spans)
    none = entries(t, amplitude * np.sin(2 * np.pi * f * t), 0.2, -0.2)
    assert none[0].size == 0


def _isolator_hb(extra: dict):
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.studies.overrides import apply_overrides

    overrides = {f"isolator.stage[{i}].hysteresis": 0.0 for i in (1, 2, 3)}
    model = apply_overrides("compact-fwd", {**overrides, **extra})
    hb = DrivetrainHB(model, BUNDLED_POINTS["drive-3"], harmonics=8, orders=[2.0])
    return hb, hb.solve_at(np.array([2200.0]) * RPM, stability=False)


def test_hb_flags_an_isolator_at_its_stop_and_not_one_short_of_it():
    # compact-fwd at drive-3, 2200 rpm, under the engine's order 2 alone, without isolator
    # hysteresis: the isolator sits in its third stage (δ_op = 8.39 deg) and swings
    # sinusoidally by A = 0.53 deg, 4.6 deg short of its 13 deg drive stop: not flagged.
    # With the drive stop moved to δ_op + A/2 (a stop stiffness of 1 N·m/rad, 1e-3 of the
    # engaged stages', so that the swing stays the one measured without it) the isolator is
    # beyond it arccos(1/2)/π = 1/3 of the period (within 4/N for N AFT samples: four
    # crossings per period of order 2), and its peak torque is the law's at δ_op + A.
    hb, far = _isolator_hb({})
    stops = hb_stops(far)
    assert list(stops) == ["isolator"]
    assert not stops["isolator"].reached
    assert stop_lines(stops) == ["isolator: stops not reached"]
    amplitude = float(far.element_angle("isolator", 2.0)[0])
    delta_op = float(hb.structure(2200.0 * RPM).delta_op[hb.names.index("isolator")])
    hb_near, near = _isolator_hb(
        {"isolator.stop_drive": delta_op + 0.5 * amplitude, "isolator.stop_stiffness": 1.0}
    )
    at = hb_stops(near)["isolator"]
    samples = near.branch.solutions[0].samples
    assert at.reached
    assert at.drive[0] == pytest.approx(1 / 3, abs=4 / samples)
    assert at.coast[0] == 0.0
    law = hb_near.elements[hb_near.names.index("isolator")].law
    peak = float(law.elastic_torque(delta_op + amplitude))
    assert at.peak_torque[0] == pytest.approx(peak, rel=1e-3)  # swing within 1e-3 of A
    summary = at.to_dict()
    assert summary["drive_rpm"] == [[pytest.approx(2200.0), pytest.approx(2200.0)]]
    assert "AT ITS STOPS: drive stop at 2200 rpm" in stop_lines({"isolator": at})[0]


def _dmf_pair(stop_coast: str):
    return model_from_dict(
        {
            "name": "dmf-pair",
            "mounts": "fixed",
            "component": [
                {"type": "inertia", "name": "primary", "inertia": 1.0e4},
                {"type": "inertia", "name": "secondary", "inertia": 0.06},
                {
                    "type": "dual_mass_flywheel",
                    "name": "dmf",
                    "upstream": "primary",
                    "downstream": "secondary",
                    "stop_drive": "38 deg",
                    "stop_coast": stop_coast,
                    "stop_stiffness": "50000 N*m/rad",
                    "base_friction": "3 N*m",
                    "friction_coefficient": 0.06,
                    "spring_mass": "0.4 kg",
                    "spring_radius": "90 mm",
                    "stage": [
                        {"stiffness": "4 N*m/deg"},
                        {
                            "stiffness": "12 N*m/deg",
                            "engage_drive": "25 deg",
                            "engage_coast": "-20 deg",
                        },
                    ],
                },
            ],
        }
    )


def _dmf_run(amplitude: float):
    from torsionkit.nonlinear.timedomain.lowering import lower
    from torsionkit.nonlinear.timedomain.simulation import run_free

    dt = assemble(_dmf_pair("-22 deg"), None, None)
    low = lower(dt)
    force = dt.transform.T @ np.array([0.0, 1.0])
    forcing = (0.0, amplitude, 2 * np.pi * 0.5, -np.pi / 2)  # T = A·sin(πt) on the secondary
    return run_free(low, np.zeros(low.n), np.zeros(low.n), 4.2, force, forcing)


def test_simulator_counts_dmf_stop_impacts_and_their_torque():
    # A dual-mass flywheel whose primary (10⁴ kg·m²) stands still, its secondary driven by
    # T = A·sin(πt), far below its 10 Hz mode, so the springs follow quasi-statically:
    # elastic torque = T ∓ 3 N·m of friction. The coast stop at −22 deg carries
    # 4·22 + 12·2 = 112 N·m of spring torque.
    # - A = 60 N·m: the springs reach 57 N·m, 14 deg: no stop impact, nothing flagged.
    # - A = 150 N·m: once per period of T the coast stop is hit (and its rebounds within
    #   30 ms), the drive stop (308 N·m) never. Entered when T − 3 = 112 N·m, at
    #   t = asin(115/150)/π + 2k s; the mode, undamped between slips, adds a ripple of about
    #   1.5 N·m: within 10 ms. The peak spring torque of each contact after the start's
    #   transient is A − 3 = 147 N·m, within the same ripple (1 %).
    quiet = simulation_stops(_dmf_run(60.0))["dmf"]
    assert not quiet.reached
    assert quiet.count == 0
    hit = simulation_stops(_dmf_run(150.0))["dmf"]
    assert hit.reached
    assert (hit.sides == -1).all()
    first = [hit.times[(hit.times >= k) & (hit.times < k + 2.0)].min() for k in (0.0, 2.0)]
    expected = math.asin(115.0 / 150.0) / math.pi
    np.testing.assert_allclose(first, [expected, expected + 2.0], atol=0.01)
    assert all(0.0 <= t - max(x for x in first if x <= t) < 0.03 for t in hit.times)
    later = hit.times > 2.0
    np.testing.assert_allclose(hit.peak_torque[later].max(), 147.0, rtol=0.01)
    summary = hit.to_dict()
    assert summary["coast_impacts"] == hit.count
    assert summary["drive_impacts"] == 0
    assert summary["max_torque_nm"] == pytest.approx(hit.peak_torque.max())
    assert "STOP IMPACTS" in stop_lines({"dmf": hit})[0]


@pytest.mark.parametrize(
    ("stop", "reached"),
    [
        # drive-3 at 2100-2300 rpm without isolator hysteresis: the isolator at 8.39 deg
        # swings by about 0.5 deg
        ("8.6 deg", True),
        ("13 deg", False),
    ],
)
def test_hb_prints_and_writes_the_stop_contact(tmp_path, capsys, stop, reached):
    import json

    from torsionkit.cli.main import main
    from torsionkit.studies.overrides import apply_overrides
    from torsionkit.toolkit.modelfile import write_model

    overrides = {"isolator.stop_drive": stop}
    overrides |= {f"isolator.stage[{i}].hysteresis": 0.0 for i in (1, 2, 3)}
    path = write_model(apply_overrides("compact-fwd", overrides), tmp_path / "car.toml")
    argv = ["hb", str(path), "--op", "drive-3", "--rpm", "2100:2300", "--points", "3"]
    argv += ["--harmonics", "8", "--no-stability", "--json"]
    assert main(argv) == 0
    stops = json.loads(capsys.readouterr().out)["stops"]["isolator"]
    assert stops["reached"] is reached
    assert (stops["max_fraction"] > 0) is reached
    assert stops["stop_drive_deg"] == pytest.approx(float(stop.split()[0]), rel=1e-12)


def test_simulate_prints_and_writes_the_stop_contact(tmp_path, capsys):
    # tip-out-3's first 0.3 s, first with the isolator's own stop (13 deg, not reached: the run
    # stays below it), then with the stop moved to three quarters of the way from the run's
    # least to its largest isolator angle (reached: the same run up to the first contact).
    import dataclasses
    import json
    import math

    from torsionkit.cli.main import main
    from torsionkit.nonlinear.timedomain.maneuvers import maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.studies.overrides import apply_overrides
    from torsionkit.toolkit.modelfile import write_model

    free = simulate(
        apply_overrides("compact-fwd", {"isolator.stop_drive": "13 deg"}),
        dataclasses.replace(maneuver("tip-out-3"), duration=0.3),
    )
    angle = np.degrees(free.element_angle("isolator"))
    assert angle.max() < 13.0
    inside = float(angle.min() + 0.75 * (angle.max() - angle.min()))
    assert angle.max() - angle.min() > 0.05  # a swing to put the stop in
    for stop, reached in ((13.0, False), (inside, True)):
        folder = tmp_path / f"run-{stop:.3f}"
        model = apply_overrides("compact-fwd", {"isolator.stop_drive": f"{stop!r} deg"})
        path = write_model(model, folder.with_suffix(".toml"))
        argv = ["simulate", str(path), "--maneuver", "tip-out-3", "--duration", "0.3"]
        assert main([*argv, "-o", str(folder), "--no-progress"]) == 0
        out = capsys.readouterr().out
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        stops = summary["stops"]["isolator"]
        assert stops["reached"] is reached
        assert (stops["impacts"] > 0) is reached
        line = "isolator: STOP IMPACTS" if reached else "isolator: stops not reached"
        assert line in out
        assert math.isclose(stops["stop_drive_deg"], stop, rel_tol=1e-12)


def test_the_report_cover_tabulates_each_stop_contact_as_a_finding():
    # A variant whose HB sweep reaches the drive stop over two of three points and whose run
    # hits the coast stop twice: one row each, the speeds, the fractions and the peak torques
    # as computed; a variant reaching none adds no row.
    import dataclasses
    from types import SimpleNamespace

    from torsionkit.nonlinear.stops import StopFractions, StopImpacts
    from torsionkit.reports.review import _stop_contact
    from torsionkit.studies.runner import VariantResult

    sweep = StopFractions(
        "isolator",
        0.2,
        -0.1,
        np.array([1800.0, 1900.0, 2000.0]) * RPM,
        np.array([0.0, 0.125, 0.25]),
        np.zeros(3),
        np.array([0.0, 80.0, 95.0]),
    )
    run = StopImpacts(
        "isolator",
        0.2,
        -0.1,
        np.array([0.5, 1.5]),
        np.array([-1, -1]),
        np.array([60.0, 70.0]),
        0.01,
    )
    clear = dataclasses.replace(sweep, drive=np.zeros(3), peak_torque=np.zeros(3))
    hit = VariantResult(
        SimpleNamespace(name="hit"),
        None,
        hb_stops={"coast-3": {"isolator": sweep}},
        stop_impacts={"tip-in": {"isolator": run}},
    )
    quiet = VariantResult(
        SimpleNamespace(name="quiet"), None, hb_stops={"coast-3": {"isolator": clear}}
    )
    (table,) = _stop_contact(SimpleNamespace(variants=[hit, quiet]))
    assert table.id == "stop-contact"
    assert table.rows == [
        [
            "hit",
            "harmonic balance, coast-3",
            "isolator",
            "drive 1900-2000 rpm",
            "25% of the period at 2000 rpm",
            "95",
        ],
        [
            "hit",
            "simulation, tip-in",
            "isolator",
            "0 drive, 2 coast impacts",
            "0.01 s at the stops",
            "70",
        ],
    ]
    assert table.status == ["fail", "fail"]
    (paragraph,) = _stop_contact(SimpleNamespace(variants=[quiet]))
    assert paragraph.text == (
        "Stop contact: isolator stays off its stops in every harmonic-balance sweep."
    )
