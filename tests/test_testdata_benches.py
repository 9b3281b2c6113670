"""Measurements as test benches write them: run-up order tracking, test-system units and files.

Run-ups of 1000 → 3000 rpm with known order 2 and order 4 fluctuations (and an untracked order
6) are built exactly in crank angle, sampled as a 2 kHz speed channel, written by the tools of
the ecosystem (asammdf, npTDMS, pyuff, pandas) and read back; the amplitudes are recovered within
the accuracy docs/test-data.md states. The tables of units and file variants there name these
tests row by row.
"""

import functools
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from torsionkit.datasets.analysis import measured_orders
from torsionkit.datasets.readers import read_test_data
from torsionkit.datasets.testdata import TestData
from torsionkit.errors import ConfigurationError, DataError
from torsionkit.nonlinear.signals.fourier import (
    OrderTracker,
    angle_fourier,
    mean_trend,
    remove_trend,
    trend_projections,
)
from torsionkit.nonlinear.signals.order_tracking import (
    cycle_orders,
    order_cut,
    order_map,
    resample_to_angle,
)

RPM = math.pi / 30
DOCS = Path(__file__).parents[1] / "docs" / "test-data.md"

#: The run-up's known orders: (order, 0-peak amplitude [rpm], phase [rad]). Order 2's phase puts
#: the trend's false component (in the sine) fully onto its amplitude.
ORDERS = ((2.0, 20.0, math.pi / 2), (4.0, 2.0, 0.7))
#: Orders present in the signal but not tracked.
UNTRACKED = ((1.0, 3.0, 0.4), (6.0, 4.0, 0.2))

#: Documented amplitude accuracy of a 2 kHz speed channel, by ramp rate [rpm/s] (relative).
#: What is left at ≤ 1000 rpm/s is the cubic resampling of order 4 at 3000 rpm (10 samples a
#: period: 4e-4); at 3000 rpm/s the trend's higher derivatives in the first windows (2e-3).
ACCURACY = {200: 1e-3, 1000: 1e-3, -1000: 1e-3, 3000: 5e-3}


@functools.cache
def _runup(rate: float, fs: float = 2000.0, low: float = 1000.0, high: float = 3000.0):
    """Return a speed channel along a linear ramp of the mean speed, exact in crank angle.

    Returns the sample times [s] and speeds [rad/s] at ``fs``, and the dense crank-angle grid
    (2048 points a revolution) with its times and speeds. ``rate`` < 0 runs down.
    """
    alpha, w0 = rate * RPM, (low if rate > 0 else high) * RPM
    duration = (high - low) / abs(rate)
    end = w0 * duration + 0.5 * alpha * duration**2 + 40.0
    theta = np.linspace(0.0, end, int(end / (2 * math.pi) * 2048) + 1)

    def speed(th):
        mean = np.sqrt(np.maximum(w0**2 + 2 * alpha * th, (0.5 * low * RPM) ** 2))
        return mean + sum(a * RPM * np.cos(k * th + p) for k, a, p in ORDERS + UNTRACKED)

    inverse = 1 / speed(theta)
    time = np.concatenate([[0.0], np.cumsum(0.5 * (inverse[1:] + inverse[:-1]) * np.diff(theta))])
    t = np.arange(0.0, min(time[-1], duration), 1 / fs)
    return t, speed(np.interp(t, time, theta)), theta, time, speed(theta)


def _speed_data(rate: float) -> TestData:
    t, n, *_ = _runup(rate)
    frame = pd.DataFrame({"time": t, "engine_speed": n})
    return TestData("time-history", frame, {"time": "s", "engine_speed": "rad/s"}, {}, "runup")


def _worst(tracked, orders=ORDERS) -> float:
    """Largest relative amplitude error of the tracked orders, over every window."""
    return max(float(np.max(np.abs(tracked[k].amplitude / (a * RPM) - 1))) for k, a, _ in orders)


def _plain_fourier(signal, order: float, complex_: bool = False):
    """Return the per-revolution Fourier without the trend removed (the tests' power)."""
    per = signal.samples_per_rev
    count = (signal.theta.size - 1) // per
    theta = signal.theta[: count * per].reshape(count, per)
    x = signal.values[: count * per].reshape(count, per)
    z = 2 / per * np.sum(x * np.exp(-1j * order * theta), axis=1)  # a_k − i·b_k
    return z if complex_ else np.abs(z)


