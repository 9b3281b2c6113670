"""Bundled study files (usable by name: ``torsionkit report compact-fwd-study``)."""

from __future__ import annotations

from pathlib import Path

from torsionkit.datasets.registry import _DATA

#: Bundled studies: name → file relative to the data folder, with what it shows.
BUNDLED_STUDIES: dict[str, tuple[str, str]] = {
    "compact-fwd-study": (
        "studies/compact-fwd-study.toml",
        "original vs modified isolator over the reference maneuvers: coast rattle and its fix",
    ),
    "compact-fwd-isolation-study": (
        "studies/compact-fwd-isolation-study.toml",
        "single-mass flywheel and isolator vs dual-mass flywheel: order 2 isolation, rattle",
    ),
    "rwd-sedan-i6d-study": (
        "studies/rwd-sedan-i6d-study.toml",
        "rear-wheel-drive turbo diesel: two isolator main stages, order 3, tip-in, rattle",
    ),
}


def bundled_study_path(name: str) -> Path | None:
    """Path of a bundled study, or ``None`` when ``name`` is not one."""
    entry = BUNDLED_STUDIES.get(name)
    return _DATA / entry[0] if entry else None
