"""The compiled simulator against scipy, closed forms and the linear model."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kernel_tangent import kernel_tangent
from torsionkit.nonlinear.timedomain import _kernels as sk
from torsionkit.nonlinear.timedomain.lowering import lower
from torsionkit.nonlinear.timedomain.simulation import Tolerances, python_rhs, run_free
from torsionkit.toolkit import (
    Backlash,
    Inertia,
    Isolator,
    IsolatorStage,
    Shaft,
    VehicleModel,
    assemble,
)
from torsionkit.toolkit.laws import LawKind


def _rattle_model():
    # A flywheel driving a hub through a two-stage isolator; a free gear on the hub's backlash.
    return VehicleModel(
        name="isolator-backlash",
        mounts="fixed",
        components=(
            Inertia(name="fly", inertia=0.15),
            Inertia(name="hub", inertia=0.005),
            Inertia(name="gear", inertia=3e-4),
            Isolator(
                name="iso",
                upstream="fly",
                downstream="hub",
                stop_drive=0.2,
                stop_coast=-0.15,
                stop_stiffness=5e4,
                damping=0.3,
                stages=(
                    IsolatorStage(stiffness=34.4, engage_drive=0, engage_coast=0, hysteresis=0.4),
                    IsolatorStage(
                        stiffness=860, engage_drive=0.12, engage_coast=-0.06, hysteresis=8
                    ),
                ),
            ),
            Backlash(
                name="lash",
                upstream="hub",
                downstream="gear",
                lash=0.004,
                stiffness=2e5,
                damping=1.0,
            ),
            Shaft(name="s", upstream="hub", downstream="ground", stiffness=100.0, damping=0.5),
        ),
    )


def _without_hysteresis(model):
    """Return the model without its isolator's friction hysteresis (the linear model's view)."""
    import dataclasses

    iso = model.component("isolator")
    smooth = dataclasses.replace(
        iso, stages=tuple(dataclasses.replace(s, hysteresis=0.0) for s in iso.stages)
    )
    return dataclasses.replace(
        model, components=tuple(smooth if c.name == "isolator" else c for c in model.components)
    )


@pytest.fixture(scope="module")
def rattle():
    # Regularized dry friction: scipy's integrators have no stick-slip state machine.
    dt = assemble(_rattle_model())
    low = lower(dt, friction_regularization=sk.V_EPS)
    force = dt.transform.T @ np.eye(len(dt.dofs))[dt.dof_index("fly")]
    return low, force


def test_against_scipy_dop853(rattle):
    low, force = rattle
    forcing = (0.0, 20.0, 2 * math.pi * 30, 0.0)
    k = low.names.index("lash")
    g, half = low.coupling[k], 0.5 * low.params[k, 2]

    def contact(t, y):
        return abs(g @ y[: low.n]) - half

    ref = solve_ivp(
        python_rhs(low, force, forcing),
        (0, 0.5),
        np.zeros(2 * low.n),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        events=contact,
        dense_output=True,
    )
    assert ref.success
    scale = np.abs(ref.y).max(axis=1)
    deviation = {}
    for rtol in (1e-10, 1e-11):
        tol = Tolerances(rtol=rtol, atol_angle=rtol * 1e-2, atol_speed=rtol, max_step=1e-4)
        ours = run_free(low, np.zeros(low.n), np.zeros(low.n), 0.5, force, forcing, tol)
        states = np.hstack([ours.coordinates, ours.speeds])
        deviation[rtol] = (np.abs(states - ref.sol(ours.time).T) / scale).max(axis=0)
        # Every contact entry and exit is found, at the reference's times (0.1 µs, a thousandth
        # of the 10 kHz contact mode's period).
        assert len(ours.events) == len(ref.t_events[0])
        assert np.abs(ours.events[:, 0] - ref.t_events[0]).max() < 1e-7
        # The end state agrees to 1e-6 of each state's range.
        final = np.abs(states[-1] - ref.y[:, -1]) / scale
        assert final.max() < 1e-6
    # Pointwise deviations peak at impacts (a nanosecond of event time × the contact
    # acceleration); they shrink with the tolerance: both solvers converge to one solution.
    assert np.all(deviation[1e-11] < deviation[1e-10] / 3)


def test_energy_of_an_undamped_linear_subset_is_conserved():
    # Two inertias on a spring, no damping, free: E = ½(J1 v1² + J2 v2²) + ½ k δ² over 1e4 periods.
    model = VehicleModel(
        name="two",
        mounts="fixed",
        components=(
            Inertia(name="a", inertia=0.1),
            Inertia(name="b", inertia=0.02),
            Shaft(name="s", upstream="a", downstream="b", stiffness=400.0),
        ),
    )
    low = lower(assemble(model))
    omega = math.sqrt(400.0 * (0.12) / (0.1 * 0.02))
    periods = 1e4
    duration = periods * 2 * math.pi / omega
    tol = Tolerances(rtol=1e-11, atol_angle=1e-13, atol_speed=1e-11, max_step=1e-3)
    r = run_free(low, np.array([0.0, 0.01]), np.zeros(2), duration, tolerances=tol)
    j = np.array([0.1, 0.02])
    energy = (
        0.5 * (r.speeds**2 @ j) + 0.5 * 400.0 * (r.coordinates[:, 1] - r.coordinates[:, 0]) ** 2
    )
    e0 = 0.5 * 400.0 * 0.01**2
    assert np.abs(energy - e0).max() / e0 < 1e-6


def test_convergence_order_is_five():
    # Fixed steps (tolerances so loose that no step is rejected): the error of the two-inertia
    # oscillator against its exact solution falls as h⁵ (Dormand-Prince 5(4), local extrapolation).
    model = VehicleModel(
        name="two",
        mounts="fixed",
        components=(
            Inertia(name="a", inertia=0.1),
            Inertia(name="b", inertia=0.02),
            Shaft(name="s", upstream="a", downstream="b", stiffness=400.0),
        ),
    )
    low = lower(assemble(model))
    omega = math.sqrt(400.0 * 0.12 / (0.1 * 0.02))
    duration = 10 * 2 * math.pi / omega
    errors = []
    for h in (2e-3, 1e-3):
        tol = Tolerances(rtol=1e3, atol_angle=1e3, atol_speed=1e3, max_step=h)
        r = run_free(low, np.array([0.0, 0.01]), np.zeros(2), duration, tolerances=tol)
        exact = 0.01 * math.cos(omega * r.time[-1])  # relative angle b − a
        errors.append(abs(r.coordinates[-1, 1] - r.coordinates[-1, 0] - exact))
    order = math.log2(errors[0] / errors[1])
    assert order == pytest.approx(5.0, abs=0.3)


@pytest.mark.parametrize("point", ["drive-3", "coast-3"])
def test_jacobian_of_the_simulator_equals_the_linear_model(point):
    import dataclasses

    from torsionkit.linear.linearization import LinearBuilder
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import solve_operating_point

    # One source of truth: the element laws. Dry friction is excluded: hysteresis does
    # not enter the linear model, and its regularized law is steep at zero relative speed.
    model = read_model("compact-fwd")
    iso = model.component("isolator")
    stages = tuple(dataclasses.replace(s, hysteresis=0.0) for s in iso.stages)
    parts = tuple(
        dataclasses.replace(c, stages=stages) if c.name == "isolator" else c
        for c in model.components
        if c.type != "engine"
    )
    engine = model.engine
    parts = (*parts, dataclasses.replace(engine, oscillating_inertia_included=True))
    model = dataclasses.replace(model, components=parts)
    state = solve_operating_point(model, point)
    lin = LinearBuilder(state.drivetrain).build(state)
    k_num, c_num = kernel_tangent(state)  # the drags' dry friction left out
    # Central differences of piecewise-linear laws away from their kinks: 1e-5 of the largest
    # entry (rounding of differences over 1e-9 rad at stiffness up to 5e5 N·m/rad).
    assert k_num == pytest.approx(lin.stiffness, abs=1e-5 * np.abs(lin.stiffness).max())
    assert c_num == pytest.approx(lin.damping, abs=1e-5 * np.abs(lin.damping).max())


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.toolkit import read_model

    return maps_for(read_model("compact-fwd").engine, cache_dir=tmp_path_factory.mktemp("maps"))


def test_modified_isolator_reduces_driving_gear_rattle_when_fuel_resumes(maps):
    # The paper's Fig. 16: coasting in 3rd gear into idle speed control, the T/M driving gear
    # (the engaged 3rd-gear mesh) rattles less with the coast-side stage 2 added. When fuel
    # resumes near 1200 rpm the coast load drops from engine braking (about −19 N·m, isolator
    # in its main damper) to about −2 N·m: the isolator unloads through the coast knee into the
    # pre-damper and overshoots to the drive side (the paper's "sudden transition from the
    # negative main damper to the negative pre-damper"), and the shuffle that follows opens the
    # loaded meshes. Afterwards each isolator rests at its coast knee (original −3.5°, modified
    # −2.15°), held by its stage friction. Rattle is close to chaotic, so the claim is on an
    # ensemble of five start speeds: the ranges of the two designs do not overlap (measured:
    # original 1.18-1.56 mW, modified 0.82-0.95 mW; means 1.35 and 0.90 mW).
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.rattle import rattle_metrics
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    rpm = math.pi / 30
    index = {"compact-fwd": [], "compact-fwd-modified": []}
    rest, overshoot = {}, {}
    for start in (1240, 1250, 1260, 1270, 1280):
        coast = Maneuver(
            "coast-to-idle-3", 3, start * rpm, 8.0, (0.0,), (0.0,), idle_target=850 * rpm
        )
        for name in index:
            run = simulate(read_model(name), coast, maps=maps)
            assert np.count_nonzero(np.diff(run.firing) != 0) == 1  # one resume
            index[name].append(rattle_metrics(run, "gear3.mesh", 8.0).rattle_index(0.0, 8.0))
            angle = run.element_angle("isolator") * 180 / math.pi
            rest.setdefault(name, []).append(float(np.median(angle[run.time > 4.0])))
            overshoot.setdefault(name, []).append(float(angle[run.time < 3.0].max()))
    # The original rests on the main damper's side of its knee, within the stick band of the
    # friction there (±4.2 N·m of stages 1 and 3 on 15.6 N·m/deg: 0.27 deg).
    knee, band = -3.5, 4.2 / 15.6
    assert np.all(np.array(rest["compact-fwd"]) <= knee + 0.05)
    assert np.all(np.array(rest["compact-fwd"]) >= knee - band)
    assert np.array(rest["compact-fwd-modified"]) == pytest.approx(-2.15, abs=0.1)
    for name in index:  # through the pre-damper to the drive side after the resume
        assert min(overshoot[name]) > 0.0
    assert max(index["compact-fwd-modified"]) < min(index["compact-fwd"])


def test_cli_signals_read_back_equal_to_the_simulation(tmp_path):
    """signals.csv and signals.parquet hold the run's float64 values exactly."""
    import dataclasses

    import pandas as pd

    from torsionkit.cli.main import main
    from torsionkit.nonlinear.timedomain.maneuvers import maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    out = tmp_path / "run"
    args = ["simulate", "compact-fwd", "--maneuver", "coast-isc-3", "--duration", "0.05", "--csv"]
    assert main([*args, "-o", str(out), "--no-progress"]) == 0
    model = read_model("compact-fwd")
    run = simulate(model, dataclasses.replace(maneuver("coast-isc-3"), duration=0.05))
    expected = {"time_s": run.time, "crank_speed_rpm": run.crank_speed * 30 / np.pi}
    for name in run.lowered.drivetrain.dof_names:
        expected[f"{name}_speed_rad_s"] = run.dof_speed(name)
    for table in (pd.read_csv(out / "signals.csv"), pd.read_parquet(out / "signals.parquet")):
        assert list(table.columns) == list(expected)
        for name, values in expected.items():
            assert np.array_equal(table[name].to_numpy(), values), name


