"""A failed simulation names its suspects: the stiffest element for its inertia first."""

from __future__ import annotations

import dataclasses

import pytest

from torsionkit.errors import NumericalError
from torsionkit.nonlinear.timedomain.maneuvers import maneuver
from torsionkit.nonlinear.timedomain.simulation import simulate
from torsionkit.toolkit import read_model
from torsionkit.toolkit.modelfile import resolve_model_path


def test_a_runaway_mesh_stiffness_is_named_not_the_isolator(tmp_path):
    # The gear meshes at 2e16 N/m (1e8 times the reference vehicle's): own frequencies of tens
    # of megahertz, far past any step the integrator can take; the isolator (the element with
    # the largest deformation) is not to blame.
    text = resolve_model_path("compact-fwd").read_text(encoding="utf-8")
    stiff = text.replace('mesh_stiffness = "2.0e8 N/m"', 'mesh_stiffness = "2.0e16 N/m"')
    assert stiff != text
    path = tmp_path / "stiff.toml"
    path.write_text(stiff, encoding="utf-8")
    man = dataclasses.replace(maneuver("coast-idle-3"), duration=0.05)
    with pytest.raises(NumericalError) as err:
        simulate(read_model(path), man)
    message = str(err.value)
    assert "stiffest for its inertia: 'gear" in message
    assert ".mesh', its own frequency" in message
    frequency = float(message.split("its own frequency ")[1].split(" Hz")[0])
    assert frequency > 1e6  # the 2e16 N/m mesh, not a plausible drivetrain mode
