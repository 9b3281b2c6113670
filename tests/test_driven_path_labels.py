"""The driven-path diagram's element labels: none runs into another, for any bundled vehicle.

Checked on the rendered figure (Agg): the window extents of the compliant links' labels, as
matplotlib lays them out, pairwise disjoint.
"""

from __future__ import annotations

import itertools

import matplotlib as mpl
import pytest

from torsionkit.reports.driven_path import LABEL_ABOVE, LABEL_BELOW, driven_path, label_offsets
from torsionkit.reports.review_plots import topology
from torsionkit.toolkit import read_model
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.describe import drivetrain_summary


@pytest.mark.parametrize(
    ("name", "gear"), [("rwd-sedan-i6d", 3), ("rwd-sedan-i6d", 5), ("compact-fwd", 3)]
)
def test_link_labels_do_not_overlap(name, gear):
    mpl.use("Agg")
    summary = drivetrain_summary(assemble(read_model(name), gear, None))
    fig, table = topology(summary)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    links = set(table.loc[table["compliant"], "link"])
    labels = [t for t in fig.axes[0].texts if t.get_text() in links]
    assert len(labels) == len(links)
    boxes = [t.get_window_extent(renderer) for t in labels]
    for (a, box_a), (b, box_b) in itertools.combinations(zip(labels, boxes, strict=True), 2):
        assert not box_a.overlaps(box_b), (a.get_text(), b.get_text())


def test_neighbouring_labels_alternate_above_and_below():
    path = driven_path(drivetrain_summary(assemble(read_model("rwd-sedan-i6d"), 3, None)))
    offsets = label_offsets(path)
    # Consecutive compliant links: the layshaft box's constant mesh and its 3rd-gear mesh, the
    # two propshaft halves; the isolator and the final drive have no labelled neighbour.
    assert offsets["constant.mesh"] == LABEL_ABOVE
    assert offsets["gear3.mesh"] == LABEL_BELOW
    assert offsets["propshaft_front"] == LABEL_ABOVE
    assert offsets["propshaft_rear"] == LABEL_BELOW
    assert offsets["final_drive"] == LABEL_ABOVE
    assert offsets["isolator"] == LABEL_ABOVE
