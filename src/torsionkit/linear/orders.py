"""Linear order response: steady response per engine order to the engine's torque harmonics.

At crank speed Ω, order k excites at ω = kΩ with the force Σ_j b_j·T_k·e^{−ikφ_j} (cylinder j's
input b_j, firing phase φ_j). Cardan joints add their kinematic excitation at the orders 2n of
their shafts' speed (:mod:`torsionkit.linear.joint_excitation`), and a shaft's torque with joints
is that of its ends' angles. Amplitudes are 0-peak: speed fluctuation [rad/s] (also in rpm),
angular acceleration [rad/s²], element torque [N·m].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.linear.joint_excitation import (
    JointExcitation,
    joint_excitation,
    state_excitation,
    static_angles,
)
from torsionkit.linear.sweep import LinearSweep
from torsionkit.nonlinear.engine.excitation import (
    TorqueHarmonics,
    read_harmonics_table,
    read_pressure_trace,
    trace_harmonics,
)
from torsionkit.toolkit.display import Summary, listing, shows_summary, span
from torsionkit.toolkit.joints import cardan_shafts
from torsionkit.toolkit.units import si_values

RPM = np.pi / 30.0


@shows_summary
@dataclass(frozen=True, eq=False)
class OrderResponse:
    """Complex response per output, order and engine speed (0-peak amplitudes).

    Parameters
    ----------
    speeds : ndarray
        Mean engine speeds. [rad/s]
    orders : ndarray
        Engine orders. [-]
    outputs : tuple of str
        Output names (DOF: speed fluctuation; ``<dof>.acceleration``; element: torque).
    response : ndarray
        Complex 0-peak amplitude, shape (outputs, orders, speeds); units in ``units``.
    units : tuple of str
        Unit of each output: ``rad/s``, ``rad/s²``, ``N·m`` or ``rad``.
    """

    speeds: NDArray
    orders: NDArray
    outputs: tuple[str, ...]
    response: NDArray
    units: tuple[str, ...]

    def overview(self) -> Summary:
        """Return the outputs, orders and the speed range."""
        rows = [
            ("outputs", listing(self.outputs)),
            ("orders", listing(self.orders, 8, lambda o: f"{o:g}")),
            ("speeds", span(self.speeds, "rpm", 30 / np.pi)),
        ]
        return Summary("Linear order response", rows)

    def amplitude(self, output: str, order: float) -> NDArray:
        """0-peak amplitude of ``output`` at ``order`` vs speed (unit in ``units``)."""
        k = int(np.flatnonzero(np.isclose(self.orders, order))[0])
        return np.abs(self.response[self.outputs.index(output), k])

    def plot(self, output: str, orders=None, ax=None, log: bool = False, label=None):
        """Draw ``output`` per order vs speed; return the axis.

        :func:`torsionkit.reports.linear_plots.order_response`; ``orders`` [-] default to every
        order of the result; ``label`` prefixes the legend entries.
        """
        from torsionkit.reports import linear_plots

        return linear_plots.order_response(self, output, orders=orders, ax=ax, log=log, label=label)

    def order_sum(self, output: str) -> NDArray:
        """Sum over orders of the amplitudes (the worst-case "vibratory" value) vs speed."""
        return np.abs(self.response[self.outputs.index(output)]).sum(axis=0)

    def to_xarray(self):
        """Return the complex 0-peak response as an ``xarray.DataArray`` (output, order, speed).

        Coordinates ``speed`` [rad/s] with ``rpm``; each output's unit in ``unit``.
        """
        # deferred: xarray loads only for this export
        import xarray as xr

        return xr.DataArray(
            self.response,
            dims=("output", "order", "speed"),
            coords={
                "output": list(self.outputs),
                "unit": ("output", list(self.units)),
                "order": self.orders,
                "speed": ("speed", self.speeds, {"units": "rad/s"}),
                "rpm": ("speed", self.speeds * 30 / np.pi, {"units": "rpm"}),
            },
            name="response",
            attrs={"amplitude": "complex, 0-peak"},
        )

    def to_dataframe(self) -> pd.DataFrame:
        """Long table: rpm, order, output, amplitude (0-peak; speeds also in rpm), phase, unit."""
        frames = []
        for o, name in enumerate(self.outputs):
            for k, order in enumerate(self.orders):
                h = self.response[o, k]
                in_rpm = np.abs(h) / RPM if self.units[o] == "rad/s" else np.nan
                frames.append(
                    pd.DataFrame(
                        {
                            "rpm": self.speeds / RPM,
                            "order": order,
                            "output": name,
                            "amplitude": np.abs(h),
                            "amplitude_rpm": in_rpm,
                            "phase_deg": np.degrees(np.angle(h)),
                            "unit": self.units[o],
                            "amplitude_convention": "0-peak",
                        }
                    )
                )
        return pd.concat(frames, ignore_index=True)


def check_orders(harmonics: TorqueHarmonics, orders) -> None:
    """Refuse orders that ``harmonics`` do not hold.

    Parameters
    ----------
    harmonics : TorqueHarmonics
        The torque harmonics of one cylinder (at any speed: their orders do not change).
    orders : sequence of float
        Engine orders asked for. [-]

    Raises
    ------
    ConfigurationError
        Naming the orders missing and the orders held.
    """
    held = np.asarray(harmonics.orders, float)
    missing = [float(k) for k in orders if not np.any(np.isclose(held, k))]
    if missing:
        raise ConfigurationError(
            f"no torque harmonic of order {', '.join(f'{k:g}' for k in missing)} (the harmonics "
            f"hold {held.size} orders, {held.min():g} to {held.max():g})"
        )


def order_response(
    linear,
    harmonics: Callable[[float], TorqueHarmonics],
    speeds: NDArray | None,
    outputs: list[str],
    orders: NDArray | None = None,
) -> OrderResponse:
    """Linear order response over engine speed.

    Parameters
    ----------
    linear : LinearModel or LinearSweep
        One linear model for all speeds (``speeds`` required), or a sweep of models along speed
        (operating points that change with speed; its own speeds are used).
    harmonics : callable
        Speed [rad/s] → :class:`TorqueHarmonics` of one cylinder.
    speeds : ndarray or None
        Engine speeds [rad/s] for a single model; None for a sweep.
    outputs : list of str
        DOF names (speed fluctuation), ``<dof>.acceleration``, ``<dof>.angle``, element names
        (torque).
    orders : ndarray, optional
        Orders to keep (default: all of the harmonics). [-]

    Raises
    ------
    ConfigurationError
        An order the harmonics do not hold.
    """
    if isinstance(linear, LinearSweep):
        lin = linear.reference
        speeds = linear.speeds
        stiffness, damping, structural = linear.stiffness, linear.damping, linear.structural
    else:
        lin = linear
        speeds = si_values(speeds, "angular speed", "speeds")
        stiffness = np.broadcast_to(lin.stiffness, (len(speeds), *lin.stiffness.shape))
        damping = np.broadcast_to(lin.damping, (len(speeds), *lin.damping.shape))
        structural = np.broadcast_to(lin.structural, (len(speeds), *lin.structural.shape))
    first = harmonics(float(speeds[0]))
    joints = _joint_excitations(linear, lin, speeds)
    kinematic = joints[0].orders if joints else np.zeros(0)
    if orders is None:
        orders = np.array(sorted({*first.orders, *kinematic}), float)
        orders = orders[np.concatenate([[True], ~np.isclose(np.diff(orders), 0.0)])]
    else:
        orders = np.asarray(orders, float)
    check_orders(first, [k for k in orders if not np.any(np.isclose(kinematic, k))])
    inputs = _cylinder_inputs(lin)
    forces = np.zeros((len(speeds), len(orders), inputs.shape[0]), complex)
    leads = {}
    for s, speed in enumerate(speeds):
        h = harmonics(float(speed))
        per_cylinder = h.per_cylinder() @ inputs.T
        for k, order in enumerate(orders):
            held = np.flatnonzero(np.isclose(h.orders, order))
            if held.size:
                forces[s, k] = per_cylinder[held[0]]
            if joints:
                at = np.isclose(joints[s].orders, order)
                forces[s, k] += joints[s].forces[at].sum(axis=0)
                for name, lead in joints[s].leads.items():
                    leads.setdefault(name, np.zeros((len(orders), len(speeds)), complex))
                    leads[name][k, s] = lead[at].sum()
    w = orders[None, :] * speeds[:, None]  # (speeds, orders)
    q = _solve_orders(lin.mass, stiffness, damping, structural, w, forces)  # (speeds, orders, n)
    response = np.zeros((len(outputs), len(orders), len(speeds)), complex)
    units = []
    for o, name in enumerate(outputs):
        row, quantity, element = lin.output_row(name)
        angle = (q @ row).T  # (orders, speeds)
        wt = w.T
        if quantity == "speed":
            value, unit = 1j * wt * angle, "rad/s"
        elif quantity == "acceleration":
            value, unit = -(wt**2) * angle, "rad/s²"
        elif quantity == "torque":
            if isinstance(linear, LinearSweep):
                k_e, c_e, eta = linear.element_tangents(element)
            else:
                k_e, c_e, eta = lin.element_tangent(element)
            # A shaft with Cardan joints acts on its ends' angles: the relative angle plus the lead.
            angle = angle + leads.get(element, 0.0)
            value, unit = (k_e * (1 + 1j * eta) + 1j * wt * c_e) * angle, "N·m"
        else:
            value, unit = angle, "rad"
        response[o] = value
        units.append(unit)
    return OrderResponse(speeds, orders, tuple(outputs), response, tuple(units))


def _joint_excitations(linear, lin, speeds) -> list[JointExcitation]:
    """Return the Cardan joints' excitation at each speed (empty: the drivetrain has no joints)."""
    shafts = cardan_shafts(lin.drivetrain)
    if not shafts:
        return []
    if isinstance(linear, LinearSweep):
        statics = linear.statics
        dt = lin.drivetrain
        names = [e.name for e in dt.elements]
        return [
            joint_excitation(
                lin,
                float(speed),
                statics.speeds[s],
                {x.element: statics.torque[s, names.index(x.element)] for x in shafts},
                dof_angles=static_angles(dt, statics.deflection[s], statics.speeds[s] / speed),
            )
            for s, speed in enumerate(speeds)
        ]
    return [state_excitation(lin, lin.state, float(speed)) for speed in speeds]


