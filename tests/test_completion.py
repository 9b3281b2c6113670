"""Shell completion: the generated bash script, run by bash itself."""

import shutil
import subprocess
import sys

import pytest

BASH = shutil.which("bash")

DRIVER = """
source "$1"
shift
COMP_WORDS=("$@"); COMP_CWORD=$((${#COMP_WORDS[@]}-1)); COMPREPLY=()
_torsionkit
printf '%s\\n' "${COMPREPLY[@]}"
"""


@pytest.fixture(scope="module")
def script(tmp_path_factory):
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "completion", "bash"],
        capture_output=True,
        text=True,
        check=True,
    )
    path = tmp_path_factory.mktemp("completion") / "torsionkit.bash"
    path.write_text(out.stdout)
    return path


@pytest.mark.skipif(BASH is None, reason="bash is not installed")
@pytest.mark.parametrize(
    ("words", "expected"),
    [
        (["torsionkit", "mo"], ["modes"]),
        (["torsionkit", "modes", "--mou"], ["--mounts"]),
        (["torsionkit", "modes", "--mounts", ""], ["fixed", "flexible"]),
        (["torsionkit", "hb", "--op", "co"], ["coast-3"]),
        (["torsionkit", "info", "compact-fwd-m"], ["compact-fwd-modified"]),
        (["torsionkit", "screen", "compact-fwd-st"], ["compact-fwd-study"]),
        (["torsionkit", "bode", "--res"], ["--response"]),
        (["torsionkit", "completion", ""], ["bash", "zsh"]),
    ],
)
def test_bash_completes_verbs_options_choices_and_names(script, tmp_path, words, expected):
    # run in an empty folder: no file name joins the bundled names
    out = subprocess.run(
        [BASH, "-c", DRIVER, "driver", str(script), *words],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    )
    assert out.stdout.split() == expected


@pytest.mark.skipif(BASH is None, reason="bash is not installed")
def test_files_are_completed_beside_the_names(script, tmp_path):
    (tmp_path / "my_vehicle.toml").write_text("")
    out = subprocess.run(
        [BASH, "-c", DRIVER, "driver", str(script), "torsionkit", "check", "my_"],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    )
    assert out.stdout.split() == ["my_vehicle.toml"]
