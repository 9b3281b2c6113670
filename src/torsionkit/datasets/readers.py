"""One entry point for test data: :func:`read_test_data` picks the reader by file name."""

from __future__ import annotations

from pathlib import Path

from torsionkit.datasets import channels, csvfile, formats
from torsionkit.datasets.testdata import TestData
from torsionkit.errors import ConfigurationError, DataError, Problem

_READERS = {
    ".csv": csvfile.read_csv,
    ".txt": csvfile.read_csv,
    ".gz": csvfile.read_csv,
    ".mf4": formats.read_mdf,
    ".mdf": formats.read_mdf,
    ".dat": formats.read_mdf,
    ".tdms": formats.read_tdms,
    ".uff": formats.read_uff,
    ".unv": formats.read_uff,
}
_WRITERS = {
    ".csv": csvfile.write_csv,
    ".gz": csvfile.write_csv,
    ".mf4": formats.write_mdf,
    ".tdms": formats.write_tdms,
    ".uff": formats.write_uff,
    ".unv": formats.write_uff,
}


def _suffix(path: Path) -> str:
    return path.suffix.lower()


#: Options of each reader (keyword arguments of :func:`read_test_data`).
OPTIONS: dict[str, tuple[str, ...]] = {
    "CSV": ("encoding", "decimal", "thousands"),
    "MDF": (),
    "TDMS": ("group",),
    "UFF": (),
}


def _bundled_names() -> set[str]:
    # deferred: the bundled test data import this module
    from torsionkit.datasets.bundled_tests import BUNDLED_TESTS

    return set(BUNDLED_TESTS)


def read_test_data(path: str | Path, **options) -> TestData:
    """Read a test-data file: CSV (``.csv``, ``.csv.gz``), MDF4/MDF3, TDMS, UFF 58 (58b).

    Columns are renamed into the nomenclature and converted to SI; see docs/test-data.md.

    Parameters
    ----------
    path : str or Path
        The file, or the name of bundled test data (``torsionkit examples``).
    **options
        Reader options, per format (:data:`OPTIONS`): CSV ``encoding``, ``decimal``,
        ``thousands``; TDMS ``group`` (the group's name). ``None`` values are ignored.
    """
    path = Path(path)
    options = {k: v for k, v in options.items() if v is not None}
    if not path.exists() and str(path) in _bundled_names():
        # deferred: the bundled test data import this module
        from torsionkit.datasets.bundled_tests import resolve_test_data

        path = resolve_test_data(str(path))
    reader = _READERS.get(_suffix(path))
    if reader is None:
        if not path.suffix and not path.exists():
            # deferred: the bundled test data import this module
            from torsionkit.datasets.bundled_tests import BUNDLED_TESTS

            names = sorted(BUNDLED_TESTS)
            raise DataError(
                str(path),
                [
                    Problem(
                        "",
                        f"no such file, nor bundled test data (one of {', '.join(names)})"
                        + channels.suggestion(str(path), names),
                    )
                ],
            )
        raise DataError(
            str(path),
            [Problem("", f"unknown test-data format; use one of {sorted(_READERS)}", path.suffix)],
        )
    fmt = _FORMAT_OF[reader]
    unknown = sorted(set(options) - set(OPTIONS[fmt]))
    if unknown:
        known = ", ".join(OPTIONS[fmt]) or "none"
        raise ConfigurationError(
            f"read_test_data: option {unknown[0]!r} is not one of the {fmt} reader's ({known})"
        )
    return reader(path, **options)


_FORMAT_OF = {
    csvfile.read_csv: "CSV",
    formats.read_mdf: "MDF",
    formats.read_tdms: "TDMS",
    formats.read_uff: "UFF",
}


def write_test_data(data: TestData, path: str | Path, **options) -> Path:
    """Write ``data`` in the format its file name says (atomically)."""
    path = Path(path)
    writer = _WRITERS.get(_suffix(path))
    if writer is None:
        raise DataError(
            str(path),
            [Problem("", f"unknown test-data format; use one of {sorted(_WRITERS)}", path.suffix)],
        )
    return writer(data, path, **options)
