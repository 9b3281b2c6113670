"""Output folders and files: replaced whole, safe against a killed writer and two writers."""

from __future__ import annotations

import json
import multiprocessing
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.csv as pa_csv
import pytest

from torsionkit.errors import ConfigurationError
from torsionkit.toolkit.outputs import SCRATCH, atomic_folder, write_table, write_text_atomic

FILES = 20  # files per generation of an output folder


def _scratch(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if SCRATCH in p.name)


def _write_generation(target: Path, label: str) -> None:
    with atomic_folder(target) as scratch:
        for k in range(FILES):
            (scratch / f"part{k:02d}.txt").write_text(label)
        (scratch / "complete").write_text(label)


def test_a_folder_is_replaced_whole_with_the_umasks_mode(tmp_path):
    target = tmp_path / "out"
    old = os.umask(0o027)
    try:
        _write_generation(target, "first")
        _write_generation(target, "second")
    finally:
        os.umask(old)
    assert {p.read_text() for p in target.iterdir()} == {"second"}
    assert len(list(target.iterdir())) == FILES + 1
    assert target.stat().st_mode & 0o777 == 0o750
    assert _scratch(tmp_path) == []


def test_a_failure_leaves_the_old_folder_and_no_scratch(tmp_path):
    target = tmp_path / "out"
    _write_generation(target, "first")

    class StopError(Exception):
        pass

    def half_written():
        with atomic_folder(target) as scratch:
            (scratch / "part00.txt").write_text("half")
            raise StopError

    with pytest.raises(StopError):
        half_written()
    assert {p.read_text() for p in target.iterdir()} == {"first"}
    assert _scratch(tmp_path) == []


def test_a_file_in_the_folders_place_is_refused_by_name(tmp_path):
    target = tmp_path / "out"
    target.write_text("a file")
    with pytest.raises(ConfigurationError, match="exists and is not a folder") as err:
        _write_generation(target, "x")
    assert str(target) in str(err.value)
    assert target.read_text() == "a file"
    with pytest.raises(ConfigurationError, match="is not a folder"):
        _write_generation(target / "below", "x")


