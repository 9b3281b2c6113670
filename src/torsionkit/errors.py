"""Exceptions of torsionkit.

Every error a user can cause by bad input derives from :class:`TorsionkitError`; the command line
turns these into one clear message and exit status 2, never a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One problem found in an input.

    Parameters
    ----------
    field : str
        Path of the offending field, e.g. ``component 'isolator' > stage[2] > engage_drive``.
    message : str
        What is wrong and, where it helps, what would be right.
    value : object
        The offending value as given (``None`` when there is no single value).
    """

    field: str
    message: str
    value: object = None

    def format(self) -> str:
        """Return the problem as one line: ``field: message (got value)``."""
        got = "" if self.value is None else f" (got {self.value!r})"
        where = f"{self.field}: " if self.field else ""
        return f"{where}{self.message}{got}"


class TorsionkitError(Exception):
    """Base class of the errors caused by user input."""


class UnitError(TorsionkitError, ValueError):
    """A value could not be read as a quantity of the expected kind."""


class ModelError(TorsionkitError):
    """A model file or model description is invalid.

    Parameters
    ----------
    source : str
        The file path or bundled name the model came from.
    problems : list of Problem
        Every problem found, not just the first.
    """

    def __init__(self, source: str, problems: list[Problem]):
        self.source = source
        self.problems = list(problems)
        super().__init__(self.format())

    def format(self) -> str:
        """Return all problems, one per line, each prefixed with the source."""
        n = len(self.problems)
        head = f"{self.source}: {n} problem{'s' if n != 1 else ''} found"
        lines = [f"{self.source}: {p.format()}" for p in self.problems]
        return "\n".join([head, *lines])


class DataError(ModelError):
    """A test-data file is invalid: every problem with its column and line (or sample)."""


class ConfigurationError(TorsionkitError):
    """A request that does not fit the model, e.g. an unknown gear or DOF name."""


class NumericalError(TorsionkitError):
    """A numerical fault (singular matrix, divergence, non-convergence), said with where and why."""
