"""Design-review reports: study files, HTML in headless Chromium, PDF pages and text, escaping."""

import html as html_lib
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from figure_ink import (
    CHROMIUM_ARGS,
    chromium_figure_ink,
    not_alike,
    pdf_figure_ink,
    require,
    script_ran,
    static_page,
)
from prose_numbers import held_values, prose, unheld
from torsionkit.errors import ModelError

STUDIES = Path(__file__).parent / "data" / "studies"
ARTIFACTS = Path(__file__).parents[1] / "test-artifacts"
NASTY = "<script>window.alerted = 1</script>"


def _study_with_a_nasty_name(folder: Path) -> Path:
    """Write the fast study with its second variant's model renamed to a script tag."""
    from torsionkit.datasets import BUNDLED

    text = BUNDLED["compact-fwd-modified"].file.read_text(encoding="utf-8")
    text = re.sub(r'^name = ".*"$', f'name = "{NASTY}"', text, count=1, flags=re.M)
    (folder / "nasty.toml").write_text(text, encoding="utf-8")
    study = (STUDIES / "fast-study.toml").read_text(encoding="utf-8")
    study = study.replace('model = "compact-fwd-modified"', 'model = "nasty.toml"')
    path = folder / "study.toml"
    path.write_text(study, encoding="utf-8")
    return path


