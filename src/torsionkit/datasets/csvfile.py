"""The CSV test-data format: ``# key: value`` metadata lines, a ``name [unit]`` header, rows.

Example (docs/test-data.md)::

    # kind: time-history
    # provenance: measured, chassis dyno 2026-03-02
    # maneuver: drive-sweep-3
    time [s],engine_speed [rpm],input_shaft_speed [rpm]
    0.000,1000.2,1001.0

Commas, semicolons or tabs separate the fields; ``.csv.gz`` files are read and written gzipped.
The text is UTF-8 (a byte-order mark allowed); blank lines at the end are ignored, a blank line
among the rows is a row of missing values.
"""

from __future__ import annotations

import csv
import gzip
import io
import re
import zlib
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pandas as pd

from torsionkit.datasets import channels
from torsionkit.datasets.testdata import RawColumn, TestData, build_test_data
from torsionkit.errors import DataError, Problem
from torsionkit.toolkit import units
from torsionkit.toolkit.outputs import write_bytes_atomic

_GZIP_MAGIC = b"\x1f\x8b"
_CHUNK = 2**20
"""Bytes decompressed at a time from a ``.csv.gz`` file. [bytes]"""

MAX_DECOMPRESSED_BYTES = 512 * 2**20
"""Most bytes a ``.csv.gz`` file may decompress to; checked as it is decompressed. [bytes]"""

#: Byte-order marks of the Unicode encodings other than UTF-8, longest first.
_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"),
    (b"\x00\x00\xfe\xff", "UTF-32"),
    (b"\xff\xfe", "UTF-16"),
    (b"\xfe\xff", "UTF-16"),
)


def _read_bytes(path: Path, shown: str) -> bytes:
    try:
        with path.open("rb") as handle:
            if path.name.endswith(".gz"):
                return _gunzip(handle, shown)
            return handle.read()
    except FileNotFoundError:
        raise DataError(shown, [Problem("", "no such file")]) from None
    except OSError as exc:
        raise DataError(shown, [Problem("", f"cannot read the file: {exc.strerror}")]) from None


def _gunzip(handle: BinaryIO, shown: str) -> bytes:
    """Decompress a gzip file (every member) as it is read, refusing more than the limit."""
    if handle.read(len(_GZIP_MAGIC)) != _GZIP_MAGIC:
        raise DataError(shown, [Problem("", "not a gzip file (the name ends in .gz)")])
    handle.seek(0)
    data = bytearray()
    try:
        with gzip.GzipFile(fileobj=handle, mode="rb") as stream:
            while chunk := stream.read(_CHUNK):
                data += chunk
                if len(data) > MAX_DECOMPRESSED_BYTES:
                    limit = MAX_DECOMPRESSED_BYTES
                    size = f"{limit // 2**20} MiB" if limit % 2**20 == 0 else f"{limit} bytes"
                    why = (
                        f"decompresses to more than {size}, the most a .csv.gz file may hold "
                        "(docs/test-data.md)"
                    )
                    raise DataError(shown, [Problem("gzip", why)])
        return bytes(data)
    except EOFError:
        why = "the compressed data end early: the file is truncated"
    except (OSError, zlib.error) as exc:  # gzip.BadGzipFile is an OSError
        why = f"damaged compressed data ({exc})"
    raise DataError(shown, [Problem("gzip", why)]) from None


def _decode(data: bytes, shown: str) -> str:
    """Return the text of a UTF-8 file (without a byte-order mark); refuse other encodings."""
    for bom, encoding in _BOMS:
        if data.startswith(bom):
            raise DataError(
                shown,
                [
                    Problem(
                        "encoding",
                        f"{encoding} text (byte-order mark {bom.hex(' ').upper()}); "
                        "save the file as UTF-8",
                    )
                ],
            )
    head = data[:65536]
    if b"\0" in head:
        odd, even = head[1::2], head[0::2]
        zeros = (odd.count(0), even.count(0))
        if len(head) >= 4 and zeros in ((len(odd), 0), (0, len(even))):
            what = "UTF-16 text without a byte-order mark? save the file as UTF-8"
        else:
            what = "binary content, not a text CSV file"
        raise DataError(shown, [Problem("encoding", what)])
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        byte = data[exc.start : exc.start + 1].hex().upper()
        raise DataError(
            shown,
            [
                Problem(
                    f"line {line}",
                    f"not UTF-8 text (byte 0x{byte} at offset {exc.start}): binary, or another "
                    "encoding such as Latin-1; save the file as UTF-8",
                )
            ],
        ) from None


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
    text = _decode(data, shown)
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
    header_line = header_index + 1
    try:
        dialect = csv.Sniffer().sniff(lines[header_index], delimiters=",;\t")
        delimiter = dialect.delimiter
    except csv.Error:
        delimiter = ","
    try:
        headers = next(csv.reader([lines[header_index]], delimiter=delimiter))
    except csv.Error as exc:
        raise DataError(
            shown, [Problem(f"header line {header_line}", f"cannot read the header: {exc}")]
        ) from None
    parsed = []
    problems = []
    for h in headers:
        try:
            parsed.append(channels.split_header(h))
        except ValueError as exc:
            problems.append(Problem(f"header line {header_line}", str(exc), h))
    if problems:
        raise DataError(shown, problems)
    rows = lines[header_index + 1 :]
    while rows and not rows[-1].strip():  # blank lines at the end are no rows
        rows.pop()
    first_line = header_index + 2
    if not rows:
        raise DataError(shown, [Problem("", "no data rows after the header")])
    frame = _read_rows(rows, delimiter, len(headers), shown, first_line)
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


def _read_rows(
    rows: list[str], delimiter: str, width: int, shown: str, first_line: int
) -> pd.DataFrame:
    """Return the data rows as a table of strings, ``width`` columns (a blank row: all empty)."""
    body = "\n".join(rows)
    options = {
        "header": None,
        "sep": delimiter,
        "dtype": str,
        "keep_default_na": False,
        "skip_blank_lines": False,
    }
    if not rows[0].strip():  # pandas takes the width from the first row: give it
        options |= {"names": list(range(width)), "index_col": False}
    try:
        frame = pd.read_csv(io.StringIO(body), **options)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise DataError(shown, [_parser_problem(str(exc), first_line)]) from None
    if frame.shape[1] != width:
        raise DataError(
            shown,
            [
                Problem(
                    f"line {first_line}",
                    f"rows have {frame.shape[1]} fields, the header has {width}",
                )
            ],
        )
    return frame


_PANDAS_FIELDS = re.compile(r"Expected (\d+) fields in line (\d+), saw (\d+)")
_PANDAS_ROW = re.compile(r"(EOF inside string|EOF following escape character).*row (\d+)")


def _parser_problem(message: str, first_line: int) -> Problem:
    """Return a pandas parser message as a problem at the file's line (pandas counts from 1)."""
    fields = _PANDAS_FIELDS.search(message)
    if fields:
        expected, line, saw = (int(g) for g in fields.groups())
        return Problem(
            f"line {first_line + line - 1}",
            f"{saw} fields, where the rows before have {expected}",
        )
    row = _PANDAS_ROW.search(message)
    if row:
        return Problem(
            f"line {first_line + int(row.group(2))}",
            'a quoted field (") opened here is not closed',
        )
    return Problem("", f"malformed rows: {message.strip()}")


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
