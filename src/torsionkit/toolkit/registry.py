"""Registered model names: the vehicles usable by name wherever a model path is accepted.

A package registers its models through an entry point of the group ``torsionkit.models`` that
names a function returning a mapping of model name to model file::

    [project.entry-points."torsionkit.models"]
    bundled = "torsionkit.datasets.registry:bundled_model_files"

torsionkit's own bundled vehicles come this way; any installed package can add its own alike.
The entry points are loaded once, on the first lookup of a name.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Mapping
from importlib.metadata import entry_points
from pathlib import Path
from types import MappingProxyType

from torsionkit.errors import ModelError, Problem

#: Entry-point group of the functions that return name → model file.
GROUP = "torsionkit.models"


def _own_first(point) -> tuple[bool, str]:
    """Sort key of an entry point: torsionkit's own first, then by name."""
    return point.module.partition(".")[0] != "torsionkit", point.name


@functools.cache
def registered_models() -> Mapping[str, Path]:
    """Return every registered model name with its file.

    torsionkit's own entry points come first, then the others in the order of their names; a
    name registered again keeps its first file and the later one is ignored with a warning.

    Returns
    -------
    Mapping of str to pathlib.Path
        Model name → model file, read-only.
    """
    models: dict[str, Path] = {}
    for point in sorted(entry_points(group=GROUP), key=_own_first):
        for name, file in point.load()().items():
            if name in models:
                warnings.warn(
                    f"model name {name!r} of entry point {point.name!r} ({point.value}) is "
                    f"registered already ({models[name]}); ignored",
                    RuntimeWarning,
                    stacklevel=2,
                )
                continue
            models[name] = Path(file)
    return MappingProxyType(models)


def registered_model_path(name: str) -> Path:
    """Return the file of the registered model ``name``.

    Raises
    ------
    ModelError
        No model of that name is registered; the message lists the registered names.
    """
    models = registered_models()
    try:
        return models[name]
    except KeyError:
        known = ", ".join(models) or "none registered"
        raise ModelError(
            name, [Problem("", f"no such file, and not a bundled model name (bundled: {known})")]
        ) from None
