"""Harmonic balance of a drivetrain per engine order, condensed onto its nonlinear elements.

At every engine speed the drivetrain is linearized at its operating point (the tangent of each
nonlinear element in K, hysteresis left out); a contact open at the operating point gets an
auxiliary stiffness there, removed again in its law, so that the linear structure keeps only the
true rigid-body mode. The nonlinear laws act on the relative coordinates δ = G·q of the isolator,
the contacts and meshes and the free-gear drags, as residual laws
r(Δ, Δ̇) = τ(δ_op + Δ, δ̇_op + Δ̇) − τ_op − k_t·Δ − c_t·Δ̇. Per harmonic j of the base frequency,
the linear structure's dynamic compliance W_j = G·H_j·Gᵀ (H_j = (K + iS − (jω)²M + ijωC)⁻¹; for
j = 0 the inertia-relief flexibility) condenses the problem onto Δ:

    W_j⁻¹·Δ_j + R_j(Δ) = W_j⁻¹·G·H_j·F_j,

F_j the engine torque harmonics as generalized forces. Every named DOF and element is recovered
from X_j = H_j·(F_j − Gᵀ·R_j). The continuation parameter is the engine speed [rad/s]; the base
frequency is the crank frequency, or half of it when half orders excite (a 720° cycle), divided
by ``subharmonic`` to follow period-ν responses.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.linalg import eigh

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.linear.linearization import LinearBuilder
from torsionkit.linear.orders import engine_harmonics
from torsionkit.nonlinear.harmonic.basis import FourierBasis, aft, basis
from torsionkit.nonlinear.harmonic.laws import PackedLaws
from torsionkit.nonlinear.harmonic.solve import (
    Branch,
    HarmonicProblem,
    Solution,
    continuation,
    forcing_homotopy,
    locate,
)
from torsionkit.nonlinear.harmonic.stability import (
    METHODS,
    MIN_SAMPLES,
    HillSelectionError,
    Stability,
    floquet_multipliers,
    hill_floquet,
    is_stable,
    law_derivatives,
)
from torsionkit.toolkit.display import Summary, listing, shows_summary, span
from torsionkit.toolkit.laws import (
    ContactLaw,
    DragLaw,
    DualMassTable,
    IsolatorTable,
    at_speed,
    evaluate,
)
from torsionkit.toolkit.operating_points import StaticSolver, operating_drivetrain
from torsionkit.toolkit.wording import speeds_in_rpm

RPM = math.pi / 30.0
STRUCTURAL_FREQUENCY = 2 * math.pi * 100.0  # structural damping as viscous in the stability
OPERATING_GRID = 25 * RPM  # [rad/s] grid of the operating states (interpolated between)
LOADED_CONTACT = 1.0  # [N·m]: contacts carrying less at the operating point are free-gear meshes


@dataclass(frozen=True, eq=False)
class _Structure:
    """The linear structure and the nonlinear elements' operating state at one engine speed."""

    speed: float
    omega: float
    lin: object
    g: NDArray  # (m, n) couplings of the nonlinear elements over the kept coordinates
    stiffness: NDArray  # K with auxiliary stiffnesses
    delta_op: NDArray
    rate_op: NDArray
    tau_op: NDArray
    k_t: NDArray
    c_t: NDArray
    force: NDArray  # (H+1, n) complex generalized force per harmonic
    dforce: NDArray  # its derivative by the engine speed
    flex0: NDArray  # (n, n) static flexibility on the elastic modes, H_0
    x: NDArray  # (H+1, n, m) complex H_j·Gᵀ
    y: NDArray  # (H+1, n) complex H_j·f_j (j ≥ 1)
    fc: NDArray  # (H+1, m) complex condensed forcing Z_j·G·H_j·f_j
    dfc: NDArray  # its derivative by the engine speed
    z: NDArray  # (H+1, m, m) complex condensed dynamic stiffness
    dz: NDArray
    op: NDArray  # (m, 5) δ_op, δ̇_op, τ_op, k_t, c_t: the residual laws' operating row


