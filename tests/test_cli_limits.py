"""Command-line arguments outside what the machine or the physics allows: exit 2, before any work.

And a harmonic-balance sweep with gaps (speeds without a solution) exits 3, having written what
it found.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def _run(*args, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "torsionkit", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (
            [
                "simulate",
                "compact-fwd",
                "--maneuver",
                "coast-idle-3",
                "--duration",
                "inf",
                "-o",
                "x",
            ],
            "--duration must be above 0 and at most 600 s",
        ),
        (
            [
                "simulate",
                "compact-fwd",
                "--maneuver",
                "coast-idle-3",
                "--duration",
                "nan",
                "-o",
                "x",
            ],
            "--duration must be above 0",
        ),
        (["hb", "compact-fwd", "--op", "drive-3", "--rpm", "800:inf"], "at most 30000 rpm"),
        (
            ["hb", "compact-fwd", "--op", "drive-3", "--rpm", "800:2000", "--points", "1000000"],
            "--points in 2..100000",
        ),
        (["engine", "compact-fwd", "--rpm", "1e9"], "at most 30000 rpm"),
        (["engine", "compact-fwd", "--rpm", "20000"], "exceeds the engine's range"),
        (["campbell", "compact-fwd", "--rpm", "800:6000:100000000"], "2 ≤ COUNT ≤ 100000"),
        (["campbell", "compact-fwd", "--rpm", "800:" + "9" * 300 + ":10"], "at most 30000 rpm"),
    ],
    ids=lambda a: a[0] if isinstance(a, list) else None,
)
def test_out_of_range_arguments_exit_2_naming_the_option(tmp_path, args, says):
    run = _run(*[str(tmp_path / a) if a == "x" else a for a in args], timeout=120)
    assert run.returncode == 2, run.stderr
    assert says in run.stderr
    assert "Traceback" not in run.stderr
    assert len(run.stderr) < 400  # a 300-digit value is not printed back whole
    assert not (tmp_path / "x").exists()


def test_a_sweep_with_gaps_exits_3_and_writes_what_it_found(tmp_path):
    # Coast at -1 N·m, H = 32: the light-load knee leaves speeds near 1013-1183 rpm without a
    # converged solution; the continuation restarts past them and records each gap.
    out = tmp_path / "hb.csv"
    run = _run(
        "hb",
        "compact-fwd",
        "--op",
        "gear=3,rpm=1000,torque=-1",
        "--rpm",
        "1000:1190",
        "--harmonics",
        "32",
        "--json",
        "-o",
        str(out),
    )
    assert run.returncode == 3, run.stderr
    assert "incomplete" in run.stderr
    summary = json.loads(run.stdout)
    assert summary["gaps_rpm"]
    assert out.exists()
    assert len(summary["points"]) > 2