# ------------------------------------------------------------------------ order tracking
@pytest.mark.parametrize("rate", sorted(ACCURACY))
def test_runup_orders_within_the_documented_accuracy(rate):
    result = measured_orders(_speed_data(rate), (2.0, 4.0))
    tracked = {k: result.tracked[("engine_speed", k)] for k in (2.0, 4.0)}
    assert _worst(tracked) < ACCURACY[rate]
    mean = tracked[2.0].mean
    assert np.all(np.diff(mean) > 0) if rate > 0 else np.all(np.diff(mean) < 0)
    # the power of the test: without the trend removed, the mean speed's rise within each
    # revolution (b_k = −2s/k) is a false order: order 4 off by far more than the accuracy
    t, n, *_ = _runup(rate)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (n[1:] + n[:-1]) * np.diff(t))])
    signal = resample_to_angle("n", t, n, *_maps(t, theta), samples_per_rev=128)
    plain = _plain_fourier(signal, 4.0)
    assert np.max(np.abs(plain / (2.0 * RPM) - 1)) > 0.05


def _maps(t, theta):
    def theta_of(tt):
        return np.interp(tt, t, theta, left=np.nan, right=np.nan)

    def time_of(aa):
        return np.interp(aa, theta, t, left=np.nan, right=np.nan)

    return theta_of, time_of


@pytest.mark.parametrize("cycle", [False, True], ids=["revolution windows", "cycle windows"])
def test_cuts_waterfalls_and_the_simulators_tracker_agree(cycle):
    rate = 1000
    t, n, theta, time, dense = _runup(rate)
    # order cuts of the measured channel (25 rpm bins)
    result = measured_orders(_speed_data(rate), (2.0, 4.0), cycle_windows=cycle)
    for k, a, _ in ORDERS:
        cut = order_cut(result.tracked[("engine_speed", k)])
        np.testing.assert_allclose(cut.amplitude, a * RPM, rtol=ACCURACY[rate])
    # the waterfall of the same channel on the exact crank angle (8-revolution Hann blocks)
    signal = resample_to_angle("n", t, n, *_maps(time, theta), samples_per_rev=128)
    waterfall = order_map(signal, revolutions=8)
    for k, a, _ in ORDERS:
        column = int(np.argmin(np.abs(waterfall.orders - k)))
        np.testing.assert_allclose(waterfall.amplitude[:, column], a * RPM, rtol=ACCURACY[rate])
    # the simulator's on-the-fly Fourier fed with the signal in uneven chunks of steps; it takes
    # the signal linear between steps: order k scaled by sinc²(kΔθ/2), 1.3e-5 at 2048 a
    # revolution, within the accuracy
    tracker = OrderTracker(
        {"n": np.array([0.0, 1.0])}, np.array([1.0, 0.0]), (2.0, 4.0), cycle=cycle
    )
    states = np.column_stack([theta, dense])
    cuts = np.sort(np.random.default_rng(7).choice(np.arange(1, theta.size), 50, replace=False))
    for chunk in np.split(np.arange(theta.size), cuts):
        tracker.feed(time[chunk], states[chunk])
    live = tracker.result()
    assert _worst({k: live[("n", k)] for k in (2.0, 4.0)}) < ACCURACY[rate]
    # and the simulator's post-processing of the stored steps equals it to round-off, but for
    # the three windows at each end, whose trend sees which windows each has there: the
    # post-processing keeps the first whole window, the tracker drops the one it started in
    for k in (2.0, 4.0):
        post = angle_fourier(theta, dense, k, cycle=cycle)
        size = live[("n", k)].amplitude.size
        ours = live[("n", k)].amplitude[3 : size - 3]
        np.testing.assert_allclose(post.amplitude[4 : size - 2], ours, rtol=1e-9)


def test_half_orders_do_not_enter_the_trend_of_one_revolution_windows():
    # a steady 1500 rpm with half orders: the mean of one revolution alternates with order 0.5,
    # the mean of two does not, so the trend (from pairs of windows) is flat and the analysis
    # equals the plain Fourier to round-off
    fs = 20_000.0
    t = np.arange(0.0, 2.0, 1 / fs)
    theta = 1500 * RPM * t
    parts = ((0.5, 5.0, 0.3), (1.5, 3.0, 1.0), (2.0, 20.0, 0.0), (4.0, 2.0, 0.7))
    x = 1500 * RPM + sum(a * RPM * np.cos(k * theta + p) for k, a, p in parts)
    signal = resample_to_angle("n", t, x, *_maps(t, theta), samples_per_rev=128)
    tracked = cycle_orders(signal, (2.0, 4.0))
    for k in (2.0, 4.0):
        np.testing.assert_allclose(
            tracked[k].amplitude, _plain_fourier(signal, k), rtol=1e-9, atol=1e-12
        )
    # single windows would see a trend: their means swing with the half orders (by 3 rpm here),
    # and a trend fitted to them would move order 4 by far more than its accuracy
    mean = tracked[4.0].mean
    assert np.ptp(mean) > 2.5 * RPM
    start = tracked[4.0].start
    single = mean_trend(start, mean, 2 * math.pi)
    z = _plain_fourier(signal, 4.0, complex_=True)
    a, b = remove_trend(z.real, -z.imag, single, trend_projections(start, 2 * math.pi, 4.0))
    assert np.max(np.abs(np.hypot(a, b) / np.abs(z) - 1)) > 0.1


