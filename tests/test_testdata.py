"""Test data: readers and writers, bad files, pulse-channel speed and computed order tracking."""

import gzip
import math
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from torsionkit.datasets.csvfile import read_csv
from torsionkit.datasets.readers import read_test_data, write_test_data
from torsionkit.datasets.testdata import TestData
from torsionkit.errors import ConfigurationError, DataError, NumericalError
from torsionkit.nonlinear.signals.encoder import (
    ToothedWheel,
    edge_times,
    pitch_attenuation,
    wheel_angle,
    wheel_signal,
)
from torsionkit.nonlinear.signals.order_tracking import (
    cycle_orders,
    order_cut,
    order_map,
    resample_to_angle,
)

BAD = Path(__file__).parent / "data" / "badtest"
RPM = math.pi / 30


def _time_history():
    t = np.linspace(0.0, 1.0, 201)
    frame = pd.DataFrame(
        {"time": t, "engine_speed": 100 + 5 * t, "isolator_angle": 0.01 * np.sin(t)}
    )
    units = {"time": "s", "engine_speed": "rad/s", "isolator_angle": "rad"}
    meta = {"provenance": "synthetic: a test", "maneuver": "runup-3"}
    return TestData("time-history", frame, units, meta, "memory")


def _frf():
    f = np.linspace(1.0, 100.0, 50)
    h = 1 / (1 - (f / 40) ** 2 + 0.1j * f / 40)
    frame = pd.DataFrame({"frequency": f, "response": h})
    meta = {"input": "engine", "output": "input_shaft.speed", "op": "drive-3"}
    return TestData("frf", frame, {"frequency": "Hz", "response": "rad/s/(N*m)"}, meta, "memory")


# ------------------------------------------------------------------------------------- readers
def test_csv_renames_into_the_nomenclature_and_converts_to_si(tmp_path):
    path = tmp_path / "bench.csv"
    path.write_text(
        "# Provenance: measured, bench 7\n# maneuver: runup-3\n"
        "Time [ms];Engine Speed [rpm];Isolator Angle [deg]\n0;1000;1.5\n10;1200;2\n",
        encoding="utf-8",
    )
    data = read_csv(path)
    assert data.kind == "time-history"
    assert list(data.table.columns) == ["time", "engine_speed", "isolator_angle"]
    assert data["time"][1] == pytest.approx(0.01, rel=1e-15)
    assert data["engine_speed"][1] == pytest.approx(1200 * RPM, rel=1e-15)
    assert data["isolator_angle"][0] == pytest.approx(math.radians(1.5), rel=1e-15)
    assert data.metadata == {"provenance": "measured, bench 7", "maneuver": "runup-3"}
    assert data.original["engine_speed"] == ("Engine Speed", "rpm")
    assert not data.synthetic


@pytest.mark.parametrize(("convention", "factor"), [("rms", math.sqrt(2)), ("peak-peak", 0.5)])
def test_order_cut_amplitudes_are_converted_to_zero_peak(tmp_path, convention, factor):
    path = tmp_path / "cut.csv"
    path.write_text(
        f"# signal: engine_speed\n# amplitude: {convention}\n"
        "speed [rpm],order,amplitude [rpm]\n1000,2,10\n1100,2,12\n",
        encoding="utf-8",
    )
    data = read_csv(path)
    assert data.kind == "order-cut"
    assert data["amplitude"] == pytest.approx(np.array([10, 12]) * RPM * factor, rel=1e-15)
    assert data.metadata["amplitude"] == "peak"
    assert data.metadata["amplitude_as_given"] == convention


def test_torsion_curve_branches_from_the_direction_of_the_angle(tmp_path):
    path = tmp_path / "curve.csv"
    path.write_text("angle [deg],torque [N*m]\n0,0\n1,1\n2,2\n2,1\n1,0\n", encoding="utf-8")
    data = read_csv(path)
    assert list(data["branch"]) == ["loading"] * 3 + ["unloading"] * 2


