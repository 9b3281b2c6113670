"""The driven path of a drivetrain summary: from the engine to the vehicle in the gear selected.

The path is read from the summary's graph: DOFs are its nodes; its compliant elements and its
rigid relations (clutch, spline, synchronizer, differential, rolling) are its edges. Drag
elements and mounts carry no driving torque and the housings and ground are references, so
they are left out. The driven path is every DOF on a shortest walk from the engine's DOF (the
first of the engine component's, or the first DOF of a model without one) to the vehicle's
(or, without a vehicle, to the DOF farthest from the engine):
both half shafts of an open differential and both driven wheels are on it; an idle gear
or an undriven wheel (one rolling relation away from the vehicle) is not.

:func:`label_offsets` places the compliant links' labels of a diagram of the path: above the
boxes, and below them where the link before in the same row has its label above, so that the
labels of neighbouring links do not run into each other.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from torsionkit.toolkit.components import GROUND
from torsionkit.toolkit.topology import HOUSING

#: Element kinds that carry the driving torque along the path.
PATH_KINDS = ("spring", "isolator", "contact", "mesh", "tyre", "dual_mass_flywheel")


@dataclass(frozen=True)
class Link:
    """An edge of the driven path.

    Parameters
    ----------
    name : str
        The element or rigid relation.
    upstream, downstream : str
        The DOFs it joins (upstream nearer the engine).
    compliant : bool
        True for an element (a spring, an isolator, a mesh), False for a rigid relation.
    """

    name: str
    upstream: str
    downstream: str
    compliant: bool


@dataclass(frozen=True)
class DrivenPath:
    """The DOFs of the driven path by column (distance from the engine) and its links.

    Parameters
    ----------
    columns : tuple of tuple of str
        DOFs at each distance from the engine's DOF (parallel branches share a column).
    links : tuple of Link
        The edges between DOFs of the path.
    """

    columns: tuple[tuple[str, ...], ...]
    links: tuple[Link, ...]

    @property
    def dofs(self) -> list[str]:
        """Every DOF of the path, column by column."""
        return [d for column in self.columns for d in column]


def _references(summary: dict) -> set[str]:
    return {GROUND, HOUSING, *summary.get("housings", ())}


def _of_type(summary: dict, kind: str) -> list[str]:
    """DOFs added by components of type ``kind``, in the summary's order."""
    types = {c["name"]: c["type"] for c in summary.get("components", ())}
    return [d["name"] for d in summary["dofs"] if types.get(d.get("component")) == kind]


def _edges(summary: dict) -> list[tuple[str, str, str, bool]]:
    references = _references(summary)
    edges = []
    for e in summary["elements"]:
        if e["kind"] in PATH_KINDS:
            edges.append((e["name"], e["upstream"], e["downstream"], True))
    for c in summary.get("constraints", []):
        nodes = c["nodes"]
        edges.extend((c["name"], nodes[0], other, False) for other in nodes[1:])
    return [e for e in edges if e[1] not in references and e[2] not in references]


def _distances(start: str, adjacent: dict) -> dict[str, int]:
    seen, queue = {start: 0}, deque([start])
    while queue:
        node = queue.popleft()
        for other in adjacent.get(node, ()):
            if other not in seen:
                seen[other] = seen[node] + 1
                queue.append(other)
    return seen


def driven_path(summary: dict) -> DrivenPath:
    """Return the driven path of a drivetrain summary (``toolkit.describe.drivetrain_summary``).

    Parameters
    ----------
    summary : dict
        The summary: its ``dofs``, ``elements``, ``constraints``, ``housings`` and
        ``components`` (which say the engine's and the vehicle's DOFs).
    """
    references = _references(summary)
    names = [d["name"] for d in summary["dofs"] if d["name"] not in references]
    if not names:
        return DrivenPath((), ())
    edges = _edges(summary)
    adjacent: dict[str, list[str]] = {}
    for _, a, b, _ in edges:
        adjacent.setdefault(a, []).append(b)
        adjacent.setdefault(b, []).append(a)
    engine = [n for n in _of_type(summary, "engine") if n in names]
    start = engine[0] if engine else names[0]
    from_start = _distances(start, adjacent)
    vehicle = [n for n in _of_type(summary, "vehicle") if n in from_start]
    end = vehicle[0] if vehicle else max(from_start, key=from_start.get)
    from_end = _distances(end, adjacent)
    length = from_start[end]
    on_path = [n for n in names if n in from_end and from_start.get(n, -1) + from_end[n] == length]
    columns = tuple(tuple(n for n in on_path if from_start[n] == k) for k in range(length + 1))
    inside = set(on_path)
    links = []
    for name, a, b, compliant in edges:
        if a in inside and b in inside and abs(from_start[a] - from_start[b]) == 1:
            up, down = (a, b) if from_start[a] < from_start[b] else (b, a)
            links.append(Link(name, up, down, compliant))
    return DrivenPath(columns, tuple(links))


LABEL_ABOVE = 0.38
"""Height of a link's label above its line, clear of the boxes (0.3 high). [axis units]"""
LABEL_BELOW = -0.5
"""Height of a label set below its line, clear of the boxes. [axis units]"""


def label_offsets(path: DrivenPath, rows: dict[str, int] | None = None) -> dict[str, float]:
    """Return the vertical offset of each compliant link's label from its line. [axis units]

    The links of one row (the row of their upstream DOF's column position) are taken in column
    order; a link whose neighbour on the left (the link ending where it starts) has its label
    above gets its own below, and the other way round, so that two labels never share the
    width between neighbouring boxes.

    Parameters
    ----------
    path : DrivenPath
        The driven path.
    rows : dict, optional
        Row of each DOF in the diagram; default its position in its column.
    """
    if rows is None:
        rows = {name: row for column in path.columns for row, name in enumerate(column)}
    column = {name: k for k, names in enumerate(path.columns) for name in names}
    compliant = sorted(
        (link for link in path.links if link.compliant), key=lambda x: column[x.upstream]
    )
    offsets: dict[str, float] = {}
    last: dict[int, tuple[int, float]] = {}  # row → (column the last label ends at, its offset)
    for link in compliant:
        row, start = rows[link.upstream], column[link.upstream]
        before = last.get(row)
        below = before is not None and before[0] == start and before[1] == LABEL_ABOVE
        offsets[link.name] = LABEL_BELOW if below else LABEL_ABOVE
        last[row] = (column[link.downstream], offsets[link.name])
    return offsets
