"""Parameter sweeps and designs of experiments over a study's base variant, checkpointed.

A ``[sweep]`` table in a study file names the base variant, the parameters (override paths with
a low and a high value in one unit), the design (``grid``, ``lhs`` Latin hypercube or
``monte-carlo``, seeded) and the evaluation points (operating point, speed, order, output).
Each case is the base model with its overrides, screened at every point:

- linear: the order response of the output at that speed (its operating state at that speed),
  and the frequency of the mode with the most isolator strain energy;
- harmonic balance: the one order's periodic solution at that speed with Hill stability.

Cases run through an executor: a local process pool, or ``dask.distributed`` (a LocalCluster or
a scheduler address). Every finished case is written at once to ``cases/case-NNNNN.parquet``, so
a killed sweep resumes without recomputing; a failing case is recorded with its error and the
others go on. The sensitivity of every metric to every parameter (Spearman rank correlation and
standardized regression coefficients) comes with the results.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import shutil
import time
import traceback
from concurrent.futures import as_completed as pool_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import qmc, spearmanr
from tqdm import tqdm

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.warmup import ensure_compiled, wait_for
from torsionkit.studies.study import load_variant, number_unit
from torsionkit.studies.workers import process_pool
from torsionkit.toolkit.operating_points import operating_point
from torsionkit.toolkit.outputs import write_bytes_atomic, write_text_atomic

RPM = math.pi / 30


def design(sweep, samples: int | None = None) -> pd.DataFrame:
    """Return the design: one row per case, one column per parameter path (numbers in its unit).

    Parameters
    ----------
    sweep : Sweep
        The study's sweep.
    samples : int, optional
        Number of cases for ``lhs`` and ``monte-carlo`` (default the sweep's own).
    """
    lows, highs, names = [], [], []
    for p in sweep.parameter:
        lo, unit_lo = number_unit(p.low)
        hi, unit_hi = number_unit(p.high)
        if unit_lo != unit_hi:
            raise ValueError(f"{p.path}: low and high need the same unit ({p.low!r}, {p.high!r})")
        lows.append(lo)
        highs.append(hi)
        names.append(p.path)
    lows, highs = np.array(lows), np.array(highs)
    n = samples or sweep.samples
    if sweep.method == "grid":
        axes = [
            np.linspace(lo, hi, p.levels)
            for lo, hi, p in zip(lows, highs, sweep.parameter, strict=True)
        ]
        values = np.array(list(itertools.product(*axes)))
    elif sweep.method == "lhs":
        unit = qmc.LatinHypercube(d=len(names), seed=sweep.seed).random(n)
        values = lows + unit * (highs - lows)
    else:
        unit = np.random.default_rng(sweep.seed).random((n, len(names)))
        values = lows + unit * (highs - lows)
    table = pd.DataFrame(values, columns=names)
    table.index.name = "case"
    return table


def units_of(sweep) -> dict[str, str]:
    """Return the unit each parameter's numbers are in."""
    return {p.path: number_unit(p.low)[1] for p in sweep.parameter}


def case_overrides(row: pd.Series, units: dict[str, str], base: dict) -> dict:
    """Return one case's overrides: the base variant's, then the case's values with units."""
    out = dict(base)
    for path, value in row.items():
        unit = units[path]
        out[path] = f"{float(value)!r} {unit}" if unit else float(value)
    return out


@dataclass(frozen=True)
class CaseSpec:
    """What one case computes (picklable; sent to the workers).

    Parameters
    ----------
    model : str
        Base model reference (file or bundled name).
    points : tuple
        (label, op, speed [rad/s], order, output DOF) per evaluation point.
    harmonics : int
        HB harmonics of the order's base frequency. [-]
    mounts : str or None
        Housing mounting.
    """

    model: str
    points: tuple
    harmonics: int = 16
    mounts: str | None = None


def run_case(spec: CaseSpec, case: int, overrides: dict) -> dict:
    """Screen one case at every point; never raises: a failure is returned as ``error``."""
    wait_for("harmonic")  # a warm-up compiling these kernels (and, before, the laws' and engine's)
    started = time.perf_counter()
    row: dict = {"case": case}
    try:
        model = load_variant(spec.model, overrides, f"case {case}")
        row.update(_screen(model, spec))
        row["error"] = ""
    except Exception as exc:  # recorded, never lost: the sweep goes on with the other cases
        row["error"] = " | ".join(f"{type(exc).__name__}: {exc}".splitlines())[:1000]
        row["traceback"] = traceback.format_exc(limit=3)[-2000:]
    row["seconds"] = time.perf_counter() - started
    return row


def _screen(model, spec: CaseSpec) -> dict:
    # deferred: python-control, matplotlib and the numba kernels load in the processes that screen
    from torsionkit.linear import linearize, modal_analysis
    from torsionkit.linear.orders import engine_harmonics, order_response
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB

    out = {}
    for label, op, speed, order, output in spec.points:
        base = operating_point(op)
        point = dataclasses.replace(base, engine_speed=speed)
        lin = linearize(model, point, mounts=spec.mounts)
        modes = modal_analysis(lin)
        flexible = [m for m in modes.modes if not m.rigid_body]
        iso = max(
            flexible, key=lambda m: sum(v for k, v in m.strain_energy.items() if "isolator" in k)
        )
        out[f"{label}.isolator_mode_hz"] = iso.frequency
        harmonics = engine_harmonics(model, engine_torque=base.engine_torque)
        response = order_response(lin, harmonics, np.array([speed]), [output], np.array([order]))
        out[f"{label}.linear_rad_s"] = float(response.amplitude(output, order)[0])
        hb = DrivetrainHB(model, base, harmonics=spec.harmonics, orders=(order,))
        solved = hb.solve_at([speed])
        out[f"{label}.hb_rad_s"] = float(solved.dof_speed(output, order)[0])
        out[f"{label}.hb_stable"] = bool(solved.stable[0])
    return out


# ----------------------------------------------------------------------------------- running
def _case_file(folder: Path, case: int) -> Path:
    return folder / "cases" / f"case-{case:05d}.parquet"


def _write_case(folder: Path, row: dict) -> None:
    frame = pd.DataFrame([row])
    buffer = frame.to_parquet(index=False)
    write_bytes_atomic(_case_file(folder, int(row["case"])), buffer)


def finished_cases(folder: Path) -> dict[int, dict]:
    """Cases already checkpointed in ``folder`` (a resumed sweep skips them).

    An empty or unreadable checkpoint (a case killed while it was written on a file system
    without atomic renames, or damaged since) is removed: its case is computed again.
    """
    out = {}
    for path in sorted((folder / "cases").glob("case-*.parquet")):
        try:
            frame = pd.read_parquet(path)
            row = frame.iloc[0].to_dict()
            case = int(row["case"])
        except Exception:  # any damage: the case is recomputed
            path.unlink(missing_ok=True)
            continue
        if path != _case_file(folder, case):
            path.unlink(missing_ok=True)
            continue
        out[case] = row
    return out


def settings_of(spec: CaseSpec, table: pd.DataFrame, units: dict, base_overrides: dict) -> dict:
    """Return the settings a sweep's results depend on, as JSON-ready data (its key)."""
    return {
        "model": spec.model,
        "points": [list(p) for p in spec.points],
        "harmonics": spec.harmonics,
        "mounts": spec.mounts,
        "units": dict(units),
        "base_overrides": {k: str(v) for k, v in sorted(base_overrides.items())},
        "design_sha256": hashlib.sha256(table.to_csv().encode()).hexdigest(),
    }


def _check_settings(folder: Path, settings: dict, restart: bool) -> None:
    """Refuse to resume a checkpoint folder made with other settings (``restart`` clears it)."""
    path = folder / "settings.json"
    if restart:
        shutil.rmtree(folder / "cases", ignore_errors=True)
        path.unlink(missing_ok=True)
        (folder / "design.csv").unlink(missing_ok=True)
    (folder / "cases").mkdir(parents=True, exist_ok=True)
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = None
        if not isinstance(old, dict):
            raise ConfigurationError(
                f"{folder}: its settings.json is damaged; use --restart or a new output folder"
            )
        changed = [key for key in settings if old.get(key) != settings[key]]
        if changed:
            raise ConfigurationError(
                f"{folder}: holds a sweep with other settings ({', '.join(changed)} changed); "
                "use --restart to discard it, or a new output folder"
            )
    elif any((folder / "cases").iterdir()) or (folder / "design.csv").exists():
        raise ConfigurationError(
            f"{folder}: holds checkpoints without their settings; use --restart or a new "
            "output folder"
        )
    else:
        write_text_atomic(path, json.dumps(settings, indent=1))


def executor_for(kind: str, workers: int, scheduler: str | None = None, progress=None):
    """Return (submit, as_completed, close) for ``process``, ``dask-local`` or a scheduler.

    For local workers (a process pool, a LocalCluster) the kernels not yet compiled start
    compiling once, for all, first (``progress`` is told when they do; each case waits for
    them); a scheduler's workers have their own.
    """
    if kind == "dask-local" and not scheduler:
        ensure_compiled(progress, wait=False)
    if scheduler or kind == "dask-local":
        # deferred: dask.distributed loads only for a dask executor
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_completed

        if scheduler:
            client = Client(scheduler)
            cluster = None
        else:
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            )
            client = Client(cluster)

        def close():
            client.close()
            if cluster is not None:
                cluster.close()

        def submit(fn, *args):
            return client.submit(fn, *args, pure=False)

        return submit, dask_completed, close
    pool = process_pool(workers, progress)
    return pool.submit, pool_completed, pool.shutdown


