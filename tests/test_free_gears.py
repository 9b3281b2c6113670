"""Free-gear rattle orbits (shooting on the HB's shaft motion) against closed forms.

The closed-form case: a free gear whose drag is a constant deceleration g and whose mesh partner
moves as p(t) = a·sin(ωt) is the bouncing ball on a vibrating table (Holmes 1982, J. Sound Vib.
84, 173). Its period-1 orbit (one impact per period T, rigid impacts of restitution e) has
the impact speed g·T/(1 + e), independent of a, and exists from Γ = a·ω²/g = π(1 − e)/(1 + e).
The reference below computes that orbit and its multipliers from the exact rigid impact map
(flights in closed form, impact times by root finding: no numerical integration), and e of the
simulator's contact law from one impact solved by scipy's solve_ivp (rtol 1e-11).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from torsionkit.errors import NumericalError
from torsionkit.nonlinear.harmonic import _rattle_kernels as rk
from torsionkit.nonlinear.harmonic import free_gears as fg
from torsionkit.toolkit.laws import ContactLaw, DragLaw

J = 1.0e-3  # [kg·m²] gear inertia (mesh coefficient 1: δ is the gear's angle)
G = 100.0  # [rad/s²] deceleration by the drag
OMEGA = 2 * math.pi * 20.0  # [rad/s] base frequency: T = 50 ms
OMEGA_C = 2 * math.pi * 4000.0  # [rad/s] contact mode: 1/400 of T in contact per impact
ZETA = 0.05
LASH = 2.0  # [rad] the far flank out of reach: only the drag flank is hit
K = OMEGA_C**2 * J
C = 2 * ZETA * math.sqrt(K * J)


def _plant() -> fg.FreeGearPlant:
    return fg.FreeGearPlant(
        mesh="mesh",
        drag="drag",
        dof="gear",
        inertia=J,
        mesh_coupling=np.array([1.0]),
        drag_coupling=np.array([1.0]),
        dof_index=0,
        law=ContactLaw(K, C, LASH),
        drag_law=DragLaw(G * J, 0.0),
        ground_damping=0.0,
        equivalent_inertia=J,
    )


def _motion(a: float) -> fg.ShaftMotion:
    """Return the partner's motion p(t) = a·sin(ωt), the own shaft still (r = 0)."""
    # drag_rate: the gear spins against its shaft at 1e6 rad/s: tanh saturated, F·sign = +F.
    return fg.harmonic_motion(_plant(), OMEGA, np.array([-1j * a]), np.zeros(1), 1.0e6, 0.0)


def _restitution(duration: bool = False):
    """Return the restitution of the simulator's contact law for one impact, by solve_ivp.

    The law is the MSL ElastoBacklash's; with ``duration``, also the time in contact [s] and
    the impulse's centroid in it [s].
    """

    def torque(x, v):
        spring = K * x
        damper = C * v
        if spring + damper <= 0.0:
            return 0.0
        return spring + min(spring, damper)

    def rhs(_, y):
        return [y[1], -torque(y[0], y[1]) / J]

    def leave(_, y):
        return y[0] if y[1] < 0 else 1.0

    leave.terminal, leave.direction = True, -1
    sol = solve_ivp(
        rhs, (0, 10 / OMEGA_C), [0.0, 1.0], events=leave, rtol=1e-11, atol=1e-14, dense_output=True
    )
    e = -float(sol.y_events[0][0][1])
    if not duration:
        return e
    end = float(sol.t_events[0][0])
    t = np.linspace(0.0, end, 20001)
    force = np.array([torque(*sol.sol(x)) for x in t])
    return e, end, float(np.trapezoid(force * t, t) / np.trapezoid(force, t))


