"""The compiled kernels: declared without numba, built on first use; their on-disk cache checked.

Every torsionkit kernel is declared with :func:`njit`, numba's ``njit`` deferred: a module of
kernels imports without numba (about 0.3 s), so that reading a model, describing it or starting the
command line does not load it. The first call of any kernel from Python imports numba, builds
every kernel declared so far (:func:`build_kernels`) and puts the built ones in the place of the
declared ones in the modules that hold them, so that compiled callers see numba's own
dispatchers; kernels declared after that are numba's at once.

numba's on-disk cache (``cache=True``) is checked on load and stamped once built:

numba keeps each compiled kernel in an index file (``*.nbi``) and one data file per signature
(``*.nbc``), in ``__pycache__`` beside the source (or under ``NUMBA_CACHE_DIR``). It drops entries
whose source changed, but a damaged file (truncated, overwritten) makes it raise on load, and
again in every later process. :func:`guard_cache` makes a failed load of a torsionkit kernel a
cache miss instead: the kernel's index and data files are removed, a
:class:`DamagedCacheWarning` names them, and the kernel is compiled and saved again.

An entry older than any torsionkit module with compiled kernels is a cache miss too: numba
checks only the kernel's own module, while a kernel inlines the compiled functions it calls from
others (the element laws), so an older entry may hold an old copy of them
(:func:`newest_kernel_source`).

A **stamp** records the cache files (size and modification time) and the kernel sources once
every kernel is compiled (:func:`write_stamp`); :func:`stamp_holds` tells from file metadata
alone, without importing numba, whether the cache is still complete. It lives in the
toolkit's cache folder (``$TORSIONKIT_CACHE``, else ``~/.cache/torsionkit``), one per
installation, host and numba cache folder.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import os
import platform
import sys
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from torsionkit.toolkit.outputs import exclusive_lock, write_text_atomic

STAMP_VERSION = 1
"""Bumped whenever the stamp's content changes meaning."""

PACKAGE = Path(__file__).resolve().parents[1]
"""The torsionkit package folder whose kernels the stamp describes."""


class DamagedCacheWarning(RuntimeWarning):
    """A compiled kernel's cache files could not be loaded; they were removed and recompiled."""


class Kernel:
    """A kernel declared with :func:`njit`, handed to numba when the first kernel is called.

    It calls like the function (through numba's dispatcher, built on the first call of any
    kernel) and answers for it (``__name__``, ``__doc__``, ``py_func``: the pure-Python
    function; any other attribute is the dispatcher's).

    Parameters
    ----------
    py_func : callable
        The function to compile.
    options : dict
        numba's ``njit`` options (``cache=True``, ``inline="always"``…).
    """

    def __init__(self, py_func: Callable, options: dict):
        functools.update_wrapper(self, py_func)
        self.py_func = py_func
        self.options = options
        self.built = None

    def __call__(self, *args, **kwargs):
        """Call the compiled kernel (compiling or loading it on first use)."""
        return self.dispatcher()(*args, **kwargs)

    def dispatcher(self):
        """Return numba's dispatcher of this kernel (building every declared kernel first)."""
        if self.built is None:
            build_kernels()
        return self.built

    @property
    def _numba_type_(self):
        # numba types an object by this attribute: a compiled caller that still holds the
        # declared kernel (not one of the module globals replaced) calls the built one
        return self.dispatcher()._numba_type_

    def __getattr__(self, name: str):
        if name.startswith("__") or name in {"built", "options", "py_func"}:
            raise AttributeError(name)
        return getattr(self.dispatcher(), name)

    def __reduce__(self):
        return _kernel_named, (self.py_func.__module__, self.py_func.__qualname__)

    def __repr__(self) -> str:
        state = "built" if self.built is not None else "declared"
        return f"<torsionkit kernel {self.py_func.__module__}.{self.__qualname__} ({state})>"


def _kernel_named(module: str, qualname: str):
    """Return the kernel ``qualname`` of ``module`` (unpickling a :class:`Kernel`)."""
    value = sys.modules.get(module) or __import__(module, fromlist=["_"])
    for part in qualname.split("."):
        value = getattr(value, part)
    return value


_DECLARED: list[Kernel] = []
_BUILT: list = []  # numba's njit, once loaded (the kernels are built)
_BUILDING = threading.RLock()


def njit(**options) -> Callable[[Callable], Callable]:
    """Numba's ``njit(**options)``, deferred: a :class:`Kernel` until the first kernel is called.

    Once kernels are built (numba loaded), a kernel declared is numba's dispatcher at once.

    Parameters
    ----------
    **options
        numba's ``njit`` options (``cache=True``, ``inline="always"``, ``nogil=True``).
    """

    def declare(py_func: Callable):
        with _BUILDING:
            if _BUILT:
                return _BUILT[0](**options)(py_func)
            kernel = Kernel(py_func, options)
            _DECLARED.append(kernel)
            return kernel

    return declare