def run_sweep(
    spec: CaseSpec,
    table: pd.DataFrame,
    units: dict[str, str],
    base_overrides: dict,
    folder: Path,
    *,
    workers: int = 2,
    executor: str = "process",
    scheduler: str | None = None,
    progress: bool = True,
    restart: bool = False,
) -> pd.DataFrame:
    """Run every case of ``table`` not yet checkpointed in ``folder``; return all results.

    The settings (:func:`settings_of`) and the design are written to ``folder`` first; a
    resumed sweep must have the same (else a ``ConfigurationError`` names what changed);
    ``restart`` discards the folder's checkpoints instead.
    """
    folder = Path(folder)
    _check_settings(folder, settings_of(spec, table, units, base_overrides), restart)
    design_file = folder / "design.csv"
    text = table.to_csv()
    if design_file.exists() and design_file.read_text() != text:
        raise ValueError(
            f"{folder}: holds a different sweep (design.csv differs); use a new output folder"
        )
    if not design_file.exists():
        write_text_atomic(design_file, text)
    done = finished_cases(folder)
    pending = [i for i in table.index if int(i) not in done]
    bar = tqdm(
        total=len(table),
        initial=len(table) - len(pending),
        disable=not progress,
        unit="case",
        desc="sweep",
    )
    if pending:
        if workers <= 1 and executor == "process" and not scheduler:
            for i in pending:
                row = run_case(spec, int(i), case_overrides(table.loc[i], units, base_overrides))
                _write_case(folder, row)
                done[int(i)] = row
                bar.update(1)
        else:
            say = bar.write if progress else None
            submit, completed, close = executor_for(executor, workers, scheduler, say)
            try:
                futures = [
                    submit(
                        run_case, spec, int(i), case_overrides(table.loc[i], units, base_overrides)
                    )
                    for i in pending
                ]
                for future in completed(futures):
                    row = future.result()
                    _write_case(folder, row)
                    done[int(row["case"])] = row
                    bar.update(1)
            finally:
                close()
    bar.close()
    results = pd.DataFrame([done[int(i)] for i in table.index]).set_index("case")
    return table.join(results.drop(columns=["traceback"], errors="ignore"))