def _cylinder_inputs(lin) -> NDArray:
    """Input vectors (n, cylinders) of the cylinders' torques in ``lin``'s coordinates."""
    n_cyl = len(lin.drivetrain.engine_dofs)
    return np.column_stack([lin.input_vector(f"engine.cyl{j + 1}") for j in range(n_cyl)])


def _solve_orders(mass, stiffness, damping, structural, w, forces) -> NDArray:
    """Complex coordinate amplitudes Z(w)⁻¹·F: the models (..., n, n), ``w`` (..., orders)."""
    z = (
        (stiffness + 1j * structural)[..., None, :, :]
        - (w**2)[..., None, None] * mass
        + (1j * w)[..., None, None] * damping[..., None, :, :]
    )
    return np.linalg.solve(z, forces[..., None])[..., 0]


def coordinate_orders(lin, harmonics: TorqueHarmonics, speed: float) -> tuple[NDArray, NDArray]:
    """Steady response of ``lin``'s coordinates to every order of ``harmonics`` at ``speed``.

    Parameters
    ----------
    lin : LinearModel
        The linear model.
    harmonics : TorqueHarmonics
        One cylinder's torque harmonics, applied to each cylinder with its firing phase.
    speed : float
        Engine speed. [rad/s]

    Returns
    -------
    tuple of ndarray
        The angular frequencies k·Ω of the orders [rad/s] and the complex amplitudes Q_k of
        the coordinates (orders, n), the motion being q = Re Σ_k Q_k·e^{ikθ}. [rad]
    """
    forces = harmonics.per_cylinder() @ _cylinder_inputs(lin).T  # (orders, n)
    w = harmonics.orders * speed
    return w, _solve_orders(lin.mass, lin.stiffness, lin.damping, lin.structural, w, forces)


