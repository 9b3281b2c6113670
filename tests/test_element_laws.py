"""One definition per element law: the simulator, the harmonic balance and the linearization agree.

Every law type is evaluated three ways at random states: through the simulator's compiled
right-hand side (one element between two unit inertias: its acceleration is −τ), through the
harmonic balance's packed residual laws (operating values zero: the residual is τ), and through
:func:`~torsionkit.toolkit.laws.evaluate`. They are held together to 1e-12 relative (one compiled
function behind all three; only the surrounding arithmetic differs). The slopes each law returns
are held to central differences, and the linearization's tangent to the simulator's own torque.
A scan of the sources finds each law's formula in one file.
"""

from __future__ import annotations

import math
import pathlib
import re

import numpy as np
import pytest

from torsionkit.nonlinear.harmonic.laws import PackedLaws
from torsionkit.nonlinear.timedomain import _kernels as sk
from torsionkit.toolkit import read_model
from torsionkit.toolkit.laws import (
    LAWS,
    N_PARAMS,
    ContactLaw,
    DragLaw,
    FrictionLaw,
    IsolatorHysteresis,
    IsolatorTable,
    LawKind,
    LinearLaw,
    TyreSlipLaw,
    evaluate,
    tangent,
)
from torsionkit.toolkit.laws import friction as friction_row

SRC = pathlib.Path(__file__).resolve().parents[1] / "src" / "torsionkit"
EPS = 0.01  # [rad/s] the simulator's default regularization


def _isolator():
    return IsolatorTable.from_component(read_model("compact-fwd").component("isolator"))


def _laws():
    """One law of each kind, with its state scales (angle [rad], speed [rad/s])."""
    return {
        LawKind.LINEAR: (LinearLaw(2.0e4, 3.0, 0.02), 0.01, 5.0),
        LawKind.CONTACT: (ContactLaw(5.0e4, 0.3, 2.0e-3), 2.0e-3, 50.0),
        LawKind.ISOLATOR: (_isolator(), 0.25, 3.0),
        LawKind.DRAG: (DragLaw(0.4, 0.002), 1.0, 0.05),
        LawKind.FRICTION: (FrictionLaw(150.0, (0.0, 5.0, 20.0), (1.0, 0.85, 0.8)), 1.0, 30.0),
        LawKind.HYSTERESIS: (IsolatorHysteresis(_isolator()), 0.25, 3.0),
        LawKind.SLIP: (TyreSlipLaw(8.0e4, 4000.0, 0.3, 50.0, 1.65, -0.5), 1.0, 8.0),
    }


STICK_SLIP = (LawKind.FRICTION, LawKind.HYSTERESIS)  # rows with a mode the simulator switches


def _row(law, eps: float) -> np.ndarray:
    row = law.pack(eps)
    if law.kind in STICK_SLIP:
        row[friction_row.MODE] = 0.0  # slipping
        row[friction_row.DIRECTION] = 1.0
    return row


def _simulator_torque(law, delta, rate, eps=EPS) -> np.ndarray:
    """τ of ``law`` from the simulator's right-hand side, one element between unit inertias."""
    n = 2
    row = _row(law, eps)
    out = np.zeros(2 * n)
    tau = np.empty(delta.size)
    for i, (d, r) in enumerate(zip(delta, rate, strict=True)):
        y = np.array([d, 0.0, r, 0.0])
        sk.rhs.py_func(
            0.0,
            y,
            sk.plant(
                n,
                np.eye(n),
                np.zeros((n, n)),
                np.zeros((n, n)),
                np.array([int(law.kind)], np.int64),
                np.array([[1.0, -1.0]]),
                row[None, :].copy(),
                np.zeros(6),
                np.zeros(n),
                np.zeros(n),
            ),
            sk.KernelEngine.none(),
            sk.Prescribed(np.zeros(n), np.zeros(4)),
            out,
            np.zeros(sk.scratch_size(n, 1)),
        )
        tau[i] = -out[n]
    return tau


def _packed_torque(law, delta, rate, eps=EPS):
    packed = PackedLaws.of([law], eps)
    if law.kind in STICK_SLIP:
        packed.rows[:] = _row(law, eps)
    op = np.zeros((1, 5))
    f, dfx, dfv = packed.residual(delta[None, :], rate[None, :], op, np.array([True]))
    return f[0], dfx[0], dfv[0]


