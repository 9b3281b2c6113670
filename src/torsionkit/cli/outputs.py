"""Where a verb's output file goes: a file written atomically, or standard output for ``-``.

With ``-o -`` the table is the verb's standard output and everything the verb prints for a
reader goes to standard error, so that ``torsionkit modes MODEL -o - | other-tool`` pipes
the CSV alone. Verbs that write a folder refuse ``-``
(:func:`torsionkit.toolkit.outputs.prepare_folder`).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

STDOUT = "-"
"""The output name that means standard output."""

_STREAM: list[TextIO] = []


def to_stdout(args) -> bool:
    """Return whether the verb's output file is standard output (``-o -``)."""
    return getattr(args, "output_file", None) == STDOUT


@contextlib.contextmanager
def table_on_stdout() -> Iterator[None]:
    """Keep standard output for the table and send everything else printed to standard error."""
    _STREAM.append(sys.stdout)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        _STREAM.pop()


def write_output(target: str, text: str) -> None:
    """Write ``text`` to the file ``target`` atomically, or to standard output for ``-``."""
    if target == STDOUT:
        stream = _STREAM[-1] if _STREAM else sys.stdout
        stream.write(text)
        stream.flush()
        return
    # deferred: the atomic writer's locks load only when a file is written
    from torsionkit.toolkit.outputs import write_text_atomic

    write_text_atomic(Path(target), text)