def test_cli_simulate_writes_summary_and_windows(tmp_path):
    import json
    import os
    import subprocess
    import sys

    out = tmp_path / "run"
    env = dict(os.environ, TORSIONKIT_CACHE=str(tmp_path / "cache"))
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "simulate",
            "compact-fwd",
            "--maneuver",
            "coast-isc-3",
            "--duration",
            "0.3",
            "-o",
            str(out),
            "--signals",
            "engine,hub",
            "--csv",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert {"steps", "rejected_steps", "wall_time_s"} <= set(summary)
    mesh = summary["elements"]["gear1.mesh"]
    assert {"impacts", "rattle_index"} <= set(mesh)
    assert mesh["impacts"] > 0
    header = (out / "rattle_windows.csv").read_text().splitlines()[0]
    assert header == (
        "element,window_start_s,collisions_per_s,mean_rel_speed_rad_s,"
        "mean_rel_accel_rad_s2,impact_power_w"
    )
    assert (out / "signals.csv").read_text().splitlines()[0] == (
        "time_s,crank_speed_rpm,engine_speed_rad_s,hub_speed_rad_s"
    )
    orders = (out / "orders.csv").read_text().splitlines()
    assert orders[0] == (
        "signal,order,window_start_rad,time_s,crank_speed_rad_s,amplitude,phase_rad,mean"
    )
    assert summary["orders"] == ["crank:2", "crank:4", "hub:2", "hub:4"]
    assert len(orders) > 4 * 5  # 0.3 s at 2200 rpm: 11 revolutions, first and last dropped
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "simulate",
            "compact-fwd",
            "--maneuver",
            "nope",
            "-o",
            str(tmp_path / "x"),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2
    assert "unknown maneuver" in bad.stderr
    assert not (tmp_path / "x").exists()  # nothing half-written


