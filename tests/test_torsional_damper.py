"""The torsional vibration damper: a ring on the crank nose through rubber or silicone oil.

References: Den Hartog's two-DOF absorber (Mechanical Vibrations, 4th ed., §3.3: the fixed points
through which every damping's response passes, and the optimum tuning 1/(1 + μ) and damping
ζ² = 3μ/(8(1 + μ)³)), the untuned viscous (Lanchester) damper's fixed point, and the flexible
crank of tests/data/flexible-crank-i6d.toml for the order response.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from torsionkit.errors import ModelError
from torsionkit.toolkit import read_model

J1, K1, MU = 1.0, 1.0e4, 0.1
W1 = math.sqrt(K1 / J1)
MODEL = Path(__file__).parent / "data" / "flexible-crank-i6d.toml"
CLUTCH = "# ---------------------------------------------------------------- clutch"


def _model(folder: Path, stiffness: float, damping: float, ring: float = MU * J1):
    path = folder / f"absorber-{stiffness:.6g}-{damping:.6g}.toml"
    path.write_text(
        f"""name = "absorber"
mounts = "fixed"

[[component]]
type = "inertia"
name = "primary"
inertia = {J1}

[[component]]
type = "shaft"
name = "spring"
upstream = "primary"
downstream = "ground"
stiffness = {K1}

