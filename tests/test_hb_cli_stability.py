"""The `hb` verb's JSON and CSV name the stability method that gave each point's multipliers."""

import csv
import json

import pytest

ARGS = ["hb", "compact-fwd", "--op", "coast-3", "--rpm", "1400:1600", "--harmonics", "8"]
ARGS += ["--points", "6", "--json"]


def test_the_json_names_each_points_method_and_the_fallbacks(monkeypatch, capsys, tmp_path):
    # Hill's selection (drivetrain, 4 stability harmonics) holds on this sweep; made to lose
    # multipliers at every other point, those points' multipliers are the monodromy's. The
    # JSON then names per point the method that gave them, lists each fallback with its
    # speed and why, and gives the text's phrase ("hill (fallback: monodromy at n points)"),
    # beside the method asked; the CSV has the method per point.
    import torsionkit.nonlinear.harmonic.drivetrain as drivetrain
    from torsionkit.cli.main import main
    from torsionkit.nonlinear.harmonic.stability import HillSelectionError

    real = drivetrain.hill_floquet
    calls = []

    def every_other(*args, **kwargs):
        calls.append(None)
        if len(calls) % 2 == 0:
            raise HillSelectionError("Hill's method: lost multipliers (made to fail)")
        return real(*args, **kwargs)

    monkeypatch.setattr(drivetrain, "hill_floquet", every_other)
    out = tmp_path / "hb.csv"
    assert main([*ARGS, "--stability-method", "hill", "-o", str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    methods = [p["stability_method"] for p in data["points"]]
    assert methods == ["hill", "monodromy"] * (len(calls) // 2) + ["hill"] * (len(calls) % 2)
    assert len(methods) == len(calls) >= 6
    fell = [p["rpm"] for p in data["points"] if p["stability_method"] == "monodromy"]
    assert [f["rpm"] for f in data["stability_fallbacks"]] == fell
    assert all("made to fail" in f["why"] for f in data["stability_fallbacks"])
    assert data["stability_method"] == "hill"
    assert data["stability_by"] == f"hill (fallback: monodromy at {len(fell)} points)"
    with out.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["stability_method"] for r in rows] == methods


@pytest.mark.parametrize("extra", [[], ["--no-stability"]])
def test_the_json_without_fallbacks(capsys, extra):
    # The monodromy (the default) at every point, no fallbacks; without stability no method.
    from torsionkit.cli.main import main

    assert main([*ARGS, *extra]) == 0
    data = json.loads(capsys.readouterr().out)
    asked = None if extra else "monodromy"
    assert {p["stability_method"] for p in data["points"]} == {asked}
    assert data["stability_method"] == asked
    assert data["stability_by"] == asked
    assert data["stability_fallbacks"] == []
