"""Command-line verbs on test data: ``validate``, ``identify-isolator`` and ``orders --test``."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from torsionkit.cli.arguments import parse_orders
from torsionkit.cli.outputs import write_output
from torsionkit.errors import ConfigurationError

EXIT_OK, EXIT_FAILED = 0, 3
RPM = math.pi / 30


def add_reader_options(p) -> None:
    """Add the test-data reader's options (see :data:`torsionkit.datasets.readers.OPTIONS`)."""
    group = p.add_argument_group("reading the test data (default: detected)")
    group.add_argument("--encoding", help="CSV text encoding, e.g. utf-8, cp1252, latin-1")
    group.add_argument("--decimal", help="CSV decimal separator: '.' or ','")
    group.add_argument("--thousands", help="CSV thousands separator, e.g. '.' or ' '")
    group.add_argument("--group", help="TDMS group to read (default: the first with channels)")


def reader_options(args) -> dict:
    """Return the reader options given on the command line (the others stay detected)."""
    return {
        key: getattr(args, key)
        for key in ("encoding", "decimal", "thousands", "group")
        if getattr(args, key, None) is not None
    }


def add_cycle_windows(p) -> None:
    """Add ``--cycle-windows``: order tracking over engine cycles (two revolutions)."""
    p.add_argument(
        "--cycle-windows",
        dest="cycle_windows",
        action="store_true",
        help="track every order over engine cycles (two revolutions): half orders from "
        "cylinder differences then do not leak into the integer orders",
    )


