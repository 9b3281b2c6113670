"""Linear order levels of bundled vehicles, for the tests that compare designs."""

from __future__ import annotations

import numpy as np

from torsionkit.linear.orders import engine_harmonics, order_response
from torsionkit.linear.sweep import linear_sweep
from torsionkit.toolkit import read_model


def order_level(name: str, gear: int, torque: float, speeds, dof: str, order: float):
    """|speed fluctuation| of ``dof`` in engine ``order`` over ``speeds`` [rad/s] at a drive point.

    ``name`` is a bundled vehicle, ``gear`` the gear engaged, ``torque`` the mean engine torque
    [N·m]; the excitation is the engine model's harmonics at that torque. Returns [rad/s].
    """
    model = read_model(name)
    sweep = linear_sweep(model, gear, torque, speeds)
    harmonics = engine_harmonics(model, engine_torque=torque)
    response = order_response(sweep, harmonics, None, [dof], np.array([order]))
    return np.abs(response.amplitude(dof, order))
