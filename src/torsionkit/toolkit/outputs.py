"""Output files and folders written atomically, safe against crashes and concurrent writers.

A folder is built in a scratch folder beside its target and swapped in whole: with the
kernel's atomic exchange (``renameat2(RENAME_EXCHANGE)``, Linux) where it exists, else by
renaming the old folder aside, the new one in, and removing the old. The swap holds a lock on a
file beside the target, so that two writers of one folder take turns instead of failing each
other (the last one to finish wins). A writer that died leaves its scratch folder behind; the
next writer beside it removes scratch folders whose process is gone. Files and folders get the
modes of the user's umask, as a plain ``open()`` or ``mkdir()`` would.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import ctypes.util
import fcntl
import io
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from torsionkit.errors import ConfigurationError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

SCRATCH = ".tk-"
"""Marker in the names of scratch folders and files: ``.<target>.tk-<pid>-<random>``."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Mode a plain ``open()`` would give a new file under the current umask."""
    return 0o666 & ~_umask()


def folder_mode() -> int:
    """Mode a plain ``mkdir()`` would give a new folder under the current umask."""
    return 0o777 & ~_umask()


def _scratch_name(target: Path) -> str:
    return f".{target.name}{SCRATCH}{os.getpid()}-{uuid.uuid4().hex[:8]}"


def _owner(name: str, target: str) -> int | None:
    """Return the process id in a scratch name of ``target`` (None: not one of its names)."""
    prefix = f".{target}{SCRATCH}"
    if not name.startswith(prefix):
        return None
    pid, _, _ = name[len(prefix) :].partition("-")
    return int(pid) if pid.isdigit() else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_scratch(target: Path) -> list[Path]:
    """Remove the scratch folders and files of ``target`` left by processes that are gone.

    Returns what was removed.
    """
    target = Path(target)
    removed = []
    if not target.parent.is_dir():
        return removed
    for entry in target.parent.iterdir():
        pid = _owner(entry.name, target.name)
        if pid is None or pid == os.getpid() or _alive(pid):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry)
    return removed


@contextlib.contextmanager
def _locked(target: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``.<target>.lock`` beside ``target``."""
    with exclusive_lock(target.parent / f".{target.name}.lock", file_mode()):
        yield


@contextlib.contextmanager
def exclusive_lock(path: Path, mode: int = 0o666) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the file ``path`` (created with ``mode``), waiting for it."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, mode)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` atomically; False where the system cannot."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError, TypeError):
        return False
    renameat2.argtypes = [
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_uint,
    ]
    result = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return result == 0


def _check_target(target: Path, what: str) -> None:
    if target.exists() and not target.is_dir():
        raise ConfigurationError(f"{what} {str(target)!r} exists and is not a folder")
    parent = target.parent
    if parent.exists() and not parent.is_dir():
        raise ConfigurationError(f"{what} {str(target)!r}: {str(parent)!r} is not a folder")


def prepare_folder(target: str | Path, what: str = "output folder") -> Path:
    """Check that ``target`` can be written as a folder, before any work starts.

    Creates its parent; refuses an existing file in its place or a parent that a folder cannot
    be created in with a :class:`~torsionkit.errors.ConfigurationError` naming the path. The
    parent is tried by creating and removing a scratch folder in it: permission bits do not tell
    (root may write anywhere they allow, yet not in ``/proc`` or on a read-only mount).
    """
    if str(target) == "-":
        raise ConfigurationError(
            f"{what} '-': a folder of files cannot go to standard output; give a folder name"
        )
    target = Path(target)
    _check_target(target, what)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigurationError(
            f"{what} {str(target)!r}: cannot create {str(target.parent)!r} ({err.strerror})"
        ) from None
    probe = target.parent / _scratch_name(target)
    try:
        probe.mkdir(mode=0o700)
    except OSError as err:
        raise ConfigurationError(
            f"{what} {str(target)!r}: {str(target.parent)!r} is not writable (creating a folder "
            f"in it failed: {err.strerror})"
        ) from None
    probe.rmdir()
    return target


@contextlib.contextmanager
def atomic_folder(target: str | Path, what: str = "output folder") -> Iterator[Path]:
    """Yield a scratch folder beside ``target`` that replaces it whole when the block succeeds.

    On any error the scratch folder is removed and ``target`` is left as it was. The swap is
    atomic where the system allows it and never leaves ``target`` missing on a crash but for
    the instant between two renames on systems without the exchange.
    """
    target = prepare_folder(target, what)
    remove_stale_scratch(target)
    scratch = target.parent / _scratch_name(target)
    scratch.mkdir(mode=folder_mode())
    try:
        yield scratch
        with _locked(target):
            _check_target(target, what)
            if not target.exists():
                scratch.rename(target)
            elif _exchange(scratch, target):
                shutil.rmtree(scratch)  # now the old folder
            else:
                aside = target.parent / _scratch_name(target)
                target.rename(aside)
                scratch.rename(target)
                shutil.rmtree(aside, ignore_errors=True)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise


@contextlib.contextmanager
def _scratch_file(path: Path) -> Iterator[tuple[int, str]]:
    """Yield (descriptor, name) of a scratch file beside ``path`` that replaces it on success."""
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_scratch(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_scratch_name(path) + ".")
    try:
        os.chmod(tmp, file_mode())
        yield fd, tmp
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_atomic(path: Path, data: bytes) -> Path:
    with _scratch_file(path) as (fd, _), os.fdopen(fd, "wb") as handle:
        handle.write(data)
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` via a scratch file beside it and an atomic rename."""
    return _write_atomic(Path(path), text.encode("utf-8"))


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a scratch file beside it and an atomic rename."""
    return _write_atomic(Path(path), data)


def write_table(path: str | Path, columns: Mapping[str, ArrayLike]) -> Path:
    """Write equal-length columns to ``path`` atomically, as CSV or Parquet by its suffix.

    CSV (``.csv``): a header of the column names (quoted only where they need it), then one row
    per sample. Each float64 is written as the shortest decimal that reads back to the same
    float64 (exact round trip with a correctly rounding reader: Python's ``float``, numpy,
    pandas, pyarrow), integers as integers, non-finite values as ``nan``, ``inf``, ``-inf``.
    Parquet (``.parquet``): the columns with their types, as written (floating-point columns
    without dictionary encoding).
    """
    # deferred: numpy and pyarrow load with the verbs that write tables, not with every output
    import numpy as np
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in {".csv", ".parquet"}:
        raise ConfigurationError(f"{str(path)!r}: tables are written as .csv or .parquet")
    names = list(columns)
    table = pa.table({name: np.ascontiguousarray(columns[name]) for name in names})
    with _scratch_file(path) as (fd, tmp):
        os.close(fd)
        if suffix == ".parquet":
            # dictionary encoding only pays off for repeated values (not for float signals)
            repeated = [f.name for f in table.schema if not pa.types.is_floating(f.type)]
            pq.write_table(table, tmp, use_dictionary=repeated or False)
        else:
            header = io.StringIO()
            csv.writer(header, lineterminator="\n").writerow(names)
            with pa.OSFile(tmp, "wb") as sink:
                sink.write(header.getvalue().encode("utf-8"))
                pa_csv.write_csv(table, sink, pa_csv.WriteOptions(include_header=False))
    return path
