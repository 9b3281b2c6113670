"""Command-line verbs on study files: ``report``."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

EXIT_OK = 0
RPM = math.pi / 30


def add_verbs(verbs) -> None:
    """Add ``report`` to the sub-parsers ``verbs``."""
    p = verbs.add_parser(
        "report",
        help="run a study and write its design-review report (HTML and PDF)",
        description="Run every analysis of a study file for each variant and write "
        "report.html, report.pdf, figures/, data/ (CSV of every number), summary.json and "
        "timings.json into the output folder, atomically.",
        epilog="example: torsionkit report compact-fwd-study -o out/report",
    )
    p.add_argument("study", help="study file (TOML) or bundled study name")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--workers", type=int, default=2, help="processes for the slow analyses")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    p.set_defaults(run=run_report)


def study_summary(result) -> dict:
    """JSON-ready verdict per variant and target, and the flagged list."""
    return {
        "study": result.study.name,
        "passed": all(v.passed for v in result.variants),
        "variants": [
            {
                "name": v.variant.name,
                "model": v.model.name,
                "passed": v.passed,
                "targets": [
                    {
                        "name": t.target.name,
                        "metric": t.target.metric,
                        "value_si": t.value,
                        "limit_si": t.limit,
                        "where": t.where,
                        "passed": t.passed,
                    }
                    for t in v.targets
                ],
                "flagged": [
                    {
                        "gear": str(r.gear),
                        "condition": r.condition,
                        "order": float(r.order),
                        "rpm": float(r.rpm),
                        "frequency_hz": float(r.frequency_hz),
                        "why": r.why,
                    }
                    for r in v.flagged.itertuples()
                ],
                "validations": [
                    {"test": Path(val.test).name, "passed": val.passed} for val in v.validations
                ],
            }
            for v in result.variants
        ],
    }


def run_report(args) -> int:
    """Run ``torsionkit report``."""
    from threadpoolctl import threadpool_limits

    from torsionkit.errors import ConfigurationError
    from torsionkit.reports.render import write_report
    from torsionkit.reports.review import build_report
    from torsionkit.toolkit.study import read_study
    from torsionkit.toolkit.study_run import run_study

    if args.workers < 1:
        raise ConfigurationError(f"--workers must be ≥ 1 (got {args.workers})")
    t0 = time.perf_counter()
    study, folder = read_study(args.study)
    say = (lambda text: None) if args.quiet else (lambda text: print(f"  {text}", flush=True))
    with threadpool_limits(1):
        result = run_study(study, folder, workers=args.workers, progress=say)
        t1 = time.perf_counter()
        # the inputs only (the output folder does not change the content)
        command = f"torsionkit report {args.study} --workers {args.workers}"
        report = build_report(result, command=command)
        t2 = time.perf_counter()
        summary = study_summary(result)
        seconds = write_report(report, Path(args.output), summary)
    total = time.perf_counter() - t0
    timings = {
        "analyses_s": t1 - t0,
        "sections_s": {s.id: s.seconds for s in report.sections},
        "figures_and_tables_s": t2 - t1,
        "html_s": seconds["html"],
        "pdf_s": seconds["pdf"],
        "total_s": total,
        "per_variant_s": {v.variant.name: v.timings for v in result.variants},
    }
    (Path(args.output) / "timings.json").write_text(json.dumps(timings, indent=2), "utf-8")
    print(f"{study.name}: {report.verdict}")
    for v in summary["variants"]:
        for t in v["targets"]:
            mark = "met    " if t["passed"] else "NOT met"
            print(f"  {v['name']:<12} {mark} {t['name']} ({t['where']})")
    if not args.quiet:
        print("time per section [s]:")
        for s in report.sections:
            print(f"  {s.id:<28} {s.seconds:6.2f}")
    print(
        f"analyses {t1 - t0:.1f} s, sections {t2 - t1:.1f} s, HTML {seconds['html']:.1f} s, "
        f"PDF {seconds['pdf']:.1f} s; total {total:.1f} s"
    )
    print(f"written: {args.output}/report.html, report.pdf, figures/, data/, summary.json")
    return EXIT_OK
