"""Prescribed excitation sources: a torque on any DOF, given as a mean and an order spectrum.

A :class:`TorqueSource` drives a model that has no thermodynamic engine (an electric motor, a
test-rig drive, a measured engine torque): it acts on one DOF, with its reaction on the
powertrain housing when there is one, with the torque

    T(θ) = T_mean + Re Σ_k C_k(Ω)·e^{i·k·θ},   C_k = A_k·e^{i·φ_k},

θ the angle of its DOF relative to the housing (mechanical revolutions), k the orders per
revolution of that DOF, A_k the 0-peak amplitude and φ_k the phase of order k. The amplitudes and
phases may be tables over the mean speed Ω; C_k is then interpolated linearly between the table's
speeds as a complex number (held flat outside it). The source's DOF is the model's speed
reference: the operating point's speed is its mean speed and the operating point's torque its
mean torque. A measured torque vs time (``torque_file``) drives the simulator instead.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from torsionkit.toolkit._base import component
from torsionkit.toolkit.components import _check_table
from torsionkit.toolkit.fields import Angle, FieldError, NonNegativeTorque, Torque, quantity

Name = str


@component
class SourceOrder:
    """One order of a torque source's spectrum.

    Parameters
    ----------
    order : float
        Order k: periods of the torque per mechanical revolution of the source's DOF, a positive
        multiple of 0.5 (half orders: a cycle of two revolutions, as a four-stroke engine's). [-]
    amplitude : float or tuple of float
        0-peak amplitude A_k, or one per speed of the source's ``speed`` table. [N·m]
    phase : float or tuple of float
        Phase φ_k of the torque A_k·cos(k·θ + φ_k), or one per speed of the table. [rad]
    """

    order: quantity("dimensionless", gt=0.0)
    amplitude: NonNegativeTorque | tuple[NonNegativeTorque, ...]
    phase: Angle | tuple[Angle, ...] = 0.0


@component
class TorqueSource:
    """A prescribed torque on one DOF: a mean torque and an order spectrum over speed.

    Parameters
    ----------
    name : str
        Component name.
    dof : str
        The inertia it acts on (a motor's rotor, a rig's drive flange).
    mean_torque : float or None
        Mean torque at operating points that give none; None: the torque that balances the
        drag and road loads (the speed holds). [N·m]
    speed : tuple of float
        Mean speeds of the amplitude and phase tables, strictly increasing (empty: every order's
        amplitude and phase are single values). [rad/s]
    orders : tuple of SourceOrder
        The orders of the spectrum, each at most once.
    torque_file : str or None
        A measured torque vs time for the simulator: a file of ``time [s] ; torque [N·m]`` rows
        (strictly increasing times, linear between them, held after the last), relative to the
        model file. A run then applies it in place of the mean torque and the spectrum; the
        linear analyses and the harmonic balance take the spectrum.
    """

    type: Literal["torque_source"] = "torque_source"
    name: Name
    dof: Name
    mean_torque: Torque | None = None
    speed: tuple[quantity("angular speed", ge=0.0), ...] = ()
    orders: tuple[SourceOrder, ...] = ()
    torque_file: str | None = Field(default=None, min_length=1)

    @model_validator(mode="after")
    def _tables(self):
        if not self.orders and self.torque_file is None:
            raise FieldError(
                "orders",
                "a torque source needs an order spectrum ([[component.orders]] tables) or a "
                "measured torque (torque_file)",
            )
        if self.speed:
            _check_table(self.speed, self.speed, "speed", "speed")
        seen: dict[float, int] = {}
        for index, entry in enumerate(self.orders):
            if not float(2.0 * entry.order).is_integer():
                raise FieldError(
                    ("orders", index, "order"),
                    f"order {entry.order:g} is not a multiple of 0.5 (the harmonic balance and the "
                    "order tracking resolve orders of a two-revolution cycle at most)",
                )
            for field in ("amplitude", "phase"):
                value = getattr(entry, field)
                if not isinstance(value, tuple):
                    continue
                if not self.speed:
                    raise FieldError(
                        ("orders", index, field),
                        f"a table of {len(value)} {field}s needs the source's speed table "
                        "(speed = [...]) or a single value",
                    )
                if len(value) != len(self.speed):
                    raise FieldError(
                        ("orders", index, field),
                        f"{field} has {len(value)} values, speed has {len(self.speed)}: give one "
                        "per speed",
                    )
            twin = next((k for k in seen if math.isclose(k, entry.order)), None)
            if twin is not None:
                raise FieldError(
                    ("orders", index, "order"),
                    f"order {entry.order:g} is given twice (also orders[{seen[twin] + 1}])",
                )
            seen[entry.order] = index
        return self

    @property
    def order_values(self) -> NDArray:
        """The orders of the spectrum. [-]"""
        return np.array([entry.order for entry in self.orders], float)

    def coefficients(self, speed: float) -> NDArray:
        """Complex 0-peak coefficients C_k = A_k·e^{iφ_k} of every order at ``speed``. [N·m]

        ``speed`` is the source's mean speed [rad/s]; tables are interpolated linearly in C_k.
        """
        out = np.zeros(len(self.orders), complex)
        for k, entry in enumerate(self.orders):
            amplitude = np.broadcast_to(np.asarray(entry.amplitude, float), (len(self.speed) or 1,))
            phase = np.broadcast_to(np.asarray(entry.phase, float), amplitude.shape)
            table = amplitude * np.exp(1j * phase)
            if table.size == 1:
                out[k] = table[0]
            else:
                axis = np.asarray(self.speed, float)
                real = np.interp(speed, axis, table.real)
                out[k] = real + 1j * np.interp(speed, axis, table.imag)
        return out


__all__ = ["SourceOrder", "TorqueSource"]