HALF_ORDERS = ((0.5, 5.0, 0.3), (1.5, 3.0, 1.0))


@pytest.mark.parametrize("rate", [0, 1000])
def test_cycle_windows_keep_half_orders_out_of_the_integer_orders(rate):
    # cylinder-to-cylinder differences put orders 0.5 and 1.5 into the speed: over one
    # revolution they leak into orders 2 and 4 (14 % and 33 % here, as docs/test-data.md says);
    # over an engine cycle (two revolutions) every multiple of 0.5 is orthogonal, and the
    # amplitudes come back within the accuracy of the run-up case (ACCURACY; steady: 1e-4, the
    # cubic resampling at 128 samples a revolution)
    fs = 20_000.0
    if rate == 0:
        t = np.arange(0.0, 2.0, 1 / fs)
        theta = 1500 * RPM * t
    else:
        t = np.arange(0.0, 1.5, 1 / fs)
        theta = 1500 * RPM * t + 0.5 * rate * RPM * t**2
    parts = (*HALF_ORDERS, *((k, a, p) for k, a, p in ORDERS))
    mean = np.gradient(theta, t)
    x = mean + sum(a * RPM * np.cos(k * theta + p) for k, a, p in parts)
    data = TestData(
        "time-history",
        pd.DataFrame({"time": t, "crank_angle": theta, "engine_speed": x}),
        {"time": "s", "crank_angle": "rad", "engine_speed": "rad/s"},
        {"kind": "time-history"},
        "half orders",
    )
    accuracy = 1e-4 if rate == 0 else ACCURACY[1000]
    cycle = measured_orders(data, (2.0, 4.0), signals=("engine_speed",), cycle_windows=True)
    single = measured_orders(data, (2.0, 4.0), signals=("engine_speed",))
    for k, amplitude, _ in ORDERS:
        found = cycle.tracked[("engine_speed", k)].amplitude[1:-1] / RPM
        np.testing.assert_allclose(found, amplitude, rtol=accuracy)
        leaked = single.tracked[("engine_speed", k)].amplitude[1:-1] / RPM
        assert np.max(np.abs(leaked / amplitude - 1)) > 0.1  # the one-revolution windows leak
    # the simulator's on-the-fly tracker takes the same windows (two revolutions each); samples
    # fall exactly on window bounds here (θ = 4π at t = 0.08 s), which split no segment
    windows = angle_fourier(theta, x, 2.0, cycle=True)
    assert np.all(np.diff(windows.start) == pytest.approx(4 * math.pi))
    np.testing.assert_allclose(windows.amplitude[1:-1] / RPM, 20.0, rtol=accuracy)


# ------------------------------------------------------------------------- units and files
#: (header, unit, value in the file, value in SI, where): one row of the units table each.
UNIT_ROWS = [
    ("n_mot", "1/min", 1200, 1200 * RPM, "table"),
    ("n_mot", "U/min", 1200, 1200 * RPM, "table"),
    ("n_mot", "Upm", 1200, 1200 * RPM, "table"),
    ("n_mot", "rev/min", 1200, 1200 * RPM, "table"),
    ("n_mot", "rpm", 1200, 1200 * RPM, "table"),
    ("n_mot", "RPM", 1200, 1200 * RPM, "table"),
    ("n_mot", "min^-1", 1200, 1200 * RPM, "table"),
    ("n_mot", "min-1", 1200, 1200 * RPM, "table"),
    ("n_mot", "min⁻¹", 1200, 1200 * RPM, "table"),
    ("n_mot", "1/s", 20, 20 * 2 * math.pi, "table"),
    ("n_mot", "Hz", 20, 20 * 2 * math.pi, "table"),
    ("engine_acceleration", "1/min/s", 600, 600 * RPM, "table"),
    ("clutch_torque", "Nm", 150, 150.0, "table"),
    ("clutch_torque", "N.m", 150, 150.0, "table"),
    ("clutch_torque", "N m", 150, 150.0, "table"),
    ("clutch_torque", "N·m", 150, 150.0, "table"),
    ("clutch_torque", "N-m", 150, 150.0, "table"),
    ("clutch_torque", "kNm", 0.15, 150.0, "table"),
    ("clutch_torque", "daNm", 15, 150.0, "table"),
    ("clutch_torque", "Nmm", 150_000, 150.0, "table"),
    ("clutch_torque", "lbft", 100, 135.5817948331400, "table"),
    ("clutch_torque", "ft.lbf", 100, 135.5817948331400, "table"),
    ("crank_angle", "°KW", 90, math.pi / 2, "table"),
    ("crank_angle", "°CA", 90, math.pi / 2, "table"),
    ("crank_angle", "°", 90, math.pi / 2, "table"),
    ("oil_temp", "degC", 88, 361.15, "extra"),
    ("oil_temp", "°C", 88, 361.15, "extra"),
    ("oil_temp", "° C", 88, 361.15, "extra"),
    ("oil_temp", "deg C", 88, 361.15, "extra"),
    ("oil_temp", "degF", 212, 373.15, "extra"),
    ("oil_temp", "K", 361.15, 361.15, "extra"),
    ("Vehicle Speed", "km/h", 36, 10.0, "extra"),
    ("Vehicle Speed", "kph", 36, 10.0, "extra"),
    ("Vehicle Speed", "mph", 10, 4.4704, "extra"),
    ("boost_pressure", "bar", 1.2, 1.2e5, "extra"),
    ("boost_pressure", "mbar", 1200, 1.2e5, "extra"),
    ("throttle", "%", 50, 0.5, "extra"),
    ("lambda", "-", 1.05, 1.05, "extra"),
]


