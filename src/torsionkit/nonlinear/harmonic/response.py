"""The harmonic balance of a drivetrain over engine speed in one call (the notebook's door).

:func:`harmonic_balance` builds a :class:`~torsionkit.nonlinear.harmonic.drivetrain.DrivetrainHB`
at an operating point and continues its periodic response over a speed range, as the command
line's ``hb`` verb does. Speeds may carry units.
"""

from __future__ import annotations

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB, HBResult
from torsionkit.toolkit.modelfile import read_model
from torsionkit.toolkit.operating_points import OperatingPoint, operating_point
from torsionkit.toolkit.units import si_values


def harmonic_balance(
    model,
    point: str | OperatingPoint,
    speeds,
    *,
    harmonics: int = 32,
    points: int = 200,
    orders=None,
    free_gears: bool = False,
    stability: bool = True,
    stability_method: str = "monodromy",
    progress=None,
) -> HBResult:
    """Periodic response of ``model`` at ``point`` from the first to the last of ``speeds``.

    Parameters
    ----------
    model : VehicleModel or str
        The model, or a model file or bundled name.
    point : str or OperatingPoint
        A bundled operating point's name, a spec ``"gear=3,torque=60"`` or an OperatingPoint;
        its speed is replaced along the sweep.
    speeds : pair of angular speeds
        Start and end engine speed [rad/s]: numbers in rad/s, a pint quantity (``[1000, 4000]
        * tk.units.rpm``) or strings (``("1000 rpm", "4000 rpm")``).
    harmonics : int
        Harmonics of the base frequency. [-]
    points : int
        About this many points along the branch. [-]
    orders : sequence of float, optional
        Excite only these engine orders. [-]
    free_gears : bool
        Treat the free gears' meshes as nonlinear too (see DrivetrainHB).
    stability : bool
        Floquet multipliers of every point, by ``stability_method`` (``"monodromy"`` or
        ``"hill"``).
    progress : callable, optional
        Called as the sweep advances (see :meth:`DrivetrainHB.sweep`).
    """
    if isinstance(model, str) or hasattr(model, "__fspath__"):
        model = read_model(model)
    if not isinstance(point, OperatingPoint):
        point = operating_point(point)
    span = si_values(speeds, "angular speed", "speeds").ravel()
    if span.size < 2:
        raise ConfigurationError(f"speeds: give a start and an end speed (got {span.size} value)")
    start, stop = float(span[0]), float(span[-1])
    if not (start > 0 and stop > 0 and start != stop):
        raise ConfigurationError(
            f"speeds: start and end must be positive and differ (got {start / RPM:g}, "
            f"{stop / RPM:g} rpm)"
        )
    hb = DrivetrainHB(model, point, harmonics=harmonics, orders=orders, free_gears=free_gears)
    return hb.sweep(
        start,
        stop,
        points=points,
        stability=stability,
        stability_method=stability_method,
        progress=progress,
    )