_KILLED = """
import os, signal, sys
from torsionkit.toolkit.outputs import atomic_folder
with atomic_folder(sys.argv[1]) as scratch:
    (scratch / "part00.txt").write_text("killed")
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_the_scratch_of_a_killed_writer_is_removed_by_the_next(tmp_path):
    target = tmp_path / "out"
    _write_generation(target, "first")
    run = subprocess.run([sys.executable, "-c", _KILLED, str(target)], check=False)
    assert run.returncode == -signal.SIGKILL
    assert len(_scratch(tmp_path)) == 1  # what the killed writer left
    assert {p.read_text() for p in target.iterdir()} == {"first"}  # the old output is intact
    _write_generation(target, "second")
    assert _scratch(tmp_path) == []
    assert {p.read_text() for p in target.iterdir()} == {"second"}


def _writer(target: str, label: str, rounds: int, errors) -> None:
    try:
        for k in range(rounds):
            _write_generation(Path(target), f"{label}-{k}")
    except BaseException as err:  # reported to the parent
        errors.put(repr(err))


def test_two_writers_of_one_folder_do_not_fail_each_other(tmp_path):
    target = tmp_path / "out"
    errors = multiprocessing.get_context("fork").Queue()
    context = multiprocessing.get_context("fork")
    writers = [
        context.Process(target=_writer, args=(str(target), name, 40, errors)) for name in "ab"
    ]
    for w in writers:
        w.start()
    for w in writers:
        w.join(120)
    assert all(w.exitcode == 0 for w in writers)
    assert errors.empty()
    labels = {p.read_text() for p in target.iterdir()}
    assert len(labels) == 1  # one generation, whole
    assert len(list(target.iterdir())) == FILES + 1
    assert _scratch(tmp_path) == []


def test_a_file_is_written_whole_with_the_umasks_mode(tmp_path):
    path = tmp_path / "table.csv"
    old = os.umask(0o022)
    try:
        write_text_atomic(path, "a,b\n1,2\n")
    finally:
        os.umask(old)
    assert path.read_text() == "a,b\n1,2\n"
    assert path.stat().st_mode & 0o777 == 0o644
    stale = tmp_path / f".table.csv{SCRATCH}999999999-deadbeef.x"
    stale.write_text("left by a killed writer")
    write_text_atomic(path, "c\n")
    assert not stale.exists()
    assert _scratch(tmp_path) == []


def _awkward_columns() -> dict:
    rng = np.random.default_rng(7)
    values = rng.standard_normal(5000) * 10.0 ** rng.integers(-300, 300, 5000)
    special = [0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1.7976931348623157e308, 0.1, 1 / 3]
    return {
        "time_s": np.linspace(0.0, 12.0, values.size + len(special)),
        "x.speed_rad_s": np.concatenate([values, special]),
        "wide, quoted [-]": np.concatenate([rng.random(values.size) * 1e-5, special]),
        "count": np.arange(values.size + len(special)),
    }


def test_a_csv_table_reads_back_bit_for_bit(tmp_path):
    columns = _awkward_columns()
    path = write_table(tmp_path / "signals.csv", columns)
    header = path.read_text().splitlines()[0]
    assert header == 'time_s,x.speed_rad_s,"wide, quoted [-]",count'  # quoted where needed
    for read in (pd.read_csv(path), pa_csv.read_csv(path).to_pandas()):
        assert list(read.columns) == list(columns)
        for name, values in columns.items():
            got = read[name].to_numpy()
            assert got.dtype == values.dtype
            assert np.array_equal(got, values)  # exact: shortest round-trip decimals
            assert np.array_equal(np.signbit(got), np.signbit(values))  # -0.0 stays -0.0
    assert _scratch(tmp_path) == []


def test_non_finite_values_and_parquet_read_back(tmp_path):
    columns = {"a": np.array([np.nan, np.inf, -np.inf, 1.5]), "b": np.arange(4.0)}
    csv = write_table(tmp_path / "t.csv", columns)
    assert csv.read_text().splitlines()[1:] == ["nan,0", "inf,1", "-inf,2", "1.5,3"]
    back = pd.read_csv(csv)
    np.testing.assert_array_equal(back["a"].to_numpy(), columns["a"])
    columns = _awkward_columns()
    frame = pd.read_parquet(write_table(tmp_path / "t.parquet", columns))
    for name, values in columns.items():
        assert np.array_equal(frame[name].to_numpy(), values)
    with pytest.raises(ConfigurationError, match=r"\.csv or \.parquet"):
        write_table(tmp_path / "t.txt", columns)
    assert _scratch(tmp_path) == []


@pytest.mark.parametrize(
    "verb",
    [
        ["simulate", "compact-fwd", "--maneuver", "coast-idle-3", "--no-progress", "-o"],
        ["report", "compact-fwd-study", "-o"],
        ["sweep", "compact-fwd-study", "--samples", "2", "--no-progress", "-o"],
        ["validate", "compact-fwd", "--test", "compact-fwd-runup-3", "-o"],
    ],
    ids=lambda v: v[0],
)
def test_an_output_that_is_a_file_is_refused_before_any_work(tmp_path, verb):
    target = tmp_path / "taken"
    target.write_text("keep me")
    run = subprocess.run(
        [sys.executable, "-m", "torsionkit", *verb, str(target)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert run.returncode == 2, run.stderr
    assert str(target) in run.stderr
    assert "exists and is not a folder" in run.stderr
    assert "Traceback" not in run.stderr
    assert target.read_text() == "keep me"


UNWRITABLE = "/proc/torsionkit-test-out"
"""An output folder whose parent no one can create a folder in, root included (procfs)."""


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_parent_that_cannot_hold_a_folder_is_refused_even_for_root():
    # Permission bits let root write in /proc (os.access says yes); creating a folder there
    # fails all the same. prepare_folder tries it.
    from torsionkit.toolkit.outputs import prepare_folder

    with pytest.raises(ConfigurationError) as err:
        prepare_folder(UNWRITABLE, "-o")
    assert str(err.value).startswith(f"-o {UNWRITABLE!r}: '/proc' is not writable")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize(
    "verb",
    [
        ["simulate", "no-such-model", "--maneuver", "coast-idle-3", "--no-progress", "-o"],
        ["report", "no-such-study", "-o"],
        ["screen", "no-such-study", "-o"],
        ["sweep", "no-such-study", "--samples", "2", "--no-progress", "-o"],
        ["validate", "no-such-model", "--test", "compact-fwd-runup-3", "-o"],
    ],
    ids=lambda v: v[0],
)
def test_an_unwritable_parent_of_the_output_is_refused_before_any_work(verb):
    # The model or study does not exist: the message about -o shows that -o is checked first.
    run = subprocess.run(
        [sys.executable, "-m", "torsionkit", *verb, UNWRITABLE],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert run.returncode == 2, run.stderr
    assert run.stdout == ""
    (line,) = run.stderr.splitlines()
    assert line.startswith(f"torsionkit {verb[0]}: -o {UNWRITABLE!r}: '/proc' is not writable")


# ---------------------------------------------------------------- verbs killed while they write

#: The old output a killed run must leave as it was, unless the new one replaced it whole.
OLD = {f"old-{k}.txt": f"old output {k}" for k in range(5)} | {"old/nested.txt": "nested"}

#: A study as cheap as a report gets: one variant, one short maneuver (so that pool workers
#: run it), no harmonic balance, no verification.
CHEAP_STUDY = """name = "cheap"
speed_range = ["1500 rpm", "2600 rpm"]
speed_points = 5
operating_points = ["drive-3"]
campbell_gears = [3]
verify_flagged = false