[[component]]
type = "torsional_damper"
name = "ring"
hub = "primary"
ring_inertia = {ring}
stiffness = {stiffness}
damping = {damping}
""",
        encoding="utf-8",
    )
    return read_model(path)


def _ratio(model, g: np.ndarray) -> np.ndarray:
    """|X₁/X_st| of the primary under a unit torque at frequency ratios g = ω/ω₁."""
    from torsionkit.linear.frequency import frequency_response
    from torsionkit.linear.linearization import linearize

    r = frequency_response(
        linearize(model, None), ["primary"], ["primary.angle"], g * W1 / (2 * math.pi)
    )
    return np.abs(r.response[0, 0]) * K1


def test_tuned_rubber_damper_is_den_hartogs_absorber(tmp_path):
    # Tuned to f = 1/(1 + μ), μ = 0.1: every damping's response passes through the two fixed
    # points g² = [(1 + f² + μf²) ∓ √((1 + f² + μf²)² − 2(2 + μ)f²)]/(2 + μ), both of height
    # √(1 + 2/μ) (exact: 1e-9). At Den Hartog's damping the peak is that height; his optimum
    # puts the two maxima at the fixed points only approximately (measured 0.17 % above):
    # 0.5 %. Mistuned (f = 1.3) or undamped the peak is higher.
    f = 1.0 / (1.0 + MU)
    j2 = MU * J1
    k2 = j2 * (f * W1) ** 2
    zeta = math.sqrt(3 * MU / (8 * (1 + MU) ** 3))
    c_opt = 2 * zeta * j2 * W1
    b = 1 + f**2 + MU * f**2
    roots = (b + np.array([-1.0, 1.0]) * math.sqrt(b**2 - 2 * (2 + MU) * f**2)) / (2 + MU)
    fixed = np.sqrt(roots)
    height = math.sqrt(1 + 2 / MU)
    for c in (0.3 * c_opt, c_opt, 3 * c_opt):
        np.testing.assert_allclose(_ratio(_model(tmp_path, k2, c), fixed), height, rtol=1e-9)
    g = np.linspace(0.6, 1.4, 16001)
    optimum = _ratio(_model(tmp_path, k2, c_opt), g).max()
    assert optimum == pytest.approx(height, rel=0.005)
    assert optimum >= height * (1 - 1e-9)
    mistuned = _ratio(_model(tmp_path, j2 * (1.3 * f * W1) ** 2, c_opt), g).max()
    assert mistuned > 1.2 * optimum
    assert model_has_ring(_model(tmp_path, k2, c_opt))


def model_has_ring(model) -> bool:
    from torsionkit.toolkit.assembly import assemble

    dt = assemble(model, None, None)
    return "ring" in dt.dof_names and (
        dt.element("ring.coupling").upstream,
        dt.element("ring.coupling").downstream,
    ) == (
        "primary",
        "ring",
    )


def test_viscous_damper_passes_through_lanchesters_fixed_point(tmp_path):
    # A viscous damper (no rubber): every viscous coefficient's response passes through
    # g = √(2/(2 + μ)) at the height 1 + 2/μ (exact: 1e-9), Den Hartog's untuned damper.
    g = np.array([math.sqrt(2 / (2 + MU))])
    for c in (5.0, 20.0, 80.0):
        np.testing.assert_allclose(_ratio(_model(tmp_path, 0.0, c), g), 1 + 2 / MU, rtol=1e-9)


def test_damper_tuned_to_the_crank_mode_lowers_its_order_6_peak(tmp_path):
    # The crank alone (nose, six throws, flywheel) under a unit order-6 torque per cylinder with
    # its firing phase: without a damper the nose's order 6 peaks at the crank mode (318 Hz,
    # 3180 rpm); a rubber damper ring of 0.01 kg·m² tuned to f = 1/(1 + μ) of the mode (μ = the
    # ring over the mode's inertia at the nose, 0.17), at Den Hartog's damping, cuts the peak at
    # least fivefold (measured 13-fold: 1.25 to 0.096 rad/s per N·m), and by more than the same
    # ring tuned 30 % too high (0.17 rad/s per N·m).
    from torsionkit.linear.linearization import linearize
    from torsionkit.linear.orders import order_response
    from torsionkit.nonlinear.engine.excitation import TorqueHarmonics

    text = MODEL.read_text(encoding="utf-8")
    body = text[text.index("[[component]]") : text.index(CLUTCH)]
    bare = 'name = "crank"\nmounts = "fixed"\n\n' + body
    crank = read_model(_write(tmp_path / "crank.toml", bare))
    lin = linearize(crank, None)
    eig, vectors = scipy.linalg.eigh(lin.stiffness, lin.mass)
    k = int(np.argmax(eig > 1.0))  # the first flexible mode
    w_mode = math.sqrt(eig[k])
    assert w_mode / (2 * math.pi) == pytest.approx(318.0, rel=0.01)
    phi = vectors[:, k]
    nose = phi[list(lin.drivetrain.coordinates).index("pulley")]
    j_modal = float(phi @ lin.mass @ phi) / nose**2
    ring = 0.01
    mu = ring / j_modal
    f = 1.0 / (1.0 + mu)
    zeta = math.sqrt(3 * mu / (8 * (1 + mu) ** 3))
    engine = crank.engine
    harmonics = TorqueHarmonics(np.array([6.0]), np.array([1.0 + 0j]), 0.0, np.array(engine.phases))
    speeds = np.linspace(0.6, 1.4, 801) * w_mode / 6

    def peak(tuning: float | None) -> float:
        text = bare
        if tuning is not None:
            text += (
                '\n[[component]]\ntype = "torsional_damper"\nname = "ring"\nhub = "pulley"\n'
                f"ring_inertia = {ring}\nstiffness = {ring * (tuning * w_mode) ** 2}\n"
                f"damping = {2 * zeta * ring * w_mode}\n"
            )
        model = read_model(_write(tmp_path / "damped.toml", text))
        r = order_response(linearize(model, None), lambda s: harmonics, speeds, ["pulley"])
        return float(np.abs(r.response[0, 0]).max())

    bare_peak, tuned, mistuned = peak(None), peak(f), peak(1.3 * f)
    assert tuned < bare_peak / 5
    assert tuned < mistuned / 1.5


def test_viscous_damper_on_the_crank_nose_at_an_operating_point(tmp_path):
    # The flexible-crank car with a viscous damper (ring 0.01 kg·m², 30 N·m·s/rad, no rubber) in
    # 3rd under load: the coupling without stiffness has no static deflection (taken as 0, no
    # NaN); the ring, dragged through the oil, damps the first crank mode (318 Hz): damping
    # ratio 4.5e-5 without it (the shafts' loss factors are structural, outside ζ), 0.035 with
    # it, the damped frequency 6 % lower.
    import warnings

    from torsionkit.linear.linearization import linearize
    from torsionkit.linear.modal import modal_analysis

    text = MODEL.read_text(encoding="utf-8")
    damper = (
        '\n[[component]]\ntype = "torsional_damper"\nname = "ring"\nhub = "pulley"\n'
        "ring_inertia = 0.01\ndamping = 30.0\n"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bare = modal_analysis(linearize(read_model(MODEL), "drive-3"))
        lin = linearize(read_model(_write(tmp_path / "viscous.toml", text + damper)), "drive-3")
        damped = modal_analysis(lin)
    assert lin.state.element("ring.coupling").deflection == 0.0

    def crank_mode(result):
        return next(m for m in result.modes if 250 < m.frequency < 400 and "pulley" in m.shape)

    before, after = crank_mode(bare), crank_mode(damped)
    assert after.damping_ratio > 0.02
    assert before.damping_ratio < 1e-3
    assert after.damped_frequency < 0.97 * before.damped_frequency


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        ("ring_inertia = 0.0\nstiffness = 100.0\n", "ring_inertia"),
        ("ring_inertia = 0.01\n", "damping"),
    ],
)
def test_damper_errors_name_the_field(tmp_path, fields, field):
    text = (
        'name = "x"\nmounts = "fixed"\n\n[[component]]\ntype = "inertia"\nname = "nose"\n'
        'inertia = 0.02\n\n[[component]]\ntype = "torsional_damper"\nname = "ring"\n'
        f'hub = "nose"\n{fields}'
    )
    with pytest.raises(ModelError, match=field):
        read_model(_write(tmp_path / "bad.toml", text))