def engine_harmonics(
    model, base_dir=None, table=None, engine_torque: float | None = None, request: float = 0.5
) -> Callable[[float], TorqueHarmonics]:
    """Return speed → torque harmonics of one cylinder of ``model``'s engine.

    A model without an engine but with a torque source gives the source's spectrum at the
    source's speed (:func:`source_harmonics`). For an engine, the sources are, in order: a
    harmonics ``table`` file (orders, amplitude, phase for one cylinder, the same at every
    speed); the engine's pressure trace (files relative to ``base_dir``, the model file's
    folder); the crank-angle resolved engine model with its controller maps, at the request
    that gives ``engine_torque`` [N·m] at each speed (or at the fixed ``request`` when None). A
    torque below the fired engine's closed-throttle torque at that speed is engine braking with
    the fuel cut: the harmonics are then the motored engine's.
    """
    engine = model.engine
    if engine is None and model.torque_source is not None:
        if table is not None:
            raise ConfigurationError(
                f"a harmonics table excites an engine; the torque source "
                f"{model.torque_source.name!r} of model {model.name!r} has its spectrum in the "
                "model file"
            )
        return source_harmonics(model)
    if engine is None:
        raise ConfigurationError(
            f"model {model.name!r} has neither an engine nor a torque source to excite it"
        )
    if table is not None:
        return _FixedHarmonics(read_harmonics_table(Path(table), engine))
    if engine.excitation is not None:
        if base_dir is None:
            raise ConfigurationError("the pressure-trace files need the model file's folder")
        return _TraceHarmonics(engine, read_pressure_trace(engine, Path(base_dir)))
    if engine.valves is not None:
        # deferred: the engine model loads numba kernels; tables and pressure traces need none
        from torsionkit.nonlinear.engine.controller import maps_for
        from torsionkit.nonlinear.engine.model import EngineModel

        return _ModelHarmonics(EngineModel(engine), maps_for(engine), engine_torque, request)
    raise ConfigurationError(
        f"engine {engine.name!r} has neither a thermodynamic description nor a measured "
        "excitation: give a harmonics table (--harmonics FILE with columns order, "
        "amplitude [N*m], phase [deg])"
    )


