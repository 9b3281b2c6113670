"""The CSV test-data format: ``# key: value`` metadata lines, a ``name [unit]`` header, rows.

Example (docs/test-data.md)::

    # kind: time-history
    # provenance: measured, chassis dyno 2026-03-02
    # maneuver: drive-sweep-3
    time [s],engine_speed [rpm],input_shaft_speed [rpm]
    0.000,1000.2,1001.0

Commas, semicolons or tabs separate the fields; ``.csv.gz`` files are read and written gzipped.
"""

from __future__ import annotations

import csv
import gzip
import io
from pathlib import Path

import numpy as np
import pandas as pd

from torsionkit.datasets import channels
from torsionkit.datasets.testdata import RawColumn, TestData, build_test_data
from torsionkit.errors import DataError, Problem
from torsionkit.toolkit import units
from torsionkit.toolkit.outputs import write_bytes_atomic


def _read_bytes(path: Path, shown: str) -> bytes:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DataError(shown, [Problem("", "no such file")]) from None
    except OSError as exc:
        raise DataError(shown, [Problem("", f"cannot read the file: {exc.strerror}")]) from None
    if path.name.endswith(".gz"):
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError):
            raise DataError(
                shown, [Problem("", "not a gzip file (the name ends in .gz)")]
            ) from None
    return data


def read_csv(path: str | Path) -> TestData:
    """Read a CSV test-data file (see the module docstring) into :class:`TestData`.

    Raises
    ------
    DataError
        Empty or binary file, malformed header, missing columns, bad numbers, missing values,
        wrong units or a time column that does not increase; each named with column and line.
    """
    path = Path(path)
    shown = str(path)
    data = _read_bytes(path, shown)
    if not data.strip():
        raise DataError(shown, [Problem("", "the file is empty")])
    if b"\0" in data[:65536]:
        raise DataError(shown, [Problem("", "binary content, not a text CSV file")])
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(
            shown, [Problem("", f"not UTF-8 text (byte {exc.start}): binary, or another encoding")]
        ) from None
    lines = text.splitlines()
    metadata: dict[str, str] = {}
    header_index = None
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped.lstrip("#").strip()
            for sep in (":", "="):
                if sep in body:
                    key, value = body.split(sep, 1)
                    if key.strip():
                        metadata[key.strip().lower()] = value.strip()
                    break
            continue
        header_index = i
        break
    if header_index is None:
        raise DataError(shown, [Problem("", "no header line (only metadata or blank lines)")])
    try:
        dialect = csv.Sniffer().sniff(lines[header_index], delimiters=",;\t")
        delimiter = dialect.delimiter
    except csv.Error:
        delimiter = ","
    headers = next(csv.reader([lines[header_index]], delimiter=delimiter))
    parsed = []
    problems = []
    for h in headers:
        try:
            parsed.append(channels.split_header(h))
        except ValueError as exc:
            problems.append(Problem(f"header line {header_index + 1}", str(exc), h))
    if problems:
        raise DataError(shown, problems)
    body = "\n".join(lines[header_index + 1 :])
    first_line = header_index + 2
    if not body.strip():
        raise DataError(shown, [Problem("", "no data rows after the header")])
    try:
        frame = pd.read_csv(
            io.StringIO(body),
            header=None,
            sep=delimiter,
            dtype=str,
            keep_default_na=False,
            skip_blank_lines=False,
        )
    except pd.errors.ParserError as exc:
        raise DataError(shown, [Problem("", f"malformed rows: {exc}")]) from None
    if frame.shape[1] != len(headers):
        raise DataError(
            shown,
            [
                Problem(
                    f"line {first_line}",
                    f"rows have {frame.shape[1]} fields, the header has {len(headers)}",
                )
            ],
        )
    raw = []
    for k, (name, unit) in enumerate(parsed):
        column = frame.iloc[:, k].fillna("").str.strip()
        if channels.kind_of(channels.canonical(name)) is None:
            raw.append(RawColumn(name, unit, column.to_numpy(dtype=object)))
            continue
        numbers = pd.to_numeric(column.where(column != "", "nan"), errors="coerce").to_numpy(float)
        bad = np.flatnonzero(np.isnan(numbers) & ~column.str.lower().isin(["", "nan"]).to_numpy())
        values = numbers if bad.size == 0 else column.to_numpy(dtype=object)
        raw.append(RawColumn(name, unit, values, bad))
    return build_test_data(raw, metadata, shown, first_line)


def write_csv(data: TestData, path: str | Path, units_as: dict[str, str] | None = None) -> Path:
    """Write ``data`` as a CSV test-data file, atomically (gzipped when the name ends in .gz).

    Parameters
    ----------
    data : TestData
        The data; written in SI unless ``units_as`` names a unit for a column.
    path : str or Path
        Output file.
    units_as : dict, optional
        Column → unit to write it in (e.g. ``{"engine_speed": "rpm"}``).
    """
    path = Path(path)
    units_as = units_as or {}
    out = io.StringIO()
    meta = dict(data.metadata)
    meta["kind"] = data.kind
    for key, value in meta.items():
        out.write(f"# {key}: {value}\n")
    skip = {"order"} if data.kind == "order-cut" and data.metadata.get("order") else set()
    columns: dict[str, object] = {}
    for name, label, values in data.columns_for_writing():
        if name in skip:  # the order given once in the metadata
            continue
        if label is None:
            columns[name] = values.astype(str)
            continue
        unit = units_as.get(name, label)
        if unit != label:
            values = values * float(units.registry().Quantity(1.0, label).to(unit).magnitude)
        columns[f"{name} [{unit}]" if unit else name] = values.astype(float)
    pd.DataFrame(columns).to_csv(out, index=False, lineterminator="\n")
    raw = out.getvalue().encode("utf-8")
    if path.name.endswith(".gz"):
        raw = gzip.compress(raw, mtime=0)
    return write_bytes_atomic(path, raw)
