"""The ``torsionkit`` command line: each verb wraps the same functions as the Python API.

Errors caused by input print one clear message and exit with status 2, without a traceback
(``--debug`` shows it). Machine-readable output comes with ``--json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import textwrap
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

import torsionkit
from torsionkit.cli import study as cli_study
from torsionkit.cli import testdata as cli_testdata
from torsionkit.cli.arguments import Renamed, maneuver_reference, parse_orders
from torsionkit.cli.arguments import quoted as _quoted
from torsionkit.cli.messages import plausibility_warnings, warning_line
from torsionkit.cli.outputs import table_on_stdout, to_stdout, write_output
from torsionkit.errors import ConfigurationError, ModelError, TorsionkitError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_INCOMPLETE = 0, 1, 2, 3

_EPILOG = """examples:
  torsionkit examples                          list the bundled models
  torsionkit info compact-fwd                  DOFs, elements, parameters in the default gear
  torsionkit info compact-fwd --gear neutral --mounts fixed --json
  torsionkit check my_vehicle.toml compact-fwd every problem of each model, exit 2 if any
  torsionkit engine compact-fwd --rpm 2000 --load 0.5 -o torque.csv
  torsionkit engine-map compact-fwd -o maps.json
  torsionkit modes compact-fwd --op drive-3 --mounts fixed --json
  torsionkit bode compact-fwd --op drive-3 --input engine --response input_shaft -o frf.csv
