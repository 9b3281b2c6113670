"""The bundled study's headline results, on its own settings (``screen compact-fwd-study``).

One run of the whole screen, the real settings, feeds every test here: the design
comparison, the time-domain verification of every flagged crossing, the verdict, and the
report's figures and prose.
"""

import json
import subprocess
import sys

import pytest

from figure_ink import chromium_figure_ink, not_alike, pdf_figure_ink
from prose_numbers import held_values, prose, unheld


@pytest.fixture(scope="module")
def screened(tmp_path_factory):
    out = tmp_path_factory.mktemp("screen") / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "torsionkit", "screen", "compact-fwd-study", "-o", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return out, json.loads((out / "summary.json").read_text(encoding="utf-8"))


def _comparison(summary, target):
    row = next(c for c in summary["comparison"] if c["target"] == target)
    return {x["name"]: x for x in row["variants"]}


def test_the_modified_isolator_lowers_the_driving_gears_rattle_when_fuel_resumes(screened):
    # The paper's Fig. 16 claim, on the study's ensemble of three starts: every run of the
    # modified design below every run of the original (the ranges apart).
    _, summary = screened
    c = _comparison(summary, "rattle of the driving gear when fuel resumes")
    original, modified = c["original"], c["modified"]
    assert modified["value_si"] < original["value_si"]
    assert modified["change"] < 0.0
    assert modified["spread_si"][1] < original["spread_si"][0]
    assert modified["separated"] is True


def test_every_flagged_crossing_is_confirmed_by_the_simulator(screened):
    # Every flagged crossing of gear 3 in drive or coast is verified at its operating point:
    # HB within the stated tolerance of the simulator at every DOF, and not unstable.
    _, summary = screened
    tolerance = summary["settings"]["verification_tolerance"]
    assert tolerance == 0.03
    for v in summary["variants"]:
        flags = [f for f in v["flagged"] if f["gear"] == "3"]
        assert {f["condition"] for f in flags} == {"drive", "coast"}
        for f in flags:
            checks = [
                x
                for x in v["verifications"]
                if x["op"] == f"{f['condition']}-3"
                and x["order"] == f["order"]
                and abs(x["rpm"] - f["rpm"]) < 0.5
            ]
            assert {x["dof"] for x in checks} >= {"input_shaft"}, (v["name"], f)
            for x in checks:
                assert abs(x["difference"]) <= tolerance, (v["name"], x)
                assert x["stable"] is not False
                assert x["confirmed"] is True


def test_the_verdict_every_target_met_by_both_designs(screened):
    _, summary = screened
    assert summary["passed"] is True
    for v in summary["variants"]:
        assert [t["passed"] for t in v["targets"]] == [True, True, True], v["name"]


def test_every_figure_of_the_bundled_report_is_drawn_in_the_pdf(screened, tmp_path):
    out, _ = screened
    html = (out / "report.html").read_text(encoding="utf-8")
    pdf = pdf_figure_ink(html, out / "report.pdf", tmp_path)
    browser = chromium_figure_ink(out / "report.html")
    figures = {p.stem for p in (out / "figures").glob("*.svg")}
    assert set(pdf) == set(browser) == figures
    assert {"time-idle-neutral", "time-coast-idle-3", "time-runup-3"} <= figures
    assert not_alike(pdf, browser) == {}


def test_every_number_of_the_bundled_reports_prose_is_a_result(screened):
    out, _ = screened
    texts = prose((out / "report.html").read_text(encoding="utf-8"))
    assert unheld(texts, held_values(out)) == []