def test_isolator_torsion_curve_under_slow_torque():
    # The paper's Fig. 11 unit test: a slow sinusoidal torque through the isolator. The loading
    # and unloading branches differ by the engaged stages' loop widths; slopes and knees follow
    # the stage table (compact-fwd original).
    import dataclasses

    from torsionkit.toolkit import read_model

    iso = read_model("compact-fwd").component("isolator")
    iso = dataclasses.replace(iso, upstream="fly", downstream="ground")
    model = VehicleModel(
        name="torsion-rig", mounts="fixed", components=(Inertia(name="fly", inertia=0.01), iso)
    )
    low = lower(assemble(model))
    amplitude, frequency = 120.0, 2 * math.pi * 0.5
    tol = Tolerances(rtol=1e-7, atol_angle=1e-9, atol_speed=1e-7, max_step=1e-3)
    run = run_free(
        low,
        np.zeros(1),
        np.zeros(1),
        4.0,
        np.ones(1),
        (0.0, amplitude, frequency, -math.pi / 2),
        tol,
    )
    angle = run.coordinates[:, 0]
    rate = run.speeds[:, 0]
    # The spring-and-friction torque: applied torque minus the isolator's viscous part and the
    # small rig inertia's (both known exactly), i.e. the curve a quasi-static rig would show.
    accel = np.gradient(rate, run.time)
    torque = amplitude * np.cos(frequency * run.time - math.pi / 2) - iso.damping * rate
    torque -= 0.01 * accel
    deg = math.pi / 180

    def branch(sign, at_deg):
        # The second period: both branches swept once from stop to stop.
        sel = (np.sign(rate) == sign) & (np.abs(rate) > 0.05) & (run.time > 2.0)
        order = np.argsort(angle[sel])
        return float(np.interp(at_deg * deg, angle[sel][order], torque[sel][order]))

    # Loop width (loading − unloading) = Σ loop widths of the engaged stages [N·m].
    for at, width in (
        (1.5, 0.4),
        (5.0, 0.4 + 2.0),
        (9.0, 0.4 + 2.0 + 8.0),
        (-2.0, 0.4),
        (-5.0, 0.4 + 8.0),
    ):
        assert branch(1, at) - branch(-1, at) == pytest.approx(width, rel=0.03)
    # Slopes between the knees (mean of both branches) = Σ engaged stiffness [N·m/deg].
    for lo, hi, slope in (
        (0.5, 2.5, 0.6),
        (3.5, 6.5, 6.6),
        (7.5, 11.0, 21.6),
        (-3.0, -1.0, 0.6),
        (-7.0, -4.0, 15.6),
    ):
        mid = [(branch(1, a) + branch(-1, a)) / 2 for a in (lo, hi)]
        assert (mid[1] - mid[0]) / (hi - lo) == pytest.approx(slope, rel=0.02)