def add_verbs(verbs) -> None:
    """Add ``validate`` and ``identify-isolator`` to the sub-parsers ``verbs``."""
    p = verbs.add_parser(
        "validate",
        help="validate a model against a test-data file: metrics, pass/fail, overlays",
        description="Compare the model with test data (time history, order cut, torsion curve "
        "or FRF; CSV, MDF4, TDMS or UFF 58). Exit 0 when every metric is within its tolerance, "
        "3 when one is not, 2 on bad input.",
        epilog="example:\n  torsionkit validate compact-fwd --test compact-fwd-runup-3 -o val/",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument("--test", required=True, help="test-data file or bundled test-data name")
    p.add_argument("--orders", help="comma-separated engine orders (time histories; default 2,4)")
    p.add_argument(
        "--tol",
        action="append",
        metavar="KEY=VALUE",
        help="tolerance, e.g. amplitude_db=3, peak_speed='50 rpm' (repeatable)",
    )
    p.add_argument("--mounts", choices=["fixed", "flexible"], help="housing mounting")
    p.add_argument("-o", "--output", help="folder for metrics.csv, summary.json, overlays, figure")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    add_cycle_windows(p)
    add_reader_options(p)
    p.set_defaults(run=run_validate)

    p = verbs.add_parser(
        "identify-isolator",
        help="identify isolator stages, engagement angles and hysteresis from a torsion curve",
        description="Convex identification (cvxpy) of the per-stage stiffness, engagement angles "
        "and loop widths from a quasi-static torsion curve; prints the result and writes it as a "
        "model-file isolator block.",
        epilog="example:\n  torsionkit identify-isolator compact-fwd-torsion-curve -o iso.toml",
    )
    p.add_argument("curve", help="torsion-curve file (angle, torque, branch) or bundled name")
    p.add_argument("--grid", default="0.1 deg", help="spacing of candidate angles (unit string)")
    p.add_argument("--sparsity", type=float, default=0.002, help="group-lasso weight [-]")
    p.add_argument("--name", default="isolator", help="element name in the block")
    p.add_argument("--upstream", default="clutch_disc", help="upstream inertia name")
    p.add_argument("--downstream", default="hub", help="downstream inertia name")
    p.add_argument("-o", "--output", help="write the model-file block (TOML)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    add_reader_options(p)
    p.set_defaults(run=run_identify)


def _print_json(data) -> None:
    print(json.dumps(data, indent=2, allow_nan=False, default=_plain))


def _plain(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def run_validate(args) -> int:
    """Run ``torsionkit validate``."""
    # deferred: test-data readers and validation load pandas, scipy; other verbs start without them
    from torsionkit.datasets.bundled_tests import resolve_test_data
    from torsionkit.datasets.readers import read_test_data
    from torsionkit.datasets.validation import Tolerances, validate
    from torsionkit.toolkit.modelfile import read_model, resolve_model_path
    from torsionkit.toolkit.outputs import prepare_folder

    try:
        tolerances = Tolerances.parse(args.tol)
    except ConfigurationError as exc:
        raise ConfigurationError(f"--tol: {exc}") from None
    orders = parse_orders(args.orders)
    if args.output:
        prepare_folder(args.output, "-o")  # before the run: not a file, a writable parent
    model = read_model(args.model)
    data = read_test_data(resolve_test_data(args.test), **reader_options(args))
    result = validate(
        model,
        data,
        orders=orders,
        tolerances=tolerances,
        mounts=args.mounts,
        model_folder=resolve_model_path(args.model).parent,
        cycle_windows=args.cycle_windows,
    )
    if args.output:
        write_validation(result, Path(args.output))
    if args.json:
        _print_json(result.to_dict())
    else:
        verdict = "PASS" if result.passed else "FAIL"
        print(f"{model.name} vs {data.source} ({data.kind}): {verdict}")
        for m in result.metrics:
            mark = "ok  " if m.passed else "FAIL"
            print(
                f"  {mark} {m.item:<30} {m.metric:<15} {m.value:>10.4g} {m.unit:<4} "
                f"(tolerance {m.tolerance:.4g})"
            )
        for note in result.notes:
            print(f"  note: {note}")
        if args.output:
            print(f"  written: {args.output}")
    return EXIT_OK if result.passed else EXIT_FAILED


def write_validation(result, folder: Path) -> Path:
    """Write metrics.csv, summary.json, overlays.csv and validation.png to ``folder`` atomically."""
    # deferred: matplotlib and pandas load only to write a validation
    import matplotlib
    import pandas as pd

    # deferred: the model files load pydantic, pint and scipy; --version starts without them
    from torsionkit.toolkit.outputs import atomic_folder

    matplotlib.use("Agg")
    with atomic_folder(folder) as tmp:
        result.to_dataframe().to_csv(tmp / "metrics.csv", index=False)
        (tmp / "summary.json").write_text(
            json.dumps(result.to_dict(), indent=2, allow_nan=False), encoding="utf-8"
        )
        rows = []
        for ov in result.overlays:
            for who, x, y in (("test", ov.x_test, ov.y_test), ("model", ov.x_model, ov.y_model)):
                rows.append(pd.DataFrame({"curve": ov.name, "source": who, "x_si": x, "y_si": y}))
        if rows:
            pd.concat(rows, ignore_index=True).to_csv(tmp / "overlays.csv", index=False)
        fig = result.plot()
        fig.savefig(tmp / "validation.png", dpi=110)
        # deferred: pyplot loads after matplotlib.use("Agg") has chosen its backend
        import matplotlib.pyplot as plt

        plt.close(fig)
    return folder


def run_identify(args) -> int:
    """Run ``torsionkit identify-isolator``."""
    # deferred: the identification loads scipy, pandas and pint; other verbs start without them
    from torsionkit.datasets.bundled_tests import resolve_test_data
    from torsionkit.datasets.identification import identify_isolator
    from torsionkit.datasets.readers import read_test_data
    from torsionkit.toolkit import units
    from torsionkit.toolkit.outputs import write_text_atomic

    try:
        grid = units.to_si(args.grid, "angle")
    except Exception as exc:
        raise ConfigurationError(f"--grid: {exc}") from None
    if not grid > 0:
        raise ConfigurationError(f"--grid must be positive (got {args.grid!r})")
    data = read_test_data(resolve_test_data(args.curve), **reader_options(args))
    fit = identify_isolator(data, grid=grid, sparsity=args.sparsity)
    block = fit.to_toml(args.name, args.upstream, args.downstream)
    if args.output:
        write_text_atomic(Path(args.output), block)
    if args.json:
        _print_json(fit.to_dict())
        return EXIT_OK
    print(f"{data.source}: isolator identified from {fit.angle.size} samples")
    print(f"  {'side':<6} {'angle [deg]':>12} {'stiffness [N*m/deg]':>20} {'loop width [N*m]':>17}")
    for s in fit.stages:
        print(
            f"  {s.side:<6} {math.degrees(s.angle):>12.4f} {s.stiffness * math.pi / 180:>20.5g} "
            f"{s.hysteresis:>17.4g}"
        )
    for side, angle, found in (
        ("drive", fit.stop_drive, fit.stops_identified[0]),
        ("coast", fit.stop_coast, fit.stops_identified[1]),
    ):
        what = "identified" if found else "not in the data, placed beyond it"
        print(f"  stop {side}: {math.degrees(angle):.4f} deg ({what})")
    print("  residual RMS: " + ", ".join(f"{k} {v:.4g} N*m" for k, v in fit.residual_rms.items()))
    for note in fit.notes:
        print(f"  note: {note}")
    if args.output:
        print(f"  written: {args.output}")
    else:
        sys.stdout.write("\n" + block)
    return EXIT_OK


def run_orders_test(args) -> int:
    """Run ``torsionkit orders --test FILE``: order analysis of a measurement alone."""
    # deferred: numpy and pandas load with this verb only; --version starts without them
    import numpy as np
    import pandas as pd

    # deferred: the order tracking loads scipy and pandas; other verbs start without them
    from torsionkit.datasets.analysis import measured_orders
    from torsionkit.datasets.bundled_tests import resolve_test_data
    from torsionkit.datasets.readers import read_test_data
    from torsionkit.nonlinear.signals.order_tracking import FROM_PEAK

    if args.convention not in FROM_PEAK:
        raise ConfigurationError(f"--convention: one of {list(FROM_PEAK)}")
    orders = parse_orders(args.orders) or (2.0, 4.0)
    data = read_test_data(resolve_test_data(args.test), **reader_options(args))
    analysis = measured_orders(
        data,
        orders,
        signals=tuple(args.response) if args.response else None,
        cycle_windows=args.cycle_windows,
    )
    cuts = analysis.cuts(convention=args.convention)
    table = pd.concat([c.to_dataframe() for c in cuts], ignore_index=True)
    table["convention"] = args.convention
    if args.output_file:
        write_output(args.output_file, table.to_csv(index=False))
    if args.json:
        _print_json(
            {
                "test": data.source,
                "synthetic": data.synthetic,
                "reference": analysis.reference,
                "amplitude_convention": args.convention,
                "cuts": [
                    {
                        "signal": c.signal,
                        "order": c.order,
                        "unit": c.unit,
                        "rpm": (c.speed / RPM).tolist(),
                        "amplitude": c.amplitude.tolist(),
                    }
                    for c in cuts
                ],
                "notes": analysis.notes,
            }
        )
        return EXIT_OK
    label = " (synthetic data)" if data.synthetic else ""
    print(
        f"{data.source}{label}: order analysis, {args.convention} amplitudes, crank angle from "
        f"{analysis.reference}"
    )
    for c in cuts:
        speed, amp = c.peak()
        lo, hi = np.min(c.speed) / RPM, np.max(c.speed) / RPM
        print(
            f"  {c.signal:<22} order {c.order:<4g} {lo:.0f}-{hi:.0f} rpm: largest {amp:.4g} "
            f"{c.unit} at {speed / RPM:.0f} rpm"
        )
    for note in analysis.notes:
        print(f"  note: {note}")
    return EXIT_OK
