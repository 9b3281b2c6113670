"""Parsers of command-line values shared by the verbs: one message style, the option named.

Each parser raises :class:`~torsionkit.errors.ConfigurationError` naming the option and the value
as the user typed it (shortened when long); the command line turns it into exit status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from torsionkit.errors import ConfigurationError


def quoted(value) -> str:
    """Return the ``repr`` of a user's value, shortened when it is long (a 300-digit number)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def parse_orders(
    text: str | None, option: str = "--orders", half_orders: bool = True
) -> tuple[float, ...] | None:
    """Parse a comma-separated list of engine orders such as ``2,4`` or ``1.5,3``.

    Parameters
    ----------
    text : str or None
        The option's value as typed; ``None`` when the option was not given.
    option : str
        The option's name, as shown in messages.
    half_orders : bool
        True: orders are multiples of 0.5, the orders a four-stroke engine's cycle holds (the
        torque harmonics and the order tracking have no others); False: any positive order (an
        order line of a Campbell diagram). [-]

    Returns
    -------
    tuple of float or None
        The orders, in the order given; ``None`` when ``text`` is ``None``. [-]

    Raises
    ------
    ConfigurationError
        An entry that is not a number, or an order that is zero, negative, not finite (``nan``,
        ``inf``, ``1e400``) or, with ``half_orders``, not a multiple of 0.5.
    """
    if text is None:
        return None
    entries = text.split(",")
    try:
        values = tuple(float(x) for x in entries)
    except ValueError:
        raise ConfigurationError(
            f"{option}: expected numbers like 2,4 (got {quoted(text)})"
        ) from None
    bad = [
        quoted(x.strip())
        for x, k in zip(entries, values, strict=True)
        if not _order(k, half_orders)
    ]
    if bad:
        what = "positive multiples of 0.5" if half_orders else "positive finite numbers"
        raise ConfigurationError(
            f"{option}: orders are {what} (got {', '.join(bad)} in {quoted(text)})"
        )
    return values


def _order(k: float, half_orders: bool) -> bool:
    ok = math.isfinite(k) and k > 0
    return ok and (not half_orders or float(2 * k).is_integer())


class Renamed(argparse.Action):
    """An option's old spelling: accepted for one release, with a notice on standard error.

    Appends to the new option's list (``dest``) as ``action="append"`` does.
    """

    def __init__(self, option_strings, dest, new: str, **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(self, parser, namespace, values, option_string=None):
        """Append the value to the new option's list; say once that the spelling changed."""
        items = list(getattr(namespace, self.dest) or [])
        items.append(values)
        setattr(namespace, self.dest, items)
        if not getattr(namespace, "_renamed_notice", False):
            print(
                f"torsionkit: notice: {option_string} is now {self.new}; the old spelling is "
                "accepted in this release only",
                file=sys.stderr,
            )
            namespace._renamed_notice = True


def maneuver_reference(name: str) -> str:
    """Return a ``--maneuver`` value as the maneuver lookup takes it.

    A maneuver file in the working folder is found by its name as a bundled one is
    (``tipin-3`` for ``tipin-3.toml``); a file there comes before a bundled maneuver.
    """
    if not name.endswith(".toml") and Path(f"{name}.toml").is_file():
        return f"{name}.toml"
    return name