[flagged_harmonic_balance]
enabled = false

[[variant]]
name = "original"
model = "compact-fwd"

[[maneuver]]
name = "coast-idle-3"
duration = "0.05 s"
"""


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder``: relative path → content."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


def _processes() -> list[tuple[int, str, int, int]]:
    """Return (pid, state, parent pid, process group) of every process, from /proc."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:  # ended meanwhile
            continue
        state, ppid, pgrp = stat[stat.rindex(")") + 2 :].split()[:3]
        found.append((int(entry.name), state, int(ppid), int(pgrp)))
    return found


def _process_group(group: int) -> list[int]:
    """Return the living processes (zombies aside) of the process group ``group``."""
    return [pid for pid, state, _, pgrp in _processes() if pgrp == group and state != "Z"]


def _children(parent: int) -> list[int]:
    """Return the processes whose parent is ``parent``."""
    return [pid for pid, _, ppid, _ in _processes() if ppid == parent]


def _kill_and_rerun(command: list[str], cwd: Path, sig: int, delay: float, after_children: bool):
    """Run ``command`` writing ``cwd/out`` over an old output, kill it, check, rerun it, check.

    The kill comes ``delay`` seconds after the start, or with ``after_children`` that long after
    the command has started its first child process (pool workers).
    """
    out = cwd / "out"
    for name, text in OLD.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text(text)
    old = _tree(out)
    proc = subprocess.Popen(
        command,
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: every descendant is found by it
    )
    try:
        if after_children:
            deadline = time.monotonic() + 120
            while proc.poll() is None and not _children(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert _children(proc.pid), "the run started no worker process"
        time.sleep(delay)
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 10  # children end on their parent's death (die_with_parent)
    while _process_group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _process_group(proc.pid)
    for pid in left:  # end what a failing run leaves, then fail
        os.kill(pid, signal.SIGKILL)
    assert left == []  # no orphan of the killed run
    killed = _tree(out)
    subprocess.run(command, cwd=cwd, capture_output=True, check=True, timeout=300)
    new = _tree(out)
    assert set(new) != set(old)
    # The killed run left the old output as it was, or the new one whole: never a mix.
    assert killed == old or set(killed) == set(new), sorted(killed)
    for name, content in killed.items():
        if name.endswith(".json"):
            json.loads(content)  # a file of the new output is whole
    # The rerun removed what the killed run left beside the output (its scratch folder).
    assert [p.name for p in cwd.iterdir() if SCRATCH in p.name] == []
    assert sorted(p.name for p in cwd.iterdir() if p.name.startswith(".")) == [".out.lock"]
    return proc.returncode


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize(("sig", "seed"), [(signal.SIGKILL, 1), (signal.SIGTERM, 2)])
def test_a_killed_simulate_leaves_the_old_output_or_the_new_one_whole(tmp_path, sig, seed):
    command = [sys.executable, "-m", "torsionkit", "simulate", "compact-fwd"]
    command += ["--maneuver", "coast-idle-3", "--duration", "0.1", "--no-progress", "-o", "out"]
    delay = random.Random(seed).uniform(0.5, 3.0)  # start-up, the run and the writing: ~3 s
    status = _kill_and_rerun(command, tmp_path, sig, delay, after_children=False)
    assert status in (-sig, 0)  # killed, or done before the signal came


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_a_killed_report_leaves_the_old_output_or_the_new_one_whole_and_no_workers(tmp_path):
    (tmp_path / "study.toml").write_text(CHEAP_STUDY, encoding="utf-8")
    command = [sys.executable, "-m", "torsionkit", "report", "study.toml", "--workers", "2"]
    command += ["--fast", "--quiet", "-o", "out"]
    delay = random.Random(3).uniform(0.0, 0.5)  # while the pool's workers simulate
    status = _kill_and_rerun(command, tmp_path, signal.SIGKILL, delay, after_children=True)
    assert status == -signal.SIGKILL
