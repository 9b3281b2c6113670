"""Command-line verbs on study files: ``report``, ``screen`` and ``sweep``."""

from __future__ import annotations

import math
import time
from pathlib import Path

from torsionkit.errors import ConfigurationError

EXIT_OK = 0
RPM = math.pi / 30


def _study_arguments(p) -> None:
    """Arguments of ``report`` and ``screen`` (one pipeline)."""
    p.add_argument("study", help="study file (TOML) or bundled study name")
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--workers", type=int, default=2, help="processes for the slow analyses")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    p.add_argument(
        "--fast",
        action="store_true",
        help="fast settings: 0.6 s maneuvers, one run per ensemble, 8 HB harmonics and points",
    )
    p.set_defaults(run=run_report)


def add_verbs(verbs) -> None:
    """Add ``report``, ``screen`` and ``sweep`` to the sub-parsers ``verbs``."""
    p = verbs.add_parser(
        "report",
        help="run a study and write its design-review report (HTML and PDF)",
        description="Run every analysis of a study file for each variant and write "
        "report.html, report.pdf, figures/, data/ (CSV of every number), summary.json and "
        "timings.json into the output folder, atomically.",
        epilog="example:\n  torsionkit report compact-fwd-study -o out/report",
    )
    _study_arguments(p)

    p = verbs.add_parser(
        "screen",
        help="screen a study's designs: linear → flagged → harmonic balance → time domain → "
        "rattle → verdict → report",
        description="The main job: every variant over the study's operating grid and maneuvers; "
        "writes the report and summary.json (verdict per variant and target, flagged list).",
        epilog="example:\n  torsionkit screen compact-fwd-study -o out/screen",
    )
    _study_arguments(p)

    p = verbs.add_parser(
        "sweep",
        help="sweep or design of experiments over a variant's parameters (checkpointed)",
        description="Run the study's [sweep]: every case screened linearly and by harmonic "
        "balance at the sweep's points. Each finished case is checkpointed in OUT/cases/; "
        "rerunning the same command resumes. Writes results.parquet/.csv, sensitivity.csv "
        "and sweep.json.",
        epilog="example:\n  torsionkit sweep compact-fwd-study --samples 200 -o out/sweep",
    )
    p.add_argument("study", help="study file (TOML) or bundled study name")
    p.add_argument("-o", "--output", required=True, help="output folder (resumed if it exists)")
    p.add_argument("--samples", type=int, help="cases (lhs, monte-carlo); default the study's")
    p.add_argument(
        "--restart",
        action="store_true",
        help="discard the output folder's checkpoints (else a folder of other settings is refused)",
    )
    p.add_argument("--workers", type=int, default=2, help="worker processes")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--dask", choices=["local"], help="run on a dask LocalCluster")
    group.add_argument("--scheduler", help="run on a dask scheduler, e.g. tcp://HOST:8786")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run_sweep_cli)


def study_summary(result) -> dict:
    """JSON-ready verdict per variant and target, the flagged list and the design comparison."""
    return result.to_dict()


def run_report(args) -> int:
    """Run ``torsionkit report``."""
    # deferred: threadpoolctl loads with the study verbs only; --version starts without it
    from threadpoolctl import threadpool_limits

    # deferred: the analyses load numba, scipy and python-control, the reports matplotlib
    from torsionkit.reports.render import write_report
    from torsionkit.reports.review import build_report
    from torsionkit.studies.runner import run_study
    from torsionkit.studies.study import fast_settings, read_study
    from torsionkit.toolkit.outputs import prepare_folder

    if args.workers < 1:
        raise ConfigurationError(f"--workers must be ≥ 1 (got {args.workers})")
    prepare_folder(args.output, "-o")  # before the analyses: not a file, a writable parent
    t0 = time.perf_counter()
    study, folder = read_study(args.study)
    if args.fast:
        study = fast_settings(study)
    say = (lambda text: None) if args.quiet else (lambda text: print(f"  {text}", flush=True))
    with threadpool_limits(1):
        result = run_study(study, folder, workers=args.workers, progress=say)
        t1 = time.perf_counter()
        # the inputs only (the output folder does not change the content)
        command = f"torsionkit {args.verb} {args.study} --workers {args.workers}" + (
            " --fast" if args.fast else ""
        )
        report = build_report(result, command=command)
        t2 = time.perf_counter()
        summary = study_summary(result)

        def timings(seconds: dict) -> dict:
            return {
                "analyses_s": t1 - t0,
                "sections_s": {s.id: s.seconds for s in report.sections},
                "figures_and_tables_s": t2 - t1,
                "html_s": seconds["html"],
                "pdf_s": seconds["pdf"],
                "total_s": time.perf_counter() - t0,
                "per_variant_s": {v.variant.name: v.timings for v in result.variants},
            }

        seconds = write_report(report, Path(args.output), summary, timings=timings)
    total = time.perf_counter() - t0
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