"""


class _Formatter(argparse.HelpFormatter):
    """Wrap descriptions and examples line by line: an example starts on a line of its own."""

    def _fill_text(self, text, width, indent):
        lines = []
        for line in text.splitlines():
            lead = line[: len(line) - len(line.lstrip())]
            lines.append(
                textwrap.fill(
                    line.strip(),
                    width,
                    initial_indent=indent + lead,
                    subsequent_indent=indent + lead + "    ",
                    break_on_hyphens=False,
                )
                if line.strip()
                else ""
            )
        return "\n".join(lines)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # argparse's own errors: usage + message, exit 2
        self.print_usage(sys.stderr)
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


class _Version(argparse.Action):
    """``--version``: print the installed version (read only when asked) and exit."""

    def __init__(self, option_strings, dest, help=None):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"torsionkit {torsionkit.__version__}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``torsionkit`` command."""
    parser = _Parser(
        prog="torsionkit",
        description="Powertrain torsional vibration toolkit.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action=_Version, help="show program's version number and exit")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)

    p = verbs.add_parser(
        "info",
        help="describe a model: DOFs, elements, constraints, parameters with units",
        description="Describe a model as assembled in one gear and mounting.",
        epilog="example:\n  torsionkit info compact-fwd --gear 3 --mounts flexible",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument("--gear", help="selected gear number or 'neutral' (default: the model's)")
    p.add_argument("--mounts", choices=["fixed", "flexible"], help="housing mounting")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=_run_info)

    p = verbs.add_parser(
        "check",
        help="check models, studies and maneuver files and report every problem found",
        description="Check model files in every gear and mounting, study files with their "
        "models, maneuvers and targets, and maneuver files; exit 2 if any has problems. "
        "Values outside their plausible range are warnings (errors with --strict).",
        epilog="example:\n  torsionkit check compact-fwd my_vehicle.toml my-study.toml --strict",
    )
    p.add_argument(
        "models", nargs="+", help="model, study or maneuver files (TOML) or bundled names"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument(
        "--strict", action="store_true", help="implausible values are errors, not warnings"
    )
    p.set_defaults(run=_run_check)

    p = verbs.add_parser(
        "modes",
        help="natural frequencies, damping, mode shapes and modal energy at an operating point",
        description="Modal analysis of the linearized drivetrain at an operating point.",
        epilog="example:\n  torsionkit modes compact-fwd --op drive-3 --mounts fixed --json",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument(
        "--op",
        help="operating point: idle-neutral, drive-3, coast-3 or "
        "'gear=3,rpm=2000,torque=60' (required when the model has an engine or gearbox)",
    )
    p.add_argument("--mounts", choices=["fixed", "flexible"], help="housing mounting")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument(
        "-o",
        "--output-file",
        "--output",
        dest="output_file",
        help="write the mode table as CSV ('-': standard output)",
    )
    p.set_defaults(run=_run_modes)

    p = verbs.add_parser(
        "bode",
        help="frequency response from an input torque to an output",
        description="Frequency response of the linearized drivetrain (one batched solve).",
        epilog="example:\n  torsionkit bode compact-fwd --op drive-3 --input engine "
        "--response input_shaft --response isolator.torque",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument("--op", help="operating point (see 'modes')")
    p.add_argument("--mounts", choices=["fixed", "flexible"], help="housing mounting")
    p.add_argument("--input", action="append", required=True, help="engine, road, a DOF or element")
    p.add_argument(
        "--response",
        action="append",
        help="a DOF (.angle/.speed/.acceleration) or element (.torque/.angle); repeatable",
    )
    p.add_argument(
        "--output", action=Renamed, dest="response", new="--response", help=argparse.SUPPRESS
    )
    p.add_argument("--fmin", type=float, default=1.0, help="lowest frequency [Hz]")
    p.add_argument("--fmax", type=float, default=1000.0, help="highest frequency [Hz]")
    p.add_argument("--points", type=int, default=400, help="log-spaced frequencies")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("-o", "--output-file", dest="output_file", help="write the response as CSV")
    p.set_defaults(run=_run_bode)

    p = verbs.add_parser(
        "campbell",
        help="Campbell diagram per gear and condition with the table of order crossings",
        description="Natural frequencies vs engine speed, engine-order lines and their crossings.",
        epilog="example:\n  torsionkit campbell compact-fwd --gears 3,neutral --rpm 800:6000:100 "
        "-o crossings.csv",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument("--gears", help="comma-separated gears and/or neutral (default: all)")
    p.add_argument("--rpm", default="800:6000:100", help="START:STOP:COUNT engine speeds [rpm]")
    p.add_argument("--orders", help="comma-separated orders (default: firing order ×1, ×2, ×3)")
    p.add_argument("--half-orders", action="store_true", help="add every half order")
    p.add_argument("--drive-torque", type=float, default=60.0, help="drive condition [N*m]")
    p.add_argument("--coast-torque", type=float, default=-25.0, help="coast condition [N*m]")
    p.add_argument("--mounts", choices=["fixed", "flexible"], help="housing mounting")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("-o", "--output-file", dest="output_file", help="write the crossings as CSV")
    p.set_defaults(run=_run_campbell)

    p = verbs.add_parser(
        "orders",
        help="order response: speed fluctuation and torques per engine order vs engine speed",
        description="Linear order response of a model to the engine's torque harmonics (0-peak "
        "amplitudes), or computed order tracking of a measurement (--test).",
        epilog="examples:\n  torsionkit orders mwm-6cyl --linear --rpm 1000:2600:161 "
        "--response throw6-flywheel --sum\n"
        "  torsionkit orders --test compact-fwd-runup-3 --orders 2,4 -o cuts.csv",
    )
    p.add_argument("model", nargs="?", help="model file (TOML) or bundled name (with --linear)")
    p.add_argument("--linear", action="store_true", help="linear order response of the model")
    p.add_argument(
        "--test",
        help="order analysis of a measurement alone (time history; file or bundled name)",
    )
    p.add_argument(
        "--convention",
        default="peak",
        help="amplitude convention of --test results: peak (0-peak), peak-peak or rms",
    )
    p.add_argument("--op", help="operating point whose gear and torque hold at every speed")
    p.add_argument("--mounts", choices=["fixed", "flexible"], help="housing mounting")
    p.add_argument("--rpm", default="1000:4000:61", help="START:STOP:COUNT engine speeds [rpm]")
    p.add_argument("--orders", help="comma-separated orders (default: all, 0.5 to 12)")
    p.add_argument(
        "--response", action="append", help="DOF or element (default: every DOF); repeatable"
    )
    p.add_argument(
        "--output", action=Renamed, dest="response", new="--response", help=argparse.SUPPRESS
    )
    p.add_argument("--harmonics", help="CSV of one cylinder: order, amplitude [N*m], phase [deg]")
    p.add_argument(
        "--load",
        type=float,
        default=0.5,
        help="engine request 0..1 when no --op gives the torque (engine model)",
    )
    p.add_argument("--sum", action="store_true", help="also report the sum over orders")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("-o", "--output-file", dest="output_file", help="write the long table as CSV")
    cli_testdata.add_cycle_windows(p)
    cli_testdata.add_reader_options(p)
    p.set_defaults(run=_run_orders)

    p = verbs.add_parser(
        "engine",
        help="engine at steady speed and load: torque trace, mean pressures, torque harmonics",
        description="Crank-angle resolved engine at constant speed: torque vs crank angle "
        "(gas, inertia, friction), IMEP/BMEP/FMEP and the torque harmonics per order.",
        epilog="example:\n  torsionkit engine compact-fwd --rpm 2000 --load 0.5 --json",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument("--rpm", type=float, required=True, help="engine speed [rpm]")
    p.add_argument("--load", type=float, default=0.5, help="normalized torque request 0..1")
    p.add_argument("--misfire", help="comma-separated cylinders that do not fire")
    p.add_argument("--ac", action="store_true", help="A/C compressor on")
    p.add_argument("--maps", help="controller maps file (default: built once and cached)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("-o", "--output-file", dest="output_file", help="write the torque trace as CSV")
    p.set_defaults(run=_run_engine)

    p = verbs.add_parser(
        "engine-map",
        help="build the engine controller maps by running the engine model (mapping process)",
        description="Build and store the controller maps: request → manifold pressure, AFR, "
        "combustion phasing, with the brake torque they give.",
        epilog="example:\n  torsionkit engine-map compact-fwd -o maps.json",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument("-o", "--output-file", dest="output_file", help="maps file (JSON)")
    p.add_argument("--json", action="store_true", help="print the maps as JSON")
    p.set_defaults(run=_run_engine_map)

    p = verbs.add_parser(
        "simulate",
        help="time-domain simulation of a maneuver: rattle metrics, signals, summary",
        description="Compiled crank-angle resolved simulation of engine and drivetrain through a "
        "maneuver; writes summary.json, rattle_windows.csv, orders.csv and signals.parquet "
        "(and signals.csv with --csv, signals.mf4 with --mdf) into the output folder.",
        epilog="example:\n  torsionkit simulate compact-fwd --maneuver coast-isc-3 -o run/",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument(
        "--maneuver",
        required=True,
        help="a bundled maneuver (idle-neutral, drive-sweep-3, tip-out-3, coast-isc-3, "
        "coast-idle-3, shift-2-3) or a maneuver file (*.toml: time tables of request, gear, "
        "clutch and speed targets), by its file name or, in the working folder, its name",
    )
    p.add_argument("--duration", type=float, help="override the maneuver's duration [s]")
    p.add_argument("--mounts", choices=["fixed", "flexible"], help="housing mounting")
    p.add_argument("--signals", help="comma-separated DOFs whose speed to store (default: all)")
    p.add_argument(
        "--csv",
        action="store_true",
        help="also write signals.csv (the signals as text, every float64 exactly; more than ten "
        "times the time of signals.parquet to write, twice its size)",
    )
    p.add_argument(
        "--mdf",
        action="store_true",
        help="also write signals.mf4 (ASAM MDF4: the run as test data, readable by validate)",
    )
    p.add_argument(
        "--orders", help="comma-separated engine orders to track on the fly (default: 2,4 for I4)"
    )
    p.add_argument(
        "--order-signals",
        dest="order_signals",
        help="comma-separated signals to track: crank, DOF names (speed), element names (angle); "
        "default: crank and the DOF after the isolator",
    )
    p.add_argument("-o", "--output-dir", dest="output_dir", required=True, help="output folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=_run_simulate)

    p = verbs.add_parser(
        "hb",
        help="harmonic balance per engine order over engine speed, with stability and jumps",
        description="Periodic response of the isolator and the loaded contacts (and, with "
        "--free-gears, the free-gear meshes) to the engine's torque harmonics, continued over "
        "engine speed through turning points; stability by the monodromy (default) or by "
        "Hill's method.",
        epilog="example:\n  torsionkit hb compact-fwd --op coast-3 --rpm 800:3000 --harmonics 32 "
        "--json",
    )
    p.add_argument("model", help="model file (TOML) or bundled name")
    p.add_argument("--op", required=True, help="operating point: gear, engine torque, mounts")
    p.add_argument(
        "--mounts", choices=["fixed", "flexible"], help="housing mounting (overrides the --op's)"
    )
    p.add_argument("--rpm", default="800:4000", help="START:STOP engine speeds [rpm]")
    p.add_argument("--harmonics", type=int, default=32, help="harmonics of the base frequency")
    p.add_argument("--orders", help="comma-separated excitation orders (default: all)")
    p.add_argument(
        "--points",
        type=int,
        default=200,
        help="engine speeds in the sweep, evenly spaced (the continuation adds refinement points "
        "where the branch bends; they are counted, not listed)",
    )
    p.add_argument(
        "--free-gears",
        dest="free_gears",
        action="store_true",
        help="treat the free-gear meshes as nonlinear too (Fourier unknowns; they converge only "
        "where the free gears stay on their flanks)",
    )
    p.add_argument(
        "--rattle",
        action="store_true",
        help="free-gear rattle at every point: each free gear on the sweep's shaft motion, "
        "periodic orbits by shooting with the exact contact law, or the mean of irregular rattle",
    )
    p.add_argument(
        "--rattle-coupling",
        dest="rattle_coupling",
        choices=("two-way", "one-way"),
        default="one-way",
        help="one-way (default): the gears ride on the shafts' motion with the gears held; "
        "two-way: the rattling gears' synchronous mesh torques act back on the shafts (closer "
        "where the rattle is irregular, unreliable where it is periodic: docs)",
    )
    p.add_argument(
        "--rattle-precision",
        dest="rattle_precision",
        type=float,
        default=0.03,
        help="stop averaging an irregular rattle once the mean's standard error is this fraction "
        "of it, after at least 20 periods (default 0.03; 0: all 60 periods)",
    )
    p.add_argument(
        "--no-stability", dest="stability", action="store_false", help="skip the stability"
    )
    p.add_argument(
        "--stability-method",
        dest="stability_method",
        choices=("monodromy", "hill"),
        default="monodromy",
        help="Floquet multipliers by the monodromy of the linearized periodic system (default) "
        "or by Hill's method on 4 harmonics",
    )
    p.add_argument("--dofs", help="comma-separated DOFs whose speed to report (default: engine)")
    p.add_argument(
        "--verify-at",
        dest="verify_at",
        help="comma-separated engine speeds [rpm] at which to verify the HB against the "
        "simulator with its own engine, the speed held on a dyno",
    )
    p.add_argument("-o", "--output-file", dest="output_file", help="write the points as CSV")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=_run_hb)

    cli_testdata.add_verbs(verbs)
    cli_study.add_verbs(verbs)

    p = verbs.add_parser(
        "examples",
        help="list the bundled models and reference cases",
        description="List the bundled models, usable by name wherever a model path is accepted.",
        epilog="example:\n  torsionkit examples --json",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=_run_examples)

    p = verbs.add_parser(
        "schema",
        help="the JSON Schema of model files, for editors",
        description="Print (or write) the JSON Schema of model files: every field with its "
        "kind and SI unit; quantities as SI numbers or strings with a unit.",
        epilog="example:\n  torsionkit schema -o torsionkit-model.schema.json",
    )
    p.add_argument(
        "-o", "--output-file", dest="output_file", help="write the schema ('-': standard output)"
    )
    p.set_defaults(run=_run_schema)

    p = verbs.add_parser(
        "completion",
        help="print a shell completion script (bash or zsh)",
        description="Print a script that completes verbs, options, choices and bundled names.",
        epilog="example:\n  source <(torsionkit completion bash)",
    )
    p.add_argument("shell", choices=["bash", "zsh"], help="the shell")
    p.set_defaults(run=_run_completion)
    return parser


def _print_json(data) -> None:
    print(json.dumps(data, indent=2, allow_nan=False))


def _run_info(args) -> int:
    # deferred: the model files load pydantic, pint and scipy; --version starts without them
    from torsionkit.toolkit.assembly import assemble
    from torsionkit.toolkit.describe import drivetrain_summary, format_summary
    from torsionkit.toolkit.modelfile import read_model

    model = read_model(args.model)
    summary = drivetrain_summary(assemble(model, args.gear, args.mounts, source=args.model))
    if args.json:
        _print_json(summary)
    else:
        print(format_summary(summary))
    return EXIT_OK


def _run_check(args) -> int:
    # deferred: the model files load pydantic, pint and scipy; --version starts without them
    from torsionkit.toolkit.modelfile import read_model_checked, resolve_model_path

    def listed(problems):
        return [
            {"field": p.field, "message": p.message, "value": _jsonable(p.value)} for p in problems
        ]

    results = []
    for name in args.models:
        kind = _file_kind(name)
        if kind != "model":
            results.append(_check_other(name, kind, args.json))
            continue
        try:
            model, found = read_model_checked(name, strict=args.strict)
        except ModelError as exc:
            problems = listed(exc.problems)
            results.append({"model": name, "source": exc.source, "ok": False, "problems": problems})
            if not args.json:
                print(exc.format(), file=sys.stderr)
            continue
        results.append(
            {
                "model": name,
                "name": model.name,
                "ok": True,
                "problems": [],
                "warnings": listed(found),
            }
        )
        if not args.json:
            source = resolve_model_path(name)
            for p in found:
                print(warning_line(str(source), p), file=sys.stderr)
    if args.json:
        _print_json({"ok": all(r["ok"] for r in results), "models": results})
    else:
        for r in results:
            if r["ok"] and "kind" in r:
                print(f"{r['model']}: ok ({r['kind']} {r['name']})")
            elif r["ok"]:
                n = len(r["warnings"])
                note = f"; {n} warning{'s' if n != 1 else ''}" if n else ""
                print(f"{r['model']}: ok ({r['name']}, every gear and mounting{note})")
    return EXIT_OK if all(r["ok"] for r in results) else EXIT_INPUT


def _file_kind(name: str) -> str:
    """Whether ``check`` reads ``name`` as a model, a study or a maneuver file."""
    # deferred: the study files load the toolkit's readers
    from torsionkit.datasets.bundled_studies import bundled_study_path
    from torsionkit.toolkit.modelfile import read_toml

    if bundled_study_path(name) is not None:
        return "study"
    path = Path(name)
    if not path.is_file():
        return "model"
    try:
        data = read_toml(path)
    except ModelError:
        return "model"  # the model reader reports it
    if "variant" in data and "component" not in data:
        return "study"
    if "initial_speed" in data and "component" not in data:
        return "maneuver"
    return "model"


def _check_other(name: str, kind: str, as_json: bool) -> dict:
    """Check a study or maneuver file; return its entry of ``check``'s results."""
    # deferred: studies load the analyses' checks, maneuver files the simulator's tables
    from torsionkit.nonlinear.timedomain.maneuver_file import read_maneuver
    from torsionkit.studies.study import read_study

    try:
        title = read_study(name)[0].name if kind == "study" else read_maneuver(name).name
    except ModelError as exc:
        if not as_json:
            print(exc.format(), file=sys.stderr)
        problems = [
            {"field": p.field, "message": p.message, "value": _jsonable(p.value)}
            for p in exc.problems
        ]
        return {
            "model": name,
            "kind": kind,
            "source": exc.source,
            "ok": False,
            "problems": problems,
        }
    return {"model": name, "kind": kind, "name": title, "ok": True, "problems": [], "warnings": []}


def _jsonable(value):
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else str(value)
    return str(value)


def _linear_model(args):
    # deferred: torsionkit.linear loads python-control and matplotlib; other verbs start without it
    from torsionkit.linear import linearize
    from torsionkit.toolkit.modelfile import read_model

    model = read_model(args.model)
    if args.op is None and _needs_point(model):
        raise ConfigurationError(
            "this model needs an operating point: --op idle-neutral|drive-3|..."
        )
    return linearize(model, args.op, mounts=args.mounts)


def _needs_point(model) -> bool:
    """Whether ``model``'s linearization depends on an operating point (engine, source, gears)."""
    return any(x is not None for x in (model.engine, model.gearbox, model.torque_source))


def _run_modes(args) -> int:
    # deferred: torsionkit.linear loads python-control and matplotlib; other verbs start without it
    from torsionkit.linear import modal_analysis

    result = modal_analysis(_linear_model(args))
    if args.output_file:
        write_output(args.output_file, result.to_dataframe().to_csv(index=False))
    if args.json:
        _print_json(result.to_dict())
        return EXIT_OK
    data = result.to_dict()
    print(
        f"{data['model']}  operating point {data['operating_point']}  gear {data['gear']}  "
        f"mounts {data['mounts']}"
    )
    print(f"{'mode':>4} {'f_n [Hz]':>10} {'f_d [Hz]':>10} {'zeta [-]':>9}  strain energy (largest)")
    for k, m in enumerate(data["modes"], start=1):
        if m["rigid_body"]:
            top = "rigid body: " + ", ".join(n for n, v in m["shape"].items() if abs(v) > 1e-6)
        else:
            best = sorted(m["energy"].items(), key=lambda t: -t[1])[:3]
            top = ", ".join(f"{n} {100 * v:.0f}%" for n, v in best)
        print(
            f"{k:>4} {m['frequency_hz']:>10.2f} {m['damped_frequency_hz']:>10.2f} "
            f"{m['damping_ratio']:>9.4f}  {top}"
        )
    if data["decoupled"]:
        print(f"decoupled (drag-coupled only): {', '.join(data['decoupled'])}")
    return EXIT_OK


def _run_bode(args) -> int:
    # deferred: numpy loads with the verbs that compute; --version and help start without it
    import numpy as np

    # deferred: torsionkit.linear loads python-control and matplotlib; other verbs start without it
    from torsionkit.linear import frequency_response

    if not 0 < args.fmin < args.fmax or args.points < 2:
        raise ConfigurationError("need 0 < --fmin < --fmax and --points ≥ 2")
    lin = _linear_model(args)
    freqs = np.geomspace(args.fmin, args.fmax, args.points)
    if not args.response:
        raise ConfigurationError("bode needs at least one --response (a DOF or element)")
    fr = frequency_response(lin, args.input, args.response, freqs)
    table = fr.to_dataframe()
    if args.output_file:
        write_output(args.output_file, table.to_csv(index=False))
    if args.json:
        _print_json(
            {
                "frequencies_hz": freqs.tolist(),
                "responses": [
                    {
                        "input": i,
                        "output": o,
                        "unit": fr.units[fr.outputs.index(o)],
                        "magnitude": fr.magnitude(o, i).tolist(),
                        "phase_deg": np.degrees(fr.phase(o, i)).tolist(),
                    }
                    for o in fr.outputs
                    for i in fr.inputs
                ],
            }
        )
        return EXIT_OK
    for o in fr.outputs:
        for i in fr.inputs:
            mag = fr.magnitude(o, i)
            k = int(np.argmax(mag))
            print(
                f"{i} → {o}: peak {mag[k]:.4g} {fr.units[fr.outputs.index(o)]} at "
                f"{freqs[k]:.2f} Hz ({args.points} points, {args.fmin:g}-{args.fmax:g} Hz)"
            )
    return EXIT_OK


def _rpm_span(text: str, form: str = "START:STOP") -> tuple[float, float]:
    """Parse ``START:STOP`` engine speeds [rpm], each checked by :func:`_rpm`, START < STOP."""
    try:
        start, stop = (float(x) for x in text.split(":"))
    except ValueError:
        raise ConfigurationError(f"--rpm must be {form} (got {_quoted(text)})") from None
    for value in (start, stop):
        _rpm(value)
    if not start < stop:
        raise ConfigurationError(f"--rpm needs START < STOP (got {_quoted(text)})")
    return start, stop


def _speed_range(text: str):
    # deferred: numpy loads with the verbs that compute; --version and help start without it
    import numpy as np

    span, _, count = text.rpartition(":")
    try:
        count = int(count)
    except ValueError:
        raise ConfigurationError(f"--rpm must be START:STOP:COUNT (got {_quoted(text)})") from None
    start, stop = _rpm_span(span, "START:STOP:COUNT")
    if not 2 <= count <= MAX_POINTS:
        raise ConfigurationError(
            f"--rpm needs START < STOP and 2 ≤ COUNT ≤ {MAX_POINTS} (got {_quoted(text)})"
        )
    return np.linspace(start, stop, count) * np.pi / 30.0


def _run_campbell(args) -> int:
    # deferred: numpy loads with the verbs that compute; --version and help start without it
    import numpy as np

    # deferred: torsionkit.linear loads python-control and matplotlib; other verbs start without it
    from torsionkit.linear.campbell_diagram import campbell, default_orders
    from torsionkit.toolkit.modelfile import read_model

    given = parse_orders(args.orders, half_orders=False)
    model = read_model(args.model)
    gears = None
    if args.gears:
        gears = [g if g == "neutral" else _int(g, "--gears") for g in args.gears.split(",")]
    if given is not None:
        orders = np.array(given)
    else:
        orders = default_orders(model, args.half_orders) if model.engine else None
    if orders is None:
        raise ConfigurationError("the model has no engine: give --orders")
    conditions = {"drive": args.drive_torque, "coast": args.coast_torque}
    result = campbell(
        model,
        _speed_range(args.rpm),
        gears=gears,
        conditions=conditions,
        orders=orders,
        mounts=args.mounts,
    )
    table = result.crossings
    if args.output_file:
        write_output(args.output_file, table.to_csv(index=False))
    if args.json:
        _print_json(result.to_dict())
        return EXIT_OK
    print(
        f"{result.model}: Campbell diagram, mounts {result.mounts}, orders "
        f"{', '.join(f'{k:g}' for k in result.orders)}"
    )
    for b in result.branches:
        flexible = [
            f"{b.labels[r]} {b.frequencies[:, r].min():.1f}-{b.frequencies[:, r].max():.1f}"
            for r in range(len(b.labels))
            if not b.rigid[r]
        ]
        print(f"  gear {b.gear} {b.condition}: modes [Hz] " + "; ".join(flexible[:6]))
    print(f"crossings ({len(table)}): gear condition mode order rpm f[Hz] Q transmissibility")
    for row in table.itertuples():
        q = "—" if row.q_factor is None else f"{row.q_factor:.1f}"
        amp = (
            "—"
            if row.amplification is None
            else f"{row.amplification:.2f} ({row.amplification_dof})"
        )
        print(
            f"  {row.gear!s:>7} {row.condition:<7} {row.label:<16} {row.order:>4g} "
            f"{row.rpm:7.0f} {row.frequency_hz:7.1f} {q:>5} {amp}"
        )
    return EXIT_OK


MAX_RPM = 30_000.0
"""Highest engine speed any verb accepts (a limit that protects the machine). [rpm]"""
MAX_DURATION = 600.0
"""Longest simulated time ``simulate --duration`` accepts. [s]"""
MAX_POINTS = 100_000
"""Most speeds of a ``--rpm`` range or ``--points`` of a sweep."""


def _int(text: str, option: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ConfigurationError(f"{option}: {_quoted(text)} is not a whole number") from None


def _float(text: str, option: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigurationError(f"{option}: {_quoted(text)} is not a number") from None
    if not math.isfinite(value):
        raise ConfigurationError(f"{option}: {_quoted(text)} is not a finite number")
    return value


def _rpm(value: float, option: str = "--rpm") -> float:
    """Check an engine speed given in rpm: finite, positive, at most :data:`MAX_RPM`."""
    if not (math.isfinite(value) and 0.0 < value <= MAX_RPM):
        raise ConfigurationError(
            f"{option} must be an engine speed above 0 and at most {MAX_RPM:.0f} rpm "
            f"(got {_quoted(value)})"
        )
    return value


def _run_orders(args) -> int:
    if args.test:
        if args.linear or args.model:
            raise ConfigurationError("orders: give either --test FILE or MODEL --linear")
        return cli_testdata.run_orders_test(args)
    if not (args.linear and args.model):
        raise ConfigurationError("orders: give MODEL --linear, or --test FILE")

    # deferred: numpy loads with the verbs that compute; --version and help start without it
    import numpy as np

    # deferred: torsionkit.linear loads python-control and matplotlib; other verbs start without it
    from torsionkit.linear import linearize
    from torsionkit.linear.orders import check_orders, engine_harmonics, order_response
    from torsionkit.linear.sweep import linear_sweep
    from torsionkit.toolkit.modelfile import read_model, resolve_model_path
    from torsionkit.toolkit.operating_points import operating_point

    given = parse_orders(args.orders)
    model = read_model(args.model)
    if args.op is None and model.torque_source is not None:
        raise ConfigurationError(
            "a model driven by a torque source needs an operating point (its mean torque closes "
            "the contacts): --op 'rpm=3000' or 'rpm=3000,torque=60'"
        )
    speeds = _speed_range(args.rpm)
    torque = operating_point(args.op).engine_torque if args.op else None
    harmonics = engine_harmonics(
        model, resolve_model_path(args.model).parent, args.harmonics, torque, args.load
    )
    if args.op is None:
        linear = linearize(model, None, mounts=args.mounts)
        probe, at = linear, speeds
    else:
        base = operating_point(args.op)
        mounts = args.mounts or base.mounts
        linear = linear_sweep(model, base.gear, base.engine_torque, speeds, mounts)
        probe, at = linear.reference, None
    outputs = args.response or list(probe.dof_names)
    orders = None
    if given is not None:
        orders = np.array(given)
        try:
            check_orders(harmonics(float(speeds[0])), given)
        except ConfigurationError as exc:
            raise ConfigurationError(f"--orders {_quoted(args.orders)}: {exc}") from None
    result = order_response(linear, harmonics, at, outputs, orders)
    table = result.to_dataframe()
    if args.output_file:
        write_output(args.output_file, table.to_csv(index=False))
    if args.json:
        _print_json(
            {
                "model": model.name,
                "amplitude_convention": "0-peak",
                "rpm": (result.speeds * 30 / np.pi).tolist(),
                "orders": result.orders.tolist(),
                "outputs": [
                    {
                        "name": o,
                        "unit": result.units[i],
                        "amplitude": {
                            f"{k:g}": result.amplitude(o, k).tolist() for k in result.orders
                        },
                        **({"order_sum": result.order_sum(o).tolist()} if args.sum else {}),
                    }
                    for i, o in enumerate(result.outputs)
                ],
            }
        )
        return EXIT_OK
    rpm = result.speeds * 30 / np.pi
    print(
        f"{model.name}: linear order response, 0-peak amplitudes, {len(rpm)} speeds "
        f"{rpm[0]:.0f}-{rpm[-1]:.0f} rpm"
    )
    for i, o in enumerate(result.outputs):
        amps = np.abs(result.response[i])
        k, s = np.unravel_index(np.argmax(amps), amps.shape)
        line = (
            f"  {o:<22} largest: order {result.orders[k]:g}, {amps[k, s]:.4g} "
            f"{result.units[i]} at {rpm[s]:.0f} rpm"
        )
        if args.sum:
            total = result.order_sum(o)
            at = rpm[total.argmax()]
            line += f"; order sum peak {total.max():.4g} {result.units[i]} at {at:.0f} rpm"
        print(line)
    return EXIT_OK


def _engine_of(model):
    if model.engine is None:
        raise ConfigurationError(f"model {model.name!r} has no engine")
    return model.engine


def _run_engine(args) -> int:
    # deferred: numpy loads with the verbs that compute; --version and help start without it
    import numpy as np

    # deferred: the engine model loads numba kernels; other verbs start without it
    from torsionkit.nonlinear.engine.controller import ControllerMaps, maps_for
    from torsionkit.nonlinear.engine.excitation import read_pressure_trace
    from torsionkit.nonlinear.engine.model import EngineModel, steady_state_from_trace
    from torsionkit.toolkit.modelfile import read_model, resolve_model_path

    model = read_model(args.model)
    engine = _engine_of(model)
    _rpm(args.rpm)
    if engine.friction is not None and args.rpm * math.pi / 30 > 1.25 * max(engine.friction.speed):
        top = 1.25 * max(engine.friction.speed) * 30 / math.pi
        raise ConfigurationError(
            f"--rpm {args.rpm:.0f} exceeds the engine's range ({top:.0f} rpm: 1.25 × the top of "
            "its friction table)"
        )
    if not 0.0 <= args.load <= 1.0:
        raise ConfigurationError(f"--load must lie in 0..1 (got {_quoted(args.load)})")
    speed = args.rpm * math.pi / 30
    misfire = set()
    if args.misfire:
        misfire = {_int(x, "--misfire") for x in args.misfire.split(",")}
        bad = sorted(c for c in misfire if not 1 <= c <= engine.cylinders)
        if bad:
            raise ConfigurationError(f"--misfire: no cylinder {bad} (1-{engine.cylinders})")
    if engine.valves is not None:
        if args.ac:
            engine = dataclasses.replace(
                engine,
                accessories=dataclasses.replace(engine.accessories, air_conditioning_on=True),
            )
        maps = ControllerMaps.load(args.maps) if args.maps else maps_for(engine)
        control = maps.control(speed, args.load)
        controls = [
            dataclasses.replace(control, firing=(j + 1) not in misfire)
            for j in range(engine.cylinders)
        ]
        state = EngineModel(engine).steady_state(speed, controls)
        source = "engine model"
    else:
        trace = read_pressure_trace(engine, resolve_model_path(args.model).parent)
        state = steady_state_from_trace(engine, trace, speed)
        source = "measured pressure trace"
    if args.output_file:
        write_output(args.output_file, state.to_dataframe().to_csv(index=False))
    orders = np.arange(1, len(state.total_harmonics) + 1) / 2.0
    harmonics = [
        {
            "order": float(k),
            "amplitude_nm": float(abs(c)),
            "phase_deg": float(np.degrees(np.angle(c))),
        }
        for k, c in zip(orders, state.total_harmonics, strict=True)
    ]
    data = {
        "model": model.name,
        "source": source,
        "rpm": args.rpm,
        "load": args.load if engine.valves is not None else None,
        "misfire": sorted(misfire),
        "brake_torque_nm": state.brake_torque,
        "indicated_torque_nm": state.indicated_torque,
        "imep_bar": state.mean_imep / 1e5,
        "bmep_bar": state.bmep / 1e5,
        "fmep_bar": state.fmep / 1e5,
        "peak_pressure_bar": float(state.pressure.max() / 1e5),
        "amplitude_convention": "0-peak",
        "harmonics": harmonics,
        "cylinder_harmonics": [
            {
                "order": float(k),
                "amplitude_nm": float(abs(c)),
                "phase_deg": float(np.degrees(np.angle(c))),
            }
            for k, c in zip(state.harmonics.orders, state.harmonics.coefficients, strict=True)
        ],
        "firing_angles_deg": np.degrees(state.harmonics.phases).tolist(),
    }
    if args.json:
        _print_json(data)
        return EXIT_OK
    print(
        f"{model.name}: {source}, {args.rpm:.0f} rpm"
        + (f", request {args.load:g}" if engine.valves is not None else "")
        + (f", misfire {sorted(misfire)}" if misfire else "")
    )
    print(
        f"  brake torque {data['brake_torque_nm']:.2f} N·m   IMEP {data['imep_bar']:.3f} bar   "
        f"BMEP {data['bmep_bar']:.3f} bar   FMEP {data['fmep_bar']:.3f} bar   "
        f"p_max {data['peak_pressure_bar']:.1f} bar"
    )
    print("  crank torque harmonics (0-peak):")
    for h in harmonics:
        if h["amplitude_nm"] > 1e-6 * max(x["amplitude_nm"] for x in harmonics):
            print(
                f"    order {h['order']:>4g}: {h['amplitude_nm']:9.3f} N·m  "
                f"{h['phase_deg']:7.1f} deg"
            )
    return EXIT_OK


def _run_engine_map(args) -> int:
    # deferred: numpy loads with the verbs that compute; --version and help start without it
    import numpy as np

    # deferred: the engine model loads numba kernels; other verbs start without it
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.toolkit.modelfile import read_model

    model = read_model(args.model)
    maps = maps_for(_engine_of(model))
    if args.output_file:
        write_output(args.output_file, json.dumps(maps.to_dict(), indent=1))
    if args.json:
        _print_json(maps.to_dict())
        return EXIT_OK
    rpm = maps.speeds * 30 / np.pi
    print(f"{model.name}: controller maps, {len(rpm)} speeds × {len(maps.requests)} requests")
    print("  rpm    full-load [N·m]  closed-throttle [N·m]  motored [N·m]")
    for k, n in enumerate(rpm):
        print(
            f"  {n:5.0f}  {maps.brake_torque[k, -1]:15.1f}  {maps.brake_torque[k, 0]:21.1f}  "
            f"{maps.motored_torque[k]:13.1f}"
        )
    if args.output_file and not to_stdout(args):
        print(f"written: {args.output_file}")
    return EXIT_OK


def _run_simulate(args) -> int:
    # deferred: numpy, pandas and tqdm load with this verb only; --version starts without them
    import numpy as np
    import pandas as pd
    from tqdm import tqdm

    # deferred: the simulator loads numba kernels; other verbs start without it
    from torsionkit.nonlinear.stops import simulation_stops, stop_lines
    from torsionkit.nonlinear.timedomain.maneuvers import check_gears
    from torsionkit.nonlinear.timedomain.maneuvers import maneuver as get_maneuver
    from torsionkit.nonlinear.timedomain.rattle import rattle_metrics, rattle_summary
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.toolkit.assembly import assemble
    from torsionkit.toolkit.laws import LawKind
    from torsionkit.toolkit.modelfile import read_model, resolve_model_path
    from torsionkit.toolkit.outputs import atomic_folder, prepare_folder, write_table

    prepare_folder(args.output_dir, "-o")  # before any work: not a file, a writable parent
    model = read_model(args.model)
    man = get_maneuver(maneuver_reference(args.maneuver))
    check_gears(man, model)  # the file and field of a gear the model lacks, before assembly
    if args.duration is not None:
        if not 0 < args.duration <= MAX_DURATION:
            raise ConfigurationError(
                f"--duration must be above 0 and at most {MAX_DURATION:.0f} s "
                f"(got {_quoted(args.duration)})"
            )
        man = dataclasses.replace(man, duration=args.duration)
    known = assemble(model, man.gear, args.mounts)
    signals = args.signals.split(",") if args.signals else list(known.dof_names)
    for name in signals:
        known.dof_index(name)  # unknown names are a clear error before the run
    bar = tqdm(
        total=round(man.duration * 1000),
        unit="ms",
        disable=args.no_progress,
        leave=False,
        desc=f"{man.name} (simulated time)",
    )
    state = {"ms": 0}

    def progress(t):
        now = min(round(t * 1000), bar.total)
        bar.update(now - state["ms"])
        state["ms"] = now

    orders = parse_orders(args.orders)
    order_signals = tuple(args.order_signals.split(",")) if args.order_signals else None
    try:
        result = simulate(
            model,
            man,
            mounts=args.mounts,
            progress=progress,
            orders=orders,
            order_signals=order_signals,
            base_dir=resolve_model_path(args.model).parent,
        )
    finally:
        bar.close()
    dt = result.lowered.drivetrain
    contacts = result.lowered.names_of(LawKind.CONTACT)
    metrics = {n: rattle_metrics(result, n, man.duration) for n in contacts}
    stops = simulation_stops(result)
    summary = {
        "model": model.name,
        "maneuver": man.name,
        "gear": dt.gear,
        "duration_s": float(result.time[-1]) if result.time.size else 0.0,
        "steps": result.steps,
        "rejected_steps": result.rejected_steps,
        "wall_time_s": result.wall_time,
        "status": result.status,
        "rattle_index_unit": "W (mean impact kinetic-energy rate)",
        "elements": rattle_summary(result, man),
        "friction": _friction_summary(result),
        "orders": sorted({f"{sig}:{k:g}" for sig, k in result.orders}),
        "stops": {n: s.to_dict() for n, s in stops.items()},
    }
    windows = (
        pd.concat([m.windows for m in metrics.values()], ignore_index=True)
        if metrics
        else (pd.DataFrame())
    )
    table = {"time_s": result.time, "crank_speed_rpm": result.crank_speed * 30 / np.pi}
    for name in signals:
        table[f"{name}_speed_rad_s"] = result.dof_speed(name)
    target = Path(args.output_dir)
    with atomic_folder(target) as scratch:
        (scratch / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
        windows.to_csv(scratch / "rattle_windows.csv", index=False)
        write_table(scratch / "signals.parquet", table)
        if args.csv:
            write_table(scratch / "signals.csv", table)
        result.orders_table().to_csv(scratch / "orders.csv", index=False)
        if args.mdf:
            # deferred: asammdf loads only when an MDF file is written
            from torsionkit.datasets.simulated import write_run

            write_run(result, scratch / "signals.mf4", signals=signals, maneuver=man.name)
    print(
        f"{model.name}, {man.name}: {summary['duration_s']:.2f} s simulated in "
        f"{result.wall_time:.1f} s ({result.steps} steps, {result.rejected_steps} rejected)"
    )
    labels = [label for label, _ in man.phases]
    print("  rattle index [mW] by phase: " + " | ".join(["whole run", *labels]))
    for n, m in summary["elements"].items():
        phases_text = " | ".join(
            f"{m['rattle_index_by_phase'].get(label, 0.0) * 1e3:.3f}" for label in labels
        )
        print(
            f"  {n:<14} impacts {m['impacts']:6d}   {m['rattle_index'] * 1e3:.3f} | {phases_text}"
        )
    for line in stop_lines(stops):
        print(f"  {line}")
    optional = (("signals.csv", args.csv), ("signals.mf4", args.mdf))
    extra = [name for name, wanted in optional if wanted]
    print(
        f"written: {target}/summary.json, rattle_windows.csv, orders.csv, signals.parquet"
        + "".join(f", {name}" for name in extra)
    )
    return EXIT_OK


def _span_text(runs, limit: int = 4) -> str:
    """Speed runs [[a, b], …] [rpm] as text, the first ``limit`` and a count of the rest."""
    parts = [f"{a:.0f}" if abs(b - a) < 0.5 else f"{a:.0f}-{b:.0f}" for a, b in runs[:limit]]
    more = f" (+{len(runs) - limit} more)" if len(runs) > limit else ""
    return ", ".join(parts) + more


def _run_hb(args) -> int:
    # deferred: numpy and pandas load with this verb only; --version starts without them
    import numpy as np
    import pandas as pd

    # deferred: harmonic balance loads numba kernels; other verbs start without it
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.nonlinear.harmonic.free_gears import free_gear_rattle
    from torsionkit.nonlinear.harmonic.grid import on_grid
    from torsionkit.nonlinear.harmonic.solve import stability_summary
    from torsionkit.nonlinear.stops import hb_stops, stop_lines
    from torsionkit.toolkit.modelfile import read_model
    from torsionkit.toolkit.operating_points import operating_point

    model = read_model(args.model)
    point = operating_point(args.op)
    start, stop = _rpm_span(args.rpm)
    if not 1 <= args.harmonics <= 512 or not 2 <= args.points <= MAX_POINTS:
        raise ConfigurationError(
            f"--harmonics must lie in 1..512 and --points in 2..{MAX_POINTS} "
            f"(got {args.harmonics}, {args.points})"
        )
    orders = parse_orders(args.orders)
    hb = DrivetrainHB(
        model,
        point,
        harmonics=args.harmonics,
        orders=orders,
        free_gears=args.free_gears,
        mounts=args.mounts,
    )
    dofs = args.dofs.split(",") if args.dofs else [hb.dt.engine_dofs[0]]
    for name in dofs:
        hb.dt.dof_index(name)
    verify_at = []
    if args.verify_at:
        verify_at = [_float(x, "--verify-at") for x in args.verify_at.split(",")]
        if not all(x > 0 for x in verify_at):
            raise ConfigurationError(f"--verify-at speeds must be > 0 rpm (got {args.verify_at!r})")
    if args.rattle and args.free_gears:
        raise ConfigurationError(
            "--rattle solves the free gears on the sweep with them held on their flanks; "
            "leave out --free-gears"
        )
    if not 0.0 <= args.rattle_precision < 1.0:
        raise ConfigurationError(
            f"--rattle-precision must be at least 0 and below 1 (got {args.rattle_precision})"
        )
    # the continuation follows the branch (refinement points where it bends); the points
    # reported are the branch at the --points speeds of the grid
    branch = hb.sweep(start * RPM, stop * RPM, points=args.points, stability=False)
    grid = on_grid(
        branch,
        np.linspace(start, stop, args.points) * RPM,
        stability=args.stability,
        stability_method=args.stability_method,
    )
    result = grid.result
    rattle = None
    if args.rattle:
        rattle = free_gear_rattle(
            result, coupling=args.rattle_coupling, precision=args.rattle_precision
        )
    summary = result.to_dict(dofs=dofs, rattle=rattle)
    # the method asked; per point the method that gave its multipliers, and where Hill's
    # selection fell back to the monodromy, why (the text's "stability by" line in full)
    summary["stability_method"] = args.stability_method if args.stability else None
    summary["stability_by"] = None
    summary["stability_fallbacks"] = []
    for p, sol in zip(summary["points"], result.branch.solutions, strict=True):
        p["stability_method"] = (
            (sol.stability_method or args.stability_method) if args.stability else None
        )
        if sol.stability_fallback:
            summary["stability_fallbacks"].append({"rpm": p["rpm"], "why": sol.stability_fallback})
    if args.stability:
        summary["stability_by"] = (
            stability_summary(result.branch.solutions) or args.stability_method
        )
    stops = hb_stops(result)
    summary["stops"] = {n: s.to_dict() for n, s in stops.items()}
    summary.update({"model": model.name, "op": args.op, "mounts": hb.dt.mounts})
    summary["speeds"] = len(grid.speeds)
    summary["refinement_points"] = grid.refinement_points
    summary["missed_rpm"] = [x / RPM for x in grid.missed]
    if verify_at:
        # deferred: the simulator and the engine model load only to verify (--verify-at)
        from torsionkit.nonlinear.verification import verify_with_engine

        checks = [
            verify_with_engine(
                model,
                point.gear,
                x * RPM,
                point.engine_torque,
                orders=hb.orders[:2],
                rattle=args.rattle_coupling if args.rattle else None,
                mounts=hb.point.mounts,
            )
            for x in verify_at
        ]
        summary["verification"] = [c.to_dict() for c in checks]
    if args.output_file:
        rows = []
        for p in summary["points"]:
            row = {
                "rpm": p["rpm"],
                "stable": p["stable"],
                "stability_method": p["stability_method"],
            }
            for name, per in p["amplitudes"].items():
                for order, value in per.items():
                    row[f"{name}_order{order}_nm"] = value
            for name, per in p["dof_speed_rad_s"].items():
                for order, value in per.items():
                    row[f"{name}_order{order}_rad_s"] = value
            for name, value in p.get("free_gear_rattle_w", {}).items():
                row[f"{name}_rattle_w"] = value
                row[f"{name}_regime"] = p["free_gear_regime"][name]
            rows.append(row)
        write_output(args.output_file, pd.DataFrame(rows).to_csv(index=False))
    # A sweep with gaps (speeds without a solution) wrote what it found; its status says so.
    status = EXIT_INCOMPLETE if summary["gaps_rpm"] or grid.missed else EXIT_OK
    if status == EXIT_INCOMPLETE:
        gaps = ", ".join(
            [f"{lo:.0f}-{hi:.0f}" for lo, hi in summary["gaps_rpm"]]
            + [f"{x:.0f}" for x in summary["missed_rpm"]]
        )
        print(
            f"torsionkit hb: incomplete: no solution at {gaps} rpm; the other points are written "
            f"(exit status {EXIT_INCOMPLETE})",
            file=sys.stderr,
        )
    if args.json:
        _print_json(summary)
        return status
    rpm = np.array([p["rpm"] for p in summary["points"]])
    stable = [p["stable"] for p in summary["points"]]
    print(
        f"{model.name}, {args.op}, mounts {summary['mounts']}: harmonic balance at "
        f"{summary['speeds']} speeds "
        f"{start:.0f}-{stop:.0f} rpm, H = {args.harmonics} (base: {summary['base_frequency']}), "
        f"nonlinear: {', '.join(summary['nonlinear_elements'])}"
    )
    if len(rpm) > summary["speeds"]:
        print(f"  {len(rpm)} points: a speed between turning points has one per branch")
    if grid.refinement_points:
        print(
            f"  the continuation solved {grid.refinement_points} refinement points besides, "
            "where the branch bends or the response changes fast (not listed)"
        )
    if grid.missed:
        missed = ", ".join(f"{x / RPM:.0f}" for x in grid.missed)
        print(f"  no solution on the grid at rpm: {missed}")
    jumps = ", ".join(f"{x:.0f}" for x in summary["jump_rpm"]) or "none"
    print(f"  turning points (jumps) at rpm: {jumps}")
    for line in stop_lines(stops):
        print(f"  {line}")
    lost = summary["free_gear_contact_lost_rpm"]
    if lost:
        print("  free gears (held on their drag flank, linear): contact lost (rattle; the held")
        print("  flank does not hold there: --rattle solves them, or simulate) at rpm:")
        for name, spans in lost.items():
            text = ", ".join(f"{a:.0f}-{b:.0f}" for a, b in spans) or "nowhere"
            print(f"    {name:<12} {text}")
    if rattle is not None:
        print(
            f"  free-gear rattle ({rattle.coupling} coupling, {rattle.wall_time:.1f} s), "
            "rattle index [mW] min-max over the sweep, and where each regime holds [rpm]:"
        )
        for name in rattle.meshes:
            index = rattle.rattle_index(name) * 1e3
            spans = rattle.regime_spans(name)
            text = "; ".join(f"{regime} {_span_text(runs)}" for regime, runs in spans.items())
            print(f"    {name:<12} {index.min():8.2f}-{index.max():.2f}   {text}")
    if args.stability:
        unstable = sum(1 for s in stable if s is False)
        print(f"  unstable points: {unstable} (stability by {summary['stability_by']})")
    for f in summary["failures"]:
        print(f"  continuation: {f}")
    for a, b in summary["gaps_rpm"]:
        print(f"  gap (no solution, continuation restarted past it): {a:.0f}-{b:.0f} rpm")
    first = summary["points"][0]["amplitudes"]
    order = next(iter(next(iter(first.values()))))
    name = summary["nonlinear_elements"][0]
    print(f"  {name} torque, order {order} [N·m, 0-peak]:")
    step = max(1, len(rpm) // 12)
    for p in summary["points"][::step]:
        flag = "" if p["stable"] in (True, None) else "  unstable"
        print(f"    {p['rpm']:7.0f} rpm  {p['amplitudes'][name][order]:9.3f}{flag}")
    for c in summary.get("verification", []):
        how = "engine braking, fuel cut" if c["fuel_cut"] else f"request {c['request']:.3f}"
        print(
            f"  verified against the simulator with its own engine at {c['rpm']:.0f} rpm "
            f"({c['engine_torque_nm']:.1f} N·m, {how}; speed held on a dyno), "
            "speed fluctuation [rpm, 0-peak]:"
        )
        for row in c["rows"]:
            print(
                f"    {row['dof']:<12} order {row['order']:g}: HB {row['hb_rad_s'] / RPM:8.4f}"
                f"  simulator {row['td_rad_s'] / RPM:8.4f}  ({row['difference']:+.2%})"
            )
        if c.get("rattle"):
            print(
                "    free-gear rattle index [mW] (mean ± standard error), HB "
                f"({c['rattle'][0]['coupling']}) vs simulator:"
            )
            for row in c["rattle"]:
                print(
                    f"    {row['mesh']:<12} {row['regime']:<10} HB {row['hb_w'] * 1e3:7.2f}"
                    f" ± {row['hb_error_w'] * 1e3:.2f}   simulator {row['td_w'] * 1e3:7.2f}"
                    f" ± {row['td_error_w'] * 1e3:.2f}   ({row['difference']:+.1%})"
                )
    return status


def _friction_summary(result) -> dict:
    """Per clutch and synchronizer: slip and stick events, slip time, dissipated energy."""
    # deferred: numpy loads with the verbs that compute; --version and help start without it
    import numpy as np

    low = result.lowered
    out = {}
    for k, name in enumerate(low.friction_names):
        rate = result.speeds @ low.coupling[low.names.index(name)]
        power = np.abs(result.friction_torque[:, k] * rate)
        slipping = (np.abs(rate) > 1e-3) & (np.abs(result.friction_torque[:, k]) > 0.0)
        dt = np.diff(result.time, prepend=result.time[0] if result.time.size else 0.0)
        events = result.friction_events(name)
        out[name] = {
            "slips": int(np.sum(events[:, 1] == -2)),
            "sticks": int(np.sum(events[:, 1] == 2)),
            "slip_time_s": float(np.sum(dt[slipping])),
            "dissipated_energy_j": float(np.trapezoid(power, result.time))
            if result.time.size > 1
            else 0.0,
        }
    return out


def _run_completion(args) -> int:
    # deferred: the bundled names load the registry (numpy); --version starts without it
    from torsionkit.cli.completion import bash_script, zsh_script
    from torsionkit.datasets import BUNDLED
    from torsionkit.datasets.bundled_studies import BUNDLED_STUDIES
    from torsionkit.datasets.bundled_tests import BUNDLED_TESTS
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    names = sorted({*BUNDLED, *BUNDLED_STUDIES, *BUNDLED_TESTS})
    script = bash_script if args.shell == "bash" else zsh_script
    sys.stdout.write(script(build_parser(), names, sorted(BUNDLED_POINTS)))
    return EXIT_OK


def _run_schema(args) -> int:
    # deferred: the schema loads the model's pydantic classes; --version starts without them
    from torsionkit.toolkit.schema import model_schema

    text = json.dumps(model_schema(), indent=1) + "\n"
    if args.output_file:
        write_output(args.output_file, text)
        if not to_stdout(args):
            print(f"written: {args.output_file}")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _run_examples(args) -> int:
    # deferred: the bundled-model registry loads numpy; --version starts without it
    from torsionkit.datasets import BUNDLED

    if args.json:
        _print_json(
            [
                {
                    "name": b.name,
                    "description": b.description,
                    "source": b.source,
                    "license": b.license,
                    "path": str(b.file),
                }
                for b in BUNDLED.values()
            ]
        )
        return EXIT_OK
    for b in BUNDLED.values():
        print(f"{b.name:<22} {b.description}")
        print(f"{'':<22} source: {b.source}; licence: {b.license}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return EXIT_INPUT
    run: Callable = args.run
    try:
        with plausibility_warnings():
            if to_stdout(args):
                with table_on_stdout():
                    return run(args)
            return run(args)
    except TorsionkitError as exc:
        if args.debug:
            traceback.print_exc()
        _report_error(args, exc, EXIT_INPUT)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("torsionkit: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK
    except Exception as exc:  # a bug: say so plainly, never a raw traceback unless asked
        if args.debug:
            traceback.print_exc()
        _report_error(args, exc, EXIT_INTERNAL)
        return EXIT_INTERNAL


def _report_error(args, exc: BaseException, status: int) -> None:
    """Print an error on standard error: a line of text, or one JSON object with ``--json``.

    The JSON object is ``{"error": {"verb", "kind", "message", "exit_status"}}``; ``kind`` is
    the error's class (``ModelError``, ``DataError``, ``ConfigurationError``, ``UnitError``,
    ``NumericalError``, or ``internal`` for a bug).
    """
    internal = status == EXIT_INTERNAL
    message = str(exc)
    if internal:
        message = f"internal error ({type(exc).__name__}: {exc}); rerun with --debug and report it"
    if getattr(args, "json", False):
        error = {
            "verb": args.verb,
            "kind": "internal" if internal else type(exc).__name__,
            "message": message,
            "exit_status": status,
        }
        print(json.dumps({"error": error}), file=sys.stderr)
        return
    print(f"torsionkit {args.verb}: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