def _report(study: Path, out: Path):
    proc = subprocess.run(
        [sys.executable, "-m", "torsionkit", "report", str(study), "-o", str(out), "--quiet"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    study = _study_with_a_nasty_name(folder)
    proc = _report(study, folder / "out")
    return study, folder / "out", proc


EXPECTED_SECTIONS = [
    "verdict",
    "model",
    "operating-points",
    "modes",
    "campbell",
    "frequency-response",
    "linear-orders",
    "harmonic-balance",
    "verification",
    "engine",
    "coasting-coast-idle-3",
    "isolator",
    "rattle",
    "validation",
    "reproducibility",
]


def test_report_folder_and_sections(built):
    _, out, proc = built
    assert {p.name for p in out.iterdir()} >= {
        "report.html",
        "report.pdf",
        "figures",
        "data",
        "summary.json",
        "timings.json",
    }
    page = (out / "report.html").read_text(encoding="utf-8")
    for section in EXPECTED_SECTIONS:
        assert f'<section id="{section}"' in page
    # the markup (the scripts' text aside: Chromium's test checks that nothing is fetched)
    markup = static_page(page)
    assert not re.search(r'(src|href)="(https?:)?//', markup)
    assert "<img" not in markup  # figures are inline SVG
    assert markup.count("<svg") == len(list((out / "figures").glob("*.svg")))
    # each figure also as the JPEG the PDF shows
    stems = {p.stem for p in (out / "figures").glob("*.svg")}
    assert {p.stem for p in (out / "figures").glob("*.jpg")} == stems
    # the plotting library inlined once, whatever the number of interactive figures
    assert page.count("<script>") == 2  # the library and the lines drawing the figures
    specs = re.findall(r'<figure id="figure-([^"]+)">\s*<div class="static">', page)
    interactive = re.findall(
        r'<figure id="figure-([^"]+)">(?:(?!</figure>).)*figure-spec', page, re.S
    )
    assert len(specs) == len(list((out / "figures").glob("*.svg")))
    for kind in ("campbell-", "frf-", "orders-", "hb-", "time-"):
        assert any(i.startswith(kind) for i in interactive), kind
    # every figure and table has its data
    assert len(list((out / "data").glob("figure-*.csv"))) >= 10
    assert len(list((out / "data").glob("table-*.csv"))) >= 8
    assert "time per section" not in proc.stdout  # --quiet


def test_findings_first_figures_next_parameters_in_the_appendix(built):
    import json

    from pypdf import PdfReader

    _, out, _ = built
    page = (out / "report.html").read_text(encoding="utf-8")
    order = re.findall(r'<section id="([^"]+)"', page)
    assert order[0] == "verdict"
    assert order[-3:] == ["model", "operating-points", "reproducibility"]
    # the verdict holds the comparison, the flagged resonances and what to do about them
    verdict = page[page.index('<section id="verdict"') : page.index("</section>")]
    for table in ("targets", "comparison", "flagged", "remedies"):
        assert f'id="table-{table}"' in verdict
    summary = json.loads((out / "summary.json").read_text())
    flagged = [f for v in summary["variants"] for f in v["flagged"]]
    remedies = verdict[verdict.index('id="table-remedies"') :]
    remedies = remedies[remedies.index("<tbody>") : remedies.index("</tbody>")]
    assert remedies.count("<tr") == len(flagged) > 0
    # in the PDF: the verdict on the first page, every figure before the parameter tables
    pages = [p.extract_text() for p in PdfReader(out / "report.pdf").pages]
    assert "Targets per variant" in pages[0]
    first_parameters = next(k for k, t in enumerate(pages) if "All component parameters" in t)
    assert first_parameters > next(k for k, t in enumerate(pages) if "Campbell diagram," in t)


def test_user_strings_are_escaped_in_html_and_intact_in_pdf(built):
    from pypdf import PdfReader

    _, out, _ = built
    page = (out / "report.html").read_text(encoding="utf-8")
    assert NASTY not in page
    assert html_lib.escape(NASTY) in page
    text = "".join(p.extract_text() for p in PdfReader(out / "report.pdf").pages)
    assert NASTY in text.replace("\n", "")


def test_summary_holds_verdicts_and_flagged_list(built):
    import json

    _, out, _ = built
    summary = json.loads((out / "summary.json").read_text())
    assert [v["name"] for v in summary["variants"]] == ["original", "modified"]
    for v in summary["variants"]:
        assert {t["name"] for t in v["targets"]} == {
            "order-2 input-shaft speed in drive",
            "rattle of the 2nd-gear mesh",
        }
        assert all(f["why"] for f in v["flagged"])
    # the drive-3 isolator mode (73 Hz) meets order 2 at 2190 rpm: flagged in both designs
    rpm = [f["rpm"] for f in summary["variants"][0]["flagged"] if f["order"] == 2.0]
    assert any(abs(r - 2190) < 20 for r in rpm)


def test_pdf_pages_are_not_blank_and_hold_the_key_numbers(built, tmp_path):
    from pypdf import PdfReader

    _, out, _ = built
    require("pdftoppm")
    reader = PdfReader(out / "report.pdf")
    pages = len(reader.pages)
    assert pages >= 5
    subprocess.run(
        ["pdftoppm", "-r", "30", "-png", str(out / "report.pdf"), str(tmp_path / "page")],
        check=True,
    )
    images = sorted(tmp_path.glob("page-*.png"))
    assert len(images) == pages
    import matplotlib.image as mpimg

    for image in images:
        pixels = mpimg.imread(image)[..., :3]
        ink = np.mean(pixels < 0.9)  # share of non-white pixels
        assert ink > 0.005, f"{image.name} is blank"
    text = "".join(p.extract_text() for p in reader.pages)
    import json

    summary = json.loads((out / "summary.json").read_text())
    for v in summary["variants"]:
        for t in v["targets"]:
            assert t["where"].split(" (")[0] in text  # e.g. the speed of the largest amplitude
        for f in v["flagged"]:
            assert f"{f['rpm']:.0f}" in text
    assert "Verdict" in text
    assert "reproducibility" in text


def test_every_figure_is_drawn_in_the_pdf_as_in_chromium(built, tmp_path):
    _, out, _ = built
    html = (out / "report.html").read_text(encoding="utf-8")
    pdf = pdf_figure_ink(html, out / "report.pdf", tmp_path)
    browser = chromium_figure_ink(out / "report.html")
    figures = {p.stem for p in (out / "figures").glob("*.svg")}
    assert set(pdf) == set(browser) == figures
    assert "time-coast-idle-3" in figures  # the speed traces (drawn blank by WeasyPrint before)
    assert not_alike(pdf, browser) == {}


@pytest.mark.parametrize("drawing", ["svg", "raster"])
def test_the_figure_check_fails_on_a_blank_plot_frame(tmp_path, drawing):
    # The same figure twice; in the PDF the second one's lines are gone (its frame, ticks and
    # labels kept), as WeasyPrint left an SVG it failed to draw, or as a raster image drawn
    # without them would show it: the check names that figure.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from torsionkit.reports.content import Figure, Report, Section, images_of
    from torsionkit.reports.render import pdf_source, render_html, render_pdf

    def figure(id_, lines=True):
        fig, ax = plt.subplots(figsize=(7.5, 3.2))
        t = np.linspace(0.0, 1.0, 500)
        style = {} if lines else {"alpha": 0.0}
        ax.plot(t, 800 + 100 * np.sin(30 * t), lw=0.8, gid="trace-1", **style)
        ax.plot(t, 700 + 100 * np.sin(30 * t), lw=0.6, ls="--", gid="trace-2", **style)
        ax.set_xlabel("time [s]")
        svg, raster = images_of(fig)
        return Figure(id_, id_, svg, raster=raster if drawing == "raster" else b"")

    drawn, blank = figure("drawn"), figure("blank")
    report = Report("check", "", "", True, [Section("s", "S", [drawn, blank])])
    html = render_html(report)
    (tmp_path / "report.html").write_text(html, encoding="utf-8")
    if drawing == "svg":
        frame = re.sub(r'<g id="trace-\d">.*?</g>', "", blank.svg, flags=re.S)
        assert frame != blank.svg
        undrawn = Figure("blank", "blank", frame)
    else:  # the raster of the same frame without its lines, the HTML's SVG with them
        undrawn = figure("blank", lines=False)
        assert undrawn.raster != blank.raster
        (tmp_path / "figures").mkdir()
        for fig in (drawn, undrawn):
            (tmp_path / "figures" / f"{fig.id}.jpg").write_bytes(fig.raster)
    stripped = Report("check", "", "", True, [Section("s", "S", [drawn, undrawn])])
    images = {f.id: f.raster for f in stripped.figures() if f.raster}
    (tmp_path / "report.pdf").write_bytes(
        render_pdf(pdf_source(render_html(stripped, interactive=False), images))
    )
    pdf = pdf_figure_ink(html, tmp_path / "report.pdf", tmp_path)
    browser = chromium_figure_ink(tmp_path / "report.html")
    assert list(not_alike(pdf, browser)) == ["blank"]


def test_every_number_of_the_prose_is_one_of_the_studys_results(built):
    _, out, _ = built
    page = (out / "report.html").read_text(encoding="utf-8")
    texts = prose(page)
    assert any("Brake torque" in t for t in texts)  # paragraphs with numbers are read
    values = held_values(out)
    assert unheld(texts, values) == []
    # prose written for one vehicle (compact-fwd, drive-3) is caught in another study's report
    stale = "one-way +2 to +21 % at 2000 rpm and −16 to −1 % at 2610 rpm"
    assert ("2610", stale) in unheld([stale], values)


def test_a_missing_browser_or_rasterizer_fails_under_ci_and_skips_elsewhere(monkeypatch):
    import figure_ink

    monkeypatch.setattr(figure_ink.shutil, "which", lambda tool: None)
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="CI is set and chromium is not installed"):
        require("chromium")
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="pdftoppm is not installed"):
        require("pdftoppm")