@pytest.mark.parametrize(("header", "unit", "value", "si", "where"), UNIT_ROWS)
def test_bench_units(tmp_path, header, unit, value, si, where):
    path = tmp_path / "units.csv"
    path.write_text(f"time [s],{header} [{unit}]\n0,{value}\n0.1,{value}\n", encoding="utf-8")
    data = read_test_data(path)
    name = re.sub(r"\W+", "_", header.lower())
    name = {"n_mot": "engine_speed"}.get(name, name)
    frame = data.table if where == "table" else data.extra
    assert name in frame.columns
    # the conversion factors are exact decimals or pint's definitions: to rounding
    np.testing.assert_allclose(frame[name], si, rtol=1e-12)


def test_the_units_table_lists_every_tested_spelling():
    text = DOCS.read_text(encoding="utf-8")
    table = text.split("<!-- units table -->")[1]
    rows = re.findall(r"^\| `([^`]+)` \| `([^`]+)` \|", table, flags=re.MULTILINE)
    assert sorted(rows) == sorted({(h, u) for h, u, *_ in UNIT_ROWS})


def test_frequency_as_speed_states_what_a_frequency_counts(tmp_path):
    path = tmp_path / "speed.csv"
    body = "time [s],n_mot [1/min]\n0,60\n0.1,60\n"
    path.write_text(body)
    data = read_test_data(path)
    assert data["engine_speed"][0] == pytest.approx(2 * math.pi, rel=1e-15)  # 60 rpm
    assert any("'1/min' read as revolution*(1/min)" in n for n in data.notes)
    path.write_text("# frequency_as_speed: radians\n" + body)
    assert read_test_data(path)["engine_speed"][0] == pytest.approx(1.0, rel=1e-15)  # 60 rad/min
    path.write_text("# frequency_as_speed: refuse\n" + body)
    with pytest.raises(DataError, match=r"column 'n_mot': '1/min' is ambiguous"):
        read_test_data(path)
    path.write_text("# frequency_as_speed: cycles\n" + body)
    with pytest.raises(DataError, match=r"metadata 'frequency_as_speed': one of .* 'cycles'"):
        read_test_data(path)


def test_channels_that_are_no_torsional_quantities_are_kept_as_extra(tmp_path):
    path = tmp_path / "run.csv"
    path.write_text(
        "# extra_channels: fan_speed\n"
        "time [s],engine_speed [rpm],Vehicle Speed [km/h],fan_speed [%],gear,oil_temp [degC],"
        "lock [wdgt]\n"
        "0,1000,36,40,N,88,1\n0.1,1010,,41,D,88.5,2\n"
    )
    data = read_test_data(path)
    assert list(data.table.columns) == ["time", "engine_speed"]
    assert list(data.extra.columns) == ["vehicle_speed", "fan_speed", "gear", "oil_temp", "lock"]
    assert data.extra_units == {
        "vehicle_speed": "m / s",
        "fan_speed": "",
        "gear": None,
        "oil_temp": "K",
        "lock": "wdgt",
    }
    np.testing.assert_allclose(data["vehicle_speed"], [10.0, np.nan], rtol=1e-15)  # missing: NaN
    assert list(data["gear"]) == ["N", "D"]
    assert any("'lock': kept as written" in n for n in data.notes)
    # the order analysis leaves them alone unless named
    assert set(measured_orders(_speed_data(1000), (2.0,)).units) == {"engine_speed"}
    # a torsional channel in a unit of another quantity is still refused
    path.write_text("time [s],engine_speed [km]\n0,1\n0.1,2\n")
    with pytest.raises(DataError, match=r"column 'engine_speed': unit 'km' is not an angular"):
        read_test_data(path)