class DrivetrainHB:
    """Harmonic balance of a drivetrain along engine speed at a fixed gear and engine torque.

    Parameters
    ----------
    model : VehicleModel
        The model.
    point : OperatingPoint
        Gear, engine torque and mounting; its speed is replaced along the sweep.
    mounts : {"fixed", "flexible"}, optional
        Override the point's mounting (default: the point's, else the model's).
    harmonics : int
        Harmonics H of the base frequency. [-]
    samples : int
        Initial AFT samples per period (doubled while it changes the result). [-]
    excitation : callable
        Engine speed [rad/s] → TorqueHarmonics of one cylinder.
    orders : sequence of float, optional
        Excite only these orders (single-order studies); default all within the harmonics.
    friction_regularization : float
        ε of F·tanh(δ̇/ε) for the isolator hysteresis and the free-gear drags (the simulator's
        default). [rad/s]
    subharmonic : int
        ν: base frequency divided by ν to follow period-ν responses. [-]
    speed_grid : float
        Spacing of the engine speeds at which the excitation is computed (linear between). [rad/s]
    free_gears : bool
        Treat the meshes of the free gears (contacts carrying less than 1 N·m at the operating
        point: only their drag) as nonlinear too. By default they stay closed on their drag flank
        in the linear structure: their rattle, impacts of a few microseconds at the mesh's
        kilohertz contact modes, is beyond a few tens of harmonics and is the simulator's job;
        the isolator and the loaded contacts (gear in mesh, final drive) are nonlinear.
    structural : {"hysteretic", "viscous"}
        Structural damping (loss factors) as i·η·k, or as the simulator's viscous η·k/ω at
        100 Hz (for like-for-like comparisons with the time domain).
    """

    def __init__(
        self,
        model,
        point,
        *,
        harmonics: int = 32,
        samples: int = 1024,
        excitation=None,
        orders=None,
        friction_regularization: float = 0.01,
        subharmonic: int = 1,
        speed_grid: float = 50 * RPM,
        free_gears: bool = False,
        structural: str = "hysteretic",
        mounts: str | None = None,
    ):

        if not friction_regularization > 0:
            raise ConfigurationError("friction_regularization must be > 0 rad/s")
        self.model = model
        point = point.with_mounts(mounts)
        self.point = point
        self.dt = operating_drivetrain(model, point)  # limited-slip differentials as at point
        self.solver = StaticSolver(self.dt)
        self.builder = LinearBuilder(self.dt)
        self.eps = float(friction_regularization)
        self.free_gears = bool(free_gears)
        if structural not in ("hysteretic", "viscous"):
            raise ConfigurationError(
                f"structural must be 'hysteretic' or 'viscous' (got {structural!r})"
            )
        self.structural = structural
        if excitation is None:
            excitation = engine_harmonics(model, engine_torque=point.engine_torque)
        self.excitation = excitation
        self.speed_grid = float(speed_grid)
        probe = excitation(point.engine_speed)
        keep = probe.orders if orders is None else np.asarray(orders, float)
        # Orders that excite the drivetrain: on a rigid crankshaft the half orders of identical
        # cylinders cancel in the sum and are dropped (their generalized force vanishes).
        inputs = np.column_stack(
            [self.dt.engine_input(j + 1) for j in range(len(self.dt.engine_dofs))]
        )
        force = np.abs(probe.per_cylinder() @ inputs.T).max(axis=1)
        active = force > 1e-9 * force.max()
        self.orders = np.array(
            [
                k
                for k, on in zip(probe.orders, active, strict=True)
                if on and k > 0 and np.any(np.isclose(keep, k))
            ],
            float,
        )
        half = [k for k in self.orders if not float(k).is_integer()]
        self.nu = (2 if half else 1) * int(subharmonic)
        self.harmonics = int(harmonics)
        self.orders = self.orders[self.orders * self.nu <= self.harmonics + 1e-9]
        if self.orders.size == 0:
            raise ConfigurationError(
                f"no excitation order within {harmonics} harmonics of the base frequency"
            )
        self.options = {
            "harmonics": int(harmonics),
            "samples": int(samples),
            "excitation": excitation,
            "orders": orders,
            "friction_regularization": self.eps,
            "subharmonic": int(subharmonic),
            "speed_grid": self.speed_grid,
            "structural": structural,
        }
        self.basis0 = basis(self.harmonics, samples)
        self.elements = self._nonlinear_elements()
        if not self.elements:
            raise ConfigurationError(
                f"model {model.name!r} has no nonlinear element at {point.name!r} (an isolator, "
                "a loaded contact or mesh, a free gear's drag): its periodic response is the "
                "linear order response (torsionkit orders MODEL --linear)"
            )
        self.names = tuple(e.name for e in self.elements)
        self.packed = PackedLaws.of([e.law for e in self.elements], self.eps)
        self._speed_dependent = any(isinstance(e.law, DualMassTable) for e in self.elements)
        self._packed_speeds: dict[float, PackedLaws] = {}
        self._excitation_cache: dict[int, NDArray] = {}
        self._nodes: dict[int, dict] = {}
        self._structure = functools.lru_cache(maxsize=8)(self._build)

    # ------------------------------------------------------------------ structure
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_structure", None)  # a cache wrapping a bound method: rebuilt on load
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._structure = functools.lru_cache(maxsize=8)(self._build)

    def with_free_gears(self) -> DrivetrainHB:
        """Return the same problem with the free-gear meshes among the nonlinear elements."""
        return DrivetrainHB(self.model, self.point, free_gears=True, **self.options)

    def _nonlinear_elements(self):
        state = self.solver.solve(self.point)
        out = []
        for e in self.dt.elements:
            law = e.law
            if isinstance(law, IsolatorTable):
                out.append(e)
            elif isinstance(law, ContactLaw):
                loaded = abs(state.element(e.name).torque) >= LOADED_CONTACT
                if loaded or self.free_gears:
                    out.append(e)
            elif isinstance(law, DragLaw) and law.coulomb > 0:
                rate = float(e.coupling @ state.speeds)
                if abs(rate) < 50 * self.eps:  # a free gear on its shaft: Coulomb acts
                    out.append(e)
        return out

    def base_omega(self, speed: float) -> tuple[float, float]:
        """Return the base angular frequency at ``speed`` and its derivative. [rad/s]"""
        return speed / self.nu, 1.0 / self.nu

    def _cylinder_forces(self, speed: float) -> NDArray:
        """Complex excitation coefficient per order per cylinder at ``speed`` (interpolated)."""
        grid = self.speed_grid
        lo = int(speed // grid)
        s = speed / grid - lo
        values = []
        for node in (lo, lo + 1):
            if node not in self._excitation_cache:
                h = self.excitation(max(node * grid, 1e-3))
                idx = [int(np.flatnonzero(np.isclose(h.orders, k))[0]) for k in self.orders]
                self._excitation_cache[node] = h.per_cylinder()[idx]
            values.append(self._excitation_cache[node])
        return (1 - s) * values[0] + s * values[1], (values[1] - values[0]) / grid

    def _operating(self, node: int) -> dict:
        """Linearization at the grid speed ``node``·grid (cached): arrays to interpolate."""
        if node not in self._nodes:
            speed = node * OPERATING_GRID
            state = self.solver.solve(replace(self.point, engine_speed=float(speed)))
            lin = self.builder.build(state)
            n = lin.mass.shape[0]
            g = np.array([self.dt.reduced_coupling(e) @ lin.condensation for e in self.elements])
            g = g.reshape(len(self.elements), n)
            k_t = np.array([lin.tangents[e.name][0] for e in self.elements])
            stiffness = lin.stiffness.copy()
            for i, e in enumerate(self.elements):
                if isinstance(e.law, ContactLaw) and k_t[i] == 0.0:
                    extra = 1e-3 * e.law.stiffness  # auxiliary: removed again in the law
                    stiffness += extra * np.outer(g[i], g[i])
                    k_t[i] = extra
            cylinders = len(self.dt.engine_dofs)
            self._nodes[node] = {
                "lin": lin,
                "inputs": np.column_stack(
                    [lin.input_vector(f"engine.cyl{j + 1}") for j in range(cylinders)]
                ),
                "g": g,
                "stiffness": stiffness,
                "damping": lin.damping,
                "structural": lin.structural,
                "delta": np.array([state.element(e.name).deflection for e in self.elements]),
                "rate": np.array([float(e.coupling @ state.speeds) for e in self.elements]),
                "k_t": k_t,
                "c_t": np.array([lin.tangents[e.name][1] for e in self.elements]),
                "speeds": np.asarray(state.speeds, float),
                "free_tau": {
                    e.name: state.element(e.name).torque
                    for e in self.dt.elements
                    if isinstance(e.law, ContactLaw) and e.name not in self.names
                },
            }
        return self._nodes[node]

    def free_gear_torque(self, name: str, speed: float) -> float:
        """Operating torque of free-gear mesh ``name`` at ``speed`` [rad/s] (its drag). [N·m]"""
        lo = int(speed // OPERATING_GRID)
        frac = speed / OPERATING_GRID - lo
        a, b = self._operating(lo)["free_tau"], self._operating(lo + 1)["free_tau"]
        return (1 - frac) * a[name] + frac * b[name]

    def operating_speeds(self, speed: float) -> NDArray:
        """Mean speed of every physical DOF at engine speed ``speed`` [rad/s]. [rad/s]"""
        lo = int(speed // OPERATING_GRID)
        frac = speed / OPERATING_GRID - lo
        a, b = self._operating(lo)["speeds"], self._operating(lo + 1)["speeds"]
        return (1 - frac) * a + frac * b

    def dof_harmonics(self, solution, b: FourierBasis, prescribed=None) -> NDArray:
        """Angle harmonics Θ_j (j = 1…H) of the physical DOFs, shape (H, n_dofs). [rad]

        θ(t) = Re Σ Θ_j·e^{i·j·ω·t}; ``prescribed`` as in :meth:`residual_law`.
        """
        s, xs, _ = self._recover(solution, b, prescribed)
        return _physical(s, xs)

    def _recover(self, solution, b: FourierBasis, prescribed=None):
        """Return the structure, the harmonics X_j (H+1, n) and the elements' δ(t)."""
        s = self.structure(solution.p)
        law = self.residual_law(solution.p, prescribed)
        r, _, _, (x, _, _) = aft(b, law, solution.y, solution.omega, jacobian=False)
        # Full-coordinate harmonics X_j = H_j (F_j − Gᵀ R_j), j ≥ 1.
        rc = r[:, 1::2] - 1j * r[:, 2::2]  # (m, H) complex coefficients of R
        xs = np.zeros((self.harmonics + 1, s.lin.mass.shape[0]), complex)
        xs[1:] = s.y[1:] - np.einsum("hnm,mh->hn", s.x[1:], rc)
        return s, xs, s.delta_op[:, None] + x

    def _build(self, speed: float) -> _Structure:
        # The operating state and the linearization vary slowly with speed (drag, road load):
        # they are taken on a 25 rpm grid and interpolated linearly; the dynamic compliance is
        # formed at the exact speed.
        lo = int(speed // OPERATING_GRID)
        frac = speed / OPERATING_GRID - lo
        a, b = self._operating(lo), self._operating(lo + 1)

        def mix(key):
            return (1 - frac) * a[key] + frac * b[key]

        lin = a["lin"] if frac < 0.5 else b["lin"]
        g = a["g"]
        n = g.shape[1]
        stiffness = mix("stiffness")
        delta, rate, k_t, c_t = mix("delta"), mix("rate"), mix("k_t"), mix("c_t")
        tau = np.array(
            [
                self._law(i, delta[i : i + 1], rate[i : i + 1], speed)[0][0]
                for i in range(len(delta))
            ]
        )
        w, dw = self.base_omega(speed)
        h = self.harmonics
        cyl, dcyl = self._cylinder_forces(speed)
        inputs = a["inputs"] if frac < 0.5 else b["inputs"]
        force = np.zeros((h + 1, n), complex)
        dforce = np.zeros((h + 1, n), complex)
        for o, order in enumerate(self.orders):
            j = round(order * self.nu)
            force[j] = inputs @ cyl[o]
            dforce[j] = inputs @ dcyl[o]
        m = len(self.elements)
        flex0 = _inertia_relief_flexibility(stiffness, lin.mass)
        damping, structural, mass = mix("damping"), mix("structural"), lin.mass
        if self.structural == "viscous":
            damping = damping + structural / STRUCTURAL_FREQUENCY
            structural = np.zeros_like(structural)
        jj = np.arange(1, h + 1)[:, None, None]
        wj = jj * w
        a = stiffness + 1j * structural - wj * wj * mass + 1j * wj * damping
        # H_j·[Gᵀ, f_j] by one solve per harmonic (H_j is complex symmetric: G·H_j = (H_j·Gᵀ)ᵀ).
        rhs = np.concatenate([np.broadcast_to(g.T, (h, n, m)), force[1:, :, None]], axis=2)
        sol = np.linalg.solve(a, rhs)
        x = np.zeros((h + 1, n, m), complex)
        y = np.zeros((h + 1, n), complex)
        x[0] = flex0 @ g.T
        x[1:], y[1:] = sol[..., :m], sol[..., m]
        wmat = np.swapaxes(x, 1, 2) @ g.T  # (G·H_j·Gᵀ)ᵀ = G·H_j·Gᵀ
        try:
            z = np.linalg.inv(wmat)
        except np.linalg.LinAlgError:
            raise NumericalError(
                f"harmonic balance at {speed / RPM:.1f} rpm: the condensed compliance is singular "
                "(nonlinear elements not independent)"
            ) from None
        da = (-2 * jj * jj * w * mass + 1j * jj * damping) * dw
        xt = np.swapaxes(x[1:], 1, 2)
        dz = np.zeros_like(z)
        dz[1:] = z[1:] @ (xt @ da @ x[1:]) @ z[1:]  # −Z·dW·Z, dW = −Xᵀ·dA·X
        # The condensed forcing c_j = Z_j·G·H_j·f_j and its derivative by the speed.
        d = np.einsum("hnm,hn->hm", x[1:], force[1:])
        dd = np.einsum("hnm,hn->hm", x[1:], dforce[1:] - np.einsum("hab,hb->ha", da, y[1:]))
        fc = np.zeros((h + 1, m), complex)
        dfc = np.zeros((h + 1, m), complex)
        fc[1:] = np.einsum("hab,hb->ha", z[1:], d)
        dfc[1:] = np.einsum("hab,hb->ha", dz[1:], d) + np.einsum("hab,hb->ha", z[1:], dd)
        return _Structure(
            speed,
            w,
            lin,
            g,
            stiffness,
            delta,
            rate,
            tau,
            k_t,
            c_t,
            force,
            dforce,
            flex0,
            x,
            y,
            fc,
            dfc,
            z,
            dz,
            np.column_stack([delta, rate, tau, k_t, c_t]),
        )

    def structure(self, speed: float) -> _Structure:
        """Return the linear structure at engine speed ``speed`` [rad/s] (cached)."""
        return self._structure(float(speed))

    # ------------------------------------------------------------------ laws
    def laws_at(self, speed: float) -> list:
        """Return the nonlinear elements' laws at engine speed ``speed`` [rad/s].

        A law that depends on its carrier's speed (a dual-mass flywheel's arc-spring friction)
        is taken at the mean speed of its upstream DOF at that engine speed.
        """
        if not self._speed_dependent:
            return [e.law for e in self.elements]
        dof = self.operating_speeds(speed)
        return [at_speed(e.law, float(dof[self.dt.dof_index(e.upstream)])) for e in self.elements]

    def packed_at(self, speed: float) -> PackedLaws:
        """Return the nonlinear elements' laws packed at engine speed ``speed`` [rad/s]."""
        if not self._speed_dependent:
            return self.packed
        key = float(speed)
        if key not in self._packed_speeds:
            if len(self._packed_speeds) > 256:
                self._packed_speeds.clear()
            self._packed_speeds[key] = PackedLaws.of(self.laws_at(key), self.eps)
        return self._packed_speeds[key]

    def _law(self, i: int, delta: NDArray, rate: NDArray, speed: float):
        law = self.elements[i].law
        if self._speed_dependent:
            law = self.laws_at(speed)[i]
        return evaluate(law, delta, rate, self.eps)

    def residual_law(self, speed: float, prescribed=None):
        """Return the residual laws r(Δ, Δ̇) at engine speed ``speed`` as one AFT callable.

        ``prescribed``: element name → complex torque harmonics T_j (j = 1…H) of τ − τ_op
        [N·m]; those elements have that torque in place of their law (the coupling of the free
        gears' rattle, :mod:`torsionkit.nonlinear.harmonic.free_gears`).
        """
        s = self.structure(speed)
        packed = self.packed_at(speed)
        given = {}
        for name, t in (prescribed or {}).items():
            coef = np.zeros(2 * self.harmonics + 1)
            coef[1::2], coef[2::2] = np.real(t), -np.imag(t)
            given[self.names.index(name)] = coef

        active = np.array([i not in given for i in range(len(self.elements))])

        def law(x, v):
            f, dfx, dfv = packed.residual(x, v, s.op, active)
            for i, coef in given.items():
                tau = basis(self.harmonics, x.shape[1]).to_time(coef)
                f[i] = tau - s.k_t[i] * x[i] - s.c_t[i] * v[i]
                dfx[i] = -s.k_t[i]
                dfv[i] = -s.c_t[i]
            return f, dfx, dfv

        return law

    # ------------------------------------------------------------------ problem
    def problem(self, prescribed=None) -> HarmonicProblem:
        """Return the condensed problem with the engine speed as parameter.

        ``prescribed``: torques in place of element laws, as in :meth:`residual_law`.
        """
        m = len(self.elements)

        def stiffness(p, k):
            s = self.structure(p)
            return s.z[k], s.dz[k]

        def stiffness_all(p):
            s = self.structure(p)
            return s.z, s.dz

        def forcing(p, b: FourierBasis):
            s = self.structure(p)
            f = np.zeros((m, b.size))
            df = np.zeros((m, b.size))
            f[:, 1::2], f[:, 2::2] = s.fc[1:].real.T, -s.fc[1:].imag.T
            df[:, 1::2], df[:, 2::2] = s.dfc[1:].real.T, -s.dfc[1:].imag.T
            return f, df

        return HarmonicProblem(
            m,
            stiffness,
            None,
            forcing,
            self.base_omega,
            law_at=lambda p: self.residual_law(p, prescribed),
            stiffness_all=stiffness_all,
        )

    def start(self, speed: float, tol: float = 1e-8, aft_tol: float = 1e-5):
        """Return the solution at ``speed`` by continuation in the forcing scale from 1e-3 to 1.

        Returns (coefficients, basis).
        """
        problem = forcing_homotopy(self.problem(), speed)
        b = self.basis0
        linear = self.linear_guess(speed, b)
        try:
            branch = continuation(
                problem,
                b,
                1e-3 * linear,
                1e-3,
                1.0,
                0.05,
                tol=tol,
                aft_tol=aft_tol,
                y_scale=float(np.linalg.norm(linear)),
            )
        except NumericalError as exc:
            raise NumericalError(
                f"harmonic balance at {speed / RPM:.1f} rpm, continuation in the excitation "
                f"scale from 0.001 to 1 (p below is that scale): {exc}"
            ) from None
        last = branch.solutions[-1]
        if last.p < 1.0:
            raise NumericalError(
                f"harmonic balance at {speed / RPM:.1f} rpm: the forcing homotopy stopped at "
                f"{last.p:.3f} of the excitation ({'; '.join(branch.failures) or 'no reason'})"
            )
        if len(branch.solutions) > 1 and not math.isclose(last.p, 1.0):
            prev = branch.solutions[-2]
            last = locate(
                problem, basis(self.harmonics, last.samples), prev, last, lambda s: s.p - 1.0
            )
        return last.y, basis(self.harmonics, last.samples)

    def solve_at(
        self,
        speeds,
        tol: float = 1e-8,
        aft_tol: float = 1e-5,
        stability=True,
        stability_method: str = "monodromy",
    ):
        """Solve at each of ``speeds`` [rad/s] independently (forcing homotopy at each).

        ``stability``: the Floquet multipliers of each point by ``stability_method`` (see
        :meth:`floquet`; Hill's method on 6 harmonics).
        """
        _check_method(stability_method)
        sols = []
        b = self.basis0
        for speed in np.atleast_1d(speeds):
            y, b = self.start(float(speed), tol=tol, aft_tol=aft_tol)
            w, _ = self.base_omega(float(speed))
            sol = Solution(float(speed), w, y, 0.0, 0, b.samples)
            if stability:
                sol.set_stability(self.floquet(sol, b, stability_method, 6))
            sols.append(sol)
        return HBResult(self, Branch(sols, b))

    def linear_guess(self, speed: float, b: FourierBasis) -> NDArray:
        """Δ of the linear structure alone (R = 0) at ``speed``: the first continuation guess."""
        s = self.structure(speed)
        y = np.zeros((len(self.elements), b.size))
        d = np.einsum("hnm,hn->hm", s.x[1:], s.force[1:])  # G·H_j·f_j
        y[:, 1::2], y[:, 2::2] = d.real.T, -d.imag.T
        return y

    def held_contacts(self, speed: float) -> list[str]:
        """Contacts held closed on their operating flank at ``speed`` [rad/s] (free gears).

        Contacts in lash at the operating point (no torque: nothing closes a flank) are not
        among them, nor contacts that are nonlinear elements of the balance.
        """
        return [
            e.name
            for e in self.dt.elements
            if isinstance(e.law, ContactLaw)
            and e.name not in self.names
            and self.free_gear_torque(e.name, speed) != 0.0
        ]

    def sweep(
        self,
        speed_start: float,
        speed_end: float,
        *,
        points: int = 200,
        max_points: int = 5000,
        stability: bool = True,
        stability_harmonics: int = 4,
        stability_method: str = "monodromy",
        tol: float = 1e-8,
        aft_tol: float = 1e-5,
        progress=None,
    ) -> HBResult:
        """Continue the periodic solution from ``speed_start`` to ``speed_end`` [rad/s].

        Parameters
        ----------
        points : int
            About this many points: the arclength step is at most 1/points of the speed range
            in scaled units (coefficients by the first solution's norm), smaller where the branch
            bends. [-]
        stability : bool
            The Floquet multipliers of every point, by ``stability_method``: ``monodromy``
            (default) or ``hill`` (Hill's method on ``stability_harmonics`` harmonics); see
            :meth:`floquet`.
        tol, aft_tol : float
            Newton tolerance and the AFT doubling criterion, relative to the forcing. [-]
        """
        _check_method(stability_method)
        problem = self.problem()
        floquet = None
        if stability:

            def floquet(prob, bas, sol):
                return self.floquet(sol, bas, stability_method, stability_harmonics, prob)

        # Where the continuation stops short of the end (a corrector that no longer
        # converges), it goes on past it: a fresh start by the forcing homotopy a little
        # further on (twice as far after each start that fails), the gap recorded.
        base_skip = max((speed_end - speed_start) / points, 0.01 * speed_start)
        skip = base_skip
        parts, failures, gaps = [], [], []
        used = 0  # points so far
        start = speed_start
        while start < speed_end:
            try:
                y0, b = self.start(start, tol=tol, aft_tol=aft_tol)
            except NumericalError as exc:
                if not parts:
                    raise
                failures.append(f"no solution to restart from at {start / RPM:.1f} rpm: {exc}")
                gaps[-1] = (gaps[-1][0], min(start + skip, speed_end))
                start += skip
                skip *= 2
                continue
            skip = base_skip
            part = continuation(
                problem,
                b,
                y0,
                start,
                speed_end,
                0.5 / points,
                max_points=max(max_points - used, 2),
                max_step=1.0 / points,
                tol=tol,
                aft_tol=aft_tol,
                stability=floquet,
                callback=progress,
                y_scale=50.0 * float(np.linalg.norm(y0)),
            )
            parts.append(part)
            failures.extend(speeds_in_rpm(part.failures))
            reached = max(x.p for x in part.solutions)
            stalled = bool(part.failures) and part.failures[-1].startswith("stopped")
            used += len(part.solutions)
            if not stalled or reached >= speed_end * (1 - 1e-9) or used >= max_points:
                break
            restart = reached + skip
            failures.append(
                f"continuation stopped at {reached / RPM:.1f} rpm; restarted at "
                f"{min(restart, speed_end) / RPM:.1f} rpm"
            )
            gaps.append((reached, min(restart, speed_end)))
            start = restart
        branch = Branch(
            [x for q in parts for x in q.solutions],
            parts[-1].basis,
            [f for q in parts for f in q.folds],
            failures,
        )
        return HBResult(self, branch, gaps=tuple(gaps))

    # ------------------------------------------------------------------ stability
    def floquet(
        self,
        solution,
        b: FourierBasis,
        method: str = "monodromy",
        harmonics: int = 4,
        problem: HarmonicProblem | None = None,
    ):
        """``(stable, multipliers)`` of a point: by its monodromy (default) or by Hill's method.

        Both linearize the full linear structure about the solution (the law derivatives at
        its AFT samples; structural damping as viscous at 100 Hz). ``monodromy``: the 2n
        multipliers of the fundamental matrix over one base period
        (:func:`~torsionkit.nonlinear.harmonic.stability.floquet_multipliers`); ``hill``:
        :meth:`hill` on ``harmonics`` harmonics. |μ| ≤ 1 + 10⁻⁶ is stable. ``problem``: the
        :meth:`problem` the solution is a point of (its last Jacobian's law derivatives are
        reused where they are the solution's).
        """
        _check_method(method)
        if method == "hill":
            return self.hill(solution, b, harmonics)
        return self.monodromy(solution, b, problem)

    def monodromy(self, solution, b: FourierBasis, problem: HarmonicProblem | None = None):
        """``(stable, multipliers)`` by the monodromy of the full linear structure."""
        s = self.structure(solution.p)
        last = None
        if problem is not None and b.samples >= MIN_SAMPLES:
            last = problem.derivatives_at(b, solution.y, solution.p)
        if last is None:
            law = self.residual_law(solution.p)
            last = law_derivatives(b, law, solution.y, solution.omega, MIN_SAMPLES)
        dfx, dfv = last
        damping = s.lin.damping + s.lin.structural / STRUCTURAL_FREQUENCY
        mu = floquet_multipliers(
            s.lin.mass, damping, s.stiffness, dfx, dfv, solution.omega, coupling=s.g
        )
        return Stability(is_stable(mu), mu, "monodromy")

    def hill(self, solution, b: FourierBasis, harmonics: int = 6):
        """``(stable, multipliers)`` by Hill's method on the full linear structure.

        The variational operator is the full solution's (law derivatives sampled on it),
        projected onto ``harmonics`` harmonics; structural damping enters as viscous at 100 Hz.
        Where the selection loses multipliers they are the monodromy's (:meth:`monodromy`); the
        returned :class:`~torsionkit.nonlinear.harmonic.stability.Stability` says which.
        """
        s = self.structure(solution.p)
        hs = min(harmonics, self.harmonics)
        small = basis(hs, b.samples)
        law = self.residual_law(solution.p)
        x = b.to_time(solution.y)
        v = solution.omega * b.to_time(solution.y @ b.derivative.T)
        _, dfx, dfv = law(x, v)
        jx = small.multiplication(dfx)
        jv = small.multiplication(dfv)
        n = s.lin.mass.shape[0]
        size = small.size
        eye = np.eye(size)
        d = small.derivative
        w = solution.omega
        mass = s.lin.mass
        damping = s.lin.damping + s.lin.structural / STRUCTURAL_FREQUENCY
        d0 = np.kron(s.stiffness, eye) + w * np.kron(damping, d) + w * w * np.kron(mass, d @ d)
        d1 = 2 * w * np.kron(mass, d) + np.kron(damping, eye)
        gk = np.kron(s.g, eye)  # (m·size, n·size)
        jx_full = _block_diag(jx) + w * _block_diag(jv @ d)
        d0 += gk.T @ jx_full @ gk
        d1 += gk.T @ _block_diag(jv) @ gk
        d2 = np.kron(mass, eye)
        try:
            mu = hill_floquet(d0, d1, d2, n, size, w).multipliers
        except HillSelectionError as error:
            stable, mu = self.monodromy(solution, b)
            return Stability(stable, mu, "monodromy", str(error))
        return Stability(is_stable(mu), mu, "hill")


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ConfigurationError(f"unknown stability method {method!r}; choose from {METHODS}")


def _physical(s: _Structure, xs: NDArray) -> NDArray:
    """Physical-DOF harmonics (H, n_dofs) of the kept coordinates' X_j (H+1, n), j ≥ 1."""
    return (s.lin.physical @ xs[1:].T).T


def _spans(x: NDArray, mask: NDArray) -> list[list[float]]:
    """[first, last] of ``x`` over each run of True in ``mask``."""
    out, start = [], None
    for k, on in enumerate(mask):
        if on and start is None:
            start = k
        if start is not None and (not on or k == len(mask) - 1):
            end = k if on else k - 1
            out.append([float(x[start]), float(x[end])])
            start = None
    return out


def _block_diag(blocks: NDArray) -> NDArray:
    m, size, _ = blocks.shape
    out = np.zeros((m * size, m * size))
    for e in range(m):
        out[e * size : (e + 1) * size, e * size : (e + 1) * size] = blocks[e]
    return out


def _inertia_relief_flexibility(stiffness: NDArray, mass: NDArray) -> NDArray:
    """Return the static flexibility on the elastic modes only: Σ φ·φᵀ/ω² (unit modal mass)."""
    w2, phi = eigh(stiffness, mass)
    scale = max(float(np.abs(w2).max()), 1.0)
    elastic = w2 > 1e-9 * scale
    return (phi[:, elastic] / w2[elastic]) @ phi[:, elastic].T


@shows_summary
@dataclass(frozen=True, eq=False)
class HBResult:
    """A harmonic balance sweep of a drivetrain: per point the periodic solution and stability.

    Parameters
    ----------
    hb : DrivetrainHB
        The problem it solves.
    branch : Branch
        The continuation branch (points in arclength order).
    gaps : tuple of (float, float)
        Speed intervals skipped where the continuation stopped and was restarted further on.
        [rad/s]
    """

    hb: DrivetrainHB
    branch: Branch
    gaps: tuple = ()
    _cache: dict = field(default_factory=dict)

    def overview(self) -> Summary:
        """Return the operating point, harmonics, orders, speed range and stability found."""
        hb = self.hb
        stable = [s for s in self.stable if s is not None]
        rows = [
            ("operating point", f"{hb.point.name} (gear {hb.point.gear})"),
            ("harmonics", f"{hb.harmonics} of the base frequency (ν = {hb.nu})"),
            ("orders", listing(hb.orders, 8, lambda o: f"{o:g}")),
            ("speeds", span(self.speeds, "rpm", 30 / np.pi)),
            ("nonlinear elements", listing(hb.names, 4)),
            (
                "stability",
                f"{sum(not s for s in stable)} of {len(stable)} points unstable"
                if stable
                else "not computed",
            ),
        ]
        if self.gaps:
            rows.append(("gaps", str(len(self.gaps))))
        return Summary(f"Harmonic balance of {hb.model.name}", rows)

    @property
    def speeds(self) -> NDArray:
        """Engine speed per point. [rad/s]"""
        return self.branch.p

    @property
    def stable(self) -> NDArray:
        """Stability per point (None where not computed)."""
        return np.array([s.stable for s in self.branch.solutions], dtype=object)

    @property
    def jump_speeds(self) -> list[float]:
        """Engine speeds of the turning points (jumps of a sweep). [rad/s]"""
        return list(self.branch.folds)

    def _point(self, k: int):
        if k not in self._cache:
            sol = self.branch.solutions[k]
            b = basis(self.hb.harmonics, sol.samples)
            s, xs, delta = self.hb._recover(sol, b)
            v = sol.omega * b.to_time(sol.y @ b.derivative.T)
            tau = np.array(
                [
                    self.hb._law(i, delta[i], s.rate_op[i] + v[i], sol.p)[0]
                    for i in range(len(delta))
                ]
            )
            self._cache[k] = (sol, b, s, xs, delta, tau)
        return self._cache[k]

    def _harmonic(self, order: float) -> int:
        j = order * self.hb.nu
        if not float(j).is_integer() or not 1 <= j <= self.hb.harmonics:
            raise ConfigurationError(
                f"order {order} is not resolved by {self.hb.harmonics} harmonics of the base "
                f"frequency (crank frequency / {self.hb.nu})"
            )
        return int(j)

    def dof_harmonics(self, k: int) -> NDArray:
        """Angle harmonics Θ_j (j = 1…H) of every physical DOF at point ``k``, (H, n_dofs). [rad]

        θ(t) = Re Σ Θ_j·e^{i·j·ω·t} (see :meth:`DrivetrainHB.dof_harmonics`; cached).
        """
        _, _, s, xs, _, _ = self._point(k)
        return _physical(s, xs)

    def dof_speed(self, name: str, order: float) -> NDArray:
        """0-peak speed fluctuation of DOF ``name`` at ``order`` per point. [rad/s]"""
        j = self._harmonic(order)
        out = []
        for k in range(len(self.branch.solutions)):
            sol, _, s, xs, _, _ = self._point(k)
            row = s.lin.physical[self.hb.dt.dof_index(name)]
            out.append(abs(1j * j * sol.omega * (row @ xs[j])))
        return np.array(out)

    def element_torque(self, name: str, order: float) -> NDArray:
        """0-peak torque of element ``name`` at ``order`` per point. [N·m]"""
        j = self._harmonic(order)
        out = []
        for k in range(len(self.branch.solutions)):
            sol, b, s, xs, _, tau = self._point(k)
            if name in self.hb.names:
                c = b.from_time(tau[self.hb.names.index(name)])
                out.append(math.hypot(c[2 * j - 1], c[2 * j]))
                continue
            e = self.hb.dt.element(name)
            k_e, c_e, eta = s.lin.tangents[name]
            angle = (e.coupling @ s.lin.physical) @ xs[j]
            out.append(abs((k_e * (1 + 1j * eta) + 1j * j * sol.omega * c_e) * angle))
        return np.array(out)

    @property
    def free_gear_meshes(self) -> list[str]:
        """Contacts held closed on their operating flank in the linear structure (free gears).

        Contacts in lash at the operating point (no torque: nothing closes a flank) are not
        among them.
        """
        if not self.branch.solutions:
            return []
        return self.hb.held_contacts(float(self.branch.solutions[0].p))

    def free_gear_margin(self, name: str) -> NDArray:
        """Contact margin of free-gear mesh ``name`` per point: min over the period of τ/τ_op.

        A free-gear mesh is held on the flank its drag closes (τ_op, the drag's torque at the
        operating point) and is linear in the structure. Over the periodic solution its torque
        is τ_op plus the harmonics of its tangent law; the margin is the smallest ratio of the
        two over the period. 1: no fluctuation; between 0 and 1: the flank stays closed and
        the HB holds; below 0 the flank would have to pull: the gear lifts off and rattles,
        and the HB's linear treatment of it is no longer valid (the simulator is then the tool).
        [-]
        """
        if name not in self.free_gear_meshes:
            raise ConfigurationError(
                f"{name!r} is not a free-gear mesh of this harmonic balance "
                f"(free gears: {', '.join(self.free_gear_meshes) or 'none'})"
            )
        e = self.hb.dt.element(name)
        out = []
        for k in range(len(self.branch.solutions)):
            sol, b, s, xs, _, _ = self._point(k)
            k_e, c_e, eta = s.lin.tangents[name]
            tau_op = self.hb.free_gear_torque(name, float(sol.p))
            if tau_op == 0.0:
                raise ConfigurationError(f"{name!r} carries no torque at the operating point")
            coef = np.zeros(b.size)
            coef[0] = tau_op
            for j in range(1, self.hb.harmonics + 1):
                angle = (e.coupling @ s.lin.physical) @ xs[j]
                t_j = (k_e * (1 + 1j * eta) + 1j * j * sol.omega * c_e) * angle
                coef[2 * j - 1], coef[2 * j] = t_j.real, -t_j.imag
            out.append(float(np.min(b.to_time(coef) / tau_op)))
        return np.array(out)

    def element_angle(self, name: str, order: float) -> NDArray:
        """0-peak relative angle of nonlinear element ``name`` at ``order`` per point. [rad]"""
        j = self._harmonic(order)
        i = self.hb.names.index(name)
        return np.array(
            [math.hypot(s.y[i, 2 * j - 1], s.y[i, 2 * j]) for s in self.branch.solutions]
        )

    def contact_fraction(self, name: str) -> NDArray:
        """Fraction of each period element ``name`` (a contact) spends in contact, per point."""
        i = self.hb.names.index(name)
        law = self.hb.elements[i].law
        if not isinstance(law, ContactLaw):
            raise ConfigurationError(f"{name!r} is not a contact")
        return np.array(
            [np.mean(law.in_reach(self._point(k)[4][i])) for k in range(len(self.branch.solutions))]
        )

    def stage_fractions(self, name: str) -> NDArray:
        """Fraction of each period each stage of isolator ``name`` is engaged, (points, stages)."""
        i = self.hb.names.index(name)
        law = self.hb.elements[i].law
        if not isinstance(law, IsolatorTable):
            raise ConfigurationError(f"{name!r} is not an isolator")
        return np.array(
            [
                law.engaged(self._point(k)[4][i]).mean(axis=0)
                for k in range(len(self.branch.solutions))
            ]
        )

    def plot(self, kind: str = "response", ax=None, **options):
        """Draw with :mod:`torsionkit.reports.hb_plots` and return the axis.

        ``kind``: ``response`` (options ``name``, ``orders``) or ``contact``.
        """
        from torsionkit.reports import hb_plots

        drawers = {"response": hb_plots.response, "contact": hb_plots.contact}
        if kind not in drawers:
            raise ConfigurationError(f"unknown plot {kind!r}; choose from {', '.join(drawers)}")
        return drawers[kind](self, ax=ax, **options)

    def to_xarray(self, orders=None, dofs=None):
        """Return the 0-peak speed fluctuation per point, order and DOF as an ``xarray.Dataset``.

        Variable ``speed_amplitude`` [rad/s] over (point, order, dof); the points are in
        arclength order (a branch may turn back at folds), with ``speed`` [rad/s], ``rpm``
        and ``stable`` per point. ``orders`` (default: the solved orders) and ``dofs``
        (default: every DOF) select.
        """
        # deferred: xarray loads only for this export
        import xarray as xr

        orders = list(self.hb.orders if orders is None else orders)
        dofs = list(self.hb.dt.dof_names if dofs is None else dofs)
        values = np.array([[self.dof_speed(d, k) for d in dofs] for k in orders])  # (o, d, p)
        stable = np.array([np.nan if s is None else float(s) for s in self.stable])
        return xr.Dataset(
            {
                "speed_amplitude": (
                    ("point", "order", "dof"),
                    np.transpose(values, (2, 0, 1)),
                    {"units": "rad/s", "amplitude": "0-peak"},
                )
            },
            coords={
                "point": np.arange(self.speeds.size),
                "speed": ("point", self.speeds, {"units": "rad/s"}),
                "rpm": ("point", self.speeds * 30 / np.pi, {"units": "rpm"}),
                "stable": ("point", stable),
                "order": orders,
                "dof": dofs,
            },
            attrs={"model": self.hb.model.name, "operating_point": self.hb.point.name},
        )

    def to_dataframe(self, orders=None, dofs=None) -> pd.DataFrame:
        """Return the sweep as a long table, one row per point and order.

        Columns: rpm, order, stable, each element's torque amplitude ``<name>_nm`` [N·m] and
        each DOF's speed amplitude ``<dof>_rad_s`` [rad/s] (0-peak).

        ``orders`` default: the excited orders; ``dofs`` default: the engine DOF.
        """
        orders = list(self.hb.orders if orders is None else orders)
        elements = [e.name for e in self.hb.dt.elements]
        dofs = list(dofs) if dofs is not None else [self.hb.dt.engine_dofs[0]]
        frames = []
        for order in orders:
            columns = {
                "rpm": self.speeds / RPM,
                "order": np.full(self.speeds.size, float(order)),
                "stable": self.stable,
            }
            for name in elements:
                columns[f"{name}_nm"] = self.element_torque(name, order)
            for name in dofs:
                columns[f"{name}_rad_s"] = self.dof_speed(name, order)
            frames.append(pd.DataFrame(columns))
        return pd.concat(frames, ignore_index=True)

    def to_dict(self, orders=None, dofs=None, rattle=None) -> dict:
        """JSON-ready summary: per point rpm, stable, per-order amplitudes by element and DOF.

        ``rattle``: the sweep's :meth:`free_gear_rattle`, added per point (rattle index [W]
        and regime of each free gear) and as a whole (``free_gear_rattle``).
        """
        orders = list(self.hb.orders if orders is None else orders)
        elements = [e.name for e in self.hb.dt.elements]
        dofs = list(dofs) if dofs is not None else [self.hb.dt.engine_dofs[0]]
        torques = {(n, o): self.element_torque(n, o) for n in elements for o in orders}
        speeds = {(n, o): self.dof_speed(n, o) for n in dofs for o in orders}
        margins = {n: self.free_gear_margin(n) for n in self.free_gear_meshes}
        points = []
        for k, sol in enumerate(self.branch.solutions):
            points.append(
                {
                    "rpm": sol.p / RPM,
                    "stable": sol.stable,
                    "samples": sol.samples,
                    "amplitudes": {
                        n: {f"{o:g}": float(torques[(n, o)][k]) for o in orders} for n in elements
                    },
                    "dof_speed_rad_s": {
                        n: {f"{o:g}": float(speeds[(n, o)][k]) for o in orders} for n in dofs
                    },
                    "free_gear_margin": {n: float(m[k]) for n, m in margins.items()},
                }
            )
            if rattle is not None:
                points[-1]["free_gear_rattle_w"] = {
                    n: o[k].rattle_index for n, o in rattle.orbits.items()
                }
                points[-1]["free_gear_regime"] = {n: o[k].regime for n, o in rattle.orbits.items()}
        return {
            "amplitude_convention": "0-peak; element torques [N·m], DOF speeds [rad/s]",
            "harmonics": self.hb.harmonics,
            "nonlinear_elements": list(self.hb.names),
            "base_frequency": f"crank / {self.hb.nu}",
            "jump_rpm": [p / RPM for p in self.jump_speeds],
            "free_gear_contact_lost_rpm": {
                n: _spans(self.speeds / RPM, m < 0.0) for n, m in margins.items()
            },
            "failures": list(self.branch.failures),
            "gaps_rpm": [[a / RPM, b / RPM] for a, b in self.gaps],
            "points": points,
            **({"free_gear_rattle": rattle.to_dict()} if rattle is not None else {}),
        }