def _rigid_period1(a: float, e: float):
    """Return the rigid-impact period-1 orbit.

    Its impact time t0, impact speed, multipliers of the impact map, and the state [δ, δ̇] on
    the orbit at t = 0 (the stroboscopic section).
    """
    period = 2 * math.pi / OMEGA

    def pdot(t):
        return a * OMEGA * math.cos(OMEGA * t)

    def p(t):
        return a * math.sin(OMEGA * t)

    def impact_map(t0, u0):
        # Flight from the flank at t0 with relative rate u0 > 0: δ − δ_flank =
        # u0·s − g·s²/2 + p(t0 + s) − p(t0) − ṗ(t0)·s; the next zero is the impact.
        def gap(s):
            return u0 * s - 0.5 * G * s * s + p(t0 + s) - p(t0) - pdot(t0) * s

        lo = 1e-6 * period
        grid = np.linspace(lo, 3 * period, 3000)
        vals = np.array([gap(s) for s in grid])
        k = int(np.flatnonzero(vals < 0)[0])
        s = brentq(gap, grid[k - 1], grid[k], xtol=1e-15)
        before = u0 - G * s + pdot(t0 + s) - pdot(t0)
        return t0 + s, -e * before, before

    def step(z):
        t, u = impact_map(z[0], z[1])[:2]
        return np.array([t - period, u])

    # ṗ(t0) = −g·T·(1 − e)/(2·(1 + e)): two impact phases; of the two orbits the one with the
    # smaller largest multiplier (the other is a saddle).
    c = -G * period * (1 - e) / (2 * (1 + e)) / (a * OMEGA)
    best = None
    for t0 in (math.acos(c) / OMEGA, 2 * math.pi / OMEGA - math.acos(c) / OMEGA):
        u0 = G * period / 2 + pdot(t0)
        t1, u1, before = impact_map(t0, u0)
        assert abs(t1 - t0 - period) < 1e-9
        assert abs(u1 - u0) < 1e-9
        jac = np.zeros((2, 2))
        z0 = np.array([t0, u0])
        for i, h in enumerate((1e-7 * period, 1e-7 * u0)):
            dz = np.zeros(2)
            dz[i] = h
            jac[:, i] = (step(z0 + dz) - step(z0 - dz)) / (2 * h)
        mu = np.linalg.eigvals(jac)
        # At t = 0 the gear is a flight of s = T − t0 past the impact at t0 − T.
        s = period - t0
        gap = u0 * s - 0.5 * G * s * s + p(t0 + s) - p(t0) - pdot(t0) * s
        rate = u0 - G * s + pdot(t0 + s) - pdot(t0)
        state = np.array([-0.5 * LASH + gap, rate])
        if best is None or np.max(np.abs(mu)) < np.max(np.abs(best[2])):
            best = (t0, abs(before), mu, state)
    return best


def _at_rest() -> np.ndarray:
    """On the flank at t = 0, at rest under the drag."""
    return np.array([-0.5 * LASH - G * J / K, 0.0])


def test_restitution_of_the_contact_law():
    e = _restitution()
    # MSL cap: no damping while c·v > k·x at the start of compression, so e exceeds the
    # Kelvin-Voigt exp(−ζπ/√(1−ζ²)) = 0.855.
    assert 0.855 < e < 0.95


@pytest.mark.parametrize("gamma_factor", [1.3, 1.6])
def test_period_one_orbit_against_the_rigid_bouncing_ball(gamma_factor):
    e = _restitution()
    gamma1 = math.pi * (1 - e) / (1 + e)
    a = gamma_factor * gamma1 * G / OMEGA**2
    _, speed, mu_ref, on_orbit = _rigid_period1(a, e)
    assert np.max(np.abs(mu_ref)) < 1  # the reference orbit is stable here
    assert math.isclose(speed, G * 2 * math.pi / OMEGA / (1 + e), rel_tol=1e-9)
    # Γ < 1: the table cannot lift a gear at rest; the orbit is reached from near it.
    start = on_orbit * np.array([1.0, 0.9])
    orbit = fg.rattle_orbit(_plant(), _motion(a), start, settle=150, harmonics=1)
    assert orbit.regime == "periodic"
    assert orbit.period == 1
    assert orbit.impacts_per_period == 1
    # The compliant contact lasts 1/800 of the period (contact time ÷ T): the rigid-impact
    # reference holds to about that, and the impact is located to RK4 accuracy: 0.5 %.
    assert orbit.max_impact_speed == pytest.approx(speed, rel=5e-3)
    period = 2 * math.pi / OMEGA
    assert orbit.rattle_index == pytest.approx(0.5 * J * speed**2 / period, rel=1e-2)
    # Multipliers: the stroboscopic map and the impact map are conjugate; compliance moves them
    # by about the same 1/800: compared to 0.02 in modulus.
    got = np.sort(np.abs(orbit.multipliers))
    ref = np.sort(np.abs(mu_ref))
    np.testing.assert_allclose(got, ref, atol=2e-2)
    assert orbit.stable