@pytest.mark.parametrize("suffix", ["csv", "csv.gz", "mf4", "tdms", "uff"])
def test_time_history_round_trip(tmp_path, suffix):
    data = _time_history()
    path = write_test_data(data, tmp_path / f"run.{suffix}")
    back = read_test_data(path)
    assert back.kind == "time-history"
    assert list(back.table.columns) == list(data.table.columns)
    # CSV (shortest round-trip repr), MDF4 and TDMS (float64) are exact; ASCII UFF 58 holds 12
    # significant digits (E20.12 fields).
    rel = 1e-11 if suffix == "uff" else 0.0
    for column in data.table.columns:
        np.testing.assert_allclose(back[column], data[column], rtol=rel, atol=0)
    assert back.metadata["maneuver"] == "runup-3"
    assert back.metadata["provenance"] == "synthetic: a test"


@pytest.mark.parametrize("suffix", ["csv", "tdms", "uff"])
def test_frf_round_trip(tmp_path, suffix):
    data = _frf()
    back = read_test_data(write_test_data(data, tmp_path / f"frf.{suffix}"))
    assert back.kind == "frf"
    # ASCII UFF 58: 12 significant digits of ordinates, 6 (E13.5) of a complex record's abscissa
    rel, rel_x = (1e-11, 5e-6) if suffix == "uff" else (0.0, 0.0)
    np.testing.assert_allclose(back["response"], data["response"], rtol=rel, atol=0)
    np.testing.assert_allclose(back["frequency"], data["frequency"], rtol=rel_x, atol=0)
    assert (back.metadata["input"], back.metadata["output"]) == ("engine", "input_shaft.speed")


@pytest.mark.parametrize("suffix", ["csv", "tdms"])
def test_order_cut_and_torsion_curve_round_trip(tmp_path, suffix):
    from torsionkit.datasets.bundled_tests import BUNDLED_TESTS

    for name in ("mwm-fig31", "compact-fwd-torsion-curve"):
        data = read_test_data(BUNDLED_TESTS[name].file)
        back = read_test_data(write_test_data(data, tmp_path / f"{name}.{suffix}"))
        assert back.kind == data.kind
        for column in data.table.columns:
            if data.units[column] is None:
                assert list(back[column]) == list(data[column])
            else:  # CSV: shortest round-trip repr, TDMS: float64; the sum order is NaN
                np.testing.assert_allclose(back[column], data[column], rtol=1e-15, atol=0)


def test_temperature_scales_convert_with_their_offset_and_trailing_blank_lines_are_no_rows(
    tmp_path,
):
    path = tmp_path / "oil.csv"
    path.write_text("time [s],oil_temp [degC],coolant [degF]\n0,20,32\n0.1,25,212\n\n\n")
    data = read_csv(path)
    # temperatures are no torsional quantities: extra channels, in SI
    assert data.extra_units["oil_temp"] == "K"
    np.testing.assert_allclose(data["oil_temp"], [293.15, 298.15], rtol=1e-15)
    np.testing.assert_allclose(data["coolant"], [273.15, 373.15], rtol=1e-14)
    assert len(data.table) == 2


