"""Assembly: constraint elimination, reflected inertias, mount reactions, topology errors."""

import numpy as np
import pytest

from torsionkit.errors import ConfigurationError, ModelError
from torsionkit.toolkit import (
    GearPair,
    Housing,
    Inertia,
    Shaft,
    VehicleModel,
    assemble,
    read_model,
)


def _chain(*components, mounts="fixed"):
    return VehicleModel(name="test", components=components, mounts=mounts)


@pytest.mark.parametrize("gear", ["neutral", 1, 3, 5])
@pytest.mark.parametrize("mounts", ["fixed", "flexible"])
def test_transform_satisfies_every_constraint(gear, mounts):
    dt = assemble(read_model("compact-fwd"), gear, mounts)
    for c in dt.constraints:
        residual = c.coefficients @ dt.transform
        assert np.abs(residual).max() < 1e-12, c.name
    # Each independent coordinate is its own physical DOF.
    for k, name in enumerate(dt.coordinates):
        row = dt.transform[dt.dof_index(name)]
        assert row[k] == 1.0
        assert np.count_nonzero(row) == 1


def test_rigid_gear_reflects_inertia():
    j1, j2, i = 0.2, 0.05, 3.0
    model = _chain(
        Inertia(name="a", inertia=j1),
        Inertia(name="b", inertia=j2),
        GearPair(name="g", drive="a", driven="b", ratio=i),
    )
    dt = assemble(model)
    assert dt.coordinates == ("a",)
    # Closed form: J_eq = J1 + J2/i² referred to the drive shaft.
    assert dt.mass_matrix[0, 0] == pytest.approx(j1 + j2 / i**2, rel=1e-14)
    assert dt.transform[dt.dof_index("b")][0] == pytest.approx(1 / i)
    assert dt.sense[dt.dof_index("b")] == -1


@pytest.mark.parametrize("external", [True, False])
def test_gear_reaction_reaches_the_housing(external):
    # Quasi-static: engine torque T on the drive shaft (reaction on the housing), the load takes
    # i·T off the driven shaft. The only external torques on the whole powertrain are that load,
    # -i·T·d_b in absolute terms, and the mount torque M, so M = d_b·i·T; the generalized force the
    # drivetrain puts on the housing coordinate is -M.
    i, torque = 2.5, 100.0
    model = _chain(
        Inertia(name="a", inertia=0.1),
        Inertia(name="b", inertia=0.1),
        Housing(name="housing", inertia=10.0, mount_stiffness=1e5),
        GearPair(name="g", drive="a", driven="b", ratio=i, external=external),
        mounts="flexible",
    )
    dt = assemble(model)
    f = np.zeros(len(dt.dofs))
    a, b, h = (dt.dof_index(n) for n in ("a", "b", "housing"))
    f[a] += torque
    f[h] -= torque * dt.sense[a]
    f[b] -= i * torque
    q = dt.transform.T @ f
    assert q[dt.coordinates.index("a")] == pytest.approx(0.0, abs=1e-12)
    d_b = -1.0 if external else 1.0
    assert dt.sense[b] == d_b
    assert q[dt.coordinates.index("housing")] == pytest.approx(-d_b * i * torque, rel=1e-12)


def test_effective_inertia_through_differential():
    dt = assemble(read_model("compact-fwd"), 3, "fixed")
    # The case moves with both sides: J = J_case + J_left + J_right (sheet values).
    assert dt.effective_inertia("differential") == pytest.approx(0.030 + 2 * 1.5e-3, rel=1e-12)
    # Gear 3 mesh: drive side is hub + input shaft + gear 3 free gear (locked).
    assert dt.effective_inertia("gear3.free") == pytest.approx(0.0012 + 3.0e-3 + 0.30e-3)
    law = dt.element("gear3.mesh").law
    j_a, j_b = 0.0012 + 3.0e-3 + 0.30e-3, 4.5e-3 / (36 / 28) ** 2
    expected = 2 * 0.05 * np.sqrt(law.stiffness * j_a * j_b / (j_a + j_b))
    assert law.damping == pytest.approx(expected, rel=1e-12)


def test_over_constrained_gears_are_reported():
    model = _chain(
        Inertia(name="a", inertia=0.1),
        Inertia(name="b", inertia=0.1),
        GearPair(name="g1", drive="a", driven="b", ratio=2.0, external=False),
        GearPair(name="g2", drive="a", driven="b", ratio=3.0, external=False),
    )
    with pytest.raises(ModelError, match="over-constrained"):
        assemble(model)


def test_massless_node_is_condensable_not_inverted():
    model = _chain(
        Inertia(name="a", inertia=0.1),
        Inertia(name="mid", inertia=0.0),
        Inertia(name="b", inertia=0.2),
        Shaft(name="s1", upstream="a", downstream="mid", stiffness=1e3),
        Shaft(name="s2", upstream="mid", downstream="b", stiffness=2e3),
    )
    dt = assemble(model)
    assert dt.massless == ("mid",)


def test_bad_configuration():
    model = read_model("compact-fwd")
    with pytest.raises(ConfigurationError, match="gear 7 does not exist"):
        assemble(model, 7)
    with pytest.raises(ConfigurationError, match="mounts"):
        assemble(model, 3, "floating")
    with pytest.raises(ConfigurationError, match="no element named"):
        assemble(model, 3).element("gear3.drag")