def test_pdf_rendering_reads_nothing_outside_the_document():
    from torsionkit.errors import ConfigurationError
    from torsionkit.reports.render import render_pdf

    with pytest.raises(ConfigurationError, match="fetches nothing"):
        render_pdf('<html><body><img src="file:///etc/hostname"></body></html>')


def test_html_in_headless_chromium(built):
    chromium = require("chromium")
    from playwright.sync_api import sync_playwright

    _, out, _ = built
    errors = []
    ARTIFACTS.mkdir(exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1200, "height": 1600})
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("requestfailed", lambda r: errors.append(f"request failed: {r.url}"))
        fetched = []
        page.on("request", lambda r: fetched.append(r.url))
        page.goto((out / "report.html").as_uri())
        page.wait_for_load_state("load")
        drawn = page.evaluate(
            "Array.from(document.querySelectorAll('figure')).filter(f =>"
            " f.querySelector('.figure-spec')).map(f => [f.id,"
            " !!f.querySelector('.interactive .main-svg'), f.querySelector('.static').hidden])"
        )
        # hovering a Campbell curve's point shows its values with their units
        page.evaluate(
            "Plotly.Fx.hover(document.querySelector('[id^=figure-campbell] .interactive'),"
            " [{curveNumber: 0, pointNumber: 2}])"
        )
        hover = page.evaluate(
            "document.querySelector('[id^=figure-campbell] .hoverlayer').textContent"
        )
        broken = page.evaluate(
            "Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0).length"
        )
        sections = page.evaluate("Array.from(document.querySelectorAll('section')).map(s => s.id)")
        empty_svgs = page.evaluate(  # the figure shown: the static SVG or the interactive plot
            "Array.from(document.querySelectorAll('figure')).filter(f => {"
            " const s = f.querySelector('.static');"
            " const shown = s.hidden ? f.querySelector('.interactive') : s.querySelector('svg');"
            " return !shown || shown.getBoundingClientRect().height < 20; }).length"
        )
        page.screenshot(path=str(ARTIFACTS / "report.png"), full_page=False)
        browser.close()
    assert errors == []
    assert fetched == [(out / "report.html").as_uri()]  # the page itself, nothing else
    assert len(drawn) >= 5
    assert all(plot and hidden for _, plot, hidden in drawn), drawn
    assert re.search(r"engine speed [\d.]+ rpm", hover), hover
    assert re.search(r"frequency [\d.]+ Hz", hover), hover
    assert broken == 0
    assert empty_svgs == 0
    for section in EXPECTED_SECTIONS:
        assert section in sections
    assert (ARTIFACTS / "report.png").stat().st_size > 10_000
    assert not script_ran(out / "report.html")  # the script in a variant's name is text


