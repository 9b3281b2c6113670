"""Model files and bundled vehicles: sheet values, round trips, gearbox topology per gear."""

import math

import pytest

from torsionkit.datasets import BUNDLED, read_mwm_pressure_curve, read_mwm_vibratory_torque
from torsionkit.toolkit import assemble, model_from_dict, model_to_dict, read_model, write_model

DEG = math.pi / 180.0
RPM = math.pi / 30.0


@pytest.mark.parametrize("name", list(BUNDLED))
def test_load_save_load_is_equal(name, tmp_path):
    model = read_model(name)
    path = write_model(model, tmp_path / f"{name}.toml")
    again = read_model(path) if model.engine is None or model.engine.excitation is None else None
    if again is None:  # data files are relative to the model: validate without the file check
        again = model_from_dict(__import__("tomllib").loads(path.read_text()))
    assert again == model
    assert model_to_dict(again) == model_to_dict(model)


def test_compact_fwd_values_from_sheet():
    m = read_model("compact-fwd")
    e = m.engine
    assert (e.bore, e.stroke, e.conrod) == pytest.approx((0.079, 0.0815, 0.140))
    assert e.rod_ratio == pytest.approx(0.2911, abs=5e-5)  # sheet gives λ to 4 digits
    assert e.total_displacement == pytest.approx(1.598e-3, rel=5e-4)  # sheet: 1.598 L
    assert [p / DEG for p in e.phases] == pytest.approx([0, 540, 180, 360])
    # Sheet: crank 0.035 + flywheel with disc facings 0.115; the file splits the facings off
    # (0.003 on the clutch disc) so that the clutch can slip; the sum is the reference vehicle's.
    assert e.rigid_inertia + m.component("clutch_disc").inertia == pytest.approx(0.150)
    assert e.valves.intake_window[0] / DEG == pytest.approx(348.0)
    assert e.valves.intake_window[1] / DEG == pytest.approx(588.0)
    assert e.friction_torque(2500 * RPM) == pytest.approx(12.75)
    iso = m.component("isolator")
    assert [s.stiffness * DEG for s in iso.stages] == pytest.approx([0.6, 6.0, 15.0])
    assert iso.stages[1].engage_coast is None
    assert read_model("compact-fwd-modified").component("isolator").stages[1].engage_coast == (
        pytest.approx(-2.0 * DEG)
    )
    box = m.gearbox
    assert [round(g.ratio, 3) for g in box.gears] == [3.455, 1.944, 1.286, 0.969, 0.800]
    vehicle = m.component("vehicle")
    assert vehicle.inertia == pytest.approx(1250 * 0.295**2)
    assert m.component("housing").mount_damping == pytest.approx(2 * 0.08 * math.sqrt(45000 * 14))


@pytest.mark.parametrize("gear", ["neutral", 1, 2, 3, 4, 5])
def test_gear_selection_gives_the_topology(gear):
    dt = assemble(read_model("compact-fwd"), gear)
    synced = {c.name for c in dt.constraints if c.kind == "sync"}
    drags = {e.name for e in dt.elements if e.kind == "drag" and e.name.startswith("gear")}
    for n in range(1, 6):
        if n == gear:
            assert synced == {f"gear{n}.sync"}
            assert f"gear{n}.free" not in dt.coordinates
        else:
            assert f"gear{n}.drag" in drags
            assert f"gear{n}.free" in dt.coordinates
        assert dt.element(f"gear{n}.mesh").kind == "mesh"
    if gear == "neutral":
        assert not synced
    # The engine always stays free to turn, the housing exists, results name physical DOFs.
    assert "engine" in dt.coordinates
    assert "housing" in dt.coordinates


def test_friswell_and_mwm_bundled():
    fr = assemble(read_model("friswell-5"))
    assert fr.dof_names == ("disk0", "disk1", "disk2", "disk3", "disk4")
    mwm = read_model("mwm-6cyl")
    dt = assemble(mwm)
    assert len(dt.dofs) == 9
    assert dt.engine_dofs == tuple(f"throw{i}" for i in range(1, 7))
    assert [p / DEG for p in mwm.engine.phases] == pytest.approx([0, 480, 240, 600, 120, 360])
    angle, pressure = read_mwm_pressure_curve()
    assert angle[-1] == pytest.approx(4 * math.pi, abs=0.02)
    assert pressure.max() == pytest.approx(15.2, rel=1e-3)
    speed, torque = read_mwm_vibratory_torque(31)
    assert speed.min() == pytest.approx(1003.9 * RPM, rel=1e-3)
    assert torque.max() > 9000


def test_model_format_doc_shows_the_bundled_vehicle_verbatim():
    from pathlib import Path

    doc = (Path(__file__).parents[1] / "docs" / "model-format.md").read_text(encoding="utf-8")
    block = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    assert block == BUNDLED["compact-fwd"].file.read_text(encoding="utf-8")
