"""Layshaft (countershaft) gearboxes: constant mesh, gear pairs on the layshaft, a direct gear.

The kinematics in closed form: the layshaft turns at 1/i_c of the input (i_c = z_layshaft/z_input
of the constant mesh) in the opposite sense; gear g drives the output at 1/(i_c·i_g), in the
input's sense (two external meshes); the direct gear locks the output to the input (ratio 1).
The modes of a chain through the box (rigid meshes: reflected inertias) are held against a
hand-assembled M, K.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import scipy.linalg

from torsionkit.errors import ModelError
from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit import assemble
from torsionkit.toolkit.modelfile import model_from_dict

J_DRIVE, J_INPUT, J_LAYSHAFT, J_OUTPUT, J_LOAD = 0.15, 2.0e-3, 3.0e-3, 4.0e-3, 0.5
"""Inertias of the test chain. [kg·m²]"""
K_INPUT, K_OUTPUT, K_GROUND = 800.0, 4000.0, 9000.0
"""Stiffnesses of the test chain. [N·m/rad]"""
CONSTANT = (17, 29)
"""Constant mesh: teeth on the input shaft and on the layshaft."""
GEARS = {1: (13, 37, "driven", 1.2e-3), 2: (19, 31, "driven", 1.0e-3), 3: (27, 23, "drive", 0.8e-3)}
"""Gear pairs: teeth on the layshaft and on the output shaft, which gear is free, its inertia."""
DIRECT = 4


def _data(mesh: str = "rigid") -> dict:
    inertia = {
        "drive": J_DRIVE,
        "input": J_INPUT,
        "layshaft": J_LAYSHAFT,
        "output": J_OUTPUT,
        "load": J_LOAD,
    }
    components = [
        {"type": "inertia", "name": n, "inertia": f"{j} kg*m^2"} for n, j in inertia.items()
    ]
    gears = [
        {
            "number": n,
            "teeth_drive": a,
            "teeth_driven": b,
            "free": free,
            "free_inertia": f"{j} kg*m^2",
        }
        for n, (a, b, free, j) in GEARS.items()
    ]
    gears.append({"number": DIRECT, "direct": True})
    components += [
        {
            "type": "gearbox",
            "name": "gearbox",
            "layout": "layshaft",
            "input_shaft": "input",
            "layshaft": "layshaft",
            "output_shaft": "output",
            "center_distance": "80 mm",
            "mesh": mesh,
            "mesh_stiffness": "3e8 N/m",
            "backlash": "0.08 mm",
            "free_gear_drag_viscous": "1e-4 N*m*s/rad",
            "constant_mesh": {"teeth_drive": CONSTANT[0], "teeth_driven": CONSTANT[1]},
            "gear": gears,
        },
        {
            "type": "shaft",
            "name": "k_in",
            "upstream": "drive",
            "downstream": "input",
            "stiffness": f"{K_INPUT} N*m/rad",
        },
        {
            "type": "shaft",
            "name": "k_out",
            "upstream": "output",
            "downstream": "load",
            "stiffness": f"{K_OUTPUT} N*m/rad",
        },
        {
            "type": "shaft",
            "name": "k_ground",
            "upstream": "load",
            "downstream": "ground",
            "stiffness": f"{K_GROUND} N*m/rad",
        },
        {
            "type": "housing",
            "name": "housing",
            "inertia": "10 kg*m^2",
            "mount_stiffness": "5e4 N*m/rad",
        },
    ]
    return {"name": "layshaft-chain", "mounts": "fixed", "gear": 1, "component": components}


@pytest.fixture(scope="module")
def model():
    return model_from_dict(_data(), "layshaft-chain")


def _ratio(number: int) -> float:
    """Overall speed ratio input/output of gear ``number``, closed form. [-]"""
    if number == DIRECT:
        return 1.0
    a, b, _, _ = GEARS[number]
    return CONSTANT[1] / CONSTANT[0] * b / a


@pytest.mark.parametrize("number", [*GEARS, DIRECT])
def test_speed_ratios_in_closed_form(model, number):
    dt = assemble(model, number)
    i_c = CONSTANT[1] / CONSTANT[0]
    column = dt.coordinates.index("input")
    row = {n: dt.transform[dt.dof_index(n), column] for n in ("input", "layshaft", "output")}
    sense = {n: dt.sense[dt.dof_index(n)] for n in row}
    # Rounding only: the ratios are quotients of small integers (1e-14 relative).
    assert row["layshaft"] == pytest.approx(1.0 / i_c, rel=1e-14)
    assert row["output"] == pytest.approx(1.0 / _ratio(number), rel=1e-14)
    assert (sense["input"], sense["layshaft"], sense["output"]) == (1, -1, 1)
    assert model.gearbox.overall_ratio(number) == pytest.approx(_ratio(number), rel=1e-15)


def test_direct_gear_locks_input_to_output(model):
    dt = assemble(model, DIRECT)
    sync = next(c for c in dt.constraints if c.name == f"gear{DIRECT}.sync")
    assert set(sync.nodes) == {"input", "output"}
    assert (
        dt.transform[dt.dof_index("output")].tolist()
        == dt.transform[dt.dof_index("input")].tolist()
    )
    # Every free gear turns loose in the direct gear (on its drag and its mesh).
    assert {f"gear{n}.free" for n in GEARS} <= set(dt.dof_names)
    assert not any(c.kind == "sync" and c.name != f"gear{DIRECT}.sync" for c in dt.constraints)


def _hand_assembled(number: int) -> tuple[np.ndarray, np.ndarray]:
    """M, K over (drive, input, load): the box's inertias reflected to the input shaft.

    θ_layshaft = θ_in/i_c; the selected gear's output θ_out = θ_in/(i_c·i_g) (θ_in direct);
    a free gear on the output shaft turns with its layshaft gear, θ = θ_layshaft/i_n, one on the
    layshaft with its output gear, θ = i_n·θ_out (angles in each shaft's own sense).
    """
    i_c = CONSTANT[1] / CONSTANT[0]
    out = 1.0 / _ratio(number)
    lay = 1.0 / i_c
    reflected = J_INPUT + J_LAYSHAFT * lay**2 + J_OUTPUT * out**2
    for _n, (a, b, free, j) in GEARS.items():
        i_n = b / a
        speed = lay / i_n if free == "driven" else i_n * out
        reflected += j * speed**2
    m = np.diag([J_DRIVE, reflected, J_LOAD])
    drive, inp, load = np.eye(3)
    springs = [(drive - inp, K_INPUT), (out * inp - load, K_OUTPUT), (load, K_GROUND)]
    k = sum(kk * np.outer(g, g) for g, kk in springs)
    return m, k


@pytest.mark.parametrize("number", [*GEARS, DIRECT])
def test_modes_of_a_layshaft_chain_match_a_hand_assembly(model, number):
    # Generalized eigenvalues of a 3×3 system: rounding ~1e-13, compared at 1e-9.
    import dataclasses

    lin = linearize(dataclasses.replace(model, gear=number), None)
    found = np.sort([m.frequency for m in modal_analysis(lin).modes if not m.rigid_body])
    m, k = _hand_assembled(number)
    expected = np.sqrt(scipy.linalg.eigh(k, m, eigvals_only=True)) / (2 * np.pi)
    assert found == pytest.approx(np.sort(expected), rel=1e-9)


def test_compliant_layshaft_box_assembles_with_its_contacts():
    model = model_from_dict(_data("compliant"), "layshaft-chain")
    dt = assemble(model, 2)
    meshes = {e.name for e in dt.elements if e.kind == "mesh"}
    assert meshes == {"constant.mesh", "gear1.mesh", "gear2.mesh", "gear3.mesh"}
    slip = assemble(model, DIRECT, slip=True)
    syncs = {e.name for e in slip.elements if e.kind == "friction"}
    assert syncs == {f"gear{n}.sync" for n in (*GEARS, DIRECT)}


def _error(data: dict) -> str:
    with pytest.raises(ModelError) as err:
        model_from_dict(data, "box.toml")
    return str(err.value)


def test_bad_layshaft_parameters_are_named():
    data = _data()
    box = data["component"][5]
    no_mesh = copy.deepcopy(data)
    del no_mesh["component"][5]["constant_mesh"]
    text = _error(no_mesh)
    assert "box.toml" in text
    assert "constant_mesh" in text
    two_shaft = copy.deepcopy(data)
    two_shaft["component"][5]["layout"] = "two_shaft"
    del two_shaft["component"][5]["layshaft"], two_shaft["component"][5]["constant_mesh"]
    assert "direct" in _error(two_shaft)
    toothed = copy.deepcopy(data)
    toothed["component"][5]["gear"][-1]["teeth_drive"] = 20
    assert "teeth_drive" in _error(toothed)
    assert box["layout"] == "layshaft"
    missing = copy.deepcopy(data)
    missing["component"][5]["layshaft"] = "countershaft"
    text = _error(missing)
    assert "layshaft" in text
    assert "countershaft" in text