def test_drive_sweep_transmission_resonance_against_the_linear_model(maps):
    # Fig. 14: sweeping 3rd gear through the isolator mode, the transmission input's order-2
    # speed fluctuation overshoots the engine's. Without hysteresis the simulator must find the
    # linear model's resonance (the Campbell crossing of drive-3); with the reference vehicle's
    # hysteresis
    # (±5.2 N·m of friction on stages 1-3) the friction damps the isolator mode away, the paper's
    # point that isolator hysteresis matters to this resonance.

    from torsionkit.linear.campbell_diagram import campbell
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    rpm = math.pi / 30
    model = read_model("compact-fwd")
    frictionless = _without_hysteresis(model)
    table = campbell(
        frictionless, np.linspace(800, 6000, 100) * rpm, gears=[3], conditions={"drive": 90.0}
    ).crossings
    crossing = table[(table["order"] == 2.0) & (table["label"] == "isolator")].iloc[0]
    sweep = Maneuver("sweep-3", 3, 1700 * rpm, 20.0, (0.0,), (0.6,), stop_speed=2700 * rpm)
    ratios = {}
    for name, variant in (("frictionless", frictionless), ("sheet", model)):
        run = simulate(variant, sweep, maps=maps)
        engine, hub = run.order_windows("engine", 2.0), run.order_windows("hub", 2.0)
        ratio = hub.amplitude / engine.amplitude
        k = int(np.argmax(ratio))
        ratios[name] = (float(ratio[k]), float(engine.mean[k] / rpm))
    peak, at = ratios["frictionless"]
    # The sweep passes the 73 Hz mode quasi-statically (its time constant Q/(πf) ≈ 0.03 s against
    # about 2 s to cross its bandwidth): the peak speed within 3 %, the peak within 10 %.
    assert at == pytest.approx(crossing["rpm"], rel=0.03)
    assert peak == pytest.approx(crossing["amplification"], rel=0.10)
    assert ratios["sheet"][0] < 1.2  # no overshoot with the reference vehicle's hysteresis