def test_the_script_check_fails_on_an_unescaped_page(built, tmp_path):
    _, out, _ = built
    page = (out / "report.html").read_text(encoding="utf-8")
    raw = tmp_path / "unescaped.html"
    raw.write_text(page.replace(html_lib.escape(NASTY), NASTY, 1), encoding="utf-8")
    assert script_ran(raw)


def test_reports_are_deterministic(built, tmp_path):
    study, out, _ = built
    again = tmp_path / "again"
    _report(study, again)
    for path in sorted((out / "data").iterdir()):
        assert path.read_bytes() == (again / "data" / path.name).read_bytes(), path.name
    assert (out / "summary.json").read_bytes() == (again / "summary.json").read_bytes()
    for path in sorted((out / "figures").iterdir()):
        assert path.read_bytes() == (again / "figures" / path.name).read_bytes(), path.name
    assert (out / "report.html").read_bytes() == (again / "report.html").read_bytes()


BAD_STUDIES = {
    "unknown field": ("speed_rang = ['800 rpm', '4000 rpm']\n", "speed_rang", "unknown field"),
    "no variant": (None, "variant", "Field required"),
    "unknown model": ("MODEL:does-not-exist", "variant[1] > model", "cannot be read"),
    "unknown maneuver": ("[[maneuver]]\nname = 'no-such-maneuver'\n", "maneuver", "no-such"),
    "unknown element": (
        "[[target]]\nname = 'x'\nmetric = 'rattle_index'\nmaneuver = 'coast-idle-3'\n"
        "element = 'gear9.mesh'\nmaximum = '1 W'\n",
        "target[1] > element",
        "gear9.mesh",
    ),
    "wrong unit": (
        "[[target]]\nname = 'x'\nmetric = 'rattle_index'\nmaneuver = 'coast-idle-3'\n"
        "element = 'gear2.mesh'\nmaximum = '1 kg'\n",
        "target[1] > maximum",
        "not a power",
    ),
    "empty range": ("speed_range = ['3000 rpm', '1000 rpm']\n", "speed_range", "increasing"),
}


