"""The enumeration of element law kinds and the size of a packed parameter row."""

from __future__ import annotations

from enum import IntEnum


class LawKind(IntEnum):
    """Kind of an element law; the value is the code compiled kernels branch on."""

    LINEAR = 0
    """Spring-damper k·δ + c·δ̇ (shafts, half shafts, mounts, compliant tyres)."""
    CONTACT = 1
    """Backlash contact with MSL ElastoBacklash semantics (backlash, gear meshes)."""
    ISOLATOR = 2
    """Multi-stage clutch isolator with dry-friction hysteresis and stops."""
    DRAG = 3
    """Coulomb plus viscous drag (free gears on their shafts, bearings)."""
    FRICTION = 4
    """Slipping friction clutch or synchronizer cone (stick-slip in the simulator)."""
    HYSTERESIS = 5
    """An isolator's stage friction as a stick-slip element (the simulator's exact hysteresis)."""
    SLIP = 6
    """A tyre's longitudinal slip, Pacejka's magic formula in the slip speed."""


N_PARAMS = 22
"""Length of every packed parameter row (the longest law's layout, the isolator's)."""