def run_sweep_cli(args) -> int:
    """Run ``torsionkit sweep``."""
    # deferred: threadpoolctl loads with the study verbs only; --version starts without it
    from threadpoolctl import threadpool_limits

    # deferred: the sweeps load pandas, scipy and the toolkit; --version starts without them
    from torsionkit.studies import sweep as sw
    from torsionkit.studies.study import read_study, resolve
    from torsionkit.toolkit.outputs import prepare_folder

    prepare_folder(args.output, "-o")  # a checkpoint folder (resumed), not a file

    if args.workers < 1:
        raise ConfigurationError(f"--workers must be ≥ 1 (got {args.workers})")
    if args.samples is not None and args.samples < 1:
        raise ConfigurationError(f"--samples must be ≥ 1 (got {args.samples})")
    study, folder = read_study(args.study)
    if study.sweep is None:
        raise ConfigurationError(f"{args.study}: the study has no [sweep] table")
    spec_sweep = study.sweep
    base = study.variant_named(spec_sweep.base)
    table = sw.design(spec_sweep, args.samples)
    units = sw.units_of(spec_sweep)
    points = tuple(
        (f"{p.op}@{p.speed / RPM:.0f}rpm/o{p.order:g}", p.op, p.speed, p.order, p.output)
        for p in spec_sweep.point
    )
    spec = sw.CaseSpec(resolve(base.model, folder), points, spec_sweep.harmonics, study.mounts)
    executor = "dask-local" if args.dask == "local" else "process"
    t0 = time.perf_counter()
    try:
        with threadpool_limits(1):
            results = sw.run_sweep(
                spec,
                table,
                units,
                dict(base.overrides),
                Path(args.output),
                workers=args.workers,
                executor=executor,
                scheduler=args.scheduler,
                progress=not args.no_progress,
                restart=args.restart,
            )
    except ValueError as exc:
        raise ConfigurationError(str(exc)) from None
    wall = time.perf_counter() - t0
    parameters = list(table.columns)
    sens = sw.sensitivity(results, parameters)
    failed = results[results["error"] != ""]
    meta = {
        "study": study.name,
        "base": base.name,
        "method": spec_sweep.method,
        "seed": spec_sweep.seed,
        "cases": len(results),
        "failed": len(failed),
        "failures": [{"case": int(i), "error": str(r["error"])} for i, r in failed.iterrows()],
        "parameters": {p: units[p] for p in parameters},
        "points": [[p[0], p[1], p[2] / RPM, p[3], p[4]] for p in points],
        "wall_time_s": wall,
        "workers": args.workers,
        "executor": args.scheduler or executor,
    }
    sw.write_results(Path(args.output), results, sens, meta)
    print(
        f"{study.name}: {len(results)} cases of {base.name} ({spec_sweep.method}), "
        f"{len(failed)} failed, {wall:.1f} s"
    )
    for metric in [c for c in results.columns if c.endswith("hb_rad_s")]:
        values = results[metric][results["error"] == ""] / RPM
        if len(values):
            print(f"  {metric:<40} {values.min():.4g} .. {values.max():.4g} rpm (0-peak)")
    if not sens.empty:
        top = sens.reindex(sens["src"].abs().sort_values(ascending=False).index).head(6)
        print("  strongest sensitivities (standardized regression coefficient, Spearman):")
        for r in top.itertuples():
            print(f"    {r.metric:<40} ← {r.parameter}: {r.src:+.3f}, {r.spearman:+.3f}")
    print(f"written: {args.output}/results.parquet, results.csv, sensitivity.csv, sweep.json")
    return EXIT_OK
