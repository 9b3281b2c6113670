"""The floors of the package run one way: every import, at the top or inside a function.

Floors from the bottom up; a module may import its own floor's package and the floors below
it, never a floor above nor a sibling package of its own floor. A result's ``plot`` method may
import :mod:`torsionkit.reports` (the one line that delegates its drawing). An import inside a
function is allowed only where it defers a heavy dependency, and says so: the run of import lines
is preceded by a comment ``# deferred: <reason>``.
"""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"

FLOORS: list[list[str]] = [
    ["torsionkit.errors"],
    ["torsionkit.toolkit", "torsionkit"],
    ["torsionkit.nonlinear.engine", "torsionkit.nonlinear.signals"],
    ["torsionkit.linear"],
    ["torsionkit.nonlinear.timedomain"],
    ["torsionkit.nonlinear.harmonic"],
    ["torsionkit.nonlinear", "torsionkit.datasets"],
    ["torsionkit.reports"],
    ["torsionkit.studies"],
    ["torsionkit.cli"],
    ["torsionkit.__main__"],
]


def _unit(module: str) -> tuple[int, str] | None:
    """Return the floor and the package (longest listed prefix) of a dotted module name."""
    best: tuple[int, str] | None = None
    for level, packages in enumerate(FLOORS):
        for package in packages:
            inside = module == package or module.startswith(package + ".")
            if inside and (best is None or len(package) > len(best[1])):
                best = (level, package)
    return best


def _modules():
    for path in sorted((SRC / "torsionkit").rglob("*.py")):
        name = ".".join(path.relative_to(SRC).with_suffix("").parts).removesuffix(".__init__")
        yield name, path


class _Imports(ast.NodeVisitor):
    """Every import of a module with the function it sits in (None at module level)."""

    def __init__(self) -> None:
        self.found: list[tuple[int, str, str | None]] = []
        self._stack: list[str] = []

    def visit_FunctionDef(self, node) -> None:
        self._stack.append(node.name)
        self.generic_visit(node)
        self._stack.pop()

    visit_AsyncFunctionDef = visit_FunctionDef  # noqa: N815 - the ast visitor's name

    def _add(self, node, names) -> None:
        where = self._stack[-1] if self._stack else None
        self.found.extend((node.lineno, name, where) for name in names)

    def visit_Import(self, node) -> None:
        self._add(node, [a.name for a in node.names])

    def visit_ImportFrom(self, node) -> None:
        if node.level:
            raise AssertionError(f"relative import at line {node.lineno}: use absolute imports")
        self._add(node, [node.module])


def _imports(path: pathlib.Path):
    visitor = _Imports()
    visitor.visit(ast.parse(path.read_text(encoding="utf-8")))
    return visitor.found


def _allowed(source: str, target: str, where: str | None) -> bool:
    a, b = _unit(source), _unit(target)
    if a is None or b is None or target == "torsionkit":
        return True
    if where == "plot" and b[1] == "torsionkit.reports":
        return True  # a result's plot() delegates to reports
    if b[0] < a[0]:
        return True
    return b[0] == a[0] and b[1] == a[1]


def _deferred_reason(lines: list[str], lineno: int) -> bool:
    """Return whether the run of import lines holding ``lineno`` follows a ``# deferred:`` note."""
    k = lineno - 2
    while k >= 0:
        text = lines[k].strip()
        if text.startswith(("import ", "from ")) or text.startswith(")") or text.endswith(","):
            k -= 1
            continue
        return text.startswith("# deferred:") and len(text) > len("# deferred:") + 3
    return False


def test_the_floors_are_listed_for_every_package():
    unplaced = [name for name, _ in _modules() if _unit(name) is None]
    assert unplaced == []


def test_no_import_runs_against_the_floors():
    wrong = [
        f"{name}:{line} imports {target}" + (f" (in {where})" if where else "")
        for name, path in _modules()
        for line, target, where in _imports(path)
        if target.startswith("torsionkit") and not _allowed(name, target, where)
    ]
    assert wrong == []


def test_imports_inside_functions_say_why_they_are_deferred():
    silent = []
    for name, path in _modules():
        lines = path.read_text(encoding="utf-8").splitlines()
        for line, target, where in _imports(path):
            if where is None:
                continue
            if where == "plot" and target.startswith("torsionkit.reports"):
                continue
            if not _deferred_reason(lines, line):
                silent.append(f"{name}:{line} {target} in {where}")
    assert silent == []


@pytest.mark.parametrize(
    ("source", "target", "allowed"),
    [
        ("torsionkit.toolkit.assembly", "torsionkit.linear.modal", False),
        ("torsionkit.linear.modal", "torsionkit.toolkit.assembly", True),
        ("torsionkit.nonlinear.harmonic.solve", "torsionkit.nonlinear.timedomain.rattle", True),
        ("torsionkit.nonlinear.timedomain.rattle", "torsionkit.nonlinear.harmonic.solve", False),
        ("torsionkit.nonlinear.engine.model", "torsionkit.nonlinear.signals.fourier", False),
        ("torsionkit.datasets.validation", "torsionkit.nonlinear.verification", False),
        ("torsionkit.reports.review", "torsionkit.studies.runner", False),
        ("torsionkit.studies.runner", "torsionkit.reports.review", True),
        ("torsionkit.cli.main", "torsionkit.studies.runner", True),
    ],
)
def test_the_rule_itself(source, target, allowed):
    assert _allowed(source, target, None) is allowed


SIMULATE_VERB = """
import sys
from torsionkit.cli.main import main
status = main(["simulate", "compact-fwd", "--maneuver", "coast-isc-3", "--duration", "0.002",
               "--no-progress", "-o", sys.argv[1]])
heavy = ("control", "scipy.signal", "matplotlib")
print("status", status, "loaded", *sorted(m for m in heavy if m in sys.modules))
"""


def test_the_simulate_verb_loads_neither_python_control_nor_scipy_signal(tmp_path):
    # the whole verb, from its imports to the files written, on 2 ms of simulated time
    run = subprocess.run(
        [sys.executable, "-c", SIMULATE_VERB, str(tmp_path / "run")],
        capture_output=True,
        text=True,
        check=False,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    last = run.stdout.splitlines()[-1]
    assert last.split() == ["status", "0", "loaded"], last  # none of the heavy modules