BAD_FILES = {
    "missing_time.csv": ("column 'time'", "missing"),
    "misspelled_time.csv": ("column 'time'", "did you mean 'tme'"),
    "time_decreases.csv": ("column 'time' line 4", "decreases"),
    "time_repeats.csv": ("column 'time' line 4", "repeats"),
    "nan_run.csv": ("column 'engine_speed' lines 3-5", "missing or non-finite"),
    "wrong_unit.csv": ("column 'engine_speed'", "not an angular speed"),
    "no_unit.csv": ("column 'engine_speed'", "no unit"),
    "empty.csv": ("", "empty"),
    "header_only.csv": ("", "no header"),
    "binary.csv": ("encoding", "binary"),
    "not_a_number.csv": ("column 'engine_speed' line 3", "not a number"),
    "no_convention.csv": ("metadata 'amplitude'", "amplitude convention"),
    "bad_branch.csv": ("column 'branch' line 3", "loading"),
    "blank_after_header.csv": ("column 'time' line 2", "missing or non-finite"),
    "unknown_unit.csv": ("column 'engine_speed'", "unknown unit 'wdgt'"),
    "offset_unit.csv": ("column 'crank_torque'", "unit 'degC' is not a torque"),
    "offset_amplitude.csv": ("column 'amplitude'", "unit 'degC' has an offset"),
    "log_unit.csv": ("column 'magnitude'", "unit 'dB' is not linear"),
    "inf_value.csv": ("column 'engine_speed' line 3", "non-finite"),
    "overflow.csv": ("column 'gap' line 4", "too large to convert from km"),
    "one_row.csv": ("column 'time'", "one row only"),
    "one_sample_time.csv": ("column 'time'", "one row only"),
    "channel_twice.csv": ("column 'Engine Speed'", "same channel 'engine_speed' as column 2"),
    "unnamed_column.csv": ("column 2", "has no name"),
    "ragged_row.csv": ("line 3", "3 fields, where the rows before have 2"),
    "open_quote.csv": ("line 3", "quoted field"),
    # not UTF-8: read as Windows-1252, so the text in a number is shown as written
    "latin1.csv": ("column 'engine_speed' line 3", "not a number (1 such entry) (got '1001 café')"),
    "negative_order.csv": ("metadata 'order'", "'-2'"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_files_name_file_column_and_line(name):
    where, what = BAD_FILES[name]
    with pytest.raises(DataError) as info:
        read_test_data(BAD / name)
    text = str(info.value)
    assert str(BAD / name) in text
    assert not where or f"{where}: " in text
    assert what in text


def test_the_corpus_table_lists_every_bad_file():
    assert sorted(p.name for p in BAD.iterdir()) == sorted(BAD_FILES)


_GOOD_TEXT = "time [s],engine_speed [rpm]\n" + "".join(
    f"{i / 1000},{1000 + i}\n" for i in range(50)
)


def _written(suffix: str) -> bytes:
    """Return a small time history as written in the format ``suffix``."""
    with tempfile.TemporaryDirectory() as folder:
        return write_test_data(_time_history(), Path(folder) / f"run.{suffix}").read_bytes()


#: Binary bad files, made here rather than kept: name → (content, field, message).
GENERATED = {
    "truncated.csv.gz": (
        lambda: gzip.compress(_GOOD_TEXT.encode())[:120],
        "gzip",
        "truncated",
    ),
    "garbage.csv.gz": (lambda: b"\x1f\x8b\x08\x00" + b"garbage" * 20, "gzip", "damaged"),
    "plain.csv.gz": (lambda: _GOOD_TEXT.encode(), "", "not a gzip file"),
    "utf16.csv": (lambda: _GOOD_TEXT.encode("utf-16"), "encoding", "UTF-16 text"),
    "utf16_no_bom.csv": (lambda: _GOOD_TEXT.encode("utf-16-le"), "encoding", "UTF-16 text"),
    "binary.csv.gz": (lambda: gzip.compress(bytes(range(256))), "encoding", "binary"),
    "empty.mf4": (lambda: b"", "", "the file is empty"),
    "empty.tdms": (lambda: b"", "", "the file is empty"),
    "empty.uff": (lambda: b"", "", "the file is empty"),
    "truncated.mf4": (lambda: _written("mf4")[:3000], "", "not a readable MDF file"),
    "garbage.tdms": (lambda: b"garbage" * 50, "", "not a readable TDMS file"),
    "truncated.tdms": (lambda: _written("tdms")[:2000], "column", "samples where column"),
    "garbage.uff": (lambda: b"garbage" * 50, "", "no UFF 58"),
}


@pytest.mark.parametrize("name", sorted(GENERATED))
def test_generated_bad_files_name_file_and_field(tmp_path, name):
    content, where, what = GENERATED[name]
    path = tmp_path / name
    path.write_bytes(content())
    with pytest.raises(DataError) as info:
        read_test_data(path)
    text = str(info.value)
    assert str(path) in text
    assert not where or f"{where}" in text
    assert what in text


def _corpus(folder: Path) -> list[Path]:
    """Every bad file: the kept ones and the generated ones written to ``folder``."""
    paths = sorted(BAD.iterdir())
    for name, (content, _, _) in GENERATED.items():
        (folder / name).write_bytes(content())
        paths.append(folder / name)
    return paths


def test_every_bad_file_is_exit_2_in_every_verb_that_reads_test_data(tmp_path, capsys):
    from torsionkit.cli.main import main

    for path in _corpus(tmp_path):
        for argv in (
            ["orders", "--test", str(path)],
            ["validate", "compact-fwd", "--test", str(path)],
            ["identify-isolator", str(path)],
        ):
            with warnings.catch_warnings():
                warnings.simplefilter("error", RuntimeWarning)
                status = main(argv)
            err = capsys.readouterr().err
            assert status == 2, (argv, err)
            assert str(path) in err, (argv, err)
            assert "internal error" not in err


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning", "-m", "torsionkit", *args],
        capture_output=True,
        text=True,
        check=False,
        cwd=cwd,
    )


@pytest.mark.parametrize(
    ("args", "name", "said"),
    [
        (("orders", "--test"), "time_decreases.csv", "line 4"),
        (("orders", "--test"), "truncated.csv.gz", "gzip: the compressed data end early"),
        (("validate", "compact-fwd", "--test"), "channel_twice.csv", "column 'Engine Speed'"),
        (("identify-isolator",), "truncated.mf4", "not a readable MDF file"),
    ],
)
def test_bad_file_at_the_command_line_exits_2_without_traceback(tmp_path, args, name, said):
    path = BAD / name if (BAD / name).exists() else tmp_path / name
    if name in GENERATED:
        path.write_bytes(GENERATED[name][0]())
    out = _cli(*args, str(path))
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    assert str(path) in out.stderr
    assert said in out.stderr


def test_unknown_format_and_missing_file():
    with pytest.raises(DataError, match="unknown test-data format"):
        read_test_data("run.xlsx")
    with pytest.raises(DataError, match="no such file"):
        read_test_data("does-not-exist.csv")
    for suffix in ("mf4", "tdms", "uff"):
        with pytest.raises(DataError, match="no such file"):
            read_test_data(f"does-not-exist.{suffix}")
    with pytest.raises(DataError, match=r"nor bundled test data .*\(did you mean 'mwm-fig31'"):
        read_test_data("mwm-fig-31")


def _bomb(size: int, tail: bytes = b"") -> bytes:
    """Return gzip members of zeros decompressing to more than ``size`` bytes, then ``tail``."""
    block = min(size + 1, 2**24)
    member = gzip.compress(bytes(block), mtime=0)  # 16 MiB of zeros: 16 kB compressed
    return member * (size // block + 1) + tail


def test_a_gzip_within_the_limit_is_read_and_one_byte_more_is_refused(tmp_path, monkeypatch):
    from torsionkit.datasets import csvfile

    path = tmp_path / "run.csv.gz"
    text = _GOOD_TEXT.encode()
    path.write_bytes(gzip.compress(text[:100]) + gzip.compress(text[100:]))  # two members
    monkeypatch.setattr(csvfile, "MAX_DECOMPRESSED_BYTES", len(text))
    assert len(read_test_data(path).table) == 50
    monkeypatch.setattr(csvfile, "MAX_DECOMPRESSED_BYTES", len(text) - 1)
    with pytest.raises(DataError) as info:
        read_test_data(path)
    assert str(info.value) == (
        f"{path}: 1 problem found\n{path}: gzip: decompresses to more than {len(text) - 1} "
        "bytes, the most a .csv.gz file may hold (docs/test-data.md)"
    )


def test_a_gzip_bomb_is_refused_as_it_is_decompressed(tmp_path, monkeypatch):
    # Members of zeros past the limit, then a truncated member: a reader that decompressed the
    # whole file first would find the truncation (or run out of memory); this one stops at the
    # limit, 1 MiB here (the limit monkeypatched lower; the real one at the command line below).
    from torsionkit.datasets import csvfile

    monkeypatch.setattr(csvfile, "MAX_DECOMPRESSED_BYTES", 2**20)
    path = tmp_path / "bomb.csv.gz"
    path.write_bytes(_bomb(64 * 2**20, tail=gzip.compress(_GOOD_TEXT.encode())[:120]))
    assert path.stat().st_size < 100_000
    with pytest.raises(DataError) as info:
        read_test_data(path)
    assert str(path) in str(info.value)
    assert "gzip: decompresses to more than 1 MiB" in str(info.value)
    path.write_bytes(gzip.compress(bytes(1000)) + gzip.compress(_GOOD_TEXT.encode())[:120])
    with pytest.raises(DataError, match="the compressed data end early"):
        read_test_data(path)  # the same truncation within the limit is found


def test_a_gzip_bomb_past_the_real_limit_exits_2_at_the_command_line(tmp_path):
    from torsionkit.datasets.csvfile import MAX_DECOMPRESSED_BYTES

    assert MAX_DECOMPRESSED_BYTES == 512 * 2**20  # as docs/test-data.md states
    path = tmp_path / "bomb.csv.gz"
    path.write_bytes(_bomb(MAX_DECOMPRESSED_BYTES, tail=gzip.compress(_GOOD_TEXT.encode())[:120]))
    assert path.stat().st_size < 1_000_000
    out = _cli("orders", "--test", str(path))
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    assert out.stderr == (
        f"torsionkit orders: {path}: 1 problem found\n{path}: gzip: decompresses to more than "
        "512 MiB, the most a .csv.gz file may hold (docs/test-data.md)\n"
    )


@pytest.mark.parametrize("text", ["0", "-2", "nan", "inf", "2,1e400", "1.25", "2,,4", ""])
def test_orders_option_refuses_non_positive_non_finite_and_fractional_orders(text):
    from torsionkit.cli.arguments import parse_orders

    with pytest.raises(ConfigurationError, match="--orders") as info:
        parse_orders(text)
    assert repr(text) in str(info.value)
    assert parse_orders("2,4,0.5") == (2.0, 4.0, 0.5)
    assert parse_orders(None) is None


def test_order_analysis_refuses_bad_orders():
    from torsionkit.datasets.analysis import measured_orders

    for orders in ((0.0,), (math.nan,), (math.inf,), (-2.0,), ()):
        with pytest.raises(ConfigurationError, match="orders"):
            measured_orders(_time_history(), orders)


# ---------------------------------------------------------------------------- pulse channels
def test_edges_are_timed_between_samples_and_hysteresis_rejects_noise():
    wheel = ToothedWheel(teeth=36)
    fs = 20_000.0
    t = np.arange(0, 0.5, 1 / fs)
    theta = 150.0 * t + 20 * t**2  # accelerating shaft [rad]
    rng = np.random.default_rng(0)
    clean = wheel_signal(theta, wheel, ramp=0.4)
    noisy = clean + rng.normal(0.0, 0.1, t.size)
    exact_teeth = np.arange(1, int(theta[-1] / wheel.pitch) + 1) * wheel.pitch
    exact = (-150 + np.sqrt(150**2 + 80 * exact_teeth)) / 40  # θ(t) = tooth angle
    edges = edge_times(t, clean, 2.5, 1.0)
    exact = exact[(exact > edges[0] - 1e-4) & (exact < t[-1] - 1 / fs)]
    assert edges.size == exact.size
    # on the ramp the signal is linear in angle: interpolation error (θ''·dt²/8 relative to
    # the ramp) far below the sample interval (50 µs)
    assert np.max(np.abs(edges - exact)) < 0.05 / fs
    # noise of 0.1 V (3σ = 0.3 V) against a 1 V band: no false or lost edges; the timing noise
    # is σ / slope (slope = 5 V over 0.4 pitch)
    noisy_edges = edge_times(t, noisy, 2.5, 1.0)
    assert noisy_edges.size == exact.size
    slope = 5.0 / (0.4 * wheel.pitch / 150.0)  # V/s at the slowest speed
    assert np.std(noisy_edges - exact) < 2 * 0.1 / slope
    # sampled 10 times faster, many samples lie near the threshold on each ramp: without
    # hysteresis the noise makes false edges, with it none
    fast = np.arange(0, 0.1, 0.1 / fs)
    volts = wheel_signal(150.0 * fast, wheel, ramp=0.4) + rng.normal(0.0, 0.1, fast.size)
    teeth = int(150.0 * fast[-1] / wheel.pitch)
    assert edge_times(fast, volts, 2.5, 1.0).size == teeth
    assert edge_times(fast, volts, 2.5, 0.0).size > teeth


def test_missing_tooth_gap_gives_the_reference_and_lost_edges_are_reported():
    wheel = ToothedWheel(teeth=60, missing=2, offset=0.3)
    fs = 50_000.0
    t = np.arange(0, 0.4, 1 / fs)
    theta = 100.0 * t + 300 * t**2 + 0.7
    edges = edge_times(t, wheel_signal(theta, wheel, ramp=0.4), 2.5, 1.0)
    shaft = wheel_angle(edges, wheel)
    true = np.interp(shaft.time, t, theta)
    # the first edge after the gap is at offset (mod 2π); every later one a pitch further,
    # three pitches over the gap
    error = np.mod(shaft.angle - true + math.pi, 2 * math.pi) - math.pi
    assert np.max(np.abs(error)) < 1e-3 * wheel.pitch
    damaged = np.delete(edges, 70)
    with pytest.raises(NumericalError, match="expected 58"):
        wheel_angle(damaged, wheel)


def test_pitch_attenuation_is_the_moving_average_of_one_pitch():
    wheel = ToothedWheel(teeth=60)
    theta = np.linspace(0, 2 * math.pi, 200_001)
    x = np.cos(4 * theta)
    # the average over the pitch behind each point, in closed form vs the formula
    averaged = (np.sin(4 * theta) - np.sin(4 * (theta - wheel.pitch))) / (4 * wheel.pitch)
    gain = np.max(np.abs(averaged)) / np.max(np.abs(x))
    assert pitch_attenuation(4, wheel) == pytest.approx(gain, rel=1e-9)


# --------------------------------------------------------------------------- order tracking
def _maps(t, theta):
    return (lambda tt: np.interp(tt, t, theta), lambda aa: np.interp(aa, theta, t))


def test_per_cycle_fourier_is_exact_for_any_monotone_speed_history():
    # n(θ) = n̄ + A·cos(2θ + φ) sampled in time along an arbitrary monotone speed history
    fs = 50_000.0
    t = np.arange(0, 2.0, 1 / fs)
    rng = np.random.default_rng(5)
    speed = 120 + 60 * t + 8 * np.sin(2 * math.pi * 1.3 * t) + rng.uniform(0, 2) * t**2
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) / fs)])
    amplitude, phase, mean = 3.0, 0.7, 150.0
    x = mean + amplitude * np.cos(2 * theta + phase)
    signal = resample_to_angle("x", t, x, *_maps(t, theta), samples_per_rev=64)
    tracked = cycle_orders(signal, (2.0,))[2.0]
    # exact up to the resampling: cubic interpolation at ≥ 380 samples per revolution errs by
    # (2·2π/380)⁴/384 ≈ 3e-8 of A, the anti-aliasing filter's pass band ripples by 1e-5
    # (Kaiser design for 100 dB)
    assert np.max(np.abs(tracked.amplitude - amplitude)) < 1e-5 * amplitude
    assert np.max(np.abs(tracked.phase - phase)) < 1e-5
    assert np.max(np.abs(tracked.mean - mean)) < 1e-5 * mean


