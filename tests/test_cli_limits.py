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


# Each bad --orders value with what the message says of it; every verb that takes engine orders.
BAD_ORDERS = [
    ("0", "'0'"),
    ("-2", "'-2'"),
    ("-0", "'-0'"),
    ("nan", "'nan'"),
    ("inf", "'inf'"),
    ("2,1e400", "'1e400'"),
    ("2,,4", "'2,,4'"),
    ("two", "'two'"),
    ("", "''"),
]
ORDER_VERBS = {
    "orders --linear": [
        "orders",
        "compact-fwd",
        "--linear",
        "--op",
        "drive-3",
        "--rpm",
        "1000:2000:3",
    ],
    "campbell": ["campbell", "compact-fwd", "--gears", "3", "--rpm", "1000:2000:3"],
    "hb": ["hb", "compact-fwd", "--op", "drive-3", "--rpm", "1000:2000", "--points", "5"],
    "orders --test": ["orders", "--test", "compact-fwd-runup-3"],
    "validate": ["validate", "compact-fwd", "--test", "compact-fwd-runup-3"],
    "simulate": ["simulate", "compact-fwd", "--maneuver", "coast-idle-3", "--no-progress", "-o"],
}


@pytest.mark.parametrize("verb", sorted(ORDER_VERBS))
@pytest.mark.parametrize(("value", "shown"), BAD_ORDERS, ids=[v for v, _ in BAD_ORDERS])
def test_bad_orders_exit_2_naming_the_option_and_value(tmp_path, capsys, verb, value, shown):
    # As the command line runs them (in this process: each verb's imports once). Refused before
    # any work: one line naming --orders and the value, no output written.
    from torsionkit.cli.main import main

    argv = list(ORDER_VERBS[verb])
    if argv[-1] == "-o":
        argv.append(str(tmp_path / "run"))
    assert main([*argv, "--orders", value]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "internal error" not in err
    (line,) = err.splitlines()
    assert line.startswith(f"torsionkit {verb.split()[0]}: --orders")
    assert shown in line
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("verb", "value", "says"),
    [
        ("orders --linear", "0.3", "positive multiples of 0.5 (got '0.3'"),
        ("orders --linear", "2,50", "--orders '2,50': no torque harmonic of order 50"),
        ("hb", "1.25", "positive multiples of 0.5 (got '1.25'"),
        ("simulate", "2,0.7", "positive multiples of 0.5 (got '0.7' in '2,0.7')"),
    ],
)
def test_orders_an_engine_cannot_excite_exit_2(tmp_path, capsys, verb, value, says):
    from torsionkit.cli.main import main

    argv = list(ORDER_VERBS[verb])
    if argv[-1] == "-o":
        argv.append(str(tmp_path / "run"))
    assert main([*argv, "--orders", value]) == 2
    err = capsys.readouterr().err
    assert says in err, err
    assert "internal error" not in err


def test_a_campbell_diagram_draws_any_positive_order():
    # Order lines need not be engine orders (a mesh order of a tooth count): 0.3 is drawn.
    from torsionkit.cli.main import main

    assert (
        main(
            [
                "campbell",
                "compact-fwd",
                "--gears",
                "3",
                "--rpm",
                "1000:2000:3",
                "--orders",
                "0.3,2",
                "--json",
            ]
        )
        == 0
    )


def test_bad_orders_from_the_shell_exit_2_without_traceback():
    for args, value in (
        (["orders", "compact-fwd", "--linear", "--op", "drive-3", "--orders", "-2"], "-2"),
        (["campbell", "compact-fwd", "--orders", "2,0"], "0"),
    ):
        run = _run(*args, timeout=120)
        assert run.returncode == 2, run.stderr
        assert "Traceback" not in run.stderr
        assert run.stderr == (
            f"torsionkit {args[0]}: --orders: orders are positive "
            f"{'multiples of 0.5' if args[0] == 'orders' else 'finite numbers'} "
            f"(got '{value}' in {args[-1]!r})\n"
        )