def build_kernels() -> None:
    """Import numba and build every kernel declared so far, in the modules that hold them.

    Installs the cache check (:func:`guard_cache`) first; each module of torsionkit that holds a
    declared kernel (its own or one it imported) then holds numba's dispatcher of it instead.
    Further calls do nothing.
    """
    with _BUILDING:
        if _BUILT:
            return
        # deferred: numba loads when the first kernel is called, not with the modules declaring them
        import numba

        guard_cache()
        for kernel in _DECLARED:
            kernel.built = numba.njit(**kernel.options)(kernel.py_func)
        for name, module in list(sys.modules.items()):
            if name == "torsionkit" or name.startswith("torsionkit."):
                space = getattr(module, "__dict__", {})
                for key, value in list(space.items()):
                    if isinstance(value, Kernel):
                        space[key] = value.built
        _DECLARED.clear()
        _BUILT.append(numba.njit)


def kernels_built() -> bool:
    """Return whether numba is loaded and the declared kernels built (:func:`build_kernels`)."""
    return bool(_BUILT)


def cache_folder() -> Path:
    """Return the toolkit's cache folder: ``$TORSIONKIT_CACHE``, else ``~/.cache/torsionkit``."""
    return Path(os.environ.get("TORSIONKIT_CACHE") or Path.home() / ".cache" / "torsionkit")


def _numba_version() -> str:
    # deferred: importlib.metadata (email, zipfile) loads where the stamp is read or written
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("numba")
    except PackageNotFoundError:  # pragma: no cover - numba is a dependency
        return "unknown"


def _key() -> str:
    """Identity of this installation, host and numba cache folder (the stamp's file name)."""
    where = os.environ.get("NUMBA_CACHE_DIR", "")
    text = json.dumps([str(PACKAGE), platform.node(), platform.machine(), sys.version, where])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def stamp_path() -> Path:
    """Where the stamp of this installation and host is kept."""
    return cache_folder() / f"jit-{_key()}.json"


def _environment() -> dict:
    return {
        "numba": _numba_version(),
        "python": sys.version,
        "machine": platform.machine(),
        "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR", ""),
        "disable_jit": os.environ.get("NUMBA_DISABLE_JIT", ""),
    }


def _described(paths: Iterable[Path]) -> dict[str, list[int]]:
    """Path → [size, modification time in ns] of each file (missing files left out)."""
    out = {}
    for path in sorted({Path(p) for p in paths}):
        try:
            st = path.stat()
        except OSError:
            continue
        out[str(path)] = [st.st_size, st.st_mtime_ns]
    return out


def dispatchers(modules: Iterable | None = None) -> list:
    """Return the cached numba kernels defined in ``modules`` (default: torsionkit's loaded)."""
    build_kernels()
    # deferred: numba loads where kernels are checked or compiled, not with the stamp's check
    from numba.core.caching import FunctionCache
    from numba.core.registry import CPUDispatcher

    chosen = (
        modules
        if modules is not None
        else [m for name, m in list(sys.modules.items()) if name.startswith("torsionkit.")]
    )
    found = []
    for module in chosen:
        for value in vars(module).values():
            if (
                isinstance(value, CPUDispatcher)
                and value.__module__ == module.__name__
                and isinstance(getattr(value, "_cache", None), FunctionCache)
            ):
                found.append(value)
    return found


def _entries(cache) -> list[Path]:
    """Return the index file of a kernel's cache and its data files."""
    index = Path(cache._cache_file._index_path)
    stem = index.name.removesuffix(".nbi")
    return [index, *sorted(index.parent.glob(f"{stem}.*.nbc"))]


def cache_files(kernels: Iterable) -> list[Path]:
    """Every existing index and data file of the given kernels' caches."""
    return [p for d in kernels for p in _entries(d._cache) if p.exists()]


def write_stamp(kernels: Iterable) -> Path:
    """Record the caches of ``kernels`` and their sources as complete (see :func:`stamp_holds`)."""
    kernels = list(kernels)
    sources = {Path(d.py_func.__code__.co_filename) for d in kernels}
    data = {
        "version": STAMP_VERSION,
        "package": str(PACKAGE),
        "environment": _environment(),
        "sources": _described(sources),
        "cache": _described(cache_files(kernels)),
    }
    path = stamp_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(path, json.dumps(data, indent=1))