def test_angle_domain_anti_aliasing_removes_orders_above_nyquist():
    fs = 40_000.0
    t = np.arange(0, 1.0, 1 / fs)
    theta = 200.0 * t
    x = np.cos(8 * theta) + np.cos(40 * theta)  # order 40 aliases onto order 8 at 32/rev
    signal = resample_to_angle("x", t, x, *_maps(t, theta), samples_per_rev=32)
    tracked = cycle_orders(signal, (8.0,))[8.0]
    # filtered: order 8 unchanged, order 40 suppressed (FIR stop band); unfiltered sampling at
    # 32/rev would read 2.0 here
    assert np.max(np.abs(tracked.amplitude - 1.0)) < 0.01
    naive = np.cos(8 * signal.theta) + np.cos(40 * signal.theta)
    spr = 32
    direct = 2 / spr * np.abs(np.sum(naive[:spr] * np.exp(-8j * signal.theta[:spr])))
    assert direct == pytest.approx(2.0, rel=1e-9)


def _runup(fs=50_000.0, duration=6.0, noise=0.02, seed=1):
    t = np.arange(0, duration, 1 / fs)
    w0, w1 = 1000 * RPM, 4000 * RPM
    theta = w0 * t + 0.5 * (w1 - w0) / duration * t**2 + 0.4
    omega = w0 + (w1 - w0) * t / duration
    wres, zeta = 2500 * RPM, 0.05

    def a2(w):  # a resonance of order 2 at 2500 rpm [rad/s]
        r = w / wres
        return 2.0 / np.sqrt((1 - r**2) ** 2 + (2 * zeta * r) ** 2)

    x = a2(omega) * np.cos(2 * theta + 0.3) + 0.8 * np.cos(4 * theta - 1.0)
    wheel = ToothedWheel(teeth=60, missing=2)
    rng = np.random.default_rng(seed)
    volts = wheel_signal(theta, wheel, ramp=0.4) + rng.normal(0, noise, t.size)
    frame = pd.DataFrame({"time": t, "engine_encoder": volts, "crank_torque": x})
    meta = {
        "engine_encoder_teeth": "60",
        "engine_encoder_missing": "2",
        "engine_encoder_threshold": "2.5 V",
        "engine_encoder_hysteresis": "1 V",
    }
    units = {"time": "s", "engine_encoder": "V", "crank_torque": "N*m"}
    return TestData("time-history", frame, units, meta, "runup"), a2, wres


