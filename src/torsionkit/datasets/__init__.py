"""Bundled vehicles and reference cases, each with its source and licence.

Every bundled model can be used by name wherever a model path is accepted
(``torsionkit info compact-fwd``, ``read_model("mwm-6cyl")``).
"""

from torsionkit.datasets.registry import (
    BUNDLED,
    BundledModel,
    bundled_model_path,
    read_friswell_reference,
    read_mwm_peak_pressure,
    read_mwm_pressure_curve,
    read_mwm_vibratory_torque,
)

__all__ = [
    "BUNDLED",
    "BundledModel",
    "bundled_model_path",
    "read_friswell_reference",
    "read_mwm_peak_pressure",
    "read_mwm_pressure_curve",
    "read_mwm_vibratory_torque",
]
