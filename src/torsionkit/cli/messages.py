"""How the command line prints warnings about input: one line each, once, on stderr.

A model value outside its plausible range gives a
:class:`~torsionkit.toolkit.plausibility.PlausibilityWarning` when the model is read. Every verb
prints it as ``<model file>: warning: <field>: <what> (got <value>)``, the line ``torsionkit
check`` prints, instead of Python's ``file:line: Category: message`` format; a model read several
times (a study's variants, a worker process forked after the reading) prints each warning once.
Other warnings keep Python's format.
"""

from __future__ import annotations

import contextlib
import sys
import warnings
from collections.abc import Iterator

from torsionkit.errors import Problem


def warning_line(source: str, problem: Problem) -> str:
    """Return a warning about ``source`` (a file or name) as one line of text."""
    return f"{source}: warning: {problem.format()}"


@contextlib.contextmanager
def plausibility_warnings() -> Iterator[None]:
    """Within the block, print each plausibility warning once as :func:`warning_line`."""
    shown: set[str] = set()
    with warnings.catch_warnings():
        python_format = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            # deferred: the plausibility ranges load pint; a warning means a model was read
            from torsionkit.toolkit.plausibility import PlausibilityWarning

            if not isinstance(message, PlausibilityWarning):
                python_format(message, category, filename, lineno, file, line)
                return
            text = warning_line(message.source, message.problem)
            if text not in shown:
                shown.add(text)
                print(text, file=sys.stderr, flush=True)

        warnings.showwarning = show
        yield
