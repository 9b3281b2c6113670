"""Measurement files of NVH test systems: ASAM MDF4, UFF 58 and NI TDMS (optional extras).

Install with ``pip install torsionkit[formats]`` (asammdf, pyuff, npTDMS). Each reader hands its
channels to :func:`~torsionkit.datasets.testdata.build_test_data`, so renaming, unit conversion and
checks are those of the CSV format; problems name the channel and the sample index.

Metadata travel as ``key: value`` lines: in the MDF4 header comment, in the TDMS root object's
properties, and in the UFF 58 records' ID lines 2-5 (80 characters each, so long values are cut).
"""

from __future__ import annotations

import gc
import importlib
import math
import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

from torsionkit.datasets.channels import canonical, kind_of
from torsionkit.datasets.testdata import RawColumn, TestData, build_test_data
from torsionkit.errors import DataError, Problem

_EXTRA = {"asammdf": "asammdf", "pyuff": "pyuff", "nptdms": "npTDMS"}


def _require(module: str, source: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        raise DataError(
            source,
            [
                Problem(
                    "",
                    f"reading this format needs the optional package {_EXTRA[module]!r}: "
                    "pip install 'torsionkit[formats]'",
                )
            ],
        ) from None


def _metadata_lines(text: str) -> dict[str, str]:
    meta = {}
    for line in text.splitlines():
        if ":" in line:
            key, value = line.split(":", 1)
            if key.strip():
                meta[key.strip().lower()] = value.strip()
    return meta


def _time_columns(time, channels: list[tuple[str, str, np.ndarray]]) -> list[RawColumn]:
    raw = [_column("time", "s", time)]
    raw += [_column(name, unit, values) for name, unit, values in channels]
    return raw


def _column(name: str, unit: str, values) -> RawColumn:
    """Return a channel as a raw column: text, or numbers (the unreadable entries noted)."""
    values = np.asarray(values)
    if kind_of(canonical(name)) is None:
        return RawColumn(name, unit, np.array([str(v) for v in values], dtype=object))
    if values.dtype.kind in "biuf":
        return RawColumn(name, unit, values.astype(float))
    text = pd.Series(values.astype(str), dtype=object).str.strip()
    numbers = pd.to_numeric(text.where(text != "", "nan"), errors="coerce").to_numpy(float)
    bad = np.flatnonzero(np.isnan(numbers) & ~text.str.lower().isin(["", "nan"]).to_numpy())
    return RawColumn(name, unit, numbers if bad.size == 0 else text.to_numpy(object), bad)


def _unreadable(source: str, what: str, exc: Exception) -> DataError:
    detail = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
    why = f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
    return DataError(source, [Problem("", f"not a readable {what} file ({why})")])


def _collect_quietly() -> None:
    """Collect the garbage of a failed read; asammdf's ``__del__`` of a half-opened file raises."""
    hook = sys.unraisablehook
    sys.unraisablehook = lambda _: None
    try:
        gc.collect()
    finally:
        sys.unraisablehook = hook


def _check_file(path: str | Path, source: str) -> None:
    path = Path(path)
    if not path.exists():
        raise DataError(source, [Problem("", "no such file")])
    if not path.is_file():
        raise DataError(source, [Problem("", "not a file (a directory?)")])
    if path.stat().st_size == 0:
        raise DataError(source, [Problem("", "the file is empty")])


# --------------------------------------------------------------------------------------- MDF4
def read_mdf(path: str | Path) -> TestData:
    """Read an ASAM MDF4 file (asammdf): every channel on the densest group's time base."""
    source = str(path)
    asammdf = _require("asammdf", source)
    _check_file(path, source)
    try:
        mdf = asammdf.MDF(str(path))
    except Exception as exc:
        failed = _unreadable(source, "MDF", exc)
    else:
        failed = None
    if failed is not None:
        _collect_quietly()
        raise failed
    try:
        comment = mdf.header.comment or ""
        try:
            text = ET.fromstring(comment).findtext("TX") or ""
        except ET.ParseError:
            text = comment
        signals = [s for s in mdf.iter_channels() if s.samples.dtype.kind in "fiu"]
    except Exception as exc:  # asammdf's assorted errors of damaged blocks
        raise _unreadable(source, "MDF", exc) from None
    finally:
        mdf.close()
    if not signals:
        raise DataError(source, [Problem("", "no numeric channels")])
    problems = []
    for s in signals:
        if s.samples.ndim != 1 or s.timestamps.shape != s.samples.shape:
            problems.append(
                Problem(f"channel {s.name!r}", "not one value per time stamp", s.samples.shape)
            )
        elif s.samples.size == 0:
            problems.append(Problem(f"channel {s.name!r}", "no samples"))
        elif not np.all(np.diff(s.timestamps) > 0):
            i = int(np.flatnonzero(np.diff(s.timestamps) <= 0)[0]) + 1
            problems.append(
                Problem(f"channel {s.name!r} sample {i}", "time stamps must increase strictly")
            )
    if problems:
        raise DataError(source, problems)
    base = max(signals, key=lambda s: s.timestamps.size).timestamps
    channels = []
    for s in signals:
        values = s.samples.astype(float)
        if s.timestamps.size != base.size or not np.array_equal(s.timestamps, base):
            values = np.interp(base, s.timestamps, values)
        channels.append((s.name, s.unit or "", values))
    return build_test_data(_time_columns(base, channels), _metadata_lines(text), source)


def write_mdf(data: TestData, path: str | Path) -> Path:
    """Write a time history as an MDF4 file (one group, SI units), atomically."""
    asammdf = _require("asammdf", str(path))
    _need_time_history(data, path)
    mdf = asammdf.MDF(version="4.10")
    time = data["time"]
    signals = [
        asammdf.Signal(samples=data[c], timestamps=time, name=c, unit=data.units[c] or "")
        for c in data.channels
    ]
    mdf.append(signals, comment="torsionkit test data")
    mdf.header.comment = "\n".join(f"{k}: {v}" for k, v in _with_kind(data).items())
    return _save_via_scratch(path, lambda tmp: mdf.save(tmp, overwrite=True))


# --------------------------------------------------------------------------------------- TDMS
def read_tdms(path: str | Path) -> TestData:
    """Read an NI TDMS file (npTDMS): the first group's channels.

    Time comes from a ``time`` channel or the waveform properties ``wf_start_offset`` and
    ``wf_increment``.
    """
    source = str(path)
    nptdms = _require("nptdms", source)
    _check_file(path, source)
    try:
        tdms = nptdms.TdmsFile.read(str(path))
        meta = {str(k): str(v) for k, v in tdms.properties.items() if k != "name"}
        groups = tdms.groups()
        columns = groups[0].channels() if groups else []
        found = [
            (c.name, str(c.properties.get("unit_string", "")), c[:], dict(c.properties))
            for c in columns
        ]
    except Exception as exc:  # npTDMS's assorted errors of damaged segments
        raise _unreadable(source, "TDMS", exc) from None
    if not found:
        raise DataError(source, [Problem("", "no channels")])
    raw = [_column(name, unit, values) for name, unit, values, _ in found]
    names = [name for name, *_ in found]
    time_history = meta.get("kind", "time-history") == "time-history" and not (
        {n.lower() for n in names} & {"frequency", "angle", "speed"}
    )
    if time_history and "time" not in {n.lower() for n in names}:
        first, _, values, props = found[0]
        if "wf_increment" not in props:
            raise DataError(
                source,
                [Problem("channels", "no 'time' channel and no waveform timing (wf_increment)")],
            )
        timing = []
        for key, default in (("wf_increment", None), ("wf_start_offset", 0.0)):
            text = props.get(key, default)
            try:
                timing.append(float(text))
            except (TypeError, ValueError):
                timing.append(math.nan)
            if not math.isfinite(timing[-1]) or (key == "wf_increment" and timing[-1] <= 0):
                raise DataError(
                    source,
                    [Problem(f"channel {first!r} property {key!r}", "not a valid time", text)],
                )
        dt, t0 = timing
        raw.insert(0, RawColumn("time", "s", t0 + dt * np.arange(len(values))))
    return build_test_data(raw, meta, source)


def write_tdms(data: TestData, path: str | Path) -> Path:
    """Write ``data`` as a TDMS file (group ``data``, SI units in ``unit_string``), atomically."""
    nptdms = _require("nptdms", str(path))
    meta = {k: str(v) for k, v in _with_kind(data).items()}
    objects = [nptdms.RootObject(properties=meta), nptdms.GroupObject("data")]
    skip = {"order"} if data.kind == "order-cut" and data.metadata.get("order") else set()
    for name, label, values in data.columns_for_writing():
        if name in skip:  # the order given once in the metadata
            continue
        if label is None:
            values = values.astype(str)
        props = {} if label is None else {"unit_string": label}
        objects.append(nptdms.ChannelObject("data", name, values, properties=props))

    def write(tmp):
        with nptdms.TdmsWriter(tmp) as writer:
            writer.write_segment(objects)

    return _save_via_scratch(path, write)


# --------------------------------------------------------------------------------------- UFF 58
_FUNC_KIND = {1: "time-history", 4: "frf"}


def read_uff(path: str | Path) -> TestData:
    """Read UFF 58 records (pyuff): time responses, or one frequency response function.

    Time responses (function type 1) share one time base; an FRF (type 4) is named
    ``output/input`` in its ID line 1. ASCII UFF 58 holds 12 significant digits of the
    ordinates and of real abscissae, 6 of the abscissae of complex (FRF) records.
    """
    source = str(path)
    pyuff = _require("pyuff", source)
    _check_file(path, source)
    try:
        sets = pyuff.UFF(str(path)).read_sets()
        sets = [sets] if isinstance(sets, dict) else list(sets)
        records = [s for s in sets if s.get("type") == 58]
        for rec in records:
            rec["x"] = np.asarray(rec["x"], float).ravel()
            rec["data"] = np.asarray(rec["data"]).ravel()
    except Exception as exc:  # pyuff's assorted errors of damaged records
        raise _unreadable(source, "UFF", exc) from None
    if not records:
        raise DataError(source, [Problem("", "no UFF 58 (function) records")])
    meta: dict[str, str] = {}
    for line in (str(records[0].get(f"id{k}", "")) for k in (2, 3, 4, 5)):
        if "=" in line:
            key, value = line.split("=", 1)
            meta[key.strip().lower()] = value.strip()
    func = records[0].get("func_type", 1)
    kind = _FUNC_KIND.get(func) if isinstance(func, int | float | np.number) else None
    if kind is None:
        raise DataError(
            source, [Problem("record 1 > func_type", "only types 1 (time) and 4 (FRF)", func)]
        )
    meta.setdefault("kind", kind)
    first = records[0]
    x = first["x"]
    for k, rec in enumerate(records, start=1):
        if rec["x"].size == 0 or rec["x"].size != rec["data"].size:
            raise DataError(
                source,
                [
                    Problem(
                        f"record {k} ({rec.get('id1')})",
                        f"{rec['x'].size} abscissae for {rec['data'].size} values",
                    )
                ],
            )
    if kind == "frf":
        output, _, inp = str(first.get("id1", "")).partition("/")
        meta.setdefault("output", output.strip())
        meta.setdefault("input", inp.strip())
        data = first["data"].astype(complex)
        unit = str(first.get("ordinate_axis_units_lab", "")).strip()
        raw = [
            RawColumn("frequency", "Hz", x),
            RawColumn("real", unit, data.real.copy()),
            RawColumn("imag", unit, data.imag.copy()),
        ]
        return build_test_data(raw, meta, source)
    channels = []
    scale = max(1.0, float(np.max(np.abs(x)))) if np.all(np.isfinite(x)) else 1.0
    for k, rec in enumerate(records, start=1):
        xr = rec["x"]
        if xr.size != x.size or not np.allclose(xr, x, rtol=0, atol=1e-12 * scale):
            raise DataError(
                source, [Problem(f"record {k} ({rec.get('id1')})", "not on record 1's time base")]
            )
        if rec["data"].dtype.kind == "c":
            raise DataError(
                source,
                [Problem(f"record {k} ({rec.get('id1')})", "complex values in a time response")],
            )
        unit = str(rec.get("ordinate_axis_units_lab", "")).strip()
        channels.append((str(rec.get("id1", f"channel_{k}")).strip(), unit, rec["data"]))
    return build_test_data(_time_columns(x, channels), meta, source)


def write_uff(data: TestData, path: str | Path) -> Path:
    """Write a time history (one record per channel) or an FRF as binary UFF 58, atomically."""
    pyuff = _require("pyuff", str(path))
    meta = [f"{k}={v}"[:80] for k, v in _with_kind(data).items()][:4]
    ids = {f"id{k}": (meta[k - 2] if k - 2 < len(meta) else "") for k in (2, 3, 4, 5)}
    common = {
        "binary": 0,
        "load_case_id": 0,
        "rsp_ent_name": "torsionkit",
        "ref_ent_name": "torsionkit",
        "rsp_node": 1,
        "rsp_dir": 0,
        "ref_node": 0,
        "ref_dir": 0,
        "abscissa_spacing": 0,
        "abscissa_min": 0.0,
        "abscissa_inc": 0.0,
        "ordinate_spec_data_type": 0,
        "orddenom_spec_data_type": 0,
        "orddenom_axis_units_lab": "",
        "z_axis_spec_data_type": 0,
        "z_axis_axis_units_lab": "",
        **ids,
    }

    def record(name: str, unit: str, values, x, frf: bool) -> dict:
        return pyuff.prepare_58(
            id1=name,
            func_type=4 if frf else 1,
            ord_data_type=6 if frf else 4,
            num_pts=x.size,
            abscissa_spec_data_type=18 if frf else 17,
            abscissa_axis_units_lab="Hz" if frf else "s",
            ordinate_axis_units_lab=unit or "",
            data=values,
            x=x,
            **common,
        )

    if data.kind == "frf":
        name = f"{data.metadata['output']}/{data.metadata['input']}"
        sets = [
            record(
                name,
                data.units["response"],
                data["response"].astype(complex),
                data["frequency"],
                True,
            )
        ]
    else:
        _need_time_history(data, path)
        sets = [
            record(c, data.units[c], data[c].astype(float), data["time"], False)
            for c in data.channels
        ]
    return _save_via_scratch(path, lambda tmp: pyuff.UFF(tmp).write_sets(sets, mode="overwrite"))


# --------------------------------------------------------------------------------------- helpers
def _with_kind(data: TestData) -> dict[str, str]:
    meta = {"kind": data.kind}
    meta.update({k: v for k, v in data.metadata.items() if k != "kind"})
    return meta


def _need_time_history(data: TestData, path) -> None:
    if data.kind != "time-history":
        raise DataError(
            str(path), [Problem("", f"this format holds time histories, not {data.kind}")]
        )


def _save_via_scratch(path: str | Path, save) -> Path:
    """Let ``save`` write a scratch file beside ``path``, then rename it into place atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scratch = path.with_name(f".{path.name}.partial{path.suffix}")
    try:
        save(str(scratch))
        os.replace(scratch, path)
    finally:
        scratch.unlink(missing_ok=True)
    return path
