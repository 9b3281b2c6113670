"""Element torque laws: sheet values, MSL ElastoBacklash semantics, tangents vs differences."""

import math

import numpy as np
import pytest

from torsionkit.toolkit import assemble, read_model
from torsionkit.toolkit.laws import ContactLaw, DragLaw, IsolatorTable, evaluate, tangent


def contact_torque(delta, rate, k, c, lash):
    return evaluate(ContactLaw(k, c, lash), delta, rate)[0]


def drag_torque(rate, coulomb, viscous):
    return evaluate(DragLaw(coulomb, viscous), 0.0, rate)[0]  # ε = 0: the exact sign


DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def isolators():
    out = {}
    for name in ("compact-fwd", "compact-fwd-modified"):
        model = read_model(name)
        out[name] = IsolatorTable.from_component(model.component("isolator"))
    return out


def test_isolator_curve_matches_sheet(isolators):
    iso = isolators["compact-fwd"]
    k1, k2, k3 = 0.6 / DEG, 6.0 / DEG, 15.0 / DEG
    # Hand values from the reference vehicle's stage table (N·m/deg × deg): exact piecewise-linear
    # sums.
    assert iso.elastic_torque(2.0 * DEG) == pytest.approx(k1 * 2 * DEG, rel=1e-12)
    assert iso.elastic_torque(5.0 * DEG) == pytest.approx(0.6 * 5 + 6.0 * 2, rel=1e-12)
    assert iso.elastic_torque(10.0 * DEG) == pytest.approx(0.6 * 10 + 6.0 * 7 + 15.0 * 3, rel=1e-12)
    # Coast side, original: no stage 2, the abrupt knee at -3.5 deg.
    assert iso.elastic_torque(-3.0 * DEG) == pytest.approx(-0.6 * 3, rel=1e-12)
    assert iso.elastic_torque(-5.0 * DEG) == pytest.approx(-0.6 * 5 - 15.0 * 1.5, rel=1e-12)
    assert iso.tangent_stiffness(-3.0 * DEG) == pytest.approx(k1)
    assert iso.tangent_stiffness(-4.0 * DEG) == pytest.approx(k1 + k3)
    assert iso.tangent_stiffness(5.0 * DEG) == pytest.approx(k1 + k2)
    # Beyond the stop the stop stiffness adds.
    assert iso.tangent_stiffness(14.0 * DEG) == pytest.approx(k1 + k2 + k3 + 50000.0)
    # Modified: stage 2 joins at -2.0 deg on the coast side.
    mod = isolators["compact-fwd-modified"]
    assert mod.tangent_stiffness(-3.0 * DEG) == pytest.approx(k1 + k2)
    assert mod.elastic_torque(-3.0 * DEG) == pytest.approx(-0.6 * 3 - 6.0 * 1.0, rel=1e-12)


def test_isolator_friction_is_half_the_loop_widths(isolators):
    iso = isolators["compact-fwd"]
    assert iso.friction_torque(1.0 * DEG) == pytest.approx(0.2)
    assert iso.friction_torque(5.0 * DEG) == pytest.approx(0.2 + 1.0)
    assert iso.friction_torque(8.0 * DEG) == pytest.approx(0.2 + 1.0 + 4.0)
    assert iso.friction_torque(-4.0 * DEG) == pytest.approx(0.2 + 4.0)


@pytest.mark.parametrize("name", ["compact-fwd", "compact-fwd-modified"])
def test_isolator_tangent_equals_finite_difference(isolators, name):
    iso = isolators[name]
    # Points away from knees (knees at 0, 3, 7, 13 / -2, -3.5, -8 deg); central difference of a
    # piecewise-linear law is exact up to rounding: tolerance 1e-6 relative.
    for angle in (-9.0, -6.0, -3.0, -2.5, -1.0, 1.0, 4.0, 9.0, 15.0):
        d = angle * DEG
        h = 1e-6
        fd = (iso.elastic_torque(d + h) - iso.elastic_torque(d - h)) / (2 * h)
        assert iso.tangent_stiffness(d) == pytest.approx(fd, rel=1e-6)


def test_contact_semantics():
    k, c, lash = 1e5, 10.0, 0.01
    b = lash / 2
    # Inside the gap: nothing, whatever the speed.
    assert contact_torque(0.004, 5.0, k, c, lash) == 0.0
    # First contact (zero penetration) at closing speed: the damping is capped, torque continuous.
    assert contact_torque(b + 1e-12, 100.0, k, c, lash) == pytest.approx(2 * k * 1e-12)
    # Separating fast: the contact never pulls.
    assert contact_torque(b + 1e-5, -100.0, k, c, lash) == 0.0
    assert contact_torque(-b - 1e-5, 100.0, k, c, lash) == 0.0
    # Slow in contact: spring plus damper.
    assert contact_torque(b + 1e-3, 0.5, k, c, lash) == pytest.approx(k * 1e-3 + c * 0.5)
    assert contact_torque(-b - 1e-3, -0.5, k, c, lash) == pytest.approx(-(k * 1e-3 + c * 0.5))


def test_contact_tangent_equals_finite_difference():
    k, c, lash = 2e5, 3.0, 0.004
    for d in (-0.01, -0.001, 0.0, 0.001, 0.01):
        h = 1e-7
        fd_k = (contact_torque(d + h, 0.0, k, c, lash) - contact_torque(d - h, 0.0, k, c, lash)) / (
            2 * h
        )
        fd_c = (contact_torque(d, 1e-6, k, c, lash) - contact_torque(d, -1e-6, k, c, lash)) / 2e-6
        kt, ct = tangent(ContactLaw(k, c, lash), d)
        assert kt == pytest.approx(fd_k, rel=1e-6, abs=1e-9)
        assert ct == pytest.approx(fd_c, rel=1e-6, abs=1e-9)


def test_drag_law():
    assert drag_torque(2.0, 0.15, 1e-4) == pytest.approx(0.15 + 2e-4)
    assert drag_torque(-2.0, 0.15, 1e-4) == pytest.approx(-0.15 - 2e-4)
    assert drag_torque(0.0, 0.15, 1e-4) == 0.0


def test_mesh_laws_in_angle_of_drive_gear():
    dt = assemble(read_model("compact-fwd"), 3)
    mesh = dt.element("gear3.mesh")
    r_drive = 0.075 / (1 + 36 / 28)
    assert mesh.law.stiffness == pytest.approx(2.0e8 * r_drive**2, rel=1e-12)
    assert mesh.law.lash == pytest.approx(0.06e-3 / r_drive, rel=1e-12)
    final = dt.element("final_drive")
    r_pinion = 0.095 / (65 / 16)
    assert final.law.stiffness == pytest.approx(4.0e8 * r_pinion**2, rel=1e-12)
    assert np.isfinite(final.law.damping)
    assert final.law.damping > 0


@pytest.mark.parametrize("name", ["compact-fwd", "compact-fwd-modified"])
def test_isolator_inverse_is_exact(isolators, name):
    iso = isolators[name]
    angles = np.linspace(-10.0, 15.0, 2001) * DEG  # both stops crossed
    # Round trip through the forward law: exact to rounding of the piecewise-linear pieces.
    assert iso.elastic_angle(iso.elastic_torque(angles)) == pytest.approx(angles, abs=1e-12)
