"""The model file's JSON Schema: every bundled model is valid, broken forms are not."""

import json
import subprocess
import sys
import tomllib

import jsonschema
import pytest

import torsionkit as tk
from torsionkit.datasets import BUNDLED
from torsionkit.datasets.registry import bundled_model_path
from torsionkit.errors import ModelError
from torsionkit.toolkit.modelfile import model_from_dict


@pytest.fixture(scope="module")
def validator():
    schema = tk.model_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_every_bundled_model_is_valid(validator, name):
    data = tomllib.loads(bundled_model_path(name).read_text(encoding="utf-8"))
    assert [e.message for e in validator.iter_errors(data)] == []


def _reference():
    return tomllib.loads(bundled_model_path("compact-fwd").read_text(encoding="utf-8"))


def _component(data, kind):
    return next(c for c in data["component"] if c["type"] == kind)


@pytest.mark.parametrize(
    ("change", "says"),
    [
        (lambda d: _component(d, "shaft").update(stiffness=-5.0), "minimum"),
        (lambda d: _component(d, "shaft").update(stiffness="stiff"), "stiff"),
        (lambda d: _component(d, "shaft").update(stiffnes=5.0), "stiffnes"),
        (lambda d: _component(d, "inertia").update(inertia=True), "True"),
        (lambda d: d.pop("component"), "component"),
    ],
    ids=["negative stiffness", "not a value", "misspelt field", "boolean", "no components"],
)
def test_broken_forms_are_invalid_and_refused_by_the_reader(validator, change, says):
    data = _reference()
    change(data)
    errors = list(validator.iter_errors(data))
    assert errors
    assert any(says in message for message in _messages(errors))
    # the reader refuses it too (the schema adds no rule of its own)
    with pytest.raises(ModelError):
        model_from_dict(data, "<test>")


def _messages(errors) -> list[str]:
    """Every message of the errors and of the alternatives they tried (anyOf, oneOf)."""
    out = []
    for e in errors:
        out.append(e.message)
        out.extend(_messages(e.context or []))
    return out


def test_unit_strings_are_valid_quantities(validator):
    data = _reference()
    _component(data, "shaft").update(stiffness="500 N*m/deg")
    assert list(validator.iter_errors(data)) == []
    shaft = next(c for c in data["component"] if c["type"] == "shaft")
    quantity = validator.schema["$defs"]["Shaft"]["properties"]["stiffness"]
    assert quantity["x-si-unit"] == "N·m/rad"
    assert shaft["stiffness"] == "500 N*m/deg"


def test_the_command_line_prints_the_same_schema():
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "schema"], capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout) == json.loads(json.dumps(tk.model_schema()))