def source_harmonics(model) -> Callable[[float], TorqueHarmonics]:
    """Return speed → harmonics of ``model``'s torque source (one input, at phase 0).

    The orders are per revolution of the source's DOF and the speed is that DOF's mean speed
    [rad/s]; the harmonics' ``mean`` is the source's mean torque (0 when it leaves it to the
    operating point). [N·m]
    """
    source = model.torque_source
    if source is None:
        raise ConfigurationError(f"model {model.name!r} has no torque source")
    if not source.orders:
        raise ConfigurationError(
            f"the torque source {source.name!r} of model {model.name!r} has no order spectrum "
            "(its measured torque_file drives the simulator only): give [[component.orders]]"
        )
    return _SourceHarmonics(source)


# Speed → harmonics callables as small objects (picklable, unlike closures: results that hold
# them travel between processes).
@dataclass(frozen=True)
class _FixedHarmonics:
    harmonics: TorqueHarmonics

    def __call__(self, speed: float) -> TorqueHarmonics:
        return self.harmonics


@dataclass(frozen=True)
class _SourceHarmonics:
    source: object

    def __call__(self, speed: float) -> TorqueHarmonics:
        return TorqueHarmonics(
            self.source.order_values,
            self.source.coefficients(speed),
            float(self.source.mean_torque or 0.0),
            np.zeros(1),
        )


@dataclass(frozen=True)
class _TraceHarmonics:
    engine: object
    trace: object

    def __call__(self, speed: float) -> TorqueHarmonics:
        return trace_harmonics(self.engine, self.trace, speed)


@dataclass(frozen=True)
class _ModelHarmonics:
    engine_model: object
    maps: object
    engine_torque: float | None
    request: float

    def __call__(self, speed: float) -> TorqueHarmonics:
        if self.engine_torque is None:
            control = self.maps.control(speed, self.request)
        elif self.maps.braking(speed, self.engine_torque):
            control = self.maps.control(speed, 0.0, firing=False)  # motored, as in the simulator
        else:
            control = self.maps.control(speed, self.maps.request_for(speed, self.engine_torque))
        return self.engine_model.steady_state(speed, control).harmonics