@pytest.mark.parametrize("case", sorted(BAD_STUDIES))
def test_bad_study_files_are_refused_before_computing(tmp_path, case):
    from torsionkit.studies.study import read_study

    extra, where, what = BAD_STUDIES[case]
    base = 'name = "bad"\n'
    variant = '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n'
    if extra is None:
        text = base
    elif extra.startswith("MODEL:"):
        text = base + variant.replace("compact-fwd", extra.removeprefix("MODEL:"))
    elif extra.startswith("["):
        text = base + variant + extra
    else:
        text = base + extra + variant
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelError) as info:
        read_study(path)
    message = str(info.value)
    assert str(path) in message
    assert where in message
    assert what in message


def test_bad_study_at_the_command_line(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text('name = "bad"\n', encoding="utf-8")
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "report", str(path), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "o").exists()  # nothing half-written


#: Variant names no study file allows, as a report built in Python may still carry them.
HOSTILE_NAMES = [
    "../../etc/passwd",
    "a/b",
    "a b",
    "Ölpumpe ☃",
    "..",
    ".hidden",
    "-rf",
    "变体",
    "x" * 300,
    "",
    "tab\tand\nnewline",
    "nul\0",
    "back\\slash",
]


def test_figure_ids_of_hostile_variant_names_are_safe_distinct_file_names(tmp_path):
    # Through the review's figure naming (modes-<variant>-<op>), then written: every file lands
    # in figures/ and data/ under its id, and nothing beside or above the report folder.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from torsionkit.reports import review
    from torsionkit.reports.content import Report, Section, Table
    from torsionkit.reports.render import write_report

    figures = []
    for name in HOSTILE_NAMES:
        fig, ax = plt.subplots()
        ax.plot([0.0, 1.0], [0.0, 1.0])
        made = (fig, pd.DataFrame({"x": [0.0, 1.0]}))
        figures.append(review._figure(f"modes-{name}-drive-3", f"variant {name!r}", made))
    ids = [f.id for f in figures]
    assert len(set(ids)) == len(HOSTILE_NAMES)  # distinct names keep distinct files
    for id_ in ids:
        assert re.fullmatch(r"[A-Za-z0-9_+](?:[A-Za-z0-9_.+-]*[A-Za-z0-9_+])?", id_), id_
        assert ".." not in id_
        assert len(id_) <= review.MAX_ID + 9
        assert review.file_id(id_) == id_
    assert review.file_id("modes-original-drive-3") == "modes-original-drive-3"  # kept as is
    assert review.file_id("modes-Ölpumpe-drive-3").startswith("modes-Olpumpe-drive-3-")
    table = Table("crossings-a/b", "crossings", ["x"], [["1"]])
    section = review._safe_ids(Section("coasting-my maneuver", "Coasting", [*figures, table]))
    assert section.id == review.file_id("coasting-my maneuver") != "coasting-my maneuver"
    out = tmp_path / "parent" / "report"
    write_report(Report("hostile", "names", "verdict", True, [section]), out)
    drawn = sorted(f"{i}.{kind}" for i in ids for kind in ("svg", "jpg"))  # HTML's, PDF's
    assert sorted(p.name for p in (out / "figures").iterdir()) == drawn
    tables = [f"table-{review.file_id('crossings-a/b')}.csv"]
    data = sorted([*(f"figure-{i}.csv" for i in ids), *tables])
    assert sorted(p.name for p in (out / "data").iterdir()) == data
    assert sorted(p.name for p in (tmp_path / "parent").iterdir()) == [".report.lock", "report"]
    assert [p.name for p in tmp_path.iterdir()] == ["parent"]


