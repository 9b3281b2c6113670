"""Caches are checked on load and rebuilt when they do not match (controller maps)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from torsionkit.nonlinear.engine import controller
from torsionkit.nonlinear.engine.controller import ControllerMaps, maps_for
from torsionkit.toolkit import read_model


@pytest.fixture(scope="module")
def engine():
    return read_model("compact-fwd").engine


@pytest.fixture(scope="module")
def maps(engine):
    return maps_for(engine)


@pytest.mark.parametrize(
    ("content", "why"),
    [
        ("[]", "not a maps file"),
        ("null", "not a maps file"),
        ("{", "not a maps file"),
        ('{"speeds_rad_s": [1, 2]}', "no 'requests'"),
    ],
)
def test_a_damaged_maps_file_is_refused_with_why(tmp_path, content, why):
    path = tmp_path / "maps.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=why) as err:
        ControllerMaps.load(path)
    assert str(path) in str(err.value)


def _mangled(maps, tmp_path, change):
    data = maps.to_dict()
    change(data)
    path = tmp_path / "maps.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("change", "why"),
    [
        (lambda d: d.update(brake_torque_nm=d["brake_torque_nm"][:-1]), "has shape"),
        (lambda d: d.update(motored_torque_nm=[[0.0]]), "has shape"),
        (lambda d: d.update(requests=d["requests"][::-1]), "not an increasing grid"),
        (lambda d: d["intake_pressure_pa"][0].__setitem__(0, None), "non-finite"),
        (lambda d: d.update(burn_duration_rad="fast"), "not an array of numbers"),
        (lambda d: d["air_fuel_ratio"][1].__setitem__(2, float("inf")), "non-finite"),
    ],
)
def test_maps_of_the_wrong_shape_or_values_are_refused(maps, tmp_path, change, why):
    with pytest.raises(ValueError, match=why):
        ControllerMaps.load(_mangled(maps, tmp_path, lambda d: change(d)))


def test_a_saved_file_reads_back_equal(maps, tmp_path):
    again = ControllerMaps.load(maps.save(tmp_path / "maps.json"))
    for name in ("speeds", "requests", "brake_torque", "motored_torque", "intake_pressure"):
        np.testing.assert_array_equal(getattr(again, name), getattr(maps, name))


def test_the_cache_is_rebuilt_when_damaged_or_foreign(engine, maps, tmp_path, monkeypatch):
    built = []

    def build(e):
        built.append(e.name)
        return maps

    monkeypatch.setattr(controller, "build_maps", build)
    first = maps_for(engine, cache_dir=tmp_path)  # no cache: built and saved
    assert built == [engine.name]
    (path,) = tmp_path.glob("maps-*.json")
    assert maps_for(engine, cache_dir=tmp_path).meta == first.meta  # read back, not built
    assert len(built) == 1
    for content in ("[]", "null", "{}"):
        path.write_text(content)
        maps_for(engine, cache_dir=tmp_path)
    assert len(built) == 4  # each damaged file rebuilt
    foreign = tmp_path / "foreign.json"
    maps.save(foreign)  # valid maps, but not written for this engine's key
    data = json.loads(foreign.read_text())
    data["meta"].pop("cache_key", None)
    path.write_text(json.dumps(data))
    maps_for(engine, cache_dir=tmp_path)
    assert len(built) == 5
    shutil.rmtree(tmp_path)