# ---------------------------------------------------------------- files of the ecosystem
def _check_orders(data: TestData, rate: float, signal: str = "engine_speed") -> None:
    result = measured_orders(data, (2.0, 4.0), signals=(signal,))
    assert _worst({k: result.tracked[(signal, k)] for k in (2.0, 4.0)}) < ACCURACY[rate]


def test_mdf4_of_two_rates_with_raw_integers_and_bus_logging(tmp_path):
    asammdf = pytest.importorskip("asammdf")
    rate = 1000
    t, n, *_ = _runup(rate)
    mdf = asammdf.MDF(version="4.10")
    torque = np.round((80 + 30 * np.sin(2 * math.pi * 3 * t)) / 0.01).astype(np.int16)
    mdf.append(
        [
            asammdf.Signal(n / RPM, t, name="n_mot", unit="1/min"),
            asammdf.Signal(
                torque, t, name="clutch_torque", unit="Nm", conversion={"a": 0.01, "b": 0.0}
            ),
        ],
        comment="analog 2 kHz",
    )
    rng = np.random.default_rng(3)
    can_t = np.sort(rng.uniform(0.05, t[-1] - 0.05, 150))  # a CAN message, 75 Hz with jitter
    mdf.append(
        [
            asammdf.Signal(36 + 0 * can_t, can_t, name="VehicleSpeed", unit="km/h"),
            asammdf.Signal(
                np.full(can_t.size, 128, np.uint8),
                can_t,
                name="OilTemp",
                unit="°C",
                conversion={"a": 1.0, "b": -40.0},
            ),
            asammdf.Signal(
                np.arange(can_t.size) % 2,
                can_t,
                name="Gear",
                conversion={"val_0": 0, "text_0": "N", "val_1": 1, "text_1": "D"},
            ),
        ],
        comment="CAN1 message 0x123",
    )
    frames = np.zeros(
        can_t.size, [("CAN_DataFrame.ID", "<u4"), ("CAN_DataFrame.DataBytes", "u1", (8,))]
    )
    mdf.append([asammdf.Signal(frames, can_t, name="CAN_DataFrame")], comment="CAN1 frames")
    mdf.header.comment = "maneuver: runup\nprovenance: synthetic: a test"
    mdf.save(tmp_path / "bench.mf4", overwrite=True)
    mdf.close()
    data = read_test_data(tmp_path / "bench.mf4")
    np.testing.assert_array_equal(data["time"], t)  # the fastest torsional group's raster
    _check_orders(data, rate)
    # the raw integers through their conversion: 0.01 N·m steps
    np.testing.assert_allclose(data["clutch_torque"], torque * 0.01, rtol=1e-15)
    inside = (t >= can_t[0]) & (t <= can_t[-1])
    np.testing.assert_allclose(data["oiltemp"][inside], 361.15, 1e-12)
    assert np.isnan(data["oiltemp"][~inside]).all()
    np.testing.assert_allclose(data["vehiclespeed"][inside], 10.0, rtol=1e-12)
    assert set(data["gear"][inside]) == {"N", "D"}
    assert any("CAN_DataFrame" in n for n in data.notes)
    assert data.metadata["maneuver"] == "runup"


def test_mdf3(tmp_path):
    asammdf = pytest.importorskip("asammdf")
    rate = 200
    t, n, *_ = _runup(rate)
    mdf = asammdf.MDF(version="3.30")
    mdf.append([asammdf.Signal(n / RPM, t, name="n_mot", unit="rpm")], comment="analog")
    mdf.save(tmp_path / "bench.mdf", overwrite=True)
    mdf.close()
    data = read_test_data(tmp_path / "bench.mdf")
    _check_orders(data, rate)


