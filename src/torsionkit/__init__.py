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
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("torsionkit")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