def test_idle_neutral_isolation_against_the_linear_model(maps):
    # Fig. 12: at idle in neutral the pre-damper isolates the transmission input from the
    # engine's order 2 (800 rpm, 26.7 Hz, above the 14 Hz first-stage mode). Without hysteresis
    # the simulated transmissibility equals the linear model's; the reference vehicle's 0.4 N·m
    # loop of
    # stage 1 stiffens the isolator somewhat, and it still isolates.
    import dataclasses

    from torsionkit.linear import linearize, transmissibility
    from torsionkit.nonlinear.timedomain.maneuvers import BUNDLED_MANEUVERS
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    model = read_model("compact-fwd")
    frictionless = _without_hysteresis(model)
    idle = dataclasses.replace(BUNDLED_MANEUVERS["idle-neutral"], duration=2.5)
    ratio = {}
    for name, variant in (("frictionless", frictionless), ("sheet", model)):
        run = simulate(variant, idle, maps=maps)
        engine, hub = run.order_windows("engine", 2.0), run.order_windows("hub", 2.0)
        settled = slice(len(engine.amplitude) // 3, None)
        ratio[name] = float(np.median(hub.amplitude[settled] / engine.amplitude[settled]))
    lin = linearize(frictionless, "idle-neutral")
    expected = abs(transmissibility(lin, "engine", "hub", np.array([2 * 800 / 60]))[0])
    # Idle holds 800 rpm within a few rpm and the order-2 torque is steady: 5 %.
    assert ratio["frictionless"] == pytest.approx(expected, rel=0.05)
    assert ratio["sheet"] < 1.0


def _contact_pair():
    # a —(backlash, preloaded closed)— b —(shaft)— ground.
    return VehicleModel(
        name="preloaded-contact",
        mounts="fixed",
        components=(
            Inertia(name="a", inertia=0.002),
            Inertia(name="b", inertia=0.004),
            Backlash(
                name="lash", upstream="a", downstream="b", lash=0.004, stiffness=2e4, damping=2.0
            ),
            Shaft(name="s", upstream="b", downstream="ground", stiffness=500.0, damping=0.2),
        ),
    )


def test_small_excitation_in_contact_reproduces_the_linear_frf():
    # Preload 5 N·m keeps the contact closed; a 0.2 N·m harmonic torque on a is a small
    # excitation, so the steady response is the linear one with the contact's stiffness and
    # damping (within 1 %, the tolerance).
    low = lower(assemble(_contact_pair()))
    force = np.array([1.0, 0.0])  # on a (the reduced coordinates are a and b)
    preload, amplitude, omega = 5.0, 0.2, 2 * math.pi * 60
    g = low.coupling[0]
    k_static = low.stiffness + 2e4 * np.outer(g, g)
    gap = 0.5 * low.params[0, 2]
    # Closed contact: τ = k·(δ − b/2), so K·q = F + k·(b/2)·g at rest.
    q0 = np.linalg.solve(k_static, force * preload + 2e4 * gap * g)
    tol = Tolerances(rtol=1e-9, atol_angle=1e-12, atol_speed=1e-9, max_step=1e-4)
    run = run_free(low, q0, np.zeros(2), 3.0, force, (preload, amplitude, omega, 0.0), tol)
    assert np.all(np.abs(run.coordinates @ g) > gap)  # stayed in contact
    late = run.time > 2.0  # transients (τ ≈ 0.1 s) have died away
    b = run.coordinates[late, 1]
    simulated = 0.5 * (b.max() - b.min())
    c = low.damping + 2.0 * np.outer(g, g)
    mass = np.linalg.inv(low.minv)
    z = k_static - omega**2 * mass + 1j * omega * c
    linear = abs(np.linalg.solve(z, force * amplitude)[1])
    assert simulated == pytest.approx(linear, rel=0.01)


def test_simulator_kernels_without_jit_equal_compiled(rattle):
    # With exact stick-slip of the isolator's friction: the state machine runs in both.
    import os
    import subprocess
    import sys

    _, force = rattle
    low = lower(assemble(_rattle_model()))
    assert low.stick_slip_rows
    forcing = (0.0, 20.0, 2 * math.pi * 30, 0.0)
    tol = Tolerances(rtol=1e-8, atol_angle=1e-10, atol_speed=1e-8, max_step=1e-4)
    ours = run_free(low, np.zeros(low.n), np.zeros(low.n), 0.02, force, forcing, tol)
    code = (
        "import math, sys, numpy as np; sys.path.insert(0, %r);"
        "import test_simulator as t; from torsionkit.toolkit import assemble;"
        "from torsionkit.nonlinear.timedomain.lowering import lower;"
        "from torsionkit.nonlinear.timedomain.simulation import Tolerances, run_free;"
        "dt = assemble(t._rattle_model()); low = lower(dt);"
        "f = dt.transform.T @ np.eye(len(dt.dofs))[dt.dof_index('fly')];"
        "r = run_free(low, np.zeros(low.n), np.zeros(low.n), 0.02, f,"
        " (0.0, 20.0, 2 * math.pi * 30, 0.0),"
        " Tolerances(rtol=1e-8, atol_angle=1e-10, atol_speed=1e-8, max_step=1e-4));"
        "print(repr(list(np.concatenate([r.coordinates[-1], r.speeds[-1]]))), r.steps)"
    ).replace("%r", repr(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        timeout=600,
    )
    values, steps = out.stdout.rsplit(" ", 1)
    python_state = np.array(eval(values))  # a printed list of floats
    assert int(steps) == ours.steps  # the same step sequence
    compiled = np.concatenate([ours.coordinates[-1], ours.speeds[-1]])
    assert python_state == pytest.approx(compiled, rel=1e-9, abs=1e-12)


def _coulomb_oscillator(friction: float, stiffness: float, inertia: float):
    """Return a flywheel on a one-stage isolator to ground (spring and dry friction in parallel)."""
    return VehicleModel(
        name="coulomb-oscillator",
        mounts="fixed",
        components=(
            Inertia(name="fly", inertia=inertia),
            Isolator(
                name="iso",
                upstream="fly",
                downstream="ground",
                stop_drive=1.0,
                stop_coast=-1.0,
                stop_stiffness=1e4,
                damping=0.0,
                stages=(
                    IsolatorStage(
                        stiffness=stiffness,
                        engage_drive=0,
                        engage_coast=0,
                        hysteresis=2 * friction,
                    ),
                ),
            ),
        ),
    )


def test_exact_stick_slip_of_the_isolator_friction_closed_form():
    # Free vibration of J on a spring k with Coulomb friction F in parallel (the isolator's
    # hysteresis, loop width 2F): each half period π·√(J/k) the motion is a cosine about ±F/k, so
    # the turning angles fall by 2F/k per half period, x0 = 0.0325 → −0.0225 → 0.0125 → −0.0025
    # rad, and at −0.0025 rad the spring torque k·|x| = 0.25 N·m is below F = 0.5 N·m: it sticks
    # there for good at t = 3·π·√(J/k). Between turning points the motion is smooth (a stick and a
    # breakaway at the same instant at each reversal), so the integrator is accurate to its
    # tolerance: turning times to 1e-7 s, angles to 1e-8 rad (a thousandth of F/k).
    j, k, f = 0.01, 100.0, 0.5
    low = lower(assemble(_coulomb_oscillator(f, k, j)))
    assert low.stick_slip_rows
    half = math.pi * math.sqrt(j / k)
    tol = Tolerances(rtol=1e-10, atol_angle=1e-12, atol_speed=1e-10, max_step=1e-4)
    run = run_free(low, np.array([0.0325]), np.zeros(1), 6 * half, tolerances=tol)
    events = run.friction_events("iso")
    sticks = events[events[:, 1] == 2]
    slips = events[events[:, 1] == -2]
    np.testing.assert_allclose(sticks[:, 0], half * np.arange(1, 4), atol=1e-7)
    np.testing.assert_allclose(slips[:, 0], half * np.arange(0, 3), atol=1e-7)
    angle = run.coordinates[:, 0]
    turning = [np.interp(t, run.time, angle) for t in sticks[:, 0]]
    np.testing.assert_allclose(turning, [-0.0225, 0.0125, -0.0025], atol=1e-8)
    # Stuck for good: the angle stays, the friction holds the spring's 0.25 N·m.
    after = run.time > sticks[-1, 0] + 1e-6
    np.testing.assert_allclose(angle[after], -0.0025, atol=1e-8)
    np.testing.assert_allclose(np.abs(run.speeds[after, 0]), 0.0, atol=1e-9)


def test_exact_stick_slip_agrees_with_regularized_friction(maps):
    # The idle isolation of Fig. 12 hangs on the pre-damper's 0.4 N·m loop (0.767 against 0.58
    # without friction). With dry friction regularized as tanh(δ̇/ε) the ratio moves by about
    # 0.2 % per halving of ε; exact stick-slip (the default) must agree with ε = 0.01 and
    # 0.005 rad/s within that (measured: 0.05 % and 0.08 %).
    import dataclasses

    from torsionkit.nonlinear.timedomain.maneuvers import BUNDLED_MANEUVERS
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    idle = dataclasses.replace(BUNDLED_MANEUVERS["idle-neutral"], duration=2.5)
    ratios = []
    for eps in (None, 1e-2, 5e-3):
        run = simulate(read_model("compact-fwd"), idle, maps=maps, friction_regularization=eps)
        engine, hub = run.order_windows("engine", 2.0), run.order_windows("hub", 2.0)
        settled = slice(len(engine.amplitude) // 3, None)
        ratios.append(float(np.median(hub.amplitude[settled] / engine.amplitude[settled])))
    exact, *regularized = ratios
    assert exact == pytest.approx(0.767, abs=0.01)
    for r in regularized:
        assert r == pytest.approx(exact, rel=2e-3)


def test_result_save_and_load_round_trip(tmp_path, maps):
    import dataclasses

    from torsionkit.nonlinear.timedomain.maneuvers import BUNDLED_MANEUVERS
    from torsionkit.nonlinear.timedomain.rattle import rattle_metrics
    from torsionkit.nonlinear.timedomain.simulation import SimulationResult, simulate
    from torsionkit.toolkit import read_model

    man = dataclasses.replace(BUNDLED_MANEUVERS["coast-isc-3"], duration=0.2)
    run = simulate(read_model("compact-fwd"), man, maps=maps)
    folder = run.save(tmp_path / "result")
    again = SimulationResult.load(folder)
    assert np.array_equal(again.time, run.time)
    assert np.array_equal(again.coordinates, run.coordinates)
    assert np.array_equal(again.events, run.events)
    assert again.lowered.names == run.lowered.names
    assert again.steps == run.steps
    # Derived results come out the same from the loaded copy.
    assert (
        rattle_metrics(again, "gear1.mesh", 0.2).impacts
        == rattle_metrics(run, "gear1.mesh", 0.2).impacts
    )


# ---------------------------------------------------------------- clutch stick-slip


def _clutch_pair(capacity=50.0, ratio_table=None):
    from torsionkit.toolkit import Clutch

    extra = {} if ratio_table is None else ratio_table
    model = VehicleModel(
        name="clutch-pair",
        mounts="fixed",
        components=(
            Inertia(name="a", inertia=0.1),
            Inertia(name="b", inertia=0.02),
            Clutch(name="clutch", upstream="a", downstream="b", capacity=capacity, **extra),
        ),
    )
    return lower(assemble(model, slip=True))


def test_clutch_engagement_closed_form():
    # Two inertias, 0.1 kg·m² at 100 rad/s and 0.02 kg·m² at rest, joined by a slipping clutch of
    # 50 N·m: constant decelerations until the speeds meet at t* = Δω·J_eq/T, then locked at the
    # momentum-conserving common speed; ½·J_eq·Δω² dissipated. The accelerations are constant,
    # so the integrator is exact and the stick time is located to the bisection's precision.
    low = _clutch_pair()
    dt = low.drivetrain
    v0 = np.array([100.0 if c == "a" else 0.0 for c in dt.coordinates])
    res = run_free(low, np.zeros(low.n), v0, 0.1)
    j1, j2, cap = 0.1, 0.02, 50.0
    j_eq = j1 * j2 / (j1 + j2)
    stick = res.friction_events("clutch")
    assert stick.shape[0] == 1  # sticks once, never breaks away
    assert stick[0, 1] == 2
    assert stick[0, 0] == pytest.approx(100.0 * j_eq / cap, abs=1e-9)
    common = 100.0 * j1 / (j1 + j2)
    np.testing.assert_allclose(res.dof_speed("a")[-1], common, rtol=1e-9)
    np.testing.assert_allclose(res.dof_speed("b")[-1], common, rtol=1e-9)
    energy0 = 0.5 * j1 * 100.0**2
    energy1 = 0.5 * (j1 + j2) * common**2
    assert energy0 - energy1 == pytest.approx(0.5 * j_eq * 100.0**2, rel=1e-9)
    # While slipping, the recorded clutch torque is the capacity; stuck, no torque is needed.
    slipping = res.time < stick[0, 0] - 1e-6
    np.testing.assert_allclose(res.friction_torque[slipping, 0], cap, rtol=1e-12)
    assert np.all(np.abs(res.friction_torque[res.time > stick[0, 0] + 1e-6, 0]) < 1e-6)


def test_clutch_breakaway_closed_form():
    # Locked pair, torque 100·sin(2πt) N·m on the light side: the clutch carries J_a/(J_a+J_b) of
    # it and breaks away when that reaches its 50 N·m capacity, at sin(2πt) = 0.6. The breakaway
    # is located on the step's linear interpolation of the transmitted torque and refined by the
    # next steps; 1e-6 s is 1e-5 of the period.
    low = _clutch_pair()
    dt = low.drivetrain
    force = dt.transform.T @ np.eye(len(dt.dofs))[dt.dof_index("b")]
    res = run_free(
        low, np.zeros(low.n), np.zeros(low.n), 0.2, force, (0.0, 100.0, 2 * math.pi, -math.pi / 2)
    )
    events = res.friction_events("clutch")
    assert events[0, 1] == -2
    assert events[0, 0] == pytest.approx(math.asin(0.6) / (2 * math.pi), abs=1e-6)
    # The clutch torque before breakaway: J_a/(J_a+J_b)·T(t), with the sign of an element torque
    # (positive resists b lagging a: here b is pulled ahead, so it is negative).
    early = res.time < events[0, 0] - 1e-4
    expected = -(0.1 / 0.12) * 100.0 * np.sin(2 * math.pi * res.time[early])
    np.testing.assert_allclose(res.friction_torque[early, 0], expected, atol=1e-6 * 100.0)
    # Slipping afterwards at the capacity, opposing the slip.
    rate = res.speeds @ low.coupling[0]
    after = (res.time > events[0, 0] + 1e-4) & (np.abs(rate) > 1e-3)
    if len(events) > 1:
        after &= res.time < events[1, 0] - 1e-4
    np.testing.assert_allclose(res.friction_torque[after, 0], 50.0 * np.sign(rate[after]))


def test_stuck_clutch_and_synchronizer_equal_the_locked_drivetrain():
    # The stick-slip topology with the clutch and the 3rd-gear synchronizer stuck is the locked
    # 3rd-gear drivetrain: at random states the physical accelerations agree to round-off
    # (relative 1e-12 of the largest: the matrices differ only in the order of operations).
    import dataclasses

    from torsionkit.toolkit.modelfile import read_model

    model = read_model("compact-fwd")
    eps = sk.V_EPS  # the drags and the isolator's friction regularized alike in both
    locked = lower(assemble(model, 3), friction_regularization=eps)
    slip = lower(assemble(model, 3, slip=True), friction_regularization=eps)
    p = slip.params.copy()
    for k in slip.friction_rows:
        if slip.kinds[k] == LawKind.FRICTION:
            on = slip.names[k] in ("clutch", "gear3.sync")
            p[k, sk.F_MODE] = 1.0 if on else 0.0
            p[k, sk.F_CAP] = math.inf if on else 0.0
    slip = dataclasses.replace(slip, params=p)
    ta, tb = locked.drivetrain.transform, slip.drivetrain.transform
    order = [locked.drivetrain.dof_index(n) for n in slip.drivetrain.dof_names]
    fa, fb = python_rhs(locked), python_rhs(slip)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.normal(scale=1e-3, size=locked.n)
        v = rng.normal(scale=1.0, size=locked.n)
        qb = np.linalg.lstsq(tb, (ta @ q)[order], rcond=None)[0]
        vb = np.linalg.lstsq(tb, (ta @ v)[order], rcond=None)[0]
        acc_a = (ta @ fa(0.0, np.concatenate([q, v]))[locked.n :])[order]
        acc_b = tb @ fb(0.0, np.concatenate([qb, vb]))[slip.n :]
        np.testing.assert_allclose(acc_b, acc_a, atol=1e-12 * np.abs(acc_a).max())


@pytest.fixture(scope="module")
def shift_run():
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit.modelfile import read_model

    return simulate(read_model("compact-fwd"), "shift-2-3")


def test_shift_2_3_sequence(shift_run):
    # The upshift of the bundled maneuver, event by event: the clutch slips as its engagement
    # ramps down under the coast torque (0.55-0.65 s), the 2nd-gear dog is released at 0.7 s,
    # the 3rd-gear synchronizer synchronizes between 0.8 s and the clutch re-engagement at 1.0 s
    # and its dog then holds; the clutch sticks again before it is fully clamped (1.5 s).
    from torsionkit.toolkit.topology import gearbox_gear_pair

    r = shift_run
    assert r.status == "reached the end time"
    clutch = r.friction_events("clutch")
    sync2 = r.friction_events("gear2.sync")
    sync3 = r.friction_events("gear3.sync")
    assert clutch[0, 1] == -2
    assert 0.55 < clutch[0, 0] < 0.65
    assert sync2[0, 1] == -2
    assert 0.7 <= sync2[0, 0] < 0.72
    assert sync3.shape[0] == 1
    assert sync3[0, 1] == 2
    assert 0.8 < sync3[0, 0] < 1.0
    assert clutch[-1, 1] == 2
    assert 1.0 < clutch[-1, 0] < 1.5
    # While synchronizing, the cone torque is the synchronizer capacity (20 N·m).
    k3 = r.lowered.friction_names.index("gear3.sync")
    syncing = (r.time > 0.81) & (r.time < sync3[0, 0] - 1e-4)
    np.testing.assert_allclose(np.abs(r.friction_torque[syncing, k3]), 20.0)
    # Synchronized: the free gear turns with its shaft (the stuck constraint holds to the
    # integrator's speed tolerance), and the shafts turn at the 3rd gear ratio on average (the
    # compliant mesh vibrates about it: 1.7 % peak, 1e-3 in the mean).
    box = r.lowered.drivetrain.model.component("gearbox")
    ratio = gearbox_gear_pair(box, 3).speed_ratio
    after = r.time > sync3[0, 0] + 1e-3
    sync_rate = r.speeds[after] @ r.lowered.coupling[r.lowered.names.index("gear3.sync")]
    assert np.abs(sync_rate).max() < 1e-4
    w_in, w_out = r.dof_speed("input_shaft")[after], r.dof_speed("output_shaft")[after]
    assert np.mean(w_in) / np.mean(w_out) == pytest.approx(ratio, rel=1e-3)
    # Clutch clamped again: engine and disc turn together; the engine follows the new gear.
    late = r.time > clutch[-1, 0] + 1e-3
    np.testing.assert_allclose(
        r.dof_speed("engine")[late], r.dof_speed("clutch_disc")[late], rtol=1e-7
    )
    assert set(np.unique(r.gear)) == {0.0, 2.0, 3.0}


def test_order_tracker_closed_form():
    # x = 3 + 2·cos(2θ + 0.4) + 0.5·cos(4θ − 1) sampled at irregular steps of about 1° of an
    # increasing crank angle, fed in uneven chunks. Linear interpolation between samples scales
    # an order-k coefficient by sinc²(kΔθ/2) ≈ 1 − (kΔθ)²/12: 1.2e-4 for k = 2 and 4.9e-4 for
    # k = 4 at Δθ = 1.1°, the tolerances below.
    from torsionkit.nonlinear.signals.fourier import OrderTracker

    rng = np.random.default_rng(3)
    steps = np.radians(rng.uniform(0.9, 1.1, 20_000))
    theta = 0.3 + np.cumsum(steps)
    t = theta / 200.0
    x = 3 + 2 * np.cos(2 * theta + 0.4) + 0.5 * np.cos(4 * theta - 1.0)
    states = np.column_stack([theta, x])
    tracker = OrderTracker({"x": np.array([0.0, 1.0])}, np.array([1.0, 0.0]), (2.0, 4.0, 1.5))
    cuts = np.sort(rng.choice(np.arange(1, theta.size), 40, replace=False))
    for chunk in np.split(np.arange(theta.size), cuts):
        tracker.feed(t[chunk], states[chunk])
    out = tracker.result()
    two, four, half = out[("x", 2.0)], out[("x", 4.0)], out[("x", 1.5)]
    assert two.amplitude.size == int(theta[-1] // (2 * math.pi)) - 1
    np.testing.assert_allclose(two.amplitude, 2.0, rtol=1.2e-4 * 1.5)
    np.testing.assert_allclose(two.phase, 0.4, atol=1e-4)
    np.testing.assert_allclose(four.amplitude, 0.5, rtol=4.9e-4 * 1.5)
    np.testing.assert_allclose(four.phase, -1.0, atol=1e-4)
    np.testing.assert_allclose(two.mean, 3.0, rtol=1e-6)
    np.testing.assert_allclose(two.speed, 200.0, rtol=1e-9)
    assert np.abs(half.amplitude).max() < 1e-3  # no order 1.5 in x (two-revolution windows)


def test_on_the_fly_orders_equal_post_processing(shift_run):
    # The orders computed during the run equal the crank-angle Fourier of the stored history
    # (both integrate the linear interpolant between the steps exactly: round-off apart).
    from torsionkit.nonlinear.signals.fourier import angle_fourier

    r = shift_run
    theta = r.crank_angle()
    keep = np.concatenate([[True], np.diff(theta) > 0])
    post = angle_fourier(theta[keep], r.crank_speed[keep], 2.0)
    live = r.orders[("crank", 2.0)]
    n = min(post.amplitude.size, live.amplitude.size)
    assert n > 80
    np.testing.assert_allclose(live.amplitude[:n], post.amplitude[:n], rtol=1e-9)
    np.testing.assert_allclose(live.mean[:n], post.mean[:n], rtol=1e-12)


def test_coasting_with_idle_speed_control_trace(maps):
    # The paper's Fig. 10: coasting in gear (2nd here: the reference vehicle's car takes over 20 s
    # in 3rd)
    # from above the fuel-cut speed with the request at zero. Fuel is cut (engine braking), fuel
    # resumes when the segment-mean speed falls below 1200 rpm, the car coasts on with the
    # throttle closed, and idle speed control catches the engine at 850 rpm. Measured: cut
    # −129 rpm/s, fueled −40 rpm/s, resume at 1196 rpm, dip to 826 rpm, 855 rpm at 12.9 s.
    from torsionkit.nonlinear.timedomain.maneuvers import RPM, Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model

    man = Maneuver("coast-isc-2", 2, 1300 * RPM, 13.0, (0.0,), (0.0,), idle_target=850 * RPM)
    r = simulate(read_model("compact-fwd"), man, maps=maps)
    tr = r.orders[("crank", 2.0)]
    rpm = tr.mean / RPM
    assert r.firing[0] == 0.0  # fuel cut on overrun above 1200 rpm
    k = int(np.argmax(r.firing > 0.5))
    t_resume = r.time[k]
    # Fuel resumes once and stays on: the shuffle after the resume carries the speed back above
    # 1200 rpm (the reference vehicle's cut and resume speeds are equal), but the cut is re-armed
    # only by
    # the next request for torque.
    assert np.count_nonzero(np.diff(r.firing) != 0) == 1
    # Resumes within one firing interval (25 ms, about 3 rpm of deceleration) below 1200 rpm:
    # the mean speed of the last firing interval before the resume, as the control unit measures
    # it (a revolution window across the resume would take in the speed's rise after it).
    theta = r.crank_angle()
    t_start = np.interp(theta[k] - math.pi, theta, r.time)
    assert 1190 < math.pi / (t_resume - t_start) / RPM < 1200
    cut = tr.time < t_resume
    fueled = (tr.time > t_resume + 0.5) & (rpm > 900)
    slope_cut = np.polyfit(tr.time[cut], rpm[cut], 1)[0]
    slope_fueled = np.polyfit(tr.time[fueled], rpm[fueled], 1)[0]
    assert slope_cut < 2 * slope_fueled < 0  # engine braking decelerates much harder
    # Idle speed control acts only near its target and catches the engine without a stall dip:
    # its request turns positive where u_ff + k_p·(850 rpm − ω) = 0 (the integrator held at zero
    # by the anti-windup while the request saturates at 0 above the target), ω = 873.7 rpm here;
    # within 3 rpm (a firing interval's deceleration and the revolution windows' interpolation).
    from torsionkit.nonlinear.engine.controller import IdleSpeedControl

    feedforward = maps.request_for(850 * RPM, 0.0)
    onset = 850 + feedforward / IdleSpeedControl(850 * RPM).proportional / RPM
    assert np.interp(r.time[np.argmax(r.request > 0)], tr.time, rpm) == pytest.approx(onset, abs=3)
    assert rpm.min() > 0.95 * 850
    assert abs(rpm[-1] - 850) < 0.02 * 850


def test_plots_are_delegated_to_reports(shift_run, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from torsionkit.nonlinear.timedomain.rattle import rattle_metrics

    ax = shift_run.plot("speeds", dofs=["input_shaft"])
    assert [line.get_label() for line in ax.get_lines()] == [
        "crank (relative to block)",
        "input_shaft",
    ]
    ax = shift_run.plot("orders", signal="crank", order=2.0, versus="speed")
    np.testing.assert_allclose(
        ax.get_lines()[0].get_ydata(), shift_run.orders[("crank", 2.0)].amplitude
    )
    ax = shift_run.plot("friction")
    assert "clutch" in [line.get_label() for line in ax.get_lines()]
    ax = rattle_metrics(shift_run, "gear4.mesh", 3.0).plot()
    ax.figure.savefig(tmp_path / "rattle.png")
    assert (tmp_path / "rattle.png").stat().st_size > 1000


def test_vehicle_speed_target_is_followed(maps):
    # A maneuver with a vehicle-speed target ramping 2 m/s over 4 s from the cruise speed of
    # 2000 rpm in 3rd: the driver controller (PI on the request, about 1 s loop) follows it, the
    # tracking error shrinks along the ramp (measured 0.44 m/s at 2 s, 0.24 m/s at 3.9 s).
    from torsionkit.nonlinear.timedomain.maneuvers import RPM, Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import OperatingPoint, StaticSolver

    model = read_model("compact-fwd")
    dt = assemble(model, 3)
    radius = model.component("vehicle").rolling_radius
    state = StaticSolver(dt).solve(OperatingPoint("cruise", 3, 2000 * RPM, 20.0))
    v0 = state.speed(dt.vehicle) * radius
    man = Maneuver(
        "cruise",
        3,
        2000 * RPM,
        4.0,
        vehicle_target_times=(0.0, 4.0),
        vehicle_target_values=(v0, v0 + 2.0),
        idle_target=850 * RPM,
    )
    run = simulate(model, man, maps=maps)
    speed = run.dof_speed("vehicle") * radius
    error = [v0 + 0.5 * t - np.interp(t, run.time, speed) for t in (2.0, 3.9)]
    assert 0 < error[1] < error[0] < 0.6
    assert error[1] < 0.3
    assert np.all(run.request > 0)
