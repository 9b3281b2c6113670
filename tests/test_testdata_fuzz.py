"""Property-based tests of the test-data readers: any input is read, or refused by a DataError.

Random bytes, CSV text from a grammar of metadata, headers, units and numbers, gzip of it (whole,
truncated, damaged) and damaged MDF4 / TDMS / UFF 58 files go through the public reader
:func:`read_test_data`; what it reads as a time history goes on to the order tracking. Every
exception other than torsionkit's own error types fails, and so does a numpy RuntimeWarning.
Seeded (``derandomize``) and bounded for CI: a few seconds per test on one core.
"""

import contextlib
import functools
import gzip
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torsionkit.datasets.analysis import measured_orders
from torsionkit.datasets.readers import read_test_data, write_test_data
from torsionkit.datasets.testdata import TestData
from torsionkit.errors import DataError, TorsionkitError

# an exception in a destructor (asammdf's of a half-opened file) prints a traceback: a failure
pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")

FUZZ = settings(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

NAMES = [
    "time", "t", "Time", "zeit", "engine_speed", "Engine Speed", "engine rpm", "n_mot",
    "input_shaft_speed", "speed", "rpm", "order", "amplitude", "amp", "phase", "angle",
    "torque", "moment", "branch", "direction", "frequency", "f", "real", "imag", "magnitude",
    "crank_angle", "engine_encoder", "gear_tacho", "crank_torque", "isolator_angle",
    "oil_temp", "signal", "coherence", "", " ", "tme", "x.y-z", "é", "a b",
    "Vehicle Speed", "Zeit", "Drehzahl Motor", "Zeit (s)", "n_mot (1/min)",
]  # fmt: skip
UNITS = [
    None, "", "s", "ms", "rpm", "rad/s", "deg", "rad", "N*m", "N·m", "Hz", "V", "mV", "degC",
    "degF", "delta_degC", "K", "dB", "kg", "furlong", "1/0", "rpm**", "%", "percent", "()",
    "nan", "3", "m/s", "1/min", "kN*m", "1e300 N*m", "0*V", "degC/s", "µs", " rpm ",
    "Nm", "U/min", "min-1", "°C", "° C", "km/h", "-", "°KW", "N.m", "1/s",
]  # fmt: skip
NUMBERS = [
    "0", "1", "-1", "0.5", "1000", "1e3", "1e-300", "1e300", "1e400", "-1e400", "nan", "NaN",
    "inf", "-inf", "", " ", "abc", "1,5", "0x10", "loading", "unloading", "up", "sideways",
    '"', '"1"', "'", "#", "1 000", "٣", "1e", "--1", "+2", ".5", "5.", "1_000",
    "1.234,5", "1,234.5", "0,5", "1'000", ",5", "1.000.000", "N",
]  # fmt: skip
META_KEYS = [
    "kind", "amplitude", "signal", "order", "input", "output", "provenance", "maneuver",
    "engine_encoder_teeth", "engine_encoder_missing", "engine_encoder_hysteresis", "op",
    "decimal", "thousands", "encoding", "frequency_as_speed", "extra_channels",
]  # fmt: skip
META_VALUES = [
    "time-history", "order-cut", "torsion-curve", "frf", "nonsense", "peak", "rms",
    "peak-peak", "sum", "2", "0", "-1", "nan", "inf", "engine_speed", "crank_torque", "60",
    "2.5", "-1 V", "", "synthetic", "engine", "input_shaft.speed", ",", ".", "latin-1",
    "klingon", "radians", "refuse", "engine_speed, oil_temp", "2,5 V",
]  # fmt: skip


def _assert_read_or_refused(path: Path) -> None:
    """Read ``path``: a TestData, or a torsionkit error (a DataError naming the file)."""
    refused = None
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            data = read_test_data(path)
        except TorsionkitError as exc:
            refused = exc
        else:
            assert isinstance(data, TestData)
            assert len(data.table) >= 2
            for column, unit in data.units.items():
                if unit is not None and column != "order":  # an order cut's sum: NaN
                    assert np.all(np.isfinite(data.table[column].to_numpy()))
            if data.kind == "time-history":
                with contextlib.suppress(TorsionkitError):
                    measured_orders(data, (2.0, 0.5))
    if isinstance(refused, DataError):
        assert str(path) in str(refused)


def _write(folder: str, name: str, content: bytes) -> Path:
    path = Path(folder) / name
    path.write_bytes(content)
    return path


#: Files of each kind that read: (metadata, header, column of values per row index i of n).
KINDS = {
    "time-history": (
        [],
        ["time [s]", "engine_speed [rpm]", "crank_torque [N*m]", "isolator_angle [deg]"],
        lambda i, n: [i * 1e-3, 6000 + 100 * math.sin(i), math.sin(0.6 * i), 0.1 * i / n],
    ),
    "encoder": (
        ["engine_encoder_teeth: 12", "engine_encoder_missing: 0"],
        ["time [s]", "engine_encoder [V]", "crank_torque [N*m]"],
        lambda i, n: [i * 1e-4, 5.0 * (i % 5 < 2), math.cos(0.3 * i)],
    ),
    "order-cut": (
        ["signal: crank_torque", "amplitude: rms"],
        ["speed [rpm]", "order", "amplitude [N*m]"],
        lambda i, n: [1000 + 50 * i, 2, 10 + i],
    ),
    "torsion-curve": (
        [],
        ["angle [deg]", "torque [N*m]", "branch"],
        lambda i, n: [min(i, n - i), 8 * min(i, n - i), "loading" if i < n / 2 else "unloading"],
    ),
    "frf": (
        ["input: engine", "output: input_shaft.speed"],
        ["frequency [Hz]", "real", "imag"],
        lambda i, n: [1 + i, 1 / (1 + i), -0.1 * i],
    ),
}


@st.composite
def csv_texts(draw) -> str:
    """Build CSV test-data text: a readable file of some kind, then edits.

    Edits of its metadata, header (names, units), cells, rows (widths, blank lines, one dropped),
    columns (one twice), delimiter and line endings.
    """
    meta, header, row = KINDS[draw(st.sampled_from(sorted(KINDS)))]
    meta, header = [f"# {m}" for m in meta], list(header)
    n = draw(st.sampled_from([1, 2, 3, 8, 40, 400]))
    rows = [[f"{v:.9g}" if isinstance(v, float | int) else v for v in row(i, n)] for i in range(n)]
    for _ in range(draw(st.integers(0, 2))):  # metadata edits
        key, value = draw(st.sampled_from(META_KEYS)), draw(st.sampled_from(META_VALUES))
        meta.append(f"# {key}{draw(st.sampled_from([': ', '=', ' ']))}{value}")
    for _ in range(draw(st.integers(0, 2))):  # header edits: a name, a unit or both
        k = draw(st.integers(0, len(header) - 1))
        name, _, unit = header[k].partition(" [")
        if draw(st.booleans()):
            name = draw(st.sampled_from(NAMES))
        if draw(st.booleans()):
            unit = draw(st.sampled_from(UNITS))
            unit = None if unit is None else unit + "]"
        header[k] = name if not unit else f"{name} [{unit}"
    for _ in range(draw(st.integers(0, 3))):  # cell edits
        r, c = draw(st.integers(0, n - 1)), draw(st.integers(0, len(header) - 1))
        rows[r][c] = draw(st.sampled_from(NUMBERS))
    lines = [*meta, None, *rows]
    for _ in range(draw(st.integers(0, 2))):  # structural edits of the rows
        r = draw(st.integers(len(meta) + 1, len(lines) - 1)) if n else len(lines) - 1
        edit = draw(st.sampled_from(["blank", "drop field", "add field", "drop row", "dup col"]))
        if edit == "blank":
            lines.insert(r, [])
        elif edit == "drop field" and lines[r]:
            lines[r] = lines[r][:-1]
        elif edit == "add field" and lines[r] is not None:
            lines[r] = [*lines[r], "1"]
        elif edit == "drop row" and len(lines) > len(meta) + 2:
            del lines[r]
        elif edit == "dup col":
            header.append(header[0])
    delimiter = draw(st.sampled_from([",", ",", ";", "\t"]))
    text = [delimiter.join(header) if x is None else x for x in lines]
    text = [x if isinstance(x, str) else delimiter.join(x) for x in text]
    ending = draw(st.sampled_from(["\n", "\n", "\r\n", "\r"]))
    return ending.join(text) + draw(st.sampled_from(["", ending, ending * 2]))


@settings(FUZZ, max_examples=200)
@given(content=st.binary(max_size=400), suffix=st.sampled_from([".csv", ".csv.gz", ".txt"]))
def test_random_bytes_are_read_or_refused(content, suffix):
    with tempfile.TemporaryDirectory() as folder:
        _assert_read_or_refused(_write(folder, f"random{suffix}", content))


@settings(FUZZ, max_examples=400)
@given(
    text=csv_texts(),
    encoding=st.sampled_from(["utf-8"] * 6 + ["utf-8-sig", "utf-16", "cp1252", "latin-1"]),
)
def test_grammar_csv_is_read_or_refused(text, encoding):
    with tempfile.TemporaryDirectory() as folder:
        _assert_read_or_refused(_write(folder, "grammar.csv", text.encode(encoding, "replace")))


@settings(FUZZ, max_examples=150)
@given(text=csv_texts(), cut=st.floats(0.0, 1.0), flips=st.lists(st.integers(0, 10**6), max_size=3))
def test_gzip_whole_truncated_or_damaged_is_read_or_refused(text, cut, flips):
    packed = bytearray(gzip.compress(text.encode("utf-8"), mtime=0))
    if cut < 0.5:
        packed = packed[: int(len(packed) * 2 * cut)]
    for position in flips:
        if packed:
            packed[position % len(packed)] ^= 0x5A
    with tempfile.TemporaryDirectory() as folder:
        _assert_read_or_refused(_write(folder, "packed.csv.gz", bytes(packed)))


@functools.cache
def _good_files() -> dict[str, bytes]:
    """Return a small time history written as MDF4, TDMS and UFF 58, and a TDMS torsion curve."""
    t = np.linspace(0.0, 0.2, 41)
    frame = pd.DataFrame({"time": t, "engine_speed": 100 + 5 * t, "crank_torque": np.sin(t)})
    units = {"time": "s", "engine_speed": "rad/s", "crank_torque": "N*m"}
    data = TestData("time-history", frame, units, {"maneuver": "runup-3"}, "memory")
    angle = np.array([0.0, 0.01, 0.02, 0.01, 0.0])
    curve = TestData(
        "torsion-curve",
        pd.DataFrame(
            {"angle": angle, "torque": 50 * angle, "branch": ["loading"] * 3 + ["unloading"] * 2}
        ),
        {"angle": "rad", "torque": "N*m", "branch": None},
        {},
        "memory",
    )
    out = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, what in (
            ("run.mf4", data),
            ("run.tdms", data),
            ("run.uff", data),
            ("curve.tdms", curve),
        ):
            out[name] = write_test_data(what, Path(folder) / name).read_bytes()
    return out


@settings(FUZZ, max_examples=120)
@given(
    name=st.sampled_from(["run.mf4", "run.tdms", "run.uff", "curve.tdms"]),
    cut=st.floats(0.0, 1.0),
    edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=6),
    junk=st.binary(max_size=40),
)
def test_damaged_binary_formats_are_read_or_refused(name, cut, edits, junk):
    content = bytearray(_good_files()[name])
    if cut < 0.3:
        content = content[: max(1, int(len(content) * cut / 0.3))]
    for position, value in edits:
        content[position % len(content)] = value
    if junk and cut > 0.9:
        content[len(content) // 2 : len(content) // 2] = junk
    with tempfile.TemporaryDirectory() as folder:
        _assert_read_or_refused(_write(folder, name, bytes(content)))


@settings(FUZZ, max_examples=60)
@given(content=st.binary(max_size=300), suffix=st.sampled_from([".mf4", ".tdms", ".uff", ".unv"]))
def test_random_bytes_as_binary_formats_are_read_or_refused(content, suffix):
    with tempfile.TemporaryDirectory() as folder:
        _assert_read_or_refused(_write(folder, f"random{suffix}", content))


def test_the_grammar_reaches_valid_files():
    """Unedited, each template of the grammar is a readable file: the fuzz gets past the reader."""
    for kind, (meta, header, row) in KINDS.items():
        lines = [f"# {m}" for m in meta] + [",".join(header)]
        lines += [",".join(str(v) for v in row(i, 400)) for i in range(400)]
        with tempfile.TemporaryDirectory() as folder:
            data = read_test_data(_write(folder, "ok.csv", "\n".join(lines).encode()))
        assert data.kind == ("time-history" if kind == "encoder" else kind)
        if data.kind == "time-history":
            assert measured_orders(data, (2.0,)).tracked
