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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from torsionkit.datasets.channels import canonical, kind_of, suggestion
from torsionkit.datasets.testdata import RawColumn, TestData, build_test_data, is_extra_channel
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


# --------------------------------------------------------------------------------------- MDF
#: Channel names of ASAM MDF4 bus logging's raw frames (decoded signals are in their own groups).
_BUS_FRAMES = ("CAN_DataFrame", "CAN_RemoteFrame", "CAN_ErrorFrame", "LIN_Frame", "FLX_Frame",
               "ETH_Frame", "MOST_")  # fmt: skip


@dataclass
class _Channel:
    """A channel with its own time stamps, before it goes onto the common time base."""

    name: str
    unit: str
    time: np.ndarray
    values: np.ndarray
    group: object
    extra: bool


def read_mdf(path: str | Path) -> TestData:
    """Read an ASAM MDF4 or MDF3 file (asammdf), every group onto one time base.

    The time base is the fastest group holding a torsional channel; other groups are
    interpolated onto it (extra channels: linearly, integers and text held from their last
    sample, missing outside their own time span). Raw values are converted by the file's
    conversions (physical values); value-to-text conversions give text channels. The raw frames
    of bus logging (``CAN_DataFrame`` ...) and array channels are skipped, and said so.
    """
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
        signals = list(mdf.iter_channels())
    except Exception as exc:  # asammdf's assorted errors of damaged blocks
        raise _unreadable(source, "MDF", exc) from None
    finally:
        mdf.close()
    meta = _metadata_lines(text)
    found, skipped = [], []
    for s in signals:
        samples = np.asarray(s.samples)
        if s.name.startswith(_BUS_FRAMES) or samples.dtype.kind not in "fiuSUO":
            skipped.append(s.name)
            continue
        if samples.ndim != 1:
            skipped.append(f"{s.name} (an array per time stamp)")
            continue
        if samples.dtype.kind in "SO":
            samples = np.array([_text(v) for v in samples], dtype=object)
        unit = s.unit or ""
        extra = is_extra_channel(s.name, unit, meta)
        group = getattr(s, "group_index", None)
        found.append(_Channel(s.name, unit, np.asarray(s.timestamps, float), samples, group, extra))
    if not any(c.values.dtype.kind in "fiu" for c in found):
        raise DataError(source, [Problem("", "no numeric channels")])
    notes = (
        [f"skipped (bus frames or arrays, not signals): {', '.join(skipped)}"] if skipped else []
    )
    return _on_one_time_base(found, meta, source, notes)


def _text(value) -> str:
    return value.decode("latin-1").strip("\0 ") if isinstance(value, bytes) else str(value)


def _on_one_time_base(
    found: list[_Channel], meta: dict[str, str], source: str, notes: list[str]
) -> TestData:
    """Check each channel's time stamps, put every channel on one time base, build the data.

    Torsional channels need strictly increasing time stamps; an extra channel's repeated or
    decreasing stamps are dropped (bus signals), and said so.
    """
    problems = []
    kept = []
    for c in found:
        if c.time.shape != c.values.shape:
            problems.append(
                Problem(f"channel {c.name!r}", "not one value per time stamp", c.values.shape)
            )
            continue
        if c.values.size == 0:
            if not c.extra:
                problems.append(Problem(f"channel {c.name!r}", "no samples"))
            continue
        steps = np.diff(c.time)
        if not np.all(steps > 0):
            if not c.extra or not np.all(np.isfinite(c.time)):
                i = int(np.flatnonzero(~(steps > 0))[0]) + 1
                problems.append(
                    Problem(f"channel {c.name!r} sample {i}", "time stamps must increase strictly")
                )
                continue
            keep = np.concatenate([[True], c.time[1:] > np.maximum.accumulate(c.time[:-1])])
            notes.append(
                f"channel {c.name!r}: {int((~keep).sum())} samples out of time order dropped"
            )
            c = _Channel(c.name, c.unit, c.time[keep], c.values[keep], c.group, c.extra)
        kept.append(c)
    if problems:
        raise DataError(source, problems)
    candidates = [c for c in kept if not c.extra and c.values.dtype.kind in "fiu"] or [
        c for c in kept if c.values.dtype.kind in "fiu"
    ]
    if not candidates:
        raise DataError(source, [Problem("", "no numeric channels with samples")])
    base_channel = max(candidates, key=lambda c: (_rate(c.time), c.time.size))
    base = base_channel.time
    names: dict[str, int] = {}
    columns = []
    resampled = []
    for c in kept:
        name = c.name
        if name in names and c.extra:  # the same signal name in two groups (bus messages)
            names[name] += 1
            name = f"{name}_{names[name]}"
            notes.append(f"channel {c.name!r} of group {c.group} renamed {name!r} (name taken)")
        names.setdefault(name, 1)
        same = c.time.size == base.size and np.array_equal(c.time, base)
        values = c.values if same else _resample(c, base)
        if not same:
            resampled.append(name)
        columns.append((name, c.unit, values))
    if resampled:
        notes.append(
            f"on the time base of channel {base_channel.name!r} ({_rate(base):.6g} Hz), "
            f"interpolated: {', '.join(resampled)}"
        )
    data = build_test_data(_time_columns(base, columns), meta, source)
    return replace(data, notes=(*notes, *data.notes))


