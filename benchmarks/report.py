"""Design-review report speed: the demo report of the bundled study and its PDF step.

For this tree's code and, with ``--base SRC`` (a source folder of the previous commit, e.g.
``git archive HEAD~1 src | tar -x -C /tmp/reportbase``), for that code in the same run:

1. ``torsionkit report compact-fwd-study --workers 2`` as a process of its own, each tree with
   its own toolkit cache folder warmed by a first run: wall time, CPU time of the process and
   its workers, and the report's own timings (analyses, sections, HTML, PDF).
2. The PDF step alone on the same page (the report written by this tree, without scripts):
   CPU time, best of ``--repeats``, each tree rendering it as its ``write_report`` does (this
   tree: the figures' JPEGs written beside the page; a tree without them: the figures' SVG).

The machine may be shared: CPU times and the base/this ratios are the figures to read. Targets:
the report under 45 s on 2 cores, the PDF step under 5 s.

    python benchmarks/report.py --base /tmp/reportbase/src
"""

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1] / "src"

REPORT = [sys.executable, "-m", "torsionkit", "report", "compact-fwd-study", "--workers", "2"]
REPORT += ["--quiet"]

PDF_STEP = """
import inspect, re, sys, time
from pathlib import Path
from torsionkit.reports import render
page = Path(sys.argv[1])
html = page.read_text(encoding="utf-8")
html = re.sub(r"<script\\b.*?</script>", "", html, flags=re.S)
html = html.replace('<div class="interactive" hidden></div>', "")
source = getattr(render, "pdf_source", lambda page: page)  # as write_report renders it
if len(inspect.signature(source).parameters) > 1:  # the figures' JPEGs beside the page
    images = {p.stem: p.read_bytes() for p in (page.parent / "figures").glob("*.jpg")}
    source = lambda page, source=source: source(page, images)
render.render_pdf(source(html))  # load WeasyPrint and its fonts once
best = float("inf")
for _ in range(int(sys.argv[2])):
    t0 = time.process_time()
    render.render_pdf(source(html))
    best = min(best, time.process_time() - t0)
print(best)
"""


def _env(src: Path, cache: Path) -> dict:
    return {
        **os.environ,
        "PYTHONPATH": str(src),
        "TORSIONKIT_CACHE": str(cache),
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
    }


def report(src: Path, cache: Path, out: Path) -> dict:
    """Run the demo report in a process; return its wall and CPU time and its timings."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [*REPORT, "-o", str(out)],
        env=_env(src, cache),
        check=True,
        capture_output=True,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    timings = json.loads((out / "timings.json").read_text(encoding="utf-8"))
    return {"wall": wall, "cpu": cpu, **timings}


def pdf_step(src: Path, cache: Path, page: Path, repeats: int) -> float:
    """CPU time of the PDF step on ``page`` with the code of ``src``, best of ``repeats``. [s]"""
    done = subprocess.run(
        [sys.executable, "-c", PDF_STEP, str(page), str(repeats)],
        env=_env(src, cache),
        check=True,
        capture_output=True,
        text=True,
    )
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", type=Path, help="source folder of the previous commit")
    parser.add_argument("--repeats", type=int, default=3, help="PDF-step repeats")
    parser.add_argument(
        "--page", type=Path, help="the PDF step only, on this report.html (no report run)"
    )
    args = parser.parse_args()
    trees = {"this tree": HERE}
    if args.base is not None:
        trees["base"] = args.base
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        caches = {name: scratch / re.sub(r"\W", "-", name) for name in trees}
        runs = {}
        page = args.page
        if page is None:
            for name, src in trees.items():  # warm each cache (kernels, controller maps)
                report(src, caches[name], scratch / f"warm-{caches[name].name}")
            for name, src in trees.items():
                runs[name] = report(src, caches[name], scratch / f"run-{caches[name].name}")
            page = scratch / "run-this-tree" / "report.html"
        pdf = {name: pdf_step(src, caches[name], page, args.repeats) for name, src in trees.items()}
    ratio = len(trees) > 1
    header = "".join(f"{name:>12}" for name in trees)
    if runs:
        _print_runs(runs, trees, header, ratio)
    else:
        print(f"{'':<28}{header}" + ("   base/this" if ratio else ""))
    cells = "".join(f"{pdf[name]:12.2f}" for name in trees)
    if ratio:
        cells += f"{pdf['base'] / pdf['this tree']:12.2f}"
    print(f"  {'PDF step alone (CPU)':<26}{cells}   (best of {args.repeats}; target < 5 s)")


def _print_runs(runs: dict, trees: dict, header: str, ratio: bool) -> None:
    print("torsionkit report compact-fwd-study --workers 2 (warm caches) [s]")
    rows = [
        ("wall", lambda r: r["wall"]),
        ("CPU, process and workers", lambda r: r["cpu"]),
        ("analyses (wall)", lambda r: r["analyses_s"]),
        ("figures and tables (wall)", lambda r: r["figures_and_tables_s"]),
        ("HTML (wall)", lambda r: r["html_s"]),
        ("PDF (wall)", lambda r: r["pdf_s"]),
    ]
    print(f"{'':<28}{header}" + ("   base/this" if ratio else ""))
    for label, value in rows:
        cells = "".join(f"{value(runs[name]):12.2f}" for name in trees)
        if ratio:
            cells += f"{value(runs['base']) / value(runs['this tree']):12.2f}"
        print(f"  {label:<26}{cells}")


if __name__ == "__main__":
    main()