def test_tdms_of_segments_waveforms_and_groups(tmp_path):
    nptdms = pytest.importorskip("nptdms")
    rate = 3000
    t, n, *_ = _runup(rate)
    path = tmp_path / "bench.tdms"
    slow = np.arange(0.0, t[-1], 0.1)
    wave = {"wf_start_offset": 0.0, "wf_increment": 1 / 2000.0, "unit_string": "1/min"}
    temp = {"wf_start_offset": 0.0, "wf_increment": 0.1, "unit_string": "°C"}
    with nptdms.TdmsWriter(path) as writer:
        writer.write_segment(
            [
                nptdms.RootObject({"maneuver": "runup", "kind": "time-history"}),
                nptdms.GroupObject("Slow"),
                nptdms.ChannelObject("Slow", "coolant_temp", 90 + 0 * slow, properties=temp),
            ]
        )
        for part in np.array_split(np.arange(t.size), 5):  # written as it is acquired
            writer.write_segment(
                [
                    nptdms.GroupObject("Analog", properties={"sample_rate": "2 kHz"}),
                    nptdms.ChannelObject("Analog", "n_mot", n[part] / RPM, properties=wave),
                    nptdms.ChannelObject("Analog", "oil_temp", 88 + 0 * n[part], properties=temp)
                    if part[0] == 0
                    else nptdms.ChannelObject("Analog", "oil_temp", np.zeros(0), properties=temp),
                ]
            )
    data = read_test_data(path, group="Analog")
    np.testing.assert_allclose(data["time"], t, rtol=0, atol=1e-12)
    _check_orders(data, rate)
    assert data.metadata["sample_rate"] == "2 kHz"
    assert any("group 'Analog'" in note for note in data.notes)
    first = read_test_data(path)  # the first group with channels
    assert list(first.extra.columns) == ["coolant_temp"]
    with pytest.raises(DataError) as info:
        read_test_data(path, group="analog")
    assert f"{path}: option 'group': no such group; the file's groups are ['Slow', 'Analog']" in (
        str(info.value)
    )
    assert "(did you mean 'Analog'?)" in str(info.value)


@pytest.mark.parametrize("binary", [0, 1])
def test_uff58_time_records_ascii_and_binary(tmp_path, binary):
    pyuff = pytest.importorskip("pyuff")
    rate = 1000
    t, n, *_ = _runup(rate)
    common = {
        "binary": binary,
        "func_type": 1,
        "rsp_dir": 1,
        "ref_node": 0,
        "ref_dir": 0,
        "x": t,
        "abscissa_spacing": 1,
        "abscissa_spec_data_type": 17,
        "abscissa_axis_units_lab": "s",
        "ordinate_spec_data_type": 0,
        "orddenom_spec_data_type": 0,
        "z_axis_spec_data_type": 0,
        "id2": "maneuver=runup",
    }
    channels = [("n_mot", "1/min", n / RPM), ("clutch_torque", "Nm", 50 + 0 * t)]
    sets = [
        pyuff.prepare_58(
            id1=name,
            rsp_node=k,
            rsp_ent_name=name,
            ref_ent_name=name,
            ordinate_axis_units_lab=unit,
            data=values,
            **common,
        )
        for k, (name, unit, values) in enumerate(channels, start=1)
    ]
    path = tmp_path / "bench.uff"
    path.touch()  # pyuff writes binary records only when adding to a file
    pyuff.UFF(str(path)).write_sets(sets, mode="add")
    data = read_test_data(path)
    assert data.metadata["maneuver"] == "runup"
    # 58b holds float64 (the rpm written and converted back: two roundings); ASCII E20.11
    # twelve significant digits
    rel = 4e-16 if binary else 1e-11
    np.testing.assert_allclose(data["engine_speed"], n, rtol=rel)
    _check_orders(data, rate)


@pytest.mark.parametrize(
    ("encoding", "said"), [("cp1252", "cp1252"), ("utf-8-sig", None), ("utf-8", None)]
)
def test_csv_by_pandas_with_decimal_commas_and_german_headers(tmp_path, encoding, said):
    rate = 200
    t, n, *_ = _runup(rate)
    frame = pd.DataFrame(
        {
            "Zeit [s]": t,
            "Drehzahl Motor [1/min]": n / RPM,
            "Drehmoment [Nm]": 80 + 0 * t,
            "Öltemperatur [°C]": 88.0,
            "Fahrzeuggeschwindigkeit [km/h]": 36.0,
        }
    )
    path = tmp_path / "messung.csv"
    frame.to_csv(path, sep=";", decimal=",", encoding=encoding, index=False)
    data = read_test_data(path)
    np.testing.assert_allclose(data["engine_speed"], n, rtol=1e-15)  # shortest repr: exact
    _check_orders(data, rate)
    assert list(data.extra.columns) == ["öltemperatur", "vehicle_speed"]
    np.testing.assert_allclose(data["öltemperatur"], 361.15, rtol=1e-15)
    np.testing.assert_allclose(data["torque"], 80.0, rtol=1e-15)
    assert "numbers with decimal ','" in data.notes
    assert (f"text decoded as {said}" in data.notes) == (said is not None)


