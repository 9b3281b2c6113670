"""Output conventions of the command line: ``-o -``, one meaning of ``--output``, JSON errors."""

import contextlib
import io
import json
import os
import subprocess

import numpy as np
import pandas as pd
import pytest

import torsionkit as tk
from torsionkit.cli.main import main


def run(*args, cwd=None):
    """Run the command line in this process (as its entry point does); return what it wrote."""
    out, err = io.StringIO(), io.StringIO()
    before = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = main([str(a) for a in args])
            except SystemExit as exc:  # argparse's usage errors
                status = exc.code
    finally:
        os.chdir(before)
    return subprocess.CompletedProcess(args, status, out.getvalue(), err.getvalue())


def test_a_table_goes_to_standard_output_alone_with_dash(tmp_path):
    out = run("modes", "compact-fwd", "--op", "drive-3", "-o", "-", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    table = pd.read_csv(io.StringIO(out.stdout))
    expected = tk.modes(tk.linearize(tk.read_model("compact-fwd"), "drive-3")).to_dataframe()
    pd.testing.assert_frame_equal(table, expected, check_exact=False, rtol=1e-12)
    assert "Hz" in out.stderr  # the reader's text went to standard error
    assert not (tmp_path / "-").exists()


def test_the_same_table_is_written_to_a_file(tmp_path):
    piped = run("modes", "compact-fwd", "--op", "drive-3", "-o", "-").stdout
    out = run("modes", "compact-fwd", "--op", "drive-3", "--output-file", str(tmp_path / "m.csv"))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "m.csv").read_text() == piped


def test_the_old_spelling_of_a_response_still_works_with_a_notice(tmp_path):
    common = ("bode", "compact-fwd", "--op", "drive-3", "--input", "engine", "--points", "5")
    new = run(*common, "--response", "input_shaft", "-o", "-")
    old = run(*common, "--output", "input_shaft", "-o", "-")
    assert new.returncode == 0, new.stderr
    assert old.returncode == 0, old.stderr
    assert old.stdout == new.stdout
    assert "--output is now --response" in old.stderr
    assert "notice" not in new.stderr


def test_bode_without_a_response_says_so():
    out = run("bode", "compact-fwd", "--op", "drive-3", "--input", "engine")
    assert out.returncode == 2
    assert "--response" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize(
    "argv",
    [
        ("simulate", "compact-fwd", "--maneuver", "coast-idle-3", "-o", "-"),
        ("screen", "compact-fwd-study", "-o", "-"),
    ],
    ids=["simulate", "screen"],
)
def test_a_folder_cannot_go_to_standard_output(tmp_path, argv):
    out = run(*argv, cwd=tmp_path)
    assert out.returncode == 2
    assert "standard output" in out.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "kind"),
    [
        (("modes", "no-such-model", "--json"), "ModelError"),
        (("campbell", "compact-fwd", "--orders", "0", "--json"), "ConfigurationError"),
    ],
    ids=["model", "argument"],
)
def test_errors_are_json_with_json(argv, kind):
    out = run(*argv)
    assert out.returncode == 2
    assert out.stdout == ""
    error = json.loads(out.stderr.strip().splitlines()[-1])["error"]
    assert error["kind"] == kind
    assert error["verb"] == argv[0]
    assert error["exit_status"] == 2
    assert argv[1] in error["message"] or "--orders" in error["message"]


def test_without_json_errors_stay_one_line_of_text():
    out = run("modes", "no-such-model")
    assert out.returncode == 2
    assert out.stderr.startswith("torsionkit modes: ")


@pytest.fixture
def bench_csv(tmp_path):
    # a test bench's CSV: German headers, semicolons, decimal commas, cp1252 (Excel on Windows)
    t = np.arange(0.0, 2.0, 1 / 2000)
    theta = 1500 * np.pi / 30 * t
    n = 1500 + 20 * np.cos(2 * theta) + 5 * np.cos(0.5 * theta + 0.3)
    frame = pd.DataFrame({"Zeit [s]": t, "Motordrehzahl [U/min]": n, "Öltemperatur [°C]": 88.0})
    path = tmp_path / "bench.csv"
    frame.to_csv(path, sep=";", decimal=",", encoding="cp1252", index=False)
    return path


def test_reader_options_reach_the_reader(bench_csv):
    detected = run("orders", "--test", str(bench_csv), "--orders", "2", "-o", "-")
    given = run(
        "orders", "--test", str(bench_csv), "--orders", "2", "--encoding", "cp1252",
        "--decimal", ",", "-o", "-",
    )  # fmt: skip
    assert detected.returncode == 0, detected.stderr
    assert given.stdout == detected.stdout
    wrong = run("orders", "--test", str(bench_csv), "--encoding", "utf-8")
    assert wrong.returncode == 2
    assert "not UTF-8 text" in wrong.stderr
    foreign = run("orders", "--test", str(bench_csv), "--group", "g1")
    assert foreign.returncode == 2
    assert "'group' is not one of the CSV reader's" in foreign.stderr


def test_cycle_windows_from_the_command_line(bench_csv):
    from torsionkit.datasets.analysis import measured_orders

    out = run("orders", "--test", str(bench_csv), "--orders", "2", "--cycle-windows", "-o", "-")
    assert out.returncode == 0, out.stderr
    table = pd.read_csv(io.StringIO(out.stdout))
    data = tk.read_test_data(bench_csv)
    cut = measured_orders(data, (2.0,), cycle_windows=True).cuts()[0].to_dataframe()
    np.testing.assert_allclose(table["amplitude"], cut["amplitude"], rtol=1e-12)
    # order 2 of 20 rpm, free of the order 0.5 (5 rpm) that one-revolution windows leak in:
    # within the documented accuracy of a 2 kHz speed channel (1e-3, docs/test-data.md)
    np.testing.assert_allclose(table["amplitude"], 20 * np.pi / 30, rtol=1e-3)
    single = run("orders", "--test", str(bench_csv), "--orders", "2", "-o", "-")
    leaked = pd.read_csv(io.StringIO(single.stdout))["amplitude"]
    assert np.max(np.abs(leaked / (20 * np.pi / 30) - 1)) > 1e-2


def test_every_verbs_help_shows_its_examples_each_on_a_line_of_its_own():
    import argparse

    from torsionkit.cli.main import build_parser

    parser = build_parser()
    (verbs,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for name, sub in verbs.choices.items():
        text = sub.format_help()
        _, _, examples = text.partition("\nexample")
        assert examples, f"{name}: no example in its help"
        lines = [line for line in examples.splitlines()[1:] if line.strip()]
        starts = [line.strip() for line in lines if not line.startswith("      ")]
        assert starts, name
        assert all(line.startswith(("torsionkit ", "source ")) for line in starts), (name, lines)
