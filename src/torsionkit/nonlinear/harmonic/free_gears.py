"""Free-gear rattle on the harmonic balance's shaft motion: periodic orbits by shooting.

The harmonic balance holds a free gear's mesh on the flank its drag closes; where the shafts'
torsional motion is strong enough to lift it off (:meth:`HBResult.free_gear_margin` < 0), the
gear flies across its backlash and hits its flanks. Those impacts last about half a period of the
mesh's contact mode (a few kilohertz: order 100-1000 of the base frequency), which a few tens of
harmonics cannot resolve, so the free gears are not Fourier unknowns. A free gear's inertia is a
small fraction of its shafts' (0.3-1.1e-3 against 3-4.5e-3 kg·m² on compact-fwd, reflected
through the mesh ratio), so its rattle hardly moves them: each free gear is solved on its own,
driven by the periodic motion of the shafts it meshes with and turns on, taken from the harmonic
balance (one-way coupling; the tests check it against the simulator, which couples both ways).

Per point and free gear: the state [δ, δ̇] of its mesh coordinate at the start of a base period is
carried forward with the exact piecewise-linear contact law of the simulator, each of its modes
in closed form and every mode switch located
(:mod:`torsionkit.nonlinear.harmonic._rattle_kernels`), until
it settles; a periodic orbit of up to
``max_period`` base periods is then solved by Newton shooting on the Poincaré map, and its Floquet
multipliers are the eigenvalues of the map's Jacobian (the monodromy matrix, by finite differences
of the flow). Regimes: ``on flank`` (a periodic orbit without impacts), ``periodic`` (a stable
periodic rattle orbit: period, impacts per period and rattle index are exact for it), ``irregular``
(no stable orbit of up to ``max_period`` periods is reached: the rattle is not periodic, and the
rattle index is the mean of 5-period blocks, until its standard error is ``precision`` of it or
over ``sample`` periods, with the blocks' range).
The rattle index is the simulator's: the mean impact kinetic energy rate Σ ½·J_eq·δ̇² / time [W]
(:mod:`torsionkit.nonlinear.timedomain.rattle`).
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from threading import Lock

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.harmonic import _rattle_kernels as rk
from torsionkit.nonlinear.harmonic.basis import basis
from torsionkit.nonlinear.harmonic.drivetrain import _spans
from torsionkit.nonlinear.harmonic.solve import solve
from torsionkit.nonlinear.timedomain.rattle import contact_inertia
from torsionkit.toolkit.laws import ContactLaw, DragLaw

RPM = math.pi / 30.0
REGIMES = ("on flank", "periodic", "irregular")
CONTACT_STEPS = 32  # RK4 steps per period of the contact mode while in a flank's reach
CONTACT_SAMPLES = 16  # closed-form samples per contact-mode period, to detect its switches
FLIGHT_STEPS = 8  # RK4 steps per period of the highest harmonic in flight (at least 256)
LONG_FLIGHT = 16  # longest flight sample, in FLIGHT_STEPS samples (where no switch can fall)
TABLE_SAMPLES = 4096  # forcing table samples per base period (at least 64 per harmonic)
BLOCK = 5  # base periods per block of the irregular regime's range
MIN_BLOCKS = 4  # blocks averaged at least before the precision may stop it
PRECISION = 0.03  # default: the irregular mean's standard error at most 3 % of it
_NO_BINS = np.zeros(0)


@dataclass(frozen=True, eq=False)
class FreeGearPlant:
    """A free gear on its shaft, meshing with another: the data of its one-DOF equation.

    Parameters
    ----------
    mesh, drag : str
        Names of its mesh (a contact) and of its drag on its shaft.
    dof : str
        Its DOF.
    inertia : float
        The free gear's inertia. [kg·m²]
    mesh_coupling, drag_coupling : ndarray
        Couplings of the mesh and the drag over the physical DOFs. [rad/rad]
    dof_index : int
        Index of the free gear's DOF among the physical DOFs.
    law : ContactLaw
        The mesh's contact law (stiffness [N·m/rad], damping [N·m·s/rad], lash [rad]).
    drag_law : DragLaw
        The drag's Coulomb [N·m] and viscous [N·m·s/rad] parts.
    ground_damping : float
        The free gear's absolute viscous damping. [N·m·s/rad]
    equivalent_inertia : float
        The mesh's two-inertia equivalent J_eq for the impact energy ½·J_eq·δ̇². [kg·m²]
    """

    mesh: str
    drag: str
    dof: str
    inertia: float
    mesh_coupling: NDArray
    drag_coupling: NDArray
    dof_index: int
    law: ContactLaw
    drag_law: DragLaw
    ground_damping: float
    equivalent_inertia: float

    @property
    def contact_frequency(self) -> float:
        """Angular frequency of the gear on its flank against a shaft held still. [rad/s]"""
        a = self.mesh_coupling[self.dof_index] ** 2 / self.inertia
        return math.sqrt(a * self.law.stiffness)


def _free_gear_dof(dt, e):
    """(dof, index, drag) of the free gear on contact ``e``, or None (see free_gear_plants)."""
    for dof in (e.upstream, e.downstream):
        if dof not in dt.dof_names or dof not in dt.coordinates:
            continue
        i = dt.dof_index(dof)
        acting = [x for x in dt.elements if abs(x.coupling[i]) > 0.0]
        drags = [x for x in acting if isinstance(x.law, DragLaw)]
        if len(acting) == 2 and len(drags) == 1 and e in acting:
            return dof, i, drags[0]
    return None


def is_free_gear_mesh(dt, name: str) -> bool:
    """Whether contact ``name`` of ``dt`` meshes a free gear (see :func:`free_gear_plants`)."""
    e = dt.element(name)
    return isinstance(e.law, ContactLaw) and _free_gear_dof(dt, e) is not None


def free_gear_plants(dt, meshes) -> list[FreeGearPlant]:
    """Return the free-gear plant of each mesh in ``meshes`` of the assembled drivetrain ``dt``.

    A free gear is a DOF of its own (an independent coordinate) that only its mesh and one drag
    act on; a mesh without such a gear raises ConfigurationError.
    """
    plants = []
    for name in meshes:
        e = dt.element(name)
        if not isinstance(e.law, ContactLaw):
            raise ConfigurationError(f"{name!r} is not a contact")
        found = _free_gear_dof(dt, e)
        if found is None:
            raise ConfigurationError(
                f"{name!r}: neither {e.upstream!r} nor {e.downstream!r} is a free gear "
                "(a DOF of its own that only this mesh and one drag act on)"
            )
        dof, i, drag = found
        plants.append(
            FreeGearPlant(
                mesh=name,
                drag=drag.name,
                dof=dof,
                inertia=dt.effective_inertia(dof),
                mesh_coupling=np.asarray(e.coupling, float),
                drag_coupling=np.asarray(drag.coupling, float),
                dof_index=i,
                law=e.law,
                drag_law=drag.law,
                ground_damping=float(dt.dofs[i].damping_to_ground),
                equivalent_inertia=contact_inertia(dt, name),
            )
        )
    return plants


@dataclass(frozen=True, eq=False)
class ShaftMotion:
    """The prescribed motion a free gear sees over one base period.

    Parameters
    ----------
    period : float
        Base period. [s]
    table : ndarray
        (samples, 12): p̈ [rad/s²], ṗ [rad/s] (the other shaft's part of the mesh coordinate),
        ṙ [rad/s] (the own shaft's part of the drag's relative speed), p [rad], the flight's z
        [rad] (a solution of ż + λ·z = ṙ, λ = :func:`flight_decay`) and its integral Z [rad·s],
        then for the soft and the stiff contact mode (:func:`contact_modes`) P [rad], Ṗ
        [rad/s] and Q = ∫P [rad·s], a solution of its forced equation; fluctuations (zero mean
        where periodic). Built by :func:`harmonic_motion` or :func:`sampled_motion`.
    drag_rate : float
        Mean speed of the gear relative to its shaft, ρ₀. [rad/s]
    gear_speed : float
        Mean absolute speed of the gear. [rad/s]
    """

    period: float
    table: NDArray
    drag_rate: float
    gear_speed: float
    harmonics: int


def flight_decay(plant: FreeGearPlant) -> float:
    """Return λ, the decay rate of the gear's speed against its partner in flight. [1/s]

    The drag's viscous part and the gear's own damping to ground: λ = (c_dg²·c_v + c_g)/J with
    c_dg the drag's coupling on the gear, c_v its viscous coefficient and c_g the ground damping.
    """
    cdg = plant.drag_coupling[plant.dof_index]
    return (cdg * cdg * plant.drag_law.viscous + plant.ground_damping) / plant.inertia


def contact_modes(plant: FreeGearPlant) -> tuple[tuple[float, float], tuple[float, float]]:
    """Return (ω², α) of the soft and the stiff contact mode. [rad²/s²], [1/s]

    In reach, the contact law's torque is k·x + c·ẋ (soft) or, while its damper would exceed
    its spring, 2k·x (stiff); with the gear's own decay λ (:func:`flight_decay`) the
    penetration x obeys ẍ + 2α·ẋ + ω²·x = forcing with ω² = a·k, 2α = a·c + λ (soft) and
    ω² = 2a·k, 2α = λ (stiff), a = c_g²/J the mesh coupling over the inertia.
    """
    cg = plant.mesh_coupling[plant.dof_index]
    a = cg * cg / plant.inertia
    lam = flight_decay(plant)
    k, c = plant.law.stiffness, plant.law.damping
    return (a * k, 0.5 * (a * c + lam)), (2.0 * a * k, 0.5 * lam)


def _drag_beta(plant: FreeGearPlant) -> float:
    """β = c_g·c_dg·c_v/J: how the own shaft's speed ṙ enters the gear's equation. [1/s]"""
    i = plant.dof_index
    return plant.mesh_coupling[i] * plant.drag_coupling[i] * plant.drag_law.viscous / plant.inertia


def harmonic_motion(
    plant: FreeGearPlant,
    omega: float,
    p: NDArray,
    r: NDArray,
    drag_rate: float,
    gear_speed: float,
    samples: int = TABLE_SAMPLES,
) -> ShaftMotion:
    """Return the shaft motion of ``plant`` from the harmonics of p and r.

    Parameters
    ----------
    omega : float
        Base angular frequency. [rad/s]
    p, r : ndarray
        (H,) complex harmonics j = 1…H of p(t) (the other shaft's part of the mesh coordinate)
        and r(t) (the own shaft's part of the drag's relative angle), x(t) = Re Σ X_j·e^{ijωt}.
        [rad]
    drag_rate, gear_speed : float
        See :class:`ShaftMotion`. [rad/s]
    samples : int
        Table samples per base period. [-]

    The flight's z and the contact modes' P (periodic solutions, :mod:`._rattle_kernels`) are
    exact per harmonic.
    """
    h = p.size
    if samples < 64 * h:
        raise ConfigurationError(f"{samples} table samples are too few for {h} harmonics")
    jw = 1j * omega * np.arange(1, h + 1)
    lam = flight_decay(plant)
    z = jw * r / (lam + jw)
    force = jw * jw * p + lam * jw * p - _drag_beta(plant) * jw * r
    columns = [jw * jw * p, jw * p, jw * r, p, z, z / jw]
    for w2, alpha in contact_modes(plant):
        pp = force / (w2 + jw * jw + 2.0 * alpha * jw)
        columns += [pp, jw * pp, pp / jw]
    # All columns' series x(t) = Re Σ X_j·e^{ijωt} at once: one inverse FFT of the table.
    spec = np.zeros((len(columns), samples // 2 + 1), complex)
    spec[:, 1 : h + 1] = columns
    table = np.fft.irfft(spec, samples, axis=-1) * (samples / 2.0)
    return ShaftMotion(
        period=2 * math.pi / omega,
        table=np.ascontiguousarray(table.T),
        drag_rate=float(drag_rate),
        gear_speed=float(gear_speed),
        harmonics=h,
    )


def sampled_motion(
    plant: FreeGearPlant,
    duration: float,
    p_rate: NDArray,
    r_rate: NDArray,
    drag_rate: float,
    gear_speed: float,
    harmonics: int,
) -> ShaftMotion:
    """Return the shaft motion of ``plant`` from uniformly sampled speeds (e.g. a simulator run).

    Parameters
    ----------
    duration : float
        Time the samples span (the table's period). [s]
    p_rate, r_rate : ndarray
        ṗ and ṙ at uniform samples over ``duration``, fluctuations (zero mean). [rad/s]
    drag_rate, gear_speed : float
        See :class:`ShaftMotion`. [rad/s]
    harmonics : int
        Harmonics the motion is taken to hold (sets the flight step). [-]

    p̈ is the samples' central difference and p their trapezoidal integral; z and the contact
    modes' P are solutions (from rest at the first sample) by exact recursions of their linear
    equations under a forcing linear between samples, Z and Q their trapezoidal integrals. The
    table is read as periodic: a record that is not holds up to its last sample, at
    duration·(n − 1)/n.
    """
    # deferred: scipy.signal takes a third of a second to import; only the table needs it
    from scipy.signal import lfilter

    n = p_rate.size
    dt = duration / n
    lam = flight_decay(plant)

    def integral(x):
        return np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * dt)])

    # z[i] = e^{−λ·dt}·z[i−1] + ∫ e^{−λ(t_i − τ)}·ṙ(τ) dτ over the sample, ṙ linear in it.
    phi1, phi2 = rk.phi(lam * dt)
    step = dt * (phi1 * r_rate[:-1] + phi2 * (r_rate[1:] - r_rate[:-1]))
    z = lfilter([1.0], [1.0, -math.exp(-lam * dt)], np.concatenate([[0.0], step]))
    pdd = np.gradient(p_rate, dt)
    columns = [pdd, p_rate, r_rate, integral(p_rate), z, integral(z)]
    force = pdd + lam * p_rate - _drag_beta(plant) * r_rate
    for w2, alpha in contact_modes(plant):
        # [P, Ṗ] over a sample: e^{M·dt} and the first-order hold of the forcing, exactly.
        aug = np.zeros((4, 4))
        aug[:2, :2] = np.array([[0.0, 1.0], [-w2, -2.0 * alpha]]) * dt
        aug[1, 2] = dt
        aug[2, 3] = 1.0
        e = expm(aug)
        state = rk.linear_response(e[:2, :2].copy(), e[:2, 2].copy(), e[:2, 3].copy(), force)
        columns += [state[:, 0], state[:, 1], integral(state[:, 0])]
    table = np.ascontiguousarray(np.column_stack(columns))
    return ShaftMotion(duration, table, drag_rate, gear_speed, harmonics)


def shaft_motion(
    plant: FreeGearPlant,
    omega: float,
    harmonics: NDArray,
    speeds: NDArray,
    samples: int = TABLE_SAMPLES,
) -> ShaftMotion:
    """Return the shaft motion of ``plant`` from physical-DOF angle harmonics.

    Parameters
    ----------
    omega : float
        Base angular frequency. [rad/s]
    harmonics : ndarray
        (H, n_dofs) complex angle harmonics Θ_j, θ(t) = Re Σ Θ_j·e^{i·j·ω·t}, j = 1…H. [rad]
    speeds : ndarray
        Mean speed of every physical DOF. [rad/s]
    samples : int
        Table samples per base period. [-]
    """
    cm = plant.mesh_coupling.copy()
    cd = plant.drag_coupling.copy()
    cm[plant.dof_index] = 0.0
    cd[plant.dof_index] = 0.0
    return harmonic_motion(
        plant,
        omega,
        harmonics @ cm,
        harmonics @ cd,
        float(plant.drag_coupling @ speeds),
        float(speeds[plant.dof_index]),
        samples,
    )


METHODS = ("closed-form", "runge-kutta")


def _parameters(
    plant: FreeGearPlant, motion: ShaftMotion, eps: float, method: str = "closed-form"
) -> NDArray:
    cg = plant.mesh_coupling[plant.dof_index]
    cdg = plant.drag_coupling[plant.dof_index]
    par = np.zeros(rk.N_PARAMS)
    par[rk.P_A] = cg * cg / plant.inertia
    par[rk.P_B] = cg * cdg / plant.inertia
    par[rk.P_KAPPA] = cdg / cg
    par[rk.P_K] = plant.law.stiffness
    par[rk.P_C] = plant.law.damping
    par[rk.P_LASH] = plant.law.lash
    par[rk.P_COULOMB] = plant.drag_law.coulomb
    par[rk.P_VISCOUS] = plant.drag_law.viscous
    par[rk.P_EPS] = eps
    par[rk.P_RHO0] = motion.drag_rate
    par[rk.P_GROUND] = plant.ground_damping / plant.inertia
    par[rk.P_W0] = cg * motion.gear_speed
    par[rk.P_H_CONTACT] = 2 * math.pi / plant.contact_frequency / CONTACT_STEPS
    par[rk.P_H_FLIGHT] = motion.period / max(256, FLIGHT_STEPS * motion.harmonics)
    par[rk.P_LAMBDA] = flight_decay(plant)
    par[rk.P_H_SAMPLE] = 2 * math.pi / plant.contact_frequency / CONTACT_SAMPLES
    if method not in METHODS:
        raise ConfigurationError(f"method must be one of {', '.join(METHODS)} (got {method!r})")
    par[rk.P_RUNGE_KUTTA] = 1.0 if method == "runge-kutta" else 0.0
    (w_soft, a_soft), (w_stiff, a_stiff) = contact_modes(plant)
    par[rk.P_W2_SOFT], par[rk.P_ALPHA_SOFT] = w_soft, a_soft
    par[rk.P_W2_STIFF], par[rk.P_ALPHA_STIFF] = w_stiff, a_stiff
    # Bounds of the table's shaft motion for the flight's longer samples: |ṗ| and |ṙ| over the
    # samples with a tenth for the interpolation between them, |r̈| the largest slope of ṙ's
    # linear interpolation (exact).
    table = motion.table
    cell = motion.period / table.shape[0]
    rd = table[:, rk.T_RD]
    par[rk.P_PD_MAX] = 1.1 * float(np.max(np.abs(table[:, rk.T_PD])))
    par[rk.P_RD_MAX] = 1.1 * float(np.max(np.abs(rd)))
    par[rk.P_RDD_MAX] = float(np.max(np.abs(np.diff(rd, append=rd[0])))) / cell
    par[rk.P_LONG] = LONG_FLIGHT
    return par


@dataclass(frozen=True, eq=False)
class RattleOrbit:
    """The settled motion of one free gear at one speed.

    Parameters
    ----------
    regime : str
        ``on flank``, ``periodic`` or ``irregular`` (see the module).
    period : int
        Base periods per orbit (0 when irregular). [-]
    impacts_per_period : float
        Impacts per base period. [-]
    rattle_index : float
        Mean impact kinetic energy rate. [W]
    rattle_range : tuple of float
        Lowest and highest 5-period block mean (irregular), else the index twice. [W]
    rattle_error : float
        Standard error of the irregular regime's mean (the block means' standard deviation over
        the root of their number; 0 for an orbit). [W]
    max_impact_speed : float
        Largest |δ̇| at impact. [rad/s]
    contact_fraction : float
        Fraction of the time in a flank's reach (|δ| > lash/2). [-]
    multipliers : ndarray
        Floquet multipliers of the orbit (empty when irregular). [-]
    periods : int
        Base periods the statistics are over: the orbit's, or those averaged. [-]
    torque : ndarray
        Mesh torque per base period (the synchronous average over the orbit, or over the
        ``sample`` periods when irregular) as complex harmonics T_j, τ(t) = Re Σ T_j·e^{i·j·ω·t},
        j = 0…H. [N·m]
    state : ndarray
        [δ, δ̇] at the start of a base period: the orbit's, or the last one integrated. [rad],
        [rad/s]
    """

    regime: str
    period: int
    impacts_per_period: float
    rattle_index: float
    rattle_range: tuple[float, float]
    rattle_error: float
    max_impact_speed: float
    contact_fraction: float
    multipliers: NDArray
    periods: int
    torque: NDArray
    state: NDArray

    @property
    def stable(self) -> bool | None:
        """Whether the orbit is stable (None when irregular)."""
        if self.multipliers.size == 0:
            return None
        return bool(np.max(np.abs(self.multipliers)) < 1.0)

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "regime": self.regime,
            "period": self.period,
            "impacts_per_period": self.impacts_per_period,
            "rattle_index_w": self.rattle_index,
            "rattle_range_w": list(self.rattle_range),
            "rattle_error_w": self.rattle_error,
            "max_impact_speed_rad_s": self.max_impact_speed,
            "contact_fraction": self.contact_fraction,
            "floquet_multipliers_abs": [float(abs(m)) for m in self.multipliers],
            "periods": self.periods,
        }


@dataclass
class _Flow:
    """The compiled flow of one plant under one shaft motion."""

    plant: FreeGearPlant
    motion: ShaftMotion
    par: NDArray
    label: str

    def run(self, y: NDArray, periods: int, bins: NDArray | None = None):
        y = np.array(y, float)
        stats = np.zeros(rk.N_STATS)
        t = self.motion.period
        bins = _NO_BINS if bins is None else bins
        status = rk.flow(y, 0.0, periods * t, t, self.motion.table, self.par, stats, bins)
        if status == -2:
            raise NumericalError(
                f"{self.label}: the free gear's integration stalled at {y[0]:.3g} rad, "
                f"{y[1]:.3g} rad/s (its steps collapsed: is the shaft motion continuous?)"
            )
        if status == -3:
            raise ConfigurationError(f"{self.label}: the free gear's steps must be positive")
        if status != 0:
            raise NumericalError(
                f"{self.label}: the free gear's integration diverged (state {y[0]:.3g} rad, "
                f"{y[1]:.3g} rad/s)"
            )
        return y, stats


def _scale(plant: FreeGearPlant, motion: ShaftMotion) -> NDArray:
    """Return the scales of δ [rad] and δ̇ [rad/s] for convergence tests.

    The lash, and the speed of a flight across it in a tenth of the base period.
    """
    return np.array([plant.law.lash, 10.0 * plant.law.lash / motion.period])


def rattle_orbit(
    plant: FreeGearPlant,
    motion: ShaftMotion,
    start: NDArray,
    *,
    eps: float = 0.01,
    settle: int = 40,
    sample: int = 40,
    precision: float = 0.0,
    max_period: int = 4,
    tol: float = 1e-9,
    harmonics: int = 32,
    method: str = "closed-form",
    label: str = "free gear",
) -> RattleOrbit:
    """Return the settled motion of ``plant`` under ``motion`` from the state ``start``.

    Parameters
    ----------
    start : ndarray
        [δ, δ̇] to start from at t = 0. [rad], [rad/s]
    eps : float
        ε of the drag's F·tanh(ρ/ε) (the simulator's). [rad/s]
    settle : int
        Base periods integrated before an orbit is sought. [-]
    sample : int
        Most base periods averaged when no stable orbit is found. [-]
    precision : float
        Stop averaging, after at least ``MIN_BLOCKS`` blocks, once the mean's standard error is
        at most this fraction of it (0: average all ``sample`` periods). [-]
    max_period : int
        Longest orbit sought, in base periods. [-]
    tol : float
        Newton tolerance on the Poincaré map, relative to the lash and to the speed of a flight
        across it in a tenth of the base period. [-]
    harmonics : int
        Harmonics of the base frequency in the mesh torque returned. [-]
    method : {"closed-form", "runge-kutta"}
        The kernel's closed form of the contact law's modes (Runge-Kutta only where the drag is
        unsaturated), or Runge-Kutta throughout (the second method, for checks). [-]
    """
    flow = _Flow(plant, motion, _parameters(plant, motion, eps, method), label)
    scale = _scale(plant, motion)
    y = np.array(start, float)
    sections = [y.copy()]
    for _ in range(settle):
        y, _ = flow.run(y, 1)
        sections.append(y.copy())
    sections = np.array(sections)
    for q in range(1, max_period + 1):
        if len(sections) <= 2 * q:
            break
        if np.max(np.abs(sections[-1] - sections[-1 - q]) / scale) > 1e-3:
            continue
        orbit = _shoot(flow, sections[-1], q, scale, tol)
        if orbit is None:
            continue
        y0, mu = orbit
        if np.max(np.abs(mu)) >= 1.0:
            continue
        bins = np.zeros(TABLE_SAMPLES)
        _, stats = flow.run(y0, q, bins)
        impacts = stats[rk.S_IMPACTS] / q
        index = 0.5 * plant.equivalent_inertia * stats[rk.S_SPEED2] / (q * motion.period)
        return RattleOrbit(
            regime="on flank" if impacts == 0 else "periodic",
            period=q,
            impacts_per_period=float(impacts),
            rattle_index=float(index),
            rattle_range=(float(index), float(index)),
            rattle_error=0.0,
            max_impact_speed=float(stats[rk.S_MAX_SPEED]),
            contact_fraction=float(stats[rk.S_CONTACT_TIME] / (q * motion.period)),
            multipliers=mu,
            periods=q,
            torque=_harmonics(bins, q * motion.period / TABLE_SAMPLES, harmonics),
            state=y0,
        )
    blocks = []
    total = np.zeros(rk.N_STATS)
    bins = np.zeros(TABLE_SAMPLES)
    for _ in range(max(sample // BLOCK, 1)):
        y, stats = flow.run(y, BLOCK, bins)
        total += stats
        blocks.append(0.5 * plant.equivalent_inertia * stats[rk.S_SPEED2] / (BLOCK * motion.period))
        if precision > 0.0 and len(blocks) >= MIN_BLOCKS:
            mean = np.mean(blocks)
            if np.std(blocks, ddof=1) / math.sqrt(len(blocks)) <= precision * mean:
                break
    n = len(blocks) * BLOCK
    return RattleOrbit(
        regime="irregular",
        period=0,
        impacts_per_period=float(total[rk.S_IMPACTS] / n),
        rattle_index=float(np.mean(blocks)),
        rattle_range=(float(np.min(blocks)), float(np.max(blocks))),
        rattle_error=float(np.std(blocks, ddof=1) / math.sqrt(len(blocks)))
        if len(blocks) > 1
        else 0.0,
        max_impact_speed=float(total[rk.S_MAX_SPEED]),
        contact_fraction=float(total[rk.S_CONTACT_TIME] / (n * motion.period)),
        multipliers=np.zeros(0, complex),
        periods=n,
        torque=_harmonics(bins, n * motion.period / TABLE_SAMPLES, harmonics),
        state=y,
    )


def _harmonics(bins: NDArray, width: float, harmonics: int) -> NDArray:
    """Complex harmonics T_j (j = 0…H) of the bin means ∫τ dt / ``width`` (one base period)."""
    mean = bins / width
    spec = np.fft.rfft(mean) / mean.size
    out = spec[: harmonics + 1].copy()
    out[1:] *= 2.0
    # The bin mean of harmonic j is sinc(j/N) times its value at the bin centre, half a bin
    # after the bin start at which the FFT places it.
    j = np.arange(harmonics + 1)
    out *= np.exp(-1j * np.pi * j / mean.size) / np.sinc(j / mean.size)
    return out


def _shoot(flow: _Flow, y0: NDArray, q: int, scale: NDArray, tol: float):
    """Newton on P^q(y) − y with the monodromy by central differences; None if it fails."""
    y = np.array(y0, float)
    for _ in range(8):
        yq, _ = flow.run(y, q)
        res = (yq - y) / scale
        m = np.zeros((2, 2))
        for c in range(2):
            dy = np.zeros(2)
            dy[c] = 1e-7 * scale[c]
            plus, _ = flow.run(y + dy, q)
            minus, _ = flow.run(y - dy, q)
            m[:, c] = (plus - minus) / (2 * dy[c])
        if np.max(np.abs(res)) < tol:
            return y, np.linalg.eigvals(m)
        jac = m - np.eye(2)
        try:
            step = np.linalg.solve(jac, -(yq - y))
        except np.linalg.LinAlgError:
            return None
        # Safeguard: at most a tenth of the lash and of the speed scale per iteration.
        limit = np.max(np.abs(step) / (0.1 * scale))
        y = y + step / max(1.0, limit)
    return None


@dataclass(frozen=True, eq=False)
class FreeGearRattle:
    """Free-gear rattle along a harmonic balance sweep.

    Parameters
    ----------
    speeds : ndarray
        Engine speed per point. [rad/s]
    dof_names : tuple of str
        The drivetrain's physical DOFs (the columns of ``shaft_harmonics``).
    nu : int
        Base frequency = crank frequency / ν. [-]
    orbits : dict
        Mesh name → list of :class:`RattleOrbit`, one per point.
    plants : dict
        Mesh name → :class:`FreeGearPlant`.
    coupling : str
        ``one-way`` (the shafts move as the harmonic balance with the free gears held on their
        flanks has them) or ``two-way`` (the rattling gears' mesh torques act back on the
        shafts, see :func:`free_gear_rattle`).
    coupling_change : ndarray
        Per point, the largest relative change of a free gear's rattle index in the last
        coupling update (0 one-way). [-]
    shaft_harmonics : list of ndarray
        Per point, the physical DOFs' angle harmonics (H, n_dofs) the free gears were last
        driven by. [rad]
    omegas : ndarray
        Base angular frequency per point. [rad/s]
    wall_time : float
        Time the orbits took. [s]
    """

    speeds: NDArray
    dof_names: tuple
    nu: int
    orbits: dict
    plants: dict
    coupling: str
    coupling_change: NDArray
    shaft_harmonics: list
    omegas: NDArray
    wall_time: float = 0.0

    @property
    def meshes(self) -> list[str]:
        """The free-gear meshes."""
        return list(self.orbits)

    def _orbits(self, mesh: str) -> list[RattleOrbit]:
        if mesh not in self.orbits:
            raise ConfigurationError(
                f"{mesh!r} is not a free gear of this sweep (free gears: "
                f"{', '.join(self.orbits) or 'none'})"
            )
        return self.orbits[mesh]

    def rattle_index(self, mesh: str) -> NDArray:
        """Rattle index of ``mesh`` per point. [W]"""
        return np.array([o.rattle_index for o in self._orbits(mesh)])

    def regimes(self, mesh: str) -> list[str]:
        """Regime of ``mesh`` per point."""
        return [o.regime for o in self._orbits(mesh)]

    def regime_spans(self, mesh: str) -> dict:
        """Regime → [first, last] engine speed [rpm] of each run of points in it."""
        reg = np.array(self.regimes(mesh))
        return {r: _spans(self.speeds / RPM, reg == r) for r in REGIMES if np.any(reg == r)}

    def dof_speed(self, name: str, order: float) -> NDArray:
        """0-peak speed fluctuation of DOF ``name`` at ``order`` that drove the gears. [rad/s]"""
        if name not in self.dof_names:
            raise ConfigurationError(f"no DOF named {name!r}; DOFs: {', '.join(self.dof_names)}")
        i = self.dof_names.index(name)
        j = round(order * self.nu)
        return np.array(
            [
                abs(1j * j * w * th[j - 1, i])
                for w, th in zip(self.omegas, self.shaft_harmonics, strict=True)
            ]
        )

    def summary(self) -> dict:
        """Per mesh: rattle index range and mean over the sweep [W], and the regimes' spans."""
        out = {"coupling": self.coupling, "points": len(self.speeds), "meshes": {}}
        for m in self.meshes:
            index = self.rattle_index(m)
            out["meshes"][m] = {
                "rattle_index_min_w": float(index.min()),
                "rattle_index_max_w": float(index.max()),
                "rattle_index_mean_w": float(index.mean()),
                "max_at_rpm": float(self.speeds[int(np.argmax(index))] / RPM),
                "regimes_rpm": self.regime_spans(m),
            }
        return out

    def to_dict(self) -> dict:
        """JSON-ready: per mesh and point the orbit summary; regimes' speed spans."""
        return {
            "method": (
                "free gears by shooting on the harmonic balance's shaft motion, exact contact "
                f"law, {self.coupling} coupling"
            ),
            "rattle_index_unit": "W (mean impact kinetic-energy rate)",
            "coupling": self.coupling,
            "rpm": [float(x) for x in self.speeds / RPM],
            "meshes": {
                m: {
                    "points": [o.to_dict() for o in orbits],
                    "regimes_rpm": self.regime_spans(m),
                }
                for m, orbits in self.orbits.items()
            },
            "coupling_change": [float(x) for x in self.coupling_change],
            "wall_time_s": self.wall_time,
        }

    def plot(self, ax=None, **options):
        """Draw the rattle index along speed (:func:`torsionkit.reports.hb_plots.rattle`)."""
        from torsionkit.reports import hb_plots

        return hb_plots.rattle(self, ax=ax, **options)


COUPLINGS = ("one-way", "two-way")


def _flank_state(hb, plant: FreeGearPlant, mesh: str, speed: float, states: dict) -> None:
    """Start ``mesh`` on its flank (held by its operating drag torque) unless it has a state."""
    if mesh not in states:
        tau = hb.free_gear_torque(mesh, speed)
        states[mesh] = np.array([float(plant.law.deflection(tau)), 0.0])


def _drive(hb, plants, sol, theta, speeds, states, settle, label, options, pool) -> dict:
    """Orbits of every free gear under the shaft motion ``theta``; ``states`` updated.

    The gears are independent here (each driven by the given shaft motion): with ``pool`` (a
    thread pool; the compiled flow releases the GIL) they are solved at once.
    """
    for m, p in plants.items():
        _flank_state(hb, p, m, float(sol.p), states)

    def one(m):
        p = plants[m]
        return rattle_orbit(
            p,
            shaft_motion(p, sol.omega, theta, speeds),
            states[m],
            settle=settle,
            label=f"{label}, {m}",
            **options,
        )

    orbits = pool.map(one, plants) if pool is not None else map(one, plants)
    out = dict(zip(plants, orbits, strict=True))
    for m, o in out.items():
        states[m] = o.state
    return out


class _Tracker:
    """The free gears' rattle along a sweep, point by point (see :func:`free_gear_rattle`)."""

    def __init__(
        self,
        hb,
        held,
        meshes,
        *,
        coupling: str = "one-way",
        updates: int = 1,
        settle: int = 40,
        resettle: int = 10,
        sample: int = 60,
        precision: float = PRECISION,
        max_period: int = 4,
        workers: int | None = None,
        method: str = "closed-form",
    ):
        if coupling not in COUPLINGS:
            raise ConfigurationError(
                f"coupling must be one of {', '.join(COUPLINGS)} (got {coupling!r})"
            )
        if updates < 1 or settle < 1 or resettle < 1 or sample < BLOCK or max_period < 1:
            raise ConfigurationError(
                "free-gear rattle needs updates, settle, resettle, max_period ≥ 1 and sample ≥ "
                f"{BLOCK} base periods"
            )
        if not 0.0 <= precision < 1.0 or (workers is not None and workers < 1):
            raise ConfigurationError(
                f"free-gear rattle needs 0 ≤ precision < 1 and workers ≥ 1 (got {precision}, "
                f"{workers})"
            )
        if hb.free_gears:
            raise ConfigurationError(
                "free-gear rattle needs a sweep with the free gears held on their flanks"
            )
        if meshes is None:
            meshes = [m for m in held if is_free_gear_mesh(hb.dt, m)]
        meshes = list(meshes)
        for m in meshes:
            if m not in held:
                raise ConfigurationError(
                    f"{m!r} is not a free-gear mesh of this sweep (free gears: "
                    f"{', '.join(held) or 'none'})"
                )
        self.hb = hb
        self.coupling = coupling
        self.updates = updates
        self.settle, self.resettle = settle, resettle
        self.options = {
            "sample": sample,
            "precision": precision,
            "max_period": max_period,
            "harmonics": hb.harmonics,
            "method": method,
        }
        self.plants = {p.mesh: p for p in free_gear_plants(hb.dt, meshes)}
        self.coupled = hb.with_free_gears() if coupling == "two-way" and self.plants else None
        self.orbits = {m: [] for m in self.plants}
        self.states: dict[str, NDArray] = {}
        self.changes, self.shafts, self.omegas, self.speeds = [], [], [], []
        self.workers = workers
        n = (os.cpu_count() or 1) if workers is None else workers
        n = min(n, len(self.plants))
        self.pool = ThreadPoolExecutor(n) if n > 1 else None

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()
            self.pool = None

    def gear_sweeps(self, solutions, thetas, progress=None) -> None:
        """All points at once, one-way: each gear's whole sweep is one task.

        One-way, the gears are independent along the whole sweep (each point starts from the
        gear's own state at the last), so their sweeps run on threads without waiting for each
        other at every point: one thread per gear (the machine's cores shared among them),
        unless ``workers`` says fewer. The orbits are those :meth:`point` gives, to the bit.
        """
        hb = self.hb
        speeds = [float(sol.p) for sol in solutions]
        dof_speeds = [hb.operating_speeds(x) for x in speeds]
        for m in self.plants:
            _flank_state(hb, self.plants[m], m, speeds[0], self.states)
        lock = Lock()
        done = dict.fromkeys(self.plants, 0)

        def task(m):
            p = self.plants[m]
            out = []
            for k, sol in enumerate(solutions):
                o = rattle_orbit(
                    p,
                    shaft_motion(p, sol.omega, thetas[k], dof_speeds[k]),
                    self.states[m],
                    settle=self.settle if k == 0 and not self.speeds else self.resettle,
                    label=f"free-gear rattle at {speeds[k] / RPM:.1f} rpm, {m}",
                    **self.options,
                )
                self.states[m] = o.state
                out.append(o)
                if progress is not None:
                    with lock:
                        before = min(done.values())
                        done[m] += 1
                        if min(done.values()) > before:
                            progress(min(done.values()))
            return out

        n = len(self.plants) if self.workers is None else min(self.workers, len(self.plants))
        with ThreadPoolExecutor(max(n, 1)) as pool:
            orbits = dict(zip(self.plants, pool.map(task, self.plants), strict=True))
        for m, o in orbits.items():
            self.orbits[m].extend(o)
        self.changes.extend([0.0] * len(solutions))
        self.shafts.extend(thetas)
        self.omegas.extend(sol.omega for sol in solutions)
        self.speeds.extend(speeds)

    def point(self, sol, theta: NDArray) -> None:
        """Add the point ``sol`` of the sweep, its physical-DOF angle harmonics ``theta``."""
        hb = self.hb
        speed = float(sol.p)
        label = f"free-gear rattle at {speed / RPM:.1f} rpm"
        speeds = hb.operating_speeds(speed)
        first = not self.speeds
        args = (hb, self.plants, sol)
        now = _drive(
            *args,
            theta,
            speeds,
            self.states,
            self.settle if first else self.resettle,
            label,
            self.options,
            self.pool,
        )
        change = 0.0
        if self.coupled is not None:
            coupled = self.coupled
            b = basis(hb.harmonics, sol.samples)
            y = np.zeros((len(coupled.names), b.size))
            for i, name in enumerate(coupled.names):
                if name in hb.names:
                    y[i] = sol.y[hb.names.index(name)]
            bc = b
            for _ in range(self.updates):
                torques = {m: o.torque[1:] for m, o in now.items()}
                try:
                    sc, bc = solve(coupled.problem(torques), bc, y, speed)
                except NumericalError as exc:
                    raise NumericalError(
                        f"{label}: the harmonic balance with the free gears' rattle torques "
                        f"did not converge ({exc})"
                    ) from None
                theta = coupled.dof_harmonics(sc, bc, torques)
                y = sc.y
                before = now
                now = _drive(
                    *args,
                    theta,
                    speeds,
                    self.states,
                    self.resettle,
                    label,
                    self.options,
                    self.pool,
                )
                change = max(
                    abs(now[m].rattle_index - before[m].rattle_index)
                    / max(before[m].rattle_index, now[m].rattle_index, 1e-300)
                    for m in now
                )
        for m, o in now.items():
            self.orbits[m].append(o)
        self.changes.append(change)
        self.shafts.append(theta)
        self.omegas.append(sol.omega)
        self.speeds.append(speed)

    def result(self, wall_time: float) -> FreeGearRattle:
        return FreeGearRattle(
            speeds=np.array(self.speeds, float),
            dof_names=self.hb.dt.dof_names,
            nu=self.hb.nu,
            orbits=self.orbits,
            plants=self.plants,
            coupling=self.coupling,
            coupling_change=np.array(self.changes),
            shaft_harmonics=self.shafts,
            omegas=np.array(self.omegas),
            wall_time=wall_time,
        )


def free_gear_rattle(result, meshes=None, *, progress=None, **options) -> FreeGearRattle:
    """Rattle of the free gears at every point of a harmonic balance sweep.

    Parameters
    ----------
    result : HBResult
        The sweep (free gears held on their flanks, the default).
    meshes : sequence of str, optional
        Free-gear meshes; default all of the sweep's meshes held on their flanks
        (:attr:`HBResult.free_gear_meshes`) that mesh a free gear (at a light load an engaged
        gear's mesh can carry too little torque to be among the nonlinear elements; it is not a
        free gear and is left out: its margin says whether it holds).
    coupling : {"one-way", "two-way"}
        ``one-way``: the gears are driven by the held sweep's shaft motion. ``two-way``: at
        each point, the free gears' synchronous-average mesh torques replace their held meshes
        in the harmonic balance (solved again at that speed), and the gears are driven by the
        shafts' new motion; ``updates`` times. Two-way takes out the meshes' contact stiffness
        and damping as well, and where the rattle is periodic its coherent torques can then
        drive a shaft mode far above the simulator's level (drive-3 at 2610 rpm: the output
        shaft's orders 24-28 ten times the simulator's); see docs/harmonic-balance.md.
    updates : int
        Coupling updates per point (two-way). [-]
    settle, resettle : int
        Base periods integrated before an orbit is sought: at the first point, and at every
        further point and update (each starts from the last state). [-]
    sample : int
        Most base periods averaged when the rattle is irregular. [-]
    precision : float
        Averaging stops, after at least ``MIN_BLOCKS`` blocks of ``BLOCK`` periods, once the
        mean's standard error is at most this fraction of it (0: all ``sample`` periods). [-]
    max_period : int
        Longest orbit sought, in base periods. [-]
    workers : int, optional
        Threads the gears of a point are solved on (default: one per gear, at most the
        machine's cores; 1: in this thread). The result does not depend on it. [-]
    method : {"closed-form", "runge-kutta"}
        The kernel's method (see :func:`rattle_orbit`). [-]
    progress : callable, optional
        Called with the number of points done.
    """
    start_time = time.perf_counter()
    solutions = result.branch.solutions
    held = result.free_gear_meshes
    tracker = _Tracker(result.hb, held, meshes, **options)
    try:
        if tracker.coupled is None and tracker.pool is not None:
            thetas = [result.dof_harmonics(k) for k in range(len(solutions))]
            tracker.gear_sweeps(solutions, thetas, progress)
        else:
            for k, sol in enumerate(solutions):
                tracker.point(sol, result.dof_harmonics(k))
                if progress is not None:
                    progress(k + 1)
    finally:
        tracker.close()
    return tracker.result(time.perf_counter() - start_time)