@pytest.fixture(scope="module")
def six_cylinder(tmp_path_factory):
    out = tmp_path_factory.mktemp("mwm") / "out"
    _report(STUDIES / "mwm-study.toml", out)
    return out


def test_a_six_cylinder_report_draws_orders_3_6_9_and_every_figure(six_cylinder, tmp_path):
    out = six_cylinder
    campbell = (out / "figures" / "campbell-mwm.svg").read_text(encoding="utf-8")
    assert re.findall(r'<g id="order-([\d.]+)"', campbell) == ["3", "6", "9"]
    data = pd.read_csv(out / "data" / "figure-campbell-mwm.csv")
    assert ((data["frequency_hz"] - 217.0).abs() < 5.0).any()  # its first crank mode drawn
    # its mode shapes at its own operating point (no bundled operating-point name assumed)
    from torsionkit.reports.review import file_id

    modes = [p.name for p in (out / "figures").glob("modes-*.svg")]
    assert modes == [file_id("modes-mwm-rpm=1800,torque=500") + ".svg"]
    html = (out / "report.html").read_text(encoding="utf-8")
    pdf = pdf_figure_ink(html, out / "report.pdf", tmp_path)
    browser = chromium_figure_ink(out / "report.html")
    assert set(pdf) == set(browser) == {p.stem for p in (out / "figures").glob("*.svg")}
    assert not_alike(pdf, browser) == {}
    assert unheld(prose(html), held_values(out)) == []


def _rwd_summary() -> dict:
    """Return a rear-wheel-drive drivetrain summary written by hand (as ``drivetrain_summary``)."""
    dofs = [
        "engine",
        "clutch_disc",
        "input_shaft",
        "layshaft",
        "output_shaft",
        "propshaft_rear",
        "pinion",
        "differential",
        "side_left",
        "side_right",
        "wheel_rear_left",
        "wheel_rear_right",
        "wheel_front_left",
        "wheel_front_right",
        "vehicle",
        "housing",
    ]

    def element(name, kind, up, down):
        return {"name": name, "kind": kind, "upstream": up, "downstream": down}

    def relation(name, *nodes):
        return {"name": name, "kind": "rigid", "nodes": list(nodes), "eliminates": nodes[-1]}

    return {
        "model": "rwd",
        "gear": 4,
        "dofs": [{"name": d, "component": d} for d in dofs],
        "components": [
            {"name": "engine", "type": "engine"},
            {"name": "vehicle", "type": "vehicle"},
        ],
        "housings": ["housing"],
        "elements": [
            element("isolator", "isolator", "clutch_disc", "input_shaft"),
            element("constant_mesh", "mesh", "input_shaft", "layshaft"),
            element("gear4.mesh", "mesh", "layshaft", "output_shaft"),
            element("propshaft", "spring", "output_shaft", "propshaft_rear"),
            element("input_shaft.drag", "drag", "input_shaft", "housing"),
            element("axle", "mesh", "pinion", "differential"),
            element("halfshaft_left", "spring", "side_left", "wheel_rear_left"),
            element("halfshaft_right", "spring", "side_right", "wheel_rear_right"),
            element("mounts", "mount", "housing", "ground"),
        ],
        "constraints": [
            relation("clutch", "engine", "clutch_disc"),
            relation("rear_joint", "propshaft_rear", "pinion"),
            relation("open_differential", "differential", "side_left", "side_right"),
            *[
                relation(f"{w}.rolling", w, "vehicle")
                for w in (
                    "wheel_rear_left",
                    "wheel_rear_right",
                    "wheel_front_left",
                    "wheel_front_right",
                )
            ],
        ],
    }