@pytest.mark.parametrize(
    ("row", "delimiter", "value"),
    [
        ("1.234,5", ";", 1234.5),
        ("1.234.567,25", ";", 1234567.25),
        ("1,234.5", "\t", 1234.5),
        ("1 234,5", ";", 1234.5),
        ("1\u00a0234,5", ";", 1234.5),
        ("1'234.5", ";", 1234.5),
        ("0,5", "\t", 0.5),
        ("1.000.000", ";", 1e6),
    ],
)
def test_csv_decimal_commas_and_thousands_separators(tmp_path, row, delimiter, value):
    path = tmp_path / "numbers.csv"
    path.write_text(
        f"time [s]{delimiter}clutch_torque [N*m]\n0{delimiter}{row}\n1{delimiter}{row}\n",
        encoding="utf-8",
    )
    assert read_test_data(path)["clutch_torque"][0] == pytest.approx(value, rel=1e-15)


def test_number_style_given_and_inconsistent_numbers_refused(tmp_path):
    path = tmp_path / "numbers.csv"
    path.write_text("time [s];clutch_torque [N*m]\n0;1,500\n1;2,500\n")
    assert read_test_data(path)["clutch_torque"][0] == 1.5  # a decimal comma: told
    assert read_test_data(path, thousands=",")["clutch_torque"][0] == 1500.0  # given
    path.write_text("# thousands: ,\ntime [s];clutch_torque [N*m]\n0;1,500\n1;2,500\n")
    assert read_test_data(path)["clutch_torque"][0] == 1500.0
    path.write_text("time [s];clutch_torque [N*m]\n0;1.000,5\n1;2.5\n")
    with pytest.raises(DataError) as info:
        read_test_data(path)
    assert f"{path}: column 'clutch_torque' line 3: not a number (1 such entry) (got '2.5')" in (
        str(info.value)
    )
    with pytest.raises(DataError, match=r"option 'decimal': '\.' or ','"):
        read_test_data(path, decimal=";")


def test_encodings_detected_given_or_declared(tmp_path):
    path = tmp_path / "latin.csv"
    text = "time [s],engine_speed [rpm],Öl [°C]\n0,1000,88\n0.1,1001,88\n"
    path.write_bytes(text.encode("latin-1"))
    data = read_test_data(path)
    assert "text decoded as cp1252" in data.notes
    assert list(data.extra.columns) == ["öl"]
    assert "text decoded as latin-1" in read_test_data(path, encoding="latin-1").notes
    path.write_bytes(b"# encoding: latin-1\n" + text.encode("latin-1"))
    assert "text decoded as latin-1" in read_test_data(path).notes
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(DataError) as info:
        read_test_data(path, encoding="utf-8")
    assert f"{path}: line 1: not UTF-8 text (byte 0xD6 at offset 28)" in str(info.value)
    with pytest.raises(DataError, match=r"option 'encoding': unknown encoding \(got 'klingon'\)"):
        read_test_data(path, encoding="klingon")


def test_units_in_a_row_of_their_own_or_in_parentheses(tmp_path):
    path = tmp_path / "units.csv"
    path.write_text("Zeit;n_mot;Öltemperatur\ns;1/min;°C\n0;1000;88\n0,1;1001;88\n")
    data = read_test_data(path)
    assert data["engine_speed"][1] == pytest.approx(1001 * RPM, rel=1e-15)
    assert "units from line 2, under the header" in data.notes
    path.write_text("Zeit (s);n_mot (1/min);Moment (gefiltert) [Nm]\n0;1000;1\n0,1;1001;1\n")
    data = read_test_data(path)
    assert data["engine_speed"][1] == pytest.approx(1001 * RPM, rel=1e-15)
    assert "moment_(gefiltert)" in data.extra.columns  # "(gefiltert)" is no unit
    path.write_text("Zeit;n_mot\ns;1/min\n0;1000\n0,1;x\n")
    with pytest.raises(DataError, match=r"line 4: not a number .* \(got 'x'\)"):
        read_test_data(path)


def test_reader_options_are_checked():
    with pytest.raises(ConfigurationError, match=r"option 'group' is not one of the CSV reader"):
        read_test_data("run.csv", group="Analog")


# ------------------------------------------------------------------ validation that can tell
_STIFF_STAGE = ('stiffness = "15.0 N*m/deg"', 'stiffness = "18.0 N*m/deg"')