def _evaluated(law, delta, rate, eps=EPS):
    if law.kind in STICK_SLIP:
        from torsionkit.toolkit.laws.point import law_point

        row = _row(law, eps)
        out = np.array(
            [law_point(int(law.kind), d, r, row) for d, r in zip(delta, rate, strict=True)]
        )
        return out[:, 0], out[:, 1], out[:, 2]
    return evaluate(law, delta, rate, eps)


@pytest.mark.parametrize("kind", list(LawKind), ids=lambda k: k.name.lower())
def test_simulator_harmonic_balance_and_evaluation_share_one_law(kind):
    law, scale_x, scale_v = _laws()[kind]
    rng = np.random.default_rng(int(kind) + 11)
    delta = rng.uniform(-1.5, 1.5, 400) * scale_x
    rate = rng.uniform(-1.5, 1.5, 400) * scale_v
    if kind in STICK_SLIP:
        rate = np.abs(rate)  # slipping in its direction
    tau_sim = _simulator_torque(law, delta, rate)
    tau_hb, dx_hb, dv_hb = _packed_torque(law, delta, rate)
    tau, dx, dv = _evaluated(law, delta, rate)
    scale = np.max(np.abs(tau)) + 1e-300
    np.testing.assert_allclose(tau_sim, tau, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(tau_hb, tau, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(dx_hb, dx, rtol=1e-12)
    np.testing.assert_allclose(dv_hb, dv, rtol=1e-12)
    assert np.any(tau != 0.0)


@pytest.mark.parametrize("kind", list(LawKind), ids=lambda k: k.name.lower())
def test_each_laws_slopes_are_its_differences(kind):
    """∂τ/∂δ and ∂τ/∂δ̇ against central differences of the simulator's torque.

    Steps of 1e-7 of the state scales; samples whose difference straddles a kink (the pieces on
    the two sides differ) are skipped. The laws are piecewise linear in δ, and smooth in δ̇ at the
    regularization ε = 0.01 rad/s ≫ the step: held to 1e-5 relative.
    """
    law, scale_x, scale_v = _laws()[kind]
    rng = np.random.default_rng(int(kind) + 23)
    delta = rng.uniform(-1.5, 1.5, 300) * scale_x
    rate = rng.uniform(-1.5, 1.5, 300) * scale_v
    if kind in STICK_SLIP:
        rate = np.abs(rate) + 0.1
    _, dx, dv = _evaluated(law, delta, rate)
    hx, hv = 1e-7 * scale_x, 1e-7 * scale_v
    up, down = (_simulator_torque(law, delta + s * hx, rate) for s in (1.0, -1.0))
    right, left = (_simulator_torque(law, delta, rate + s * hv) for s in (1.0, -1.0))
    mid = _simulator_torque(law, delta, rate)
    fd_x = (up - down) / (2 * hx)
    fd_v = (right - left) / (2 * hv)
    # one piece on both sides: the one-sided differences agree
    tol_x = 1e-6 * np.abs(dx).max()
    smooth_x = np.isclose((up - mid) / hx, (mid - down) / hx, rtol=1e-6, atol=tol_x)
    smooth_v = np.isclose((right - mid) / hv, (mid - left) / hv, rtol=1e-4, atol=1e-9)
    assert smooth_x.sum() > 200
    assert smooth_v.sum() > 200
    scale_dx = np.abs(dx).max() + 1e-300
    scale_dv = np.abs(dv).max() + 1e-300
    np.testing.assert_allclose(fd_x[smooth_x], dx[smooth_x], rtol=1e-5, atol=1e-5 * scale_dx)
    np.testing.assert_allclose(fd_v[smooth_v], dv[smooth_v], rtol=1e-5, atol=1e-5 * scale_dv)


@pytest.mark.parametrize(
    "kind",
    [LawKind.LINEAR, LawKind.CONTACT, LawKind.ISOLATOR, LawKind.SLIP],
    ids=lambda k: k.name.lower(),
)
def test_the_linearizations_tangent_is_the_simulators_slope_without_friction(kind):
    """The tangent (k, c) at rest equals differences of the simulator's torque with ε = ∞.

    Dry friction has no tangent; the simulator's law with its friction left out (ε = ∞) is the
    elastic and viscous law whose slopes the linear model takes. The law is piecewise linear:
    away from kinks a central difference is exact but for rounding, about 1e-15·|τ|/h; held to
    1e-13·max|τ|/h (and 1e-6 relative for the stiffness, whose step is 1e-7 of the angle scale).
    """
    law, scale_x, _ = _laws()[kind]
    rng = np.random.default_rng(int(kind) + 37)
    delta = rng.uniform(-1.5, 1.5, 200) * scale_x
    k, c = tangent(law, delta)
    hx, hv = 1e-7 * scale_x, 1e-3
    zero = np.zeros_like(delta)
    up = _simulator_torque(law, delta + hx, zero, eps=math.inf)
    down = _simulator_torque(law, delta - hx, zero, eps=math.inf)
    mid = _simulator_torque(law, delta, zero, eps=math.inf)
    smooth = np.isclose(up - mid, mid - down, rtol=1e-6, atol=1e-9 * np.abs(mid).max())
    assert smooth.sum() > 100
    np.testing.assert_allclose(((up - down) / (2 * hx))[smooth], k[smooth], rtol=1e-6)
    closed = k > 0  # in contact (a contact in its lash has no damping either)
    forward = _simulator_torque(law, delta, zero + hv, eps=math.inf)
    backward = _simulator_torque(law, delta, zero - hv, eps=math.inf)
    fd_c = (forward - backward) / (2 * hv)
    rounding = 1e-13 * np.abs(mid).max() / hv
    np.testing.assert_allclose(fd_c[smooth & closed], c[smooth & closed], rtol=0, atol=rounding)


def test_every_kind_has_one_law_type_and_a_row_that_fits():
    assert [law.kind for law in LAWS] == list(LawKind)
    for law, _, _ in _laws().values():
        row = law.pack(EPS)
        assert row.shape == (N_PARAMS,)
        tau, dx, dv = evaluate(law, np.array([0.3]), np.array([0.2]), EPS)
        assert np.isfinite(np.concatenate([tau, dx, dv])).all()


def _code(path: pathlib.Path) -> str:
    """Return the source of ``path`` without docstrings and comments."""
    text = re.sub(r'"""(?:.|\n)*?"""', "", path.read_text(encoding="utf-8"))
    return "\n".join(line.split("#", 1)[0] for line in text.splitlines())


@pytest.mark.parametrize(
    ("formula", "home"),
    [
        (r"spring \+ damper", "toolkit/laws/contact.py"),  # the MSL contact's damper cap
        (r"\btanh\(", "toolkit/laws/friction_sign.py"),  # regularized dry friction
        (r"\(y1 - y0\) \* \(speed - x0\)", "toolkit/laws/friction.py"),  # friction table
        (r"\babs\([^()]*\) > (?:half|0\.5 \*)", "toolkit/laws/contact.py"),  # the free play
        (r"STOP_STIFFNESS\] \* \(delta", "toolkit/laws/isolator.py"),  # isolator stops
        (r"\(delta - p\[base \+ [12]\]\)", "toolkit/laws/isolator.py"),  # isolator stages
        (r"c \* math\.atan\(phi\)", "toolkit/laws/slip.py"),  # the magic formula
    ],
)
def test_each_law_formula_is_written_once(formula, home):
    found = sorted(
        str(path.relative_to(SRC)) for path in SRC.rglob("*.py") if re.search(formula, _code(path))
    )
    assert found == [home]


def test_tyre_slip_curve_has_the_linear_slip_stiffness_at_zero_and_saturates_at_its_peak():
    # dF/dκ at zero slip is B·C·D = C_κ (exact: the formula's slope at zero), so the torque's
    # slope in the slip speed is r_w·C_κ/ω_v, the linear analysis's C_κ·r_w²/v; the force peaks
    # at D where C·atan(φ) = π/2, and the curve is odd.
    c_k, d, r, w = 8.0e4, 4000.0, 0.3, 50.0
    law = TyreSlipLaw(c_k, d, r, w, 1.65, -0.5)
    tau, k_t, c_t = evaluate(law, 0.0, 0.0)
    assert (float(tau), float(k_t)) == (0.0, 0.0)
    assert float(c_t) == pytest.approx(c_k * r / w, rel=1e-14)
    assert law.damping == pytest.approx(c_k * r**2 / (w * r), rel=1e-14)
    assert tangent(law, 0.0)[1] == pytest.approx(law.damping, rel=1e-14)
    speeds = np.linspace(-40.0, 40.0, 8001)
    torque = evaluate(law, 0.0, speeds)[0]
    np.testing.assert_allclose(torque, -torque[::-1], rtol=0, atol=1e-12 * d * r)
    assert np.abs(torque).max() == pytest.approx(d * r, rel=1e-6)  # on a 0.01 rad/s grid
    assert law.state(1.0) == "slipping"
    assert law.state(30.0) == "beyond the peak"