def test_period_doubling_is_followed():
    """Past the period-1 orbit's flip (a multiplier through −1), the period-2 orbit is found."""
    e = _restitution()
    gamma1 = math.pi * (1 - e) / (1 + e)
    # Find Γ of the flip on the rigid reference: the smallest multiplier crosses −1.
    factors = np.linspace(1.2, 6.0, 97)
    flip = None
    for f in factors:
        _, _, mu, _ = _rigid_period1(f * gamma1 * G / OMEGA**2, e)
        if np.min(mu.real) < -1 and np.all(np.abs(mu.imag) < 1e-9):
            flip = f
            break
    assert flip is not None
    # Below the flip the period-1 orbit is the one found, from near it.
    a = (flip - 0.15) * gamma1 * G / OMEGA**2
    near = _rigid_period1(a, e)[3] * np.array([1.0, 0.9])
    below = fg.rattle_orbit(_plant(), _motion(a), near, settle=300, harmonics=1)
    assert below.regime == "periodic"
    assert below.period == 1
    # Past it, from the same start, the period-2 orbit.
    a = (flip + 0.1) * gamma1 * G / OMEGA**2
    orbit = fg.rattle_orbit(_plant(), _motion(a), near, settle=300, harmonics=1)
    assert orbit.regime == "periodic"
    assert orbit.period == 2
    assert orbit.stable
    assert orbit.impacts_per_period == 1


def test_on_flank_without_enough_excitation():
    """Below lift-off (table acceleration a·ω² < g) the gear stays on its flank: no impacts."""
    a = 0.8 * G / OMEGA**2
    orbit = fg.rattle_orbit(_plant(), _motion(a), _at_rest(), settle=20, harmonics=1)
    assert orbit.regime == "on flank"
    assert orbit.impacts_per_period == 0
    assert orbit.rattle_index == 0.0
    a = 1.05 * G / OMEGA**2
    lifted = fg.rattle_orbit(_plant(), _motion(a), _at_rest(), settle=20, harmonics=1)
    assert lifted.impacts_per_period > 0


def test_mesh_torque_harmonics_of_the_orbit():
    """Check the synchronous-average mesh torque of a period-1 orbit.

    Its mean is the drag's g·J; its harmonics are those of the impulse train J·Δv at the
    impact phase (the contact is short).
    """
    e, contact, centroid = _restitution(duration=True)
    gamma1 = math.pi * (1 - e) / (1 + e)
    a = 1.3 * gamma1 * G / OMEGA**2
    t0, speed, _, on_orbit = _rigid_period1(a, e)
    orbit = fg.rattle_orbit(_plant(), _motion(a), on_orbit, settle=150, harmonics=4)
    period = 2 * math.pi / OMEGA
    assert orbit.torque[0].real == pytest.approx(-G * J, rel=5e-3)
    # The flank pushes the gear up: τ of the mesh law is negative at the −b flank. Each impact
    # is an impulse −J·(1 + e)·speed (per period) centred at t0 + its centroid in the contact,
    # whose harmonic j is 2·impulse/T at phase −j·ω·(t0 + centroid). Amplitude: the impulse's
    # spread over its 1/800 T changes harmonic 4 by (4·ω·duration)²/24 ≈ 1e-4 and the orbit's
    # impact speed is off the rigid one by 0.06 % (the test above): held to 0.5 %. Phase: the
    # compliant orbit's flight is shorter than T by up to the contact time, which moves its
    # impact by up to that again: held to j·ω·2·contact time.
    impulse = -J * (1 + e) * speed
    for j in range(1, 5):
        ref = 2 * impulse / period * np.exp(-1j * j * OMEGA * (t0 + centroid))
        assert abs(orbit.torque[j]) == pytest.approx(abs(ref), rel=5e-3)
        assert abs(np.angle(orbit.torque[j] / ref)) < j * OMEGA * 2 * contact