def _rate(time: np.ndarray) -> float:
    span = float(time[-1] - time[0]) if time.size > 1 else 0.0
    return (time.size - 1) / span if span > 0 else 0.0


def _resample(c: _Channel, base: np.ndarray) -> np.ndarray:
    """Channel ``c`` at the times ``base``: linear (held at the ends for torsional channels)."""
    if not c.extra:
        return np.interp(base, c.time, c.values.astype(float))
    inside = (base >= c.time[0]) & (base <= c.time[-1])
    if c.values.dtype.kind in "iuO":  # integers (states, counters) and text: held
        index = np.clip(np.searchsorted(c.time, base, side="right") - 1, 0, c.time.size - 1)
        held = c.values[index]
        if held.dtype == object:
            return np.where(inside, held, "").astype(object)
        return np.where(inside, held.astype(float), np.nan)
    return np.where(inside, np.interp(base, c.time, c.values.astype(float)), np.nan)


def write_mdf(data: TestData, path: str | Path) -> Path:
    """Write a time history as an MDF4 file (one group, SI units), atomically."""
    asammdf = _require("asammdf", str(path))
    _need_time_history(data, path)
    mdf = asammdf.MDF(version="4.10")
    time = data["time"]
    signals = [
        asammdf.Signal(samples=data[c], timestamps=time, name=c, unit=unit or "")
        for c, unit in _numeric_channels(data)
    ]
    mdf.append(signals, comment="torsionkit test data")
    mdf.header.comment = "\n".join(f"{k}: {v}" for k, v in _with_kind(data).items())
    return _save_via_scratch(path, lambda tmp: mdf.save(tmp, overwrite=True))


