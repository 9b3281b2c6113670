"""The compiled kernels' cache: damaged entries are recompiled, the stamp, the warm-up."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time
import warnings

import pytest

from torsionkit.nonlinear import warmup
from torsionkit.toolkit import jit

KERNEL = """
from numba import njit


@njit(cache=True)
def twice(x):
    return 2.0 * x
"""
NAME = "torsionkit._test_cached_kernel"  # a torsionkit module: the guard applies to it


@pytest.fixture
def kernel_file(tmp_path, monkeypatch):
    monkeypatch.setenv("TORSIONKIT_CACHE", str(tmp_path / "toolkit-cache"))
    path = tmp_path / "cached_kernel.py"
    path.write_text(KERNEL)
    jit.guard_cache()
    yield path
    sys.modules.pop(NAME, None)


def _fresh(path, name: str = NAME):
    """Import the kernel module anew: a new dispatcher, which loads from numba's cache."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_the_stamp_holds_until_a_cache_file_or_source_changes(kernel_file):
    module = _fresh(kernel_file)
    assert module.twice(3.0) == 6.0
    files = jit.cache_files([module.twice])
    assert sorted(p.suffix for p in files) == [".nbc", ".nbi"]
    assert not jit.stamp_holds()
    jit.write_stamp([module.twice])
    assert jit.stamp_holds()
    index = next(p for p in files if p.suffix == ".nbi")
    st = index.stat()
    os.utime(index, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert not jit.stamp_holds()
    jit.write_stamp([module.twice])
    assert jit.stamp_holds()
    kernel_file.write_text(KERNEL + "\n# another line\n")
    assert not jit.stamp_holds()
    jit.write_stamp([module.twice])
    data = json.loads(jit.stamp_path().read_text())
    data["environment"]["numba"] = "0.0"
    jit.stamp_path().write_text(json.dumps(data))
    assert not jit.stamp_holds()


@pytest.mark.parametrize("damage", ["truncated index", "garbage data"])
def test_a_damaged_entry_is_removed_and_compiled_again(kernel_file, damage):
    first = _fresh(kernel_file)
    assert first.twice(3.0) == 6.0
    jit.write_stamp([first.twice])
    index, data = sorted(jit.cache_files([first.twice]), key=lambda p: p.suffix != ".nbi")
    if damage == "truncated index":
        index.write_bytes(index.read_bytes()[:40])
    else:
        size = data.stat().st_size
        data.write_bytes(os.urandom(size))
    again = _fresh(kernel_file)
    with pytest.warns(jit.DamagedCacheWarning, match="compiling it again") as caught:
        assert again.twice(3.0) == 6.0
    assert index.name in str(caught[0].message)
    assert not jit.stamp_holds()  # a damaged cache is no longer stamped complete
    third = _fresh(kernel_file)
    with warnings.catch_warnings():
        warnings.simplefilter("error", jit.DamagedCacheWarning)
        assert third.twice(3.0) == 6.0
    assert sum(third.twice.stats.cache_hits.values()) == 1  # the rebuilt entry loads


def test_other_packages_kernels_keep_numbas_behaviour(kernel_file):
    first = _fresh(kernel_file, "elsewhere_cached_kernel")
    assert first.twice(3.0) == 6.0
    (index,) = [p for p in jit.cache_files([first.twice]) if p.suffix == ".nbi"]
    index.write_bytes(index.read_bytes()[:40])
    again = _fresh(kernel_file, "elsewhere_cached_kernel")
    try:
        with pytest.raises(Exception, match="pickle"):
            again.twice(3.0)
    finally:
        sys.modules.pop("elsewhere_cached_kernel", None)


def test_a_command_runs_through_damaged_cache_files(tmp_path):
    env = dict(
        os.environ,
        NUMBA_CACHE_DIR=str(tmp_path / "numba"),
        TORSIONKIT_CACHE=str(tmp_path / "toolkit-cache"),
    )
    command = [sys.executable, "-m", "torsionkit", "modes", "compact-fwd", "--op", "drive-3"]

    def run():
        done = subprocess.run(
            [*command, "--json"], capture_output=True, text=True, env=env, check=False
        )
        assert done.returncode == 0, done.stderr
        return done

    clean = run()  # compiles the laws into the empty cache
    index = sorted((tmp_path / "numba").rglob("point._many-*.nbi"))
    data = sorted((tmp_path / "numba").rglob("isolator._parts_many-*.nbc"))
    assert index
    assert data
    index[0].write_bytes(index[0].read_bytes()[:20])
    data[0].write_bytes(b"\x80\x05not a pickle" * 64)
    damaged = run()
    assert damaged.stdout == clean.stdout
    assert damaged.stderr.count("compiling it again") == 2, damaged.stderr
    assert "_many" in damaged.stderr
    assert "_parts_many" in damaged.stderr
    rebuilt = run()
    assert rebuilt.stdout == clean.stdout
    assert "compiling it again" not in rebuilt.stderr


COMPILES = """
from numba.core import event

class Count(event.Listener):
    n = 0

    def on_start(self, event):
        pass

    def on_end(self, event):  # torsionkit's kernels (numba's own overloads compile anyway)
        if event.data["dispatcher"].py_func.__module__.startswith("torsionkit"):
            Count.n += 1

event.register("numba:compile", Count())
from torsionkit.nonlinear import warmup
warmup.run_cases()
print("compiled", Count.n)
"""


def test_after_the_warm_up_its_cases_compile_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("TORSIONKIT_CACHE", str(tmp_path / "toolkit-cache"))
    done = warmup.ensure_compiled()
    assert sorted(done.started) == sorted(warmup.STAGES)
    assert jit.stamp_holds()
    data = json.loads(jit.stamp_path().read_text())
    assert len(data["cache"]) > 20  # index and data files of the kernels
    again = warmup.ensure_compiled()
    assert not again.built  # the stamp holds: nothing runs
    run = subprocess.run(
        [sys.executable, "-c", COMPILES], capture_output=True, text=True, check=False
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split()[-2:] == ["compiled", "0"]


def test_callers_that_do_not_wait_wait_for_each_stage(tmp_path, monkeypatch):
    monkeypatch.setenv("TORSIONKIT_CACHE", str(tmp_path / "toolkit-cache"))
    first = warmup.ensure_compiled(wait=False)
    assert sorted(first.started) == sorted(warmup.STAGES)
    second = warmup.ensure_compiled(wait=False)  # the stages are claimed: nothing more starts
    assert second.started == ()
    warmup.wait_for("simulator")
    assert jit.is_done("simulator")
    warmup.wait_for(*warmup.STAGES)
    assert all(jit.is_done(stage) for stage in warmup.STAGES)
    for proc in warmup._RUNNING:
        assert proc.wait() == 0
    assert jit.stamp_holds()  # stamped by the last process to finish


def test_without_the_jit_there_is_nothing_to_warm_up(tmp_path, monkeypatch):
    monkeypatch.setenv("TORSIONKIT_CACHE", str(tmp_path / "toolkit-cache"))
    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    done = warmup.ensure_compiled()
    assert not done.built
    assert not jit.stamp_path().exists()


LAW = """
from numba import njit


@njit(cache=True, inline="always")
def law(x):
    return {factor} * x
"""
CALLER = """
from numba import njit

from {law_module} import law


@njit(cache=True)
def caller(x):
    return law(x)
"""


@pytest.mark.parametrize("ours", [True, False], ids=["torsionkit", "other package"])
def test_an_entry_older_than_an_inlined_kernel_is_compiled_again(tmp_path, monkeypatch, ours):
    # numba checks only the caller's own module: after the inlined law changes, a cached caller
    # from another package still returns the old law's value (the control); a torsionkit kernel
    # older than the newest kernel module is compiled again and returns the new one.
    monkeypatch.setenv("TORSIONKIT_CACHE", str(tmp_path / "toolkit-cache"))
    prefix = "torsionkit._test_" if ours else "elsewhere_test_"
    law_name, caller_name = prefix + "law", prefix + "caller"
    law_path, caller_path = tmp_path / "law.py", tmp_path / "caller.py"
    law_path.write_text(LAW.format(factor=2.0))
    caller_path.write_text(CALLER.format(law_module=law_name))
    jit.guard_cache()
    try:
        _fresh(law_path, law_name)
        first = _fresh(caller_path, caller_name).caller
        assert first(3.0) == 6.0
        law_path.write_text(LAW.format(factor=3.0))
        newer = time.time_ns()
        os.utime(law_path, ns=(newer, newer))
        for path in jit._entries(first._cache):  # the caller's entry was written before the law
            os.utime(path, ns=(newer - 10**10, newer - 10**10))
        monkeypatch.setattr(jit, "_NEWEST_SOURCE", [newer])  # the package's newest kernel module
        _fresh(law_path, law_name)
        value = _fresh(caller_path, caller_name).caller(3.0)
        assert value == (9.0 if ours else 6.0)
        # the entry compiled again is newer than the law: the next process loads it
        again = _fresh(caller_path, caller_name).caller
        assert again(3.0) == value
        assert sum(again.stats.cache_hits.values()) == 1
        assert sum(again.stats.cache_misses.values()) == 0
    finally:
        sys.modules.pop(law_name, None)
        sys.modules.pop(caller_name, None)