def test_kernel_rejects_nothing_silently():
    """A diverging state is reported by the kernel, not returned."""
    par = np.zeros(rk.N_PARAMS)
    par[rk.P_A] = 1.0
    par[rk.P_K] = 1.0e6  # contact mode 1000 rad/s against a 1 s step: RK4 is unstable
    par[rk.P_LASH] = 0.0
    par[rk.P_EPS] = 1.0
    par[rk.P_H_CONTACT] = 1.0
    par[rk.P_H_FLIGHT] = 1.0
    par[rk.P_H_SAMPLE] = 1.0
    table = np.zeros((8, rk.N_COLUMNS))
    y = np.array([1.0, 0.0])
    status = rk.flow(y, 0.0, 1e4, 1.0, table, par, np.zeros(rk.N_STATS), np.zeros(0))
    assert status == -1


def test_divergence_is_an_error_that_names_the_point():
    plant = _plant()
    motion = _motion(0.0)
    # The Runge-Kutta step (taken where the drag is unsaturated: here a drag whose tanh never
    # saturates) is set for the stated stiffness; a contact 10⁶ times faster cannot be held.
    flow = fg._Flow(plant, motion, fg._parameters(plant, motion, 0.01), "at 1234 rpm")
    flow.par[rk.P_EPS] = 1e30
    flow.par[rk.P_K] = K * 1e12
    with pytest.raises(NumericalError, match=r"at 1234 rpm.*diverged"):
        flow.run(_at_rest(), 5)


# ---------------------------------------------------------------------- against the simulator
RPM = math.pi / 30.0


def _on_dyno(rpm: float):
    """compact-fwd in 3rd at 60 N·m on a dyno at ``rpm``: a 3 s run and the HB at its speed."""
    from torsionkit.datasets.registry import bundled_model_path
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.nonlinear.verification import held_speed_model
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import OperatingPoint

    held = held_speed_model(read_model(bundled_model_path("compact-fwd")))
    maps = maps_for(held.engine)
    request = maps.request_for(rpm * RPM, 60.0)
    man = Maneuver(
        "held",
        3,
        rpm * RPM,
        3.0,
        (0.0,),
        (request,),
        idle_target=held.engine.control.idle_speed_in_gear,
    )
    # Dry friction regularized as in the HB and its free-gear kernel (ε = 0.01 rad/s): the
    # comparisons below hold two solutions of one model.
    run = simulate(
        held,
        man,
        maps=maps,
        order_signals=("engine",),
        orders=(2.0,),
        friction_regularization=0.01,
    )
    tracked = run.orders[("engine", 2.0)]
    speed = float(np.mean(tracked.mean[tracked.time > 1.0]))
    point = OperatingPoint("held", 3, speed, maps.torque(speed, request))
    hb = DrivetrainHB(held, point, harmonics=32, structural="viscous")
    return run, hb.solve_at([speed], stability=False)


@pytest.fixture(scope="module")
def drive3_on_dyno():
    """2000 rpm: the free gears rattle irregularly."""
    return _on_dyno(2000.0)


def _td_index(run, mesh, start, end, block):
    from torsionkit.nonlinear.timedomain.rattle import rattle_metrics

    m = rattle_metrics(run, mesh, end)
    edges = start + block * np.arange(int((end - start) / block))
    blocks = np.array([m.rattle_index(a, a + block) for a in edges])
    return m.rattle_index(start, end), float(np.std(blocks, ddof=1) / math.sqrt(len(blocks)))