def test_the_driven_path_runs_from_the_engine_to_the_driven_wheels():
    # compact-fwd in 3rd: the engine through the isolator, the 3rd-gear pair, the final drive
    # and both half shafts to the front wheels; not the idle gears, the rear wheels, the
    # drags, the mounts or the housing.
    from torsionkit.reports.driven_path import driven_path
    from torsionkit.toolkit import assemble, read_model
    from torsionkit.toolkit.describe import drivetrain_summary

    path = driven_path(drivetrain_summary(assemble(read_model("compact-fwd"), 3, None)))
    assert path.columns[0] == ("engine",)
    assert path.columns[-1] == ("vehicle",)
    assert ("side_left", "side_right") in path.columns
    assert ("wheel_front_left", "wheel_front_right") in path.columns
    assert set(path.dofs).isdisjoint(
        {"gear1.free", "gear2.free", "gear4.free", "wheel_rear_left", "housing"}
    )
    compliant = [link.name for link in path.links if link.compliant]
    assert compliant == [
        "isolator",
        "gear3.mesh",
        "final_drive",
        "halfshaft_left",
        "halfshaft_right",
    ]
    # rear-wheel drive: the propshaft, the axle, both half shafts and the rear wheels
    rwd = driven_path(_rwd_summary())
    names = [link.name for link in rwd.links if link.compliant]
    assert names == [
        "isolator",
        "constant_mesh",
        "gear4.mesh",
        "propshaft",
        "axle",
        "halfshaft_left",
        "halfshaft_right",
    ]
    assert ("wheel_rear_left", "wheel_rear_right") in rwd.columns
    assert "wheel_front_left" not in rwd.dofs
    # the bundled rear-wheel-drive sedan, its housing and vehicle renamed: the path still runs
    # from the engine to the vehicle through the propshaft to the rear wheels
    import tomllib

    from torsionkit.datasets import BUNDLED
    from torsionkit.toolkit.modelfile import model_from_dict

    data = tomllib.loads(BUNDLED["rwd-sedan-i6d"].file.read_text(encoding="utf-8"))
    for c in data["component"]:
        if c["name"] == "housing":
            c["name"] = "powertrain"
        elif c["name"] == "vehicle":
            c["name"] = "car"
        elif c.get("relative_to") == "housing":
            c["relative_to"] = "powertrain"
    sedan = driven_path(drivetrain_summary(assemble(model_from_dict(data, "sedan"), 3, None)))
    assert sedan.columns[0] == ("engine",)
    assert sedan.columns[-1] == ("car",)
    assert {"propshaft_centre", "pinion", "wheel_rear_left", "wheel_rear_right"} <= set(sedan.dofs)
    assert set(sedan.dofs).isdisjoint({"wheel_front_left", "powertrain", "axle_carrier"})
    # a chain without a vehicle: engine end to the far end
    chain = driven_path(drivetrain_summary(assemble(read_model("mwm-6cyl"), None, None)))
    assert chain.dofs[0] == "gear_train"
    assert chain.dofs[-1] == "flywheel"
    assert len(chain.links) == 8