def test_synthetic_runup_orders_are_recovered():
    from torsionkit.datasets.analysis import measured_orders

    data, a2, wres = _runup()
    result = measured_orders(data, (2.0, 4.0), signals=("crank_torque",))
    o2 = result.tracked[("crank_torque", 2.0)]
    o4 = result.tracked[("crank_torque", 4.0)]
    err2 = 20 * np.log10(o2.amplitude / a2(o2.speed))
    near = np.abs(o2.speed / wres - 1) < 0.1
    # Validation targets: within 0.2 dB on steady segments and 1 dB near resonance (the window
    # averages a changing amplitude over one revolution there)
    assert np.max(np.abs(err2[~near])) < 0.2
    assert np.max(np.abs(err2[near])) < 1.0
    # order 4 is steady, but around the order-2 resonance the fast-changing order 2 (25 times
    # larger, its amplitude changing by several % per revolution within ±20 % of the resonance)
    # leaks into it through the one-revolution window: 1 dB there too
    err4 = 20 * np.log10(o4.amplitude / 0.8)
    near4 = np.abs(o4.speed / wres - 1) < 0.2
    assert np.max(np.abs(err4[~near4])) < 0.2
    assert np.max(np.abs(err4[near4])) < 1.0
    cut = order_cut(o2, convention="rms")
    k = int(np.argmax(cut.amplitude))
    assert cut.speed[k] == pytest.approx(wres, abs=25 * RPM)  # within the bin width
    assert cut.amplitude[k] == pytest.approx(a2(cut.speed[k]) / math.sqrt(2), rel=0.12)