def test_kernel_on_the_simulators_own_shaft_motion(drive3_on_dyno):
    """Each free gear driven by the run's own shaft motion rattles as it does in the run.

    The run's speeds of the other DOFs over its last 2 s (resampled at 2.5 µs, the mesh
    partner's acceleration by differences) drive the one-DOF kernel from the run's own state at
    the window's start. The motion is irregular, so the comparison is statistical: each rattle
    index is a mean over 2 s with a standard error from its 5-period blocks (1-2 %); the two
    are held within 3 combined standard errors plus 2 % for the gear's feedback on its own
    shafts, which the kernel leaves out (its inertia is under a fifth of theirs).
    """
    run, hb_result = drive3_on_dyno
    dt = hb_result.hb.dt
    start, end = 1.0, 3.0
    block = 5 * 2 * math.pi / hb_result.branch.solutions[0].omega
    n = 800_000
    t = np.linspace(start, end, n, endpoint=False)
    speeds = np.column_stack([np.interp(t, run.time, run.dof_speed(d)) for d in dt.dof_names])
    for plant in fg.free_gear_plants(dt, hb_result.free_gear_meshes):
        cm = plant.mesh_coupling.copy()
        cd = plant.drag_coupling.copy()
        cm[plant.dof_index] = cd[plant.dof_index] = 0.0
        p_rate, r_rate = speeds @ cm, speeds @ cd
        motion = fg.sampled_motion(
            plant,
            end - start,
            p_rate - p_rate.mean(),
            r_rate - r_rate.mean(),
            float(np.mean(speeds @ plant.drag_coupling)),
            float(speeds[:, plant.dof_index].mean()),
            32,
        )
        par = fg._parameters(plant, motion, 0.01)
        par[rk.P_H_FLIGHT] = 1e-5
        delta0 = float(np.interp(start, run.time, run.element_angle(plant.mesh)))
        y = np.array([delta0, float(speeds[0] @ plant.mesh_coupling)])
        bins = np.zeros(0)
        stats = np.zeros(rk.N_STATS)
        span = (end - start) * (n - 1) / n  # to the last sample: the record is not periodic
        assert rk.flow(y, 0.0, span, end - start, motion.table, par, stats, bins) == 0
        ours = 0.5 * plant.equivalent_inertia * stats[rk.S_SPEED2] / span
        td, td_error = _td_index(run, plant.mesh, start, end, block)
        assert ours == pytest.approx(td, rel=0.02 + 3 * math.sqrt(2) * td_error / td), plant.mesh


def test_rattle_by_shooting_on_the_hb_against_the_simulator(drive3_on_dyno):
    """Check the HB's free-gear rattle index against the run's, both couplings.

    The free gears rattle irregularly here (no stable orbit of up to 4 periods). Model error
    budget of the two-way coupling, measured: it feeds the synchronous average of each gear's
    mesh torque back into the shafts but not the irregular rest, which in the run shifts the
    shafts' orders 8-12 by 10-30 % and the gears' rattle by up to 12 % after one coupling
    update (16 % after two; the kernel itself, on the run's own motion, agrees to 4 %: the
    test above). Each gear is held to 20 % two-way; the one-way coupling (the shafts as with
    the gears held) is off by up to about 21 %, held to that plus 3 combined standard errors of
    the two irregular averages (the run's blocks, 1-2 %, for each); on average over the gears
    the two-way one is closer.
    """
    run, hb_result = drive3_on_dyno
    block = 5 * 2 * math.pi / hb_result.branch.solutions[0].omega
    errors = {}
    for coupling in ("one-way", "two-way"):
        rattle = fg.free_gear_rattle(hb_result, coupling=coupling, sample=100, precision=0.0)
        assert rattle.meshes == ["gear1.mesh", "gear2.mesh", "gear4.mesh", "gear5.mesh"]
        errors[coupling] = []
        for mesh in rattle.meshes:
            orbit = rattle.orbits[mesh][0]
            assert orbit.regime == "irregular"
            td, td_error = _td_index(run, mesh, 1.0, 3.0, block)
            errors[coupling].append(orbit.rattle_index / td - 1)
            if coupling == "one-way":
                bound = 0.21 + 3 * math.sqrt(2) * td_error / td
                assert abs(errors[coupling][-1]) < bound, (mesh, errors, bound)
    assert max(abs(e) for e in errors["two-way"]) < 0.20, errors
    assert np.mean(np.abs(errors["two-way"])) < np.mean(np.abs(errors["one-way"])), errors


def test_precision_stops_the_average_and_threads_change_nothing(drive3_on_dyno):
    """The irregular average stops once its standard error is 3 % of it, not before 4 blocks.

    The shortened average is the first k blocks of the full one's n (the same deterministic
    run), so it differs from it by sampling error alone, of variance σ²·(1/k − 1/n) with σ the
    blocks' spread: held to 3 of those standard deviations, σ estimated from the full run's n =
    20 blocks (the short run's own estimate, from as few as 4 blocks, has 3 degrees of freedom:
    its t-ratio exceeds 3 one time in 17 by chance alone). On one thread or several, the
    numbers are the same to the last bit.
    """
    _, hb_result = drive3_on_dyno
    full = fg.free_gear_rattle(hb_result, sample=100, precision=0.0)
    short = fg.free_gear_rattle(hb_result, sample=100, precision=0.03, workers=1)
    again = fg.free_gear_rattle(hb_result, sample=100, precision=0.03, workers=4)
    for mesh in full.meshes:
        f, s, a = full.orbits[mesh][0], short.orbits[mesh][0], again.orbits[mesh][0]
        assert f.periods == 100
        assert fg.MIN_BLOCKS * fg.BLOCK <= s.periods < 100
        assert s.rattle_error <= 0.03 * s.rattle_index
        # f.rattle_error = σ/√n, so σ·√(1/k − 1/n) = f.rattle_error·√(n/k − 1), n/k = 100/periods
        spread = f.rattle_error * math.sqrt(100 / s.periods - 1)
        assert abs(s.rattle_index - f.rattle_index) < 3 * spread, mesh
        assert (a.rattle_index, a.periods, a.impacts_per_period) == (
            s.rattle_index,
            s.periods,
            s.impacts_per_period,
        )