def test_the_report_shows_the_driven_path_stop_contact_and_the_single_run_caveat(built):
    import json

    _, out, _ = built
    topology = pd.read_csv(out / "data" / "figure-topology.csv")
    assert {"halfshaft_left", "halfshaft_right", "final_drive"} <= set(topology["link"])
    assert not topology[["upstream", "downstream"]].isin(["wheel_rear_left"]).any().any()
    page = (out / "report.html").read_text(encoding="utf-8")
    verdict = page[page.index('<section id="verdict"') : page.index("</section>")]
    # one run per maneuver (fast settings): the rattle comparison says it has no spread
    assert "(one run: no spread)" in verdict
    assert "Caveat: rattle of the 2nd-gear mesh rests on a single simulated run" in verdict
    # stop contact: every sweep and run checked, each stop reported (the isolator stays off
    # its stops in this study)
    summary = json.loads((out / "summary.json").read_text())
    for v in summary["variants"]:
        stops = v["stop_contact"]
        assert set(stops["harmonic_balance"]) >= {"drive-3"}
        assert set(stops["simulations"]) == {"coast-idle-3"}
        assert stops["reached"] == []
        assert stops["simulations"]["coast-idle-3"]["isolator"]["impacts"] == 0
    assert "Stop contact: isolator stays off their stops" not in verdict
    assert (
        "Stop contact: isolator stays off its stops" in verdict or "table-stop-contact" in verdict
    )


def _six_cylinder_models(folder: Path) -> None:
    """Write compact-fwd and its modified isolator with an inline six beside the study."""
    from torsionkit.datasets import BUNDLED

    for name in ("compact-fwd", "compact-fwd-modified"):
        text = BUNDLED[name].file.read_text(encoding="utf-8")
        text = re.sub(r"^cylinders = 4$", "cylinders = 6", text, flags=re.M)
        text = re.sub(
            r"^firing_order = \[1, 3, 4, 2\]", "firing_order = [1, 5, 3, 6, 2, 4]", text, flags=re.M
        )
        text = re.sub(rf'^name = "{name}"$', f'name = "{name}-i6"', text, count=1, flags=re.M)
        assert "cylinders = 6" in text
        (folder / f"{name}-i6.toml").write_text(text, encoding="utf-8")


@pytest.fixture(scope="module")
def inline_six(tmp_path_factory):
    folder = tmp_path_factory.mktemp("i6")
    _six_cylinder_models(folder)
    study = folder / "study.toml"
    study.write_text((STUDIES / "six-cylinder-study.toml").read_text(encoding="utf-8"))
    _report(study, folder / "out")
    return folder / "out"


def test_an_inline_six_report_draws_its_orders_and_names_the_missed_target(inline_six):
    import json

    out = inline_six
    # every order figure draws the engine's excited orders (3 and 6), not 2 and 4
    curves = pd.read_csv(out / "data" / "figure-orders-drive-3.csv")["curve"].unique()
    assert sorted(curves) == sorted(f"{v} order {k}" for v in ("i6", "i6-modified") for k in (3, 6))
    hb_figures = sorted(p.stem for p in (out / "figures").glob("hb-*.svg"))
    assert hb_figures == ["hb-drive-3-order-3", "hb-drive-3-order-6"]
    campbell = (out / "figures" / "campbell-i6.svg").read_text(encoding="utf-8")
    assert re.findall(r'<g id="order-([\d.]+)"', campbell)[:2] == ["3", "6"]
    # the cover names the missed target, its value, its maximum and its margin
    summary = json.loads((out / "summary.json").read_text())
    page = (out / "report.html").read_text(encoding="utf-8")
    for v in summary["variants"]:
        (t,) = v["targets"]
        assert not t["passed"]
        assert t["margin"] == pytest.approx(t["value_si"] / t["limit_si"] - 1.0, rel=1e-12)
        value = f"{t['value_si'] * 30 / np.pi:.4g}"
        line = (
            f"{v['name']}: order-3 input-shaft speed in drive is {value} rpm against a maximum "
            f"of 30 rpm ({t['margin']:+.1%})"
        )
        assert html_lib.escape(line) in page or line in page
        short = f"{v['name']}: order-3 input-shaft speed in drive {value} rpm over 30 rpm"
        assert f"{short} ({t['margin']:+.1%})" in page  # the verdict line
    assert unheld(prose(page), held_values(out)) == []