def test_speed_from_encoder_recovers_a_speed_fluctuation():
    from torsionkit.datasets.analysis import measured_orders

    fs, duration = 50_000.0, 3.0
    t = np.arange(0, duration, 1 / fs)
    mean, amp = 1500 * RPM, 6.0  # n(θ) = n̄ + A·cos(2θ): integrate dt = dθ / n(θ)
    grid = np.linspace(0, mean * duration * 1.01, 2_000_001)
    time_of = np.concatenate(
        [[0.0], np.cumsum(np.diff(grid) / (mean + amp * np.cos(2 * (grid[1:] + grid[:-1]) / 2)))]
    )
    theta = np.interp(t, time_of, grid)
    wheel = ToothedWheel(teeth=60, missing=2)
    frame = pd.DataFrame({"time": t, "engine_encoder": wheel_signal(theta, wheel, ramp=0.4)})
    meta = {"engine_encoder_teeth": "60", "engine_encoder_missing": "2"}
    data = TestData("time-history", frame, {"time": "s", "engine_encoder": "V"}, meta, "enc")
    result = measured_orders(data, (2.0,))
    tracked = result.tracked[("engine_speed", 2.0)]
    # Δθ/Δt is the harmonic mean over a pitch: besides the corrected pitch average, a
    # second-order bias of order A²/n̄ ≈ 0.02 % of A here
    assert np.max(np.abs(tracked.amplitude / amp - 1)) < 2e-3
    assert np.max(np.abs(tracked.mean / mean - 1)) < 1e-4