def test_long_flight_samples_change_no_impact():
    """The flight's longer samples (where a bound shows no switch can fall) change no impact.

    drive-3 at 2000 rpm (irregular rattle), each gear over 3 base periods from the same state,
    with every flight sample P_H_FLIGHT and with samples up to 16 times longer: the same
    impacts, and Σ δ̇² at impact, time in reach and the final state equal to 1e-9 relative
    (measured 2e-13 to 8e-12: either way the switches are located to 1e-10 of a sample, and
    the irregular motion amplifies such differences over the periods), with fewer steps
    (measured 600-913 against 969-1098).
    """
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import operating_point

    hb = DrivetrainHB(read_model("compact-fwd"), operating_point("drive-3"), harmonics=32)
    sweep = hb.sweep(2000 * RPM, 2010 * RPM, points=2, stability=False)
    rattle = fg.free_gear_rattle(sweep, sample=20)
    sol = sweep.branch.solutions[-1]
    k = len(sweep.branch.solutions) - 1
    speeds = hb.operating_speeds(sol.p)
    for mesh, plant in rattle.plants.items():
        motion = fg.shaft_motion(plant, sol.omega, sweep.dof_harmonics(k), speeds)
        runs = []
        for long in (0.0, fg.LONG_FLIGHT):
            par = fg._parameters(plant, motion, 0.01)
            par[rk.P_LONG] = long
            y = rattle.orbits[mesh][-1].state.copy()
            stats = np.zeros(rk.N_STATS)
            t = motion.period
            assert rk.flow(y, 0.0, 3 * t, t, motion.table, par, stats, np.zeros(0)) == 0
            runs.append((y, stats))
        (y0, s0), (y1, s1) = runs
        assert s0[rk.S_IMPACTS] == s1[rk.S_IMPACTS] > 0, mesh
        for q in (rk.S_SPEED2, rk.S_CONTACT_TIME):
            assert s1[q] == pytest.approx(s0[q], rel=1e-9), mesh
        scale = fg._scale(plant, motion)
        assert np.max(np.abs(y1 - y0) / scale) < 1e-9, mesh
        assert s1[rk.S_STEPS] < s0[rk.S_STEPS], mesh


def test_gear_sweeps_on_threads_are_the_point_by_point_ones():
    """One-way, each gear's whole sweep runs as one task on its thread: the same orbits.

    drive-3 over 1990-2030 rpm (irregular rattle, each point started from the last): on one
    thread point by point, and on threads gear by gear, every orbit's index, periods, impacts
    and final state to the last bit; the progress counts every point once, in order.
    """
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import operating_point

    hb = DrivetrainHB(read_model("compact-fwd"), operating_point("drive-3"), harmonics=32)
    sweep = hb.sweep(1990 * RPM, 2030 * RPM, points=4, stability=False)
    assert len(sweep.speeds) >= 4
    serial = fg.free_gear_rattle(sweep, sample=30, workers=1)
    ticks = []
    threaded = fg.free_gear_rattle(sweep, sample=30, progress=ticks.append)
    assert ticks == list(range(1, len(sweep.speeds) + 1))
    assert "irregular" in {o.regime for m in serial.meshes for o in serial.orbits[m]}
    for mesh in serial.meshes:
        for a, b in zip(serial.orbits[mesh], threaded.orbits[mesh], strict=True):
            assert (a.rattle_index, a.periods, a.impacts_per_period) == (
                b.rattle_index,
                b.periods,
                b.impacts_per_period,
            )
            np.testing.assert_array_equal(a.state, b.state)
            np.testing.assert_array_equal(a.torque, b.torque)


