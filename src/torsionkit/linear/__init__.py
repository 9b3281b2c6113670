"""Linear analysis at operating points: linearization, modes with energy, frequency response."""

from torsionkit.linear.frequency import FrequencyResponse, frequency_response, transmissibility
from torsionkit.linear.linearization import LinearModel, linearize
from torsionkit.linear.modal import ModalResult, Mode, modal_analysis
from torsionkit.toolkit.operating_points import (
    BUNDLED_POINTS,
    OperatingPoint,
    OperatingState,
    operating_point,
    solve_operating_point,
)

__all__ = [
    "BUNDLED_POINTS",
    "FrequencyResponse",
    "LinearModel",
    "ModalResult",
    "Mode",
    "OperatingPoint",
    "OperatingState",
    "frequency_response",
    "linearize",
    "modal_analysis",
    "operating_point",
    "solve_operating_point",
    "transmissibility",
]
