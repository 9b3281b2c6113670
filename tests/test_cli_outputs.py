"""Output conventions of the command line: ``-o -``, one meaning of ``--output``, JSON errors."""

import io
import json
import subprocess
import sys

import pandas as pd
import pytest

import torsionkit as tk


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "torsionkit", *args],
        capture_output=True,
        text=True,
        check=False,
        cwd=cwd,
    )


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