def test_closed_form_against_runge_kutta(drive3_on_dyno):
    """The kernel's closed form against its second method, Runge-Kutta throughout.

    Periodic (drive-3, 2600-2620 rpm, all four gears period-1 with 8 impacts): the rattle
    index within 0.5 % (measured −0.17 to +0.02 %: Runge-Kutta lands up to 1e-3 of a step past
    each crossing, 32 steps per contact period) and the largest multiplier within 0.02 in
    modulus (Runge-Kutta's finite-difference monodromy jitters by 0.001 from speed to speed).
    Irregular (2000 rpm, 100 periods): the two motions part, so their means are two samples
    of the rattle: held to 3 combined standard errors.
    """
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import operating_point

    hb = DrivetrainHB(read_model("compact-fwd"), operating_point("drive-3"), harmonics=32)
    periodic = hb.sweep(2600 * RPM, 2620 * RPM, points=2, stability=False)
    exact = fg.free_gear_rattle(periodic, precision=0.0)
    rk4 = fg.free_gear_rattle(periodic, precision=0.0, method="runge-kutta")
    for mesh in exact.meshes:
        for a, b in zip(exact.orbits[mesh], rk4.orbits[mesh], strict=True):
            assert (a.regime, a.period, a.impacts_per_period) == ("periodic", 1, 8.0)
            assert (b.regime, b.period, b.impacts_per_period) == ("periodic", 1, 8.0)
            assert a.rattle_index == pytest.approx(b.rattle_index, rel=5e-3), mesh
            assert np.max(np.abs(a.multipliers)) == pytest.approx(
                np.max(np.abs(b.multipliers)), abs=0.02
            )
    _, irregular = drive3_on_dyno
    exact = fg.free_gear_rattle(irregular, sample=100, precision=0.0)
    rk4 = fg.free_gear_rattle(irregular, sample=100, precision=0.0, method="runge-kutta")
    for mesh in exact.meshes:
        a, b = exact.orbits[mesh][0], rk4.orbits[mesh][0]
        assert a.regime == b.regime == "irregular"
        bound = 3 * math.hypot(a.rattle_error, b.rattle_error)
        assert abs(a.rattle_index - b.rattle_index) < bound, mesh


def test_periodic_rattle_against_the_simulator():
    """At 2610 rpm the run's free gears rattle periodically, 8 impacts per revolution each.

    One-way shooting finds period-1 orbits with 8 impacts per period for all four gears; their
    rattle index is held to 20 % of the run's (measured −16 to −1 %: the held shafts' motion
    misses the gears' feedback, as at 2000 rpm).
    """
    run, hb_result = _on_dyno(2610.0)
    period = 2 * math.pi / hb_result.branch.solutions[0].omega
    rattle = fg.free_gear_rattle(hb_result, sample=100, precision=0.0)
    for mesh in rattle.meshes:
        orbit = rattle.orbits[mesh][0]
        assert orbit.regime == "periodic", mesh
        assert orbit.period == 1
        assert orbit.impacts_per_period == 8
        assert orbit.stable
        impacts = run.impacts(mesh)[:, 0]
        per_period = np.sum(impacts > 1.0) / (2.0 / period)
        assert per_period == pytest.approx(8, abs=0.05)
        td, _ = _td_index(run, mesh, 1.0, 3.0, 5 * period)
        assert orbit.rattle_index == pytest.approx(td, rel=0.20), mesh


