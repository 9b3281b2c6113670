"""The CSV test-data format: ``# key: value`` metadata lines, a ``name [unit]`` header, rows.

Example (docs/test-data.md)::

    # kind: time-history
    # provenance: measured, chassis dyno 2026-03-02
    # maneuver: drive-sweep-3
    time [s],engine_speed [rpm],input_shaft_speed [rpm]
    0.000,1000.2,1001.0

Commas, semicolons or tabs separate the fields; ``.csv.gz`` files are read and written gzipped.
Blank lines at the end are ignored, a blank line among the rows is a row of missing values.

As test systems write them:

- **encoding**: UTF-8 (a byte-order mark allowed), else Windows-1252 (a superset of Latin-1's
  printable characters), else Latin-1; or as given (``encoding=``, or a ``# encoding: ...`` line);
  UTF-16/32 and binary content are refused;
- **numbers**: a decimal comma (``0,5``) and thousands separators (``1.000,5``, ``1,000.5``,
  ``1 000``, ``1'000``) are detected from the file's numbers, or given (``decimal=``,
  ``thousands=``, or ``# decimal: ,`` / ``# thousands: .`` lines);
- **units**: ``name [unit]`` or ``name (unit)`` headers, or a row of units under a header of
  names only.
"""

from __future__ import annotations

import codecs
import csv
import gzip
import io
import re
import zlib
from dataclasses import replace
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pandas as pd

from torsionkit.datasets import channels
from torsionkit.datasets.testdata import RawColumn, TestData, bench_unit, build_test_data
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


_DECLARED_ENCODING = re.compile(rb"^\s*#\s*encoding\s*[:=]\s*([A-Za-z0-9_.:-]+)", re.MULTILINE)

#: Control characters that plain text does not hold (tab, line feed, carriage return, form feed
#: and Ctrl-Z, an old end-of-file mark, are allowed).
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0e-\x19\x1b-\x1f\x7f]")


