"""API hygiene: documented units on every component field, the core free of edge imports."""

import dataclasses
import re
import subprocess
import sys

import pytest

from torsionkit.toolkit import components, engine_spec, model
from torsionkit.toolkit.fields import field_kinds

CLASSES = [
    obj
    for module in (components, engine_spec, model)
    for obj in vars(module).values()
    if dataclasses.is_dataclass(obj) and obj.__module__ == module.__name__
]


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_quantity_field_documents_its_unit(cls):
    doc = cls.__doc__ or ""
    kinds = field_kinds(cls)
    for f in dataclasses.fields(cls):
        if f.name == "type":
            continue
        entry = re.search(
            rf"^    (?:[\w, ]*\b)?{re.escape(f.name)}\b[\w, ]* :.*?(?=^    \w|\Z)",
            doc,
            re.S | re.M,
        )
        assert entry, f"{cls.__name__}.{f.name} is not documented"
        if f.name in kinds:
            assert re.search(r"\[[^\]]+\]", entry.group(0)), (
                f"{cls.__name__}.{f.name}: no unit in brackets"
            )


def test_unknown_keyword_raises():
    with pytest.raises(Exception, match="stifness"):
        components.Shaft(name="s", upstream="a", downstream="b", stiffness=1.0, stifness=2.0)


def test_core_does_not_import_the_edges():
    code = (
        "import sys, torsionkit.toolkit.assembly, torsionkit.toolkit.laws;"
        "print(sorted(m for m in sys.modules if m.startswith(('torsionkit.reports',"
        "'torsionkit.datasets', 'matplotlib'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