def sensitivity(results: pd.DataFrame, parameters: list[str]) -> pd.DataFrame:
    """Spearman rank correlation and standardized regression coefficient of metric vs parameter."""
    ok = results[results["error"] == ""] if "error" in results else results
    metrics = [
        c
        for c in ok.columns
        if c not in parameters
        and c not in ("error", "seconds")
        and pd.api.types.is_numeric_dtype(ok[c])
        and not pd.api.types.is_bool_dtype(ok[c])
    ]
    rows = []
    if len(ok) < 3:
        return pd.DataFrame(columns=["metric", "parameter", "spearman", "src"])
    x = ok[parameters].to_numpy(float)
    xs = (x - x.mean(axis=0)) / np.where(x.std(axis=0) > 0, x.std(axis=0), 1.0)
    for metric in metrics:
        y = ok[metric].to_numpy(float)
        if not np.all(np.isfinite(y)) or np.std(y) <= 1e-9 * max(np.abs(y).max(), 1e-300):
            continue  # constant to the solver's precision: no sensitivity to speak of
        ys = (y - y.mean()) / y.std()
        src = np.linalg.lstsq(np.column_stack([xs, np.ones(len(ys))]), ys, rcond=None)[0]
        for k, p in enumerate(parameters):
            rho = spearmanr(x[:, k], y).statistic if np.std(x[:, k]) > 0 else float("nan")
            rows.append(
                {"metric": metric, "parameter": p, "spearman": float(rho), "src": float(src[k])}
            )
    return pd.DataFrame(rows)


def write_results(folder: Path, results: pd.DataFrame, sens: pd.DataFrame, meta: dict) -> None:
    """Write results.parquet/.csv, sensitivity.csv and sweep.json (each atomically)."""
    folder = Path(folder)
    write_bytes_atomic(folder / "results.parquet", results.reset_index().to_parquet(index=False))
    write_text_atomic(folder / "results.csv", results.to_csv())
    write_text_atomic(folder / "sensitivity.csv", sens.to_csv(index=False))
    write_text_atomic(folder / "sweep.json", json.dumps(meta, indent=2, allow_nan=False))