def _decode(data: bytes, shown: str, encoding: str | None = None) -> tuple[str, str]:
    """Return the text of a file and its encoding; see the module docstring.

    UTF-8 (without its byte-order mark), else Windows-1252, else Latin-1, unless ``encoding``
    (or a ``# encoding:`` line) names one; UTF-16/32 and binary content are refused.
    """
    declared = _DECLARED_ENCODING.search(data[:4096])
    if encoding is None and declared:
        encoding = declared.group(1).decode("ascii")
    if encoding is not None:
        try:
            codecs.lookup(encoding)
        except LookupError:
            where = "option 'encoding'" if not declared else "metadata 'encoding'"
            raise DataError(shown, [Problem(where, "unknown encoding", encoding)]) from None
        if codecs.lookup(encoding).name == "utf-8":
            encoding = "utf-8-sig"
    for bom, name in _BOMS:
        if data.startswith(bom):
            raise DataError(
                shown,
                [
                    Problem(
                        "encoding",
                        f"{name} text (byte-order mark {bom.hex(' ').upper()}); "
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
    tried = [encoding] if encoding else ["utf-8-sig", "cp1252", "latin-1"]
    for name in tried:
        try:
            text = data.decode(name)
        except UnicodeDecodeError as exc:
            if name != tried[-1]:
                continue
            line = data[: exc.start].count(b"\n") + 1
            byte = data[exc.start : exc.start + 1].hex().upper()
            shown_name = "UTF-8" if name == "utf-8-sig" else name
            raise DataError(
                shown,
                [
                    Problem(
                        f"line {line}",
                        f"not {shown_name} text (byte 0x{byte} at offset {exc.start}): binary, "
                        "or another encoding (give it: encoding=...)",
                    )
                ],
            ) from None
        control = _CONTROL.search(text)
        if control is not None:
            line = text[: control.start()].count("\n") + 1
            raise DataError(
                shown,
                [
                    Problem(
                        "encoding",
                        f"binary content, not a text CSV file (control character "
                        f"{control.group()!r} on line {line})",
                    )
                ],
            )
        return text, name
    raise AssertionError("unreachable")  # pragma: no cover - the last codec decides


def read_csv(
    path: str | Path,
    encoding: str | None = None,
    decimal: str | None = None,
    thousands: str | None = None,
) -> TestData:
    """Read a CSV test-data file (see the module docstring) into :class:`TestData`.

    Parameters
    ----------
    path : str or Path
        The file.
    encoding : str, optional
        Text encoding (default: detected, see the module docstring).
    decimal : {".", ","}, optional
        Decimal separator (default: detected).
    thousands : str, optional
        Thousands separator (``"."``, ``","``, ``" "``, ``"'"``; ``""`` for none; default:
        detected).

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
    text, used = _decode(data, shown, encoding)
    notes = [] if used == "utf-8-sig" else [f"text decoded as {used}"]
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
            parsed.append(_paren_unit(*channels.split_header(h)))
        except ValueError as exc:
            problems.append(Problem(f"header line {header_line}", str(exc), h))
    if problems:
        raise DataError(shown, problems)
    rows = lines[header_index + 1 :]
    while rows and not rows[-1].strip():  # blank lines at the end are no rows
        rows.pop()
    first_line = header_index + 2
    if rows and _is_unit_row(rows[0], delimiter, parsed):
        unit_cells = next(csv.reader([rows[0]], delimiter=delimiter))
        pairs = zip(parsed, unit_cells, strict=True)
        parsed = [(name, u.strip().strip("[]()").strip()) for (name, _), u in pairs]
        notes.append(f"units from line {first_line}, under the header")
        rows = rows[1:]
        first_line += 1
    if not rows:
        raise DataError(shown, [Problem("", "no data rows after the header")])
    frame = _read_rows(rows, delimiter, len(headers), shown, first_line)
    numeric = [
        k
        for k, (name, _) in enumerate(parsed)
        if channels.kind_of(channels.canonical(name)) is not None
    ]
    cells = [frame.iloc[:, k].fillna("").str.strip() for k in range(frame.shape[1])]
    style = _number_style(
        [cells[k] for k in numeric], delimiter, metadata, decimal, thousands, shown
    )
    if style != (".", ""):
        notes.append(
            f"numbers with decimal {style[0]!r}"
            + (f" and thousands separator {style[1]!r}" if style[1] else "")
        )
        metadata = {key: _metadata_number(value, style) for key, value in metadata.items()}
    raw = []
    for k, (name, unit) in enumerate(parsed):
        column = cells[k]
        if k not in numeric:
            raw.append(RawColumn(name, unit, column.to_numpy(dtype=object)))
            continue
        plain = _plain_numbers(column, style)
        numbers = pd.to_numeric(plain.where(plain != "", "nan"), errors="coerce").to_numpy(float)
        bad = np.flatnonzero(np.isnan(numbers) & ~plain.str.lower().isin(["", "nan"]).to_numpy())
        values = numbers if bad.size == 0 else column.to_numpy(dtype=object)
        raw.append(RawColumn(name, unit, values, bad))
    data = build_test_data(raw, metadata, shown, first_line)
    return replace(data, notes=(*notes, *data.notes))


_PAREN = re.compile(r"^(?P<name>.*?)\s*\((?P<unit>[^()]*)\)\s*$")


def _paren_unit(name: str, unit: str) -> tuple[str, str]:
    """Return ``("Zeit", "s")`` for a header ``Zeit (s)``: a unit in parentheses, if it is one."""
    match = _PAREN.match(name)
    if unit or match is None or not match.group("name"):
        return name, unit
    candidate = bench_unit(match.group("unit"))
    if not candidate.strip():
        return match.group("name"), ""
    try:
        units.registry().Quantity(1.0, candidate)
    except Exception:  # not a unit: the parentheses belong to the name
        return name, unit
    return match.group("name"), match.group("unit").strip()


_THOUSANDS = (".", ",", " ", "\u00a0", "\u202f", "'", "")


def _number_style(
    columns: list[pd.Series],
    delimiter: str,
    metadata: dict[str, str],
    decimal: str | None,
    thousands: str | None,
    shown: str,
) -> tuple[str, str]:
    """Decimal and thousands separators: given (option, metadata) or told by the numbers.

    Told: a cell with both a point and a comma has its decimal separator last (``1.000,5``); in
    a file separated by commas the decimal is a point; else any comma in a number makes it a
    decimal comma (``0,5``; ``1,000`` too: test systems that separate by semicolons or tabs
    write decimal commas), and so does a point grouping thousands twice (``1.000.000``). The
    thousands separator is one that groups digits by three before the decimal in some cell.
    """
    given = {"decimal": decimal, "thousands": thousands}
    for key in given:
        if given[key] is None and key in metadata:
            word = metadata[key].strip().strip("'\"")
            named = {"comma": ",", "point": ".", "dot": ".", "space": " ", "none": ""}
            given[key] = named.get(word.lower(), word)
    dec, sep = given["decimal"], given["thousands"]
    where = "option" if decimal is not None else "metadata"
    if dec not in (None, ".", ","):
        raise DataError(shown, [Problem(f"{where} 'decimal'", "'.' or ','", dec)])
    where = "option" if thousands is not None else "metadata"
    if sep not in (None, *_THOUSANDS) or (sep and sep == dec):
        raise DataError(
            shown,
            [Problem(f"{where} 'thousands'", f"one of {list(_THOUSANDS)}, not the decimal", sep)],
        )
    text = pd.concat(columns, ignore_index=True) if columns else pd.Series([], dtype=object)
    text = text[text.str.contains(r"\d", regex=True)]
    if dec is None:
        both = text[text.str.contains(",", regex=False) & text.str.contains(".", regex=False)]
        if sep in (".", ","):
            dec = "," if sep == "." else "."
        elif len(both):
            first = both.iloc[0]
            dec = "," if first.rfind(",") > first.rfind(".") else "."
        elif delimiter == ",":
            dec = "."
        else:
            comma = text.str.contains(",", regex=False).any()
            millions = text.str.match(r"^[+-]?\d{1,3}(?:\.\d{3}){2,}$").any()
            dec = "," if comma or millions else "."
    if sep is None:
        sep = ""
        for candidate in _THOUSANDS[:-1]:
            if candidate == dec or (candidate == "." and dec != ","):
                continue
            if not text.str.contains(candidate, regex=False).any():
                continue
            grouped = rf"^[+-]?\d{{1,3}}(?:{re.escape(candidate)}\d{{3}})+(?:{re.escape(dec)}\d*)?$"
            if text.str.match(grouped).any():
                sep = candidate
                break
    return dec, sep


def _number_pattern(style: tuple[str, str]) -> re.Pattern:
    dec, sep = (re.escape(c) for c in style)
    whole = rf"\d{{1,3}}(?:{sep}\d{{3}})+|\d+" if sep else r"\d+"
    return re.compile(rf"^[+-]?(?:(?:{whole})(?:{dec}\d*)?|{dec}\d+)(?:[eE][+-]?\d+)?$")


def _plain_numbers(column: pd.Series, style: tuple[str, str]) -> pd.Series:
    """Cells with the file's separators rewritten as plain numbers (others left to be refused)."""
    dec, sep = style
    if style == (".", ""):
        return column
    ok = column.str.match(_number_pattern(style))
    plain = column.where(~ok, column.str.replace(sep, "", regex=False) if sep else column)
    plain = plain.where(~ok, plain.str.replace(dec, ".", regex=False))
    if dec == ",":  # a point in a decimal-comma file that is no thousands separator: refused
        plain = plain.where(ok | ~column.str.contains(".", regex=False), "not a number")
    return plain


def _metadata_number(value: str, style: tuple[str, str]) -> str:
    """Return a metadata value ``<number> [unit]`` in the file's number style as plain."""
    number, _, rest = value.partition(" ")
    if _number_pattern(style).match(number):
        plain = number.replace(style[1], "") if style[1] else number
        return (plain.replace(style[0], ".") + " " + rest).strip()
    return value


def _is_unit_row(row: str, delimiter: str, parsed: list[tuple[str, str]]) -> bool:
    """Return whether ``row``, under a header of names only, is a row of units: no numbers."""
    if any(unit for _, unit in parsed):
        return False
    try:
        cells = next(csv.reader([row], delimiter=delimiter))
    except (csv.Error, StopIteration):
        return False
    if len(cells) != len(parsed) or not any(c.strip() for c in cells):
        return False
    return not any(_is_number(c) for c in cells)


def _is_number(cell: str) -> bool:
    text = cell.strip().replace(",", ".")
    try:
        float(text)
    except ValueError:
        return False
    return True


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
        if unit != label:  # a temperature scale has an offset: value = factor·SI + zero
            quantity = units.registry().Quantity
            zero = float(quantity(0.0, label).to(unit).magnitude)
            factor = float(quantity(1.0, label).to(unit).magnitude) - zero
            values = values * factor + zero
        columns[f"{name} [{unit}]" if unit else name] = values.astype(float)
    pd.DataFrame(columns).to_csv(out, index=False, lineterminator="\n")
    raw = out.getvalue().encode("utf-8")
    if path.name.endswith(".gz"):
        raw = gzip.compress(raw, mtime=0)
    return write_bytes_atomic(path, raw)