def test_order_map_peaks_at_the_orders_with_their_amplitudes():
    fs = 20_000.0
    t = np.arange(0, 2.0, 1 / fs)
    theta = 150.0 * t + 25 * t**2
    x = 2.0 * np.cos(2 * theta) + 0.5 * np.cos(6.5 * theta)
    signal = resample_to_angle("x", t, x, *_maps(t, theta), samples_per_rev=64)
    omap = order_map(signal, revolutions=8)
    for order, amplitude in ((2.0, 2.0), (6.5, 0.5)):
        k = int(np.argmin(np.abs(omap.orders - order)))
        # exact bin (an integer number of periods per block): Hann amplitude correction exact
        np.testing.assert_allclose(omap.amplitude[:, k], amplitude, rtol=1e-3)
    assert omap.speed[0] < omap.speed[-1]


def _encoder_at_the_end(edges: int) -> TestData:
    """2000 samples at 10 kHz whose 4-tooth encoder pulses only in the last samples."""
    t = np.arange(2000) * 1e-4
    volts = np.zeros(t.size)
    volts[-2 * edges + 1 :: 2] = 5.0
    frame = pd.DataFrame({"time": t, "engine_encoder": volts, "x_torque": np.sin(t)})
    units = {"time": "s", "engine_encoder": "V", "x_torque": "N*m"}
    meta = {"engine_encoder_teeth": "4"}
    return TestData("time-history", frame, units, meta, "tail.csv")