def test_cli_hb_rattle(tmp_path):
    """Check ``torsionkit hb … --rattle``: text, JSON and CSV carry the free gears' rattle.

    The numbers are the API's (the method is deterministic).
    """
    import json
    import subprocess
    import sys

    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.harmonic.grid import on_grid
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import operating_point

    def run(*extra):
        return subprocess.run(
            [sys.executable, "-m", "torsionkit", "hb", "compact-fwd", "--op", "drive-3", *extra],
            capture_output=True,
            text=True,
            check=False,
            timeout=600,
        )

    args = ("--rpm", "2100:2200", "--points", "3", "--no-stability", "--rattle")
    out = run(*args, "--rattle-coupling", "one-way", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    rattle = data["free_gear_rattle"]
    assert rattle["coupling"] == "one-way"
    assert set(rattle["meshes"]) == {"gear1.mesh", "gear2.mesh", "gear4.mesh", "gear5.mesh"}
    hb = DrivetrainHB(read_model("compact-fwd"), operating_point("drive-3"), harmonics=32)
    sweep = hb.sweep(2100 * RPM, 2200 * RPM, points=3, stability=False)
    grid = on_grid(sweep, np.linspace(2100, 2200, 3) * RPM, stability=False).result
    api = fg.free_gear_rattle(grid, coupling="one-way")
    assert [p["rpm"] for p in data["points"]] == pytest.approx(api.speeds / RPM)
    for mesh in api.meshes:
        got = [p["free_gear_rattle_w"][mesh] for p in data["points"]]
        assert got == pytest.approx(api.rattle_index(mesh), rel=1e-12)
        assert [p["free_gear_regime"][mesh] for p in data["points"]] == api.regimes(mesh)
    for mesh in api.meshes:
        for point in rattle["meshes"][mesh]["points"]:
            if point["regime"] == "irregular":
                assert 20 <= point["periods"] <= 60
                if point["periods"] < 60:  # stopped by the precision, not at the most
                    assert point["rattle_error_w"] <= 0.03 * point["rattle_index_w"]
    bad = run(*args, "--rattle-precision", "1.5")
    assert bad.returncode == 2
    assert "--rattle-precision" in bad.stderr
    assert "1.5" in bad.stderr
    assert "Traceback" not in bad.stderr
    csv = tmp_path / "points.csv"
    out = run(*args, "-o", str(csv))
    assert out.returncode == 0, out.stderr
    assert "free-gear rattle (one-way coupling" in out.stdout
    header = csv.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert "gear2.mesh_rattle_w" in header
    assert "gear2.mesh_regime" in header
    bad = run(*args, "--free-gears")
    assert bad.returncode == 2
    assert "leave out --free-gears" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_an_engaged_gear_held_at_light_load_is_not_a_free_gear():
    """Leave the engaged gear out of the free gears at light load.

    At −1 N·m in 3rd the engaged gear's mesh carries under 1 N·m and is held on its flank with
    the free gears; the rattle by shooting takes the four free gears only, and names the
    engaged one as no free gear when asked for it.
    """
    from torsionkit.errors import ConfigurationError
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import operating_point

    point = operating_point("gear=3,rpm=1000,torque=-1")
    hb = DrivetrainHB(read_model("compact-fwd"), point, harmonics=16)
    result = hb.solve_at([1000 * RPM], stability=False)
    assert "gear3.mesh" in result.free_gear_meshes
    rattle = fg.free_gear_rattle(result, coupling="one-way", sample=10, settle=5)
    assert rattle.meshes == ["gear1.mesh", "gear2.mesh", "gear4.mesh", "gear5.mesh"]
    with pytest.raises(ConfigurationError, match=r"gear3\.mesh.*free gear"):
        fg.free_gear_rattle(result, ["gear3.mesh"], coupling="one-way")


def test_verify_with_engine_compares_the_free_gears():
    """The public verification (``hb --verify-at … --rattle``) carries the same comparison."""
    from torsionkit.nonlinear.verification import verify_with_engine
    from torsionkit.toolkit.modelfile import read_model

    check = verify_with_engine(
        read_model("compact-fwd"), 3, 2000 * RPM, 60.0, rattle="one-way", duration=3.0, window=2.0
    )
    rows = check.to_dict()["rattle"]
    assert [r["mesh"] for r in rows] == ["gear1.mesh", "gear2.mesh", "gear4.mesh", "gear5.mesh"]
    for r in rows:
        assert r["regime"] == "irregular"
        assert 0 < r["td_error_w"] < 0.05 * r["td_w"]  # 2 s of blocks: a few per cent
        assert 0 < r["hb_error_w"] < 0.05 * r["hb_w"]
        # The one-way budget of the test above: its 21 % model error plus 3 combined standard
        # errors of the two irregular averages (here each one's own block estimate).
        spread = math.hypot(r["td_error_w"] / r["td_w"], r["hb_error_w"] / r["hb_w"])
        assert abs(r["difference"]) < 0.21 + 3 * spread, r
