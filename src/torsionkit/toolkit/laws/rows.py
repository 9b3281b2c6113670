"""Packed parameter rows of the element laws, kept with the (immutable) law that packed them."""

from __future__ import annotations

from numpy.typing import NDArray


def packed(law, eps: float = 0.0) -> NDArray:
    """Return the packed row of ``law`` with regularization ``eps`` [rad/s], read-only, cached.

    A law is immutable: its row is packed once per ε and kept with it.
    """
    cache = law.__dict__.setdefault("_packed_rows", {})
    row = cache.get(eps)
    if row is None:
        row = law.pack(eps)
        row.flags.writeable = False
        cache[eps] = row
    return row
