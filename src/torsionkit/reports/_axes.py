"""Axis helper shared by the figure modules."""

from __future__ import annotations


def axis(ax=None):
    """Return ``ax``, or the axis of a new 8 × 4 in figure."""
    if ax is not None:
        return ax
    # deferred: pyplot loads only to make a new figure; a given axis needs none of it
    import matplotlib.pyplot as plt

    _, ax = plt.subplots(figsize=(8, 4))
    return ax