def stamp_holds() -> bool:
    """Return whether the stamp describes the cache files and sources as they are now."""
    try:
        data = json.loads(stamp_path().read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if not isinstance(data, dict) or data.get("version") != STAMP_VERSION:
        return False
    if data.get("package") != str(PACKAGE) or data.get("environment") != _environment():
        return False
    if not data.get("sources"):
        return False
    recorded = {**data["sources"], **data.get("cache", {})}  # no cache files: none writable
    return _described(Path(p) for p in recorded) == recorded


def forget_stamp() -> None:
    """Remove the stamp (the next :func:`stamp_holds` is False)."""
    stamp_path().unlink(missing_ok=True)


@contextlib.contextmanager
def building_lock() -> Iterator[None]:
    """Hold the lock of this installation's stamp: its writers and readers take turns."""
    path = _lock_path("building")
    path.parent.mkdir(parents=True, exist_ok=True)
    with exclusive_lock(path):
        yield


def _lock_path(stage: str) -> Path:
    return stamp_path().with_suffix(f".{stage}.lock")


def _open_lock(stage: str) -> int:
    path = _lock_path(stage)
    path.parent.mkdir(parents=True, exist_ok=True)
    return os.open(path, os.O_RDWR | os.O_CREAT, 0o666)


def claim(stage: str) -> int | None:
    """Lock ``stage`` for compiling it; return the locked descriptor (None: another has it).

    The lock lasts while the descriptor (or a copy a child process inherited) is open, or
    until :func:`release`; :func:`wait_for` waits for it.
    """
    fd = _open_lock(stage)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


def release(fd: int) -> None:
    """Release a stage claimed with :func:`claim` (others waiting for it go on)."""
    with contextlib.suppress(OSError):
        fcntl.flock(fd, fcntl.LOCK_UN)
    with contextlib.suppress(OSError):
        os.close(fd)


def busy(stage: str) -> bool:
    """Return whether a process is compiling ``stage`` now."""
    fd = _open_lock(stage)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def _done_path(stage: str) -> Path:
    return stamp_path().with_suffix(f".{stage}.done")


def mark_done(stage: str, done: bool = True) -> None:
    """Record that ``stage``'s kernels were compiled (or, ``done=False``, forget it)."""
    path = _done_path(stage)
    if done:
        write_text_atomic(path, "compiled\n")
    else:
        path.unlink(missing_ok=True)


def is_done(stage: str) -> bool:
    """Return whether ``stage``'s kernels were compiled since it was last claimed."""
    return _done_path(stage).exists()


def wait_for(*stages: str) -> None:
    """Wait until no process is compiling any of ``stages`` (at once if none is)."""
    for stage in stages:
        if not _lock_path(stage).exists():
            continue
        fd = _open_lock(stage)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)
        finally:
            os.close(fd)


_NEWEST_SOURCE: list[int] = []


def newest_kernel_source() -> int:
    """Return the latest modification time of a torsionkit module with compiled kernels. [ns]

    numba invalidates a cache entry only when its own module changes, but a kernel inlines the
    compiled functions it calls from other modules (the element laws into the simulator and the
    harmonic balance): an entry older than any kernel module may hold an old copy of them.
    Measured once per process.
    """
    if not _NEWEST_SOURCE:
        newest = 0
        for path in PACKAGE.rglob("*.py"):
            with contextlib.suppress(OSError):
                if "njit" in path.read_text(encoding="utf-8"):
                    newest = max(newest, path.stat().st_mtime_ns)
        _NEWEST_SOURCE.append(newest)
    return _NEWEST_SOURCE[0]


def _older_than_kernel_sources(cache, sig, target_context) -> bool:
    """Whether the cached entry of one signature was written before the newest kernel module.

    numba rewrites a signature's data file when it compiles it again, and its index only when a
    signature is new, so the data file's time is the entry's.
    """
    try:
        key = cache._index_key(sig, target_context.codegen())
        name = cache._cache_file._load_index().get(key)
        if name is None:
            return False
        data = Path(cache._cache_file._data_path(name))
        return data.exists() and data.stat().st_mtime_ns < newest_kernel_source()
    except (AttributeError, OSError):
        return False


def _ours(cache) -> bool:
    try:
        module = cache._py_func.__module__ or ""
    except AttributeError:
        return False
    return module == "torsionkit" or module.startswith("torsionkit.")


def guard_cache() -> None:
    """Make a damaged cache entry of a torsionkit kernel a cache miss (see the module docstring).

    Installed once per process (further calls do nothing); other packages' kernels keep numba's
    own behaviour.
    """
    # deferred: numba loads with the compiled laws; this module's stamp check runs without it
    from numba.core import caching

    load = caching.Cache.load_overload
    if getattr(load, "torsionkit_guard", False):
        return

    def load_overload(self, sig, target_context):
        try:
            if _ours(self) and _older_than_kernel_sources(self, sig, target_context):
                return None  # compiled before a kernel it may inline changed: compile it again
            return load(self, sig, target_context)
        except Exception as exc:  # any failure to read or rebuild the entry: compile it again
            if not _ours(self):
                raise
            removed = []
            for path in _entries(self):
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                    removed.append(path.name)
            folder = Path(self._cache_file._index_path).parent
            message = (
                f"the compiled-kernel cache of {self._py_func.__qualname__} in {folder} could "
                f"not be loaded ({type(exc).__name__}: {exc}); removed "
                f"{', '.join(removed) or 'nothing'} and compiling it again"
            )
            source = self._py_func.__code__.co_filename
            line = self._py_func.__code__.co_firstlineno
            warnings.warn_explicit(message, DamagedCacheWarning, source, line, "torsionkit")
            forget_stamp()
            return None

    load_overload.torsionkit_guard = True
    caching.Cache.load_overload = load_overload