# --------------------------------------------------------------------------------------- TDMS
def read_tdms(path: str | Path, group: str | None = None) -> TestData:
    """Read an NI TDMS file (npTDMS): the channels of one group.

    The group is ``group`` (its name), else the first group with channels. Time comes from a
    ``time`` channel (seconds, or time stamps: seconds from the first) or each channel's
    waveform properties ``wf_start_offset`` and ``wf_increment``; channels of different timing
    go onto the fastest torsional channel's time base (see :func:`read_mdf`). Metadata: the root
    object's properties, then the group's.
    """
    source = str(path)
    nptdms = _require("nptdms", source)
    _check_file(path, source)
    try:
        tdms = nptdms.TdmsFile.read(str(path))
        meta = {str(k): str(v) for k, v in tdms.properties.items() if k != "name"}
        groups = tdms.groups()
        names = [g.name for g in groups]
        if group is not None:
            if group not in names:
                raise DataError(
                    source,
                    [
                        Problem(
                            "option 'group'",
                            f"no such group; the file's groups are {names}"
                            + suggestion(group, names),
                            group,
                        )
                    ],
                )
            chosen = groups[names.index(group)]
        else:
            chosen = next((g for g in groups if g.channels()), groups[0] if groups else None)
        notes = []
        if chosen is not None:
            meta.update({str(k): str(v) for k, v in chosen.properties.items() if k != "name"})
            if len(groups) > 1:
                notes.append(f"group {chosen.name!r} of the file's groups {names}")
        columns = chosen.channels() if chosen is not None else []
        found = [
            (c.name, str(c.properties.get("unit_string", "")), c[:], dict(c.properties))
            for c in columns
        ]
    except DataError:
        raise
    except Exception as exc:  # npTDMS's assorted errors of damaged segments
        raise _unreadable(source, "TDMS", exc) from None
    if not found:
        raise DataError(source, [Problem("", "no channels")])
    names = [name for name, *_ in found]
    lower = {n.lower() for n in names}
    time_history = meta.get("kind", "time-history") == "time-history" and not (
        lower & {"frequency", "angle", "speed"}
    )
    if not time_history:
        raw = [_column(name, unit, values) for name, unit, values, _ in found]
        return _with_notes(build_test_data(raw, meta, source), notes)
    if "time" in lower:
        k = [n.lower() for n in names].index("time")
        name, unit, values, _ = found.pop(k)
        if np.asarray(values).dtype.kind == "M":  # time stamps: seconds from the first
            stamps = np.asarray(values).astype("datetime64[ns]").astype(np.int64)
            values, unit = (stamps - stamps[0]) * 1e-9, "s"
        raw = [_column("time", unit, values)]
        raw += [_column(n, u, v) for n, u, v, _ in found]
        return _with_notes(build_test_data(raw, meta, source), notes)
    channels = []
    first = _waveform_timing(source, found[0][0], found[0][3])
    for name, unit, values, props in found:  # a channel without timing: the first one's
        dt, t0 = _waveform_timing(source, name, props) if "wf_increment" in props else first
        values = np.asarray(values)
        if values.dtype.kind not in "fiu":
            values = np.array([_text(v) for v in values], dtype=object)
        extra = is_extra_channel(name, unit, meta)
        channels.append(_Channel(name, unit, t0 + dt * np.arange(values.size), values, None, extra))
    timing = {(c.time.size, c.time[0] if c.time.size else 0.0, _rate(c.time)) for c in channels}
    if len(timing) == 1:  # one waveform timing: no resampling
        raw = [RawColumn("time", "s", channels[0].time)]
        raw += [_column(c.name, c.unit, c.values) for c in channels]
        return _with_notes(build_test_data(raw, meta, source), notes)
    return _on_one_time_base(channels, meta, source, notes)


def _waveform_timing(source: str, name: str, props: dict) -> tuple[float, float]:
    """``wf_increment`` [s] and ``wf_start_offset`` [s] of channel ``name``."""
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
                source, [Problem(f"channel {name!r} property {key!r}", "not a valid time", text)]
            )
    return timing[0], timing[1]


def _with_notes(data: TestData, notes: list[str]) -> TestData:
    return replace(data, notes=(*notes, *data.notes)) if notes else data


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
    """Write a time history (one record per channel) or an FRF as ASCII UFF 58, atomically."""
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
            record(c, unit, data[c].astype(float), data["time"], False)
            for c, unit in _numeric_channels(data)
        ]
    return _save_via_scratch(path, lambda tmp: pyuff.UFF(tmp).write_sets(sets, mode="overwrite"))


# --------------------------------------------------------------------------------------- helpers
def _with_kind(data: TestData) -> dict[str, str]:
    meta = {"kind": data.kind}
    meta.update({k: v for k, v in data.metadata.items() if k != "kind"})
    return meta


def _numeric_channels(data: TestData) -> list[tuple[str, str | None]]:
    """(name, SI unit) of the channels of a time history with numbers, the extra ones last."""
    out = [(c, data.units[c]) for c in data.channels if data.units[c] is not None]
    return out + [(c, u) for c, u in data.extra_units.items() if u is not None]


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
