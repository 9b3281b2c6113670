"""torsionkit: powertrain torsional vibration analysis from one drivetrain model.

Subpackages
-----------
toolkit
    Model description (components, assembly, model files) and the command line.
linear
    Operating-point linearization, modes, frequency response, Campbell diagrams.
nonlinear
    Engine excitation, harmonic balance and the compiled time-domain simulator.
datasets
    Bundled vehicles, reference cases and test-data readers.
reports
    Figures and design-review reports.
studies
    Study files, the study runner, screening and sweeps.

The everyday API is at the top level and loads on first use (``import torsionkit`` itself loads
none of numpy, pint or numba, nor the installation's metadata: ``__version__`` is read on first
use too)::

    import torsionkit as tk

    model = tk.read_model("compact-fwd")
    lin = tk.linearize(model, "drive-3")
    modes = tk.modes(lin)
    diagram = tk.campbell(model, [800, 6000] * tk.units.rpm)

``tk.units`` is the toolkit's pint unit registry: quantities of it (or unit strings such as
``"800 rpm"``) are accepted wherever a function takes a physical value.
"""

import importlib

# name: (module, attribute); attribute None: the module's value is a call (see __getattr__)
_API: dict[str, tuple[str, str]] = {
    "read_model": ("torsionkit.toolkit.modelfile", "read_model"),
    "write_model": ("torsionkit.toolkit.modelfile", "write_model"),
    "model_schema": ("torsionkit.toolkit.schema", "model_schema"),
    "assemble": ("torsionkit.toolkit.assembly", "assemble"),
    "operating_point": ("torsionkit.toolkit.operating_points", "operating_point"),
    "linearize": ("torsionkit.linear.linearization", "linearize"),
    "modes": ("torsionkit.linear.modal", "modal_analysis"),
    "frequency_response": ("torsionkit.linear.frequency", "frequency_response"),
    "campbell": ("torsionkit.linear.campbell_diagram", "campbell"),
    "order_response": ("torsionkit.linear.orders", "order_response"),
    "engine_harmonics": ("torsionkit.linear.orders", "engine_harmonics"),
    "linear_sweep": ("torsionkit.linear.sweep", "linear_sweep"),
    "harmonic_balance": ("torsionkit.nonlinear.harmonic.response", "harmonic_balance"),
    "HarmonicProblem": ("torsionkit.nonlinear.harmonic.solve", "HarmonicProblem"),
    "FourierBasis": ("torsionkit.nonlinear.harmonic.basis", "FourierBasis"),
    "second_order": ("torsionkit.nonlinear.harmonic.solve", "second_order"),
    "frequency_parameter": ("torsionkit.nonlinear.harmonic.solve", "frequency_parameter"),
    "continuation": ("torsionkit.nonlinear.harmonic.solve", "continuation"),
    "hill_stability": ("torsionkit.nonlinear.harmonic.stability", "hill_stability"),
    "monodromy_stability": ("torsionkit.nonlinear.harmonic.stability", "monodromy_stability"),
    "hill_selection": ("torsionkit.nonlinear.harmonic.stability", "hill_selection"),
    "bifurcation_kind": ("torsionkit.nonlinear.harmonic.stability", "bifurcation_kind"),
    "stability_losses": ("torsionkit.nonlinear.harmonic.bifurcation", "stability_losses"),
    "locate_fold": ("torsionkit.nonlinear.harmonic.bifurcation", "locate_fold"),
    "period_two_start": ("torsionkit.nonlinear.harmonic.bifurcation", "period_two_start"),
    "period_two_branch": ("torsionkit.nonlinear.harmonic.bifurcation", "period_two_branch"),
    "simulate": ("torsionkit.nonlinear.timedomain.simulation", "simulate"),
    "maneuver": ("torsionkit.nonlinear.timedomain.maneuvers", "maneuver"),
    "read_test_data": ("torsionkit.datasets.readers", "read_test_data"),
    "validate": ("torsionkit.datasets.validation", "validate"),
    "read_study": ("torsionkit.studies.study", "read_study"),
    "run_study": ("torsionkit.studies.runner", "run_study"),
}

__all__ = ["__version__", "units", *_API]


def __getattr__(name: str):
    """Load the everyday API on first use (PEP 562)."""
    if name == "__version__":
        value = _installed_version()
    elif name == "units":
        value = importlib.import_module("torsionkit.toolkit.units").registry()
    elif name in _API:
        module, attribute = _API[name]
        value = getattr(importlib.import_module(module), attribute)
    else:
        raise AttributeError(f"module 'torsionkit' has no attribute {name!r}")
    globals()[name] = value
    return value


def _installed_version() -> str:
    """Return the installed distribution's version (its metadata: a few tens of ms to load)."""
    # deferred: importlib.metadata (email, zipfile, csv) loads only for the version
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("torsionkit")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
        return "0.0.0+unknown"


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