def test_a_reference_that_does_not_cover_the_signal_names_file_and_channel():
    from torsionkit.datasets.analysis import measured_orders

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        # 4 edges: the crank angle is known over 6 of the 2000 samples only
        with pytest.raises(DataError) as info:
            measured_orders(_encoder_at_the_end(4), (2.0,), signals=("x_torque",))
        text = str(info.value)
        assert text.startswith("tail.csv: ")
        assert "channel 'x_torque': the crank-angle reference does not cover the signal" in text
        assert "6 of its 2000 samples" in text
        assert "crank angle from engine_encoder" in text
        # the encoder's own speed: 3 intervals
        with pytest.raises(DataError, match=r"channel 'engine_encoder': 3 edge intervals"):
            measured_orders(_encoder_at_the_end(4), (2.0,))


@pytest.mark.parametrize(
    ("rows", "said"),
    [
        ([(0, 1000), (0.001, 1000), (0.002, 1000)], "3 samples; order tracking needs at least 8"),
        ([(i * 1e-3, 1000) for i in range(40)], "at least one whole revolution"),
        ([(i * 1e-3, 1e300) for i in range(100)], "exceed 33554432 angle samples"),
        ([(i * 1e-3 + (i > 50), 1000) for i in range(100)], "not sampled uniformly"),
    ],
)
def test_order_tracking_faults_name_file_and_channel_without_warnings(tmp_path, rows, said):
    from torsionkit.datasets.analysis import measured_orders

    path = tmp_path / "short.csv"
    path.write_text("time [s],engine_speed [rpm]\n" + "".join(f"{t!r},{n!r}\n" for t, n in rows))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(DataError) as info:
            measured_orders(read_test_data(path), (2.0,))
    assert f"{path}: channel 'engine_speed': " in str(info.value)
    assert said in str(info.value)


def test_wheel_metadata_problems_name_the_key_and_value():
    from torsionkit.datasets.analysis import wheel_from_metadata

    data = _encoder_at_the_end(4)
    for key, value, said in (
        ("teeth", "60.5", "a whole number"),
        ("teeth", "1", "at least 2"),
        ("missing", "3", "from 0 to teeth - 2"),
        ("hysteresis", "-1 V", "≥ 0 V"),
        ("threshold", "2 kg", "not a voltage"),
    ):
        meta = data.metadata | {f"engine_encoder_{key}": value}
        bad = TestData(data.kind, data.table, data.units, meta, data.source)
        with pytest.raises(DataError) as info:
            wheel_from_metadata(bad, "engine_encoder")
        assert f"tail.csv: metadata 'engine_encoder_{key}': " in str(info.value)
        assert said in str(info.value)
        assert repr(value) in str(info.value)