def _variant(folder: Path, name: str, old: str, new: str) -> Path:
    """Write compact-fwd with ``old`` replaced by ``new`` (once) as model ``name``."""
    from torsionkit.datasets.registry import bundled_model_path

    text = bundled_model_path("compact-fwd").read_text(encoding="utf-8")
    assert text.count(old) == 1
    text = text.replace(old, new).replace('name = "compact-fwd"', f'name = "{name}"')
    path = folder / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_time_history_validation_tells_a_stiffer_isolator_from_the_matching_model(tmp_path, capsys):
    # A full-load run-up in 3rd, 1950 → 2330 rpm in 1.2 s, "measured" on a car whose main
    # isolator stage is 20 % stiffer (15 → 18 N·m/deg), through the sensor model (60-2 crank
    # encoder, 36-tooth input-shaft tacho, 20 kHz, noise, 12-bit ADC).
    from torsionkit.cli.main import main
    from torsionkit.datasets.readers import write_test_data
    from torsionkit.datasets.synthetic import measurement_from_simulation
    from torsionkit.datasets.validation import Tolerances, validate
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    stiff = _variant(tmp_path, "compact-fwd-stiff", *_STIFF_STAGE)
    maneuver = tmp_path / "short-runup.toml"
    maneuver.write_text(
        'name = "short-runup"\ngear = 3\ninitial_speed = "1950 rpm"\nduration = "1.2 s"\n'
        '[request]\ntime = ["0 s"]\nvalue = [1.0]\n'
    )
    run = simulate(read_model(stiff), str(maneuver))
    test = measurement_from_simulation(run, seed=4, metadata={"maneuver": maneuver.name})
    path = write_test_data(test, tmp_path / "bench.mf4")
    data = read_test_data(path)
    # the tolerance at the sensor noise: the matching model's order 2 is within 0.1 dB RMS of
    # the measurement's (edge timing of a 12-bit, 20 kHz sensor signal), so 0.3 dB
    tol = Tolerances(amplitude_db=0.3)
    same = validate(read_model(stiff), data, orders=(2.0,), tolerances=tol)
    assert same.passed
    other = validate(read_model("compact-fwd"), data, orders=(2.0,), tolerances=tol)
    failed = {(m.item, m.metric): m.value for m in other.metrics if not m.passed}
    # the input shaft, behind the isolator, sees the stiffer stage (0.8 dB RMS over the run);
    # the crank, before it, hardly: the metric that should fail, fails, and only it
    assert list(failed) == [("input_shaft_speed order 2", "amplitude_db")]
    assert failed[("input_shaft_speed order 2", "amplitude_db")] > 2 * tol.amplitude_db
    # at the command line: exit 3 for the wrong model
    args = ["--test", str(path), "--orders", "2", "--tol", "amplitude_db=0.3"]
    status = main(["validate", "compact-fwd", *args])
    assert status == 3
    assert "FAIL" in capsys.readouterr().out


def test_frf_validation_tells_a_20_percent_stiffness_change(tmp_path):
    # A synthetic FRF input-shaft speed / engine torque at drive-3 (2 % noise: 0.17 dB RMS) of
    # the model whose main isolator stage is 20 % stiffer, against both models with the FRF
    # tolerance at three times the noise
    from torsionkit.datasets.validation import Tolerances, validate
    from torsionkit.linear import linearize
    from torsionkit.linear.frequency import frequency_response
    from torsionkit.toolkit import read_model

    stiff = read_model(str(_variant(tmp_path, "compact-fwd-stiff", *_STIFF_STAGE)))
    f = np.geomspace(2.0, 200.0, 400)
    frf = frequency_response(linearize(stiff, "drive-3"), ["engine"], ["input_shaft.speed"], f)
    rng = np.random.default_rng(11)
    h = frf.response[0, 0] * (1 + 0.02 * rng.standard_normal(f.size))
    meta = {"input": "engine", "output": "input_shaft.speed", "op": "drive-3"}
    units = {"frequency": "Hz", "response": "rad/s/(N*m)"}
    data = TestData("frf", pd.DataFrame({"frequency": f, "response": h}), units, meta, "frf")
    tol = Tolerances(frf_db=0.5)
    assert validate(stiff, data, tolerances=tol).passed
    other = validate(read_model("compact-fwd"), data, tolerances=tol)
    failed = {m.metric: m.value for m in other.metrics if not m.passed}
    # the magnitude above the isolator mode differs by 1 dB RMS; the dominant peak stays
    # within one frequency step (1.2 %) of the test's, inside the 3 % resonance tolerance
    assert list(failed) == ["frf_db"]
    assert failed["frf_db"] > 2 * tol.frf_db


def test_the_file_variants_table_names_tests_that_exist():
    text = DOCS.read_text(encoding="utf-8")
    table = text.split("### Files as test systems write them")[1].split("\n\n")[2]
    named = set(re.findall(r"`(test_\w+)", table))
    assert len(named) >= 9  # one per variant row, the CSV-by-pandas test twice
    assert named <= {n for n in globals() if n.startswith("test_")}
