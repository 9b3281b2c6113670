"""Registered model names: torsionkit's bundled vehicles and those of other installed packages."""

import sys
from importlib.metadata import EntryPoint

import pytest

from torsionkit.datasets import BUNDLED
from torsionkit.errors import ModelError
from torsionkit.toolkit import registry
from torsionkit.toolkit.modelfile import read_model, resolve_model_path


@pytest.fixture
def installed(monkeypatch, tmp_path):
    """Entry points as if a package ``acme`` registered a vehicle beside torsionkit."""
    (tmp_path / "van.toml").write_text(
        BUNDLED["compact-fwd"]
        .file.read_text(encoding="utf-8")
        .replace('name = "compact-fwd"', 'name = "acme-van"'),
        encoding="utf-8",
    )
    found = {"acme-van": tmp_path / "van.toml", "compact-fwd": tmp_path / "shadow.toml"}
    monkeypatch.setattr(sys.modules[__name__], "_ACME", found)
    points = [
        EntryPoint("acme", f"{__name__}:_acme_models", registry.GROUP),
        EntryPoint("bundled", "torsionkit.datasets.registry:bundled_model_files", registry.GROUP),
    ]
    monkeypatch.setattr(registry, "entry_points", lambda group: points)
    registry.registered_models.cache_clear()
    yield tmp_path
    registry.registered_models.cache_clear()


_ACME: dict = {}  # the vehicles of the package ``acme`` (set by the fixture)


def _acme_models():
    return _ACME


def test_the_bundled_models_are_registered_through_the_entry_point():
    registry.registered_models.cache_clear()
    models = registry.registered_models()
    assert list(models) == list(BUNDLED)
    assert all(models[name] == b.file for name, b in BUNDLED.items())


def test_another_package_registers_its_vehicles(installed):
    with pytest.warns(RuntimeWarning, match="'compact-fwd' of entry point 'acme'"):
        models = registry.registered_models()
    assert list(models) == [*BUNDLED, "acme-van"]  # torsionkit's own first
    assert models["compact-fwd"] == BUNDLED["compact-fwd"].file  # not shadowed
    assert resolve_model_path("acme-van") == installed / "van.toml"
    assert read_model("acme-van").name == "acme-van"


def test_an_unknown_name_lists_the_registered_ones():
    registry.registered_models.cache_clear()
    with pytest.raises(ModelError) as err:
        resolve_model_path("compact-fwdd")
    assert err.value.source == "compact-fwdd"
    assert f"not a bundled model name (bundled: {', '.join(BUNDLED)})" in str(err.value)
