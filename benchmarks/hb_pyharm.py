"""The clearance oscillator sweep against pyHarm-os (a benchmark-only dependency).

Comparin-Singh clearance oscillator x'' + 2ζx' + f(x) = F_m + F_a·cos(Ωτ) (ζ = 0.05, F_m = 0.1,
F_a = 0.05, f the dead-zone spring of unit half-gap), Ω 0.2-1.4, H = 15, N = 1024 time samples,
both started from the same in-contact solution at Ω = 0.2 and stepped to about 400 points; both
measured in this run (pyHarm-os after a warm-up run that compiles its kernels). Equal accuracy:
the same basis and samples; the largest first-harmonic amplitude and the fold frequencies of
both are printed side by side. Ours without stability, with the Floquet multipliers at every
point by the monodromy (the default) and by Hill's method (the previous default); each timing
(pyHarm-os's too) the best of 3 runs; the per-point ratios to pyHarm-os without stability. Run
with ``make bench`` (it installs pyHarm-os into ``.venv-bench``).

``--baseline DIR``: also time ours with an earlier torsionkit's sources (``DIR/src``, e.g. a git
worktree of an earlier commit) in a subprocess, without and with its stability (Hill's method
before the monodromy), and print the ratios.
"""

import functools
import math
import time

import numpy as np

ZETA, FM, FA = 0.05, 0.1, 0.05


def start():
    y0 = np.zeros(31)
    y0[0] = 1 + FM
    y0[1] = FA / math.hypot(1 - 0.04, 2 * ZETA * 0.2)
    return y0


def pyharm_run(ds: float):
    import pyHarm

    problem = {
        "system": {"type": "Base", "nh": 15, "nti": 1024},
        "substructures": {
            "osc": {
                "matrix": {
                    "M": np.array([[1.0]]),
                    "K": np.array([[0.0]]),
                    "C": np.array([[2 * ZETA]]),
                },
                "ndofs": 1,
            }
        },
        "connectors": {
            "mean": {
                "type": "GOForcing",
                "connect": {"osc": [0]},
                "dirs": [0],
                "amp": FM,
                "ho": 0,
                "dto": 0,
                "phi": 0,
            },
            "drive": {
                "type": "GOForcing",
                "connect": {"osc": [0]},
                "dirs": [0],
                "amp": FA,
                "ho": 1,
                "dto": 0,
                "phi": 0,
            },
            "gap": {
                "type": "PenaltyBilateralGap",
                "connect": {"osc": [0]},
                "dirs": [0],
                "g": 1.0,
                "k": 1.0,
            },
        },
        "analysis": {
            "frf": {
                "study": "frf",
                "puls_inf": 0.2,
                "puls_start": 0.2,
                "puls_sup": 1.4,
                "ds0": ds,
                "ds_min": 1e-8,
                "ds_max": ds,
                "sign_ds": 1,
                "verbose": False,
                "stepsizer": "acceptance",
                "predictor": "tangent",
                "corrector": "arc_length",
                "stopper": "bounds",
                "solver": "scipyroot",
            }
        },
    }
    t0 = time.perf_counter()
    maestro = pyHarm.Maestro(problem)
    maestro.operate(x0=start())
    wall = time.perf_counter() - t0
    sols = [s for s in maestro.nls["frf"].SolList if s.flag_accepted]
    omega = np.array([s.x[-1] for s in sols])
    amp = np.array([math.hypot(s.x[1], s.x[2]) for s in sols])
    turns = np.nonzero(np.diff(np.sign(np.diff(omega))))[0] + 1
    return wall, len(sols), amp.max(), omega[turns]


def ours_run(step: float, stability):
    from torsionkit.nonlinear.harmonic.basis import FourierBasis
    from torsionkit.nonlinear.harmonic.examples import clearance_oscillator
    from torsionkit.nonlinear.harmonic.solve import continuation

    problem = clearance_oscillator(ZETA, FM, FA)
    basis = FourierBasis(15, 1024)
    t0 = time.perf_counter()
    branch = continuation(
        problem,
        basis,
        start()[None],
        0.2,
        1.4,
        step,
        max_step=step,
        aft_tol=1e9,  # fixed N = 1024, as pyHarm-os
        stability=stability,
    )
    wall = time.perf_counter() - t0
    amp = max(math.hypot(s.y[0, 1], s.y[0, 2]) for s in branch.solutions)
    return wall, len(branch.solutions), amp, np.array(branch.folds)


def _best(step: float, stability, repeat: int = 3):
    """Return the best of ``repeat`` :func:`ours_run` (its wall time the least)."""
    return min((ours_run(step, stability) for _ in range(repeat)), key=lambda r: r[0])


def _ours() -> dict:
    """Best-of-3 wall times [s] and points of ours per stability method of this tree."""
    from torsionkit.nonlinear.harmonic import stability as st

    methods = [("none", None), ("hill", st.hill_stability)]
    if hasattr(st, "monodromy_stability"):
        methods.insert(1, ("monodromy", st.monodromy_stability))
    if hasattr(st, "HILL_HARMONICS"):  # Hill's on the solution's own basis as well
        own = functools.partial(st.hill_stability, harmonics=15, samples=0)
        methods.append(("hill on the solution's basis", own))
    for _, stability in methods:
        ours_run(0.02, stability)  # warm-up: compilation
    out = {}
    for label, stability in methods:
        wall, n, amp, folds = _best(0.0040, stability)
        out[label] = {"wall": wall, "points": n, "amp": amp, "folds": folds.tolist()}
    return out


def _baseline(directory: str) -> dict:
    """:func:`_ours` with the sources in ``directory``/src, in a subprocess."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=os.path.join(directory, "src"))
    done = subprocess.run(
        [sys.executable, __file__, "--ours"], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    import argparse
    import json

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="an earlier torsionkit source tree to compare with")
    parser.add_argument("--ours", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.ours:  # the baseline's subprocess: its timings as one JSON line
        print(json.dumps(_ours()))
        raise SystemExit
    old = _baseline(args.baseline) if args.baseline else None
    pyharm_run(0.02)  # warm-up: numba compilation of pyHarm-os's kernels
    wall_p, n_p, amp_p, folds_p = min((pyharm_run(0.00345) for _ in range(3)), key=lambda r: r[0])
    ours = _ours()
    per_p = wall_p / n_p
    print(
        f"pyHarm-os: {n_p} points in {wall_p:.2f} s ({1e3 * per_p:.2f} ms/point, without "
        f"stability; best of 3), max amplitude {amp_p:.6f}, turning points "
        f"{np.round(folds_p, 4).tolist()}"
    )
    for label, o in ours.items():
        per = o["wall"] / o["points"]
        what = "without stability" if label == "none" else f"stability by {label} at every point"
        print(
            f"torsionkit ({what}; best of 3): {o['points']} points in {o['wall']:.2f} s "
            f"({1e3 * per:.2f} ms/point), max amplitude {o['amp']:.6f}, folds "
            f"{np.round(o['folds'], 4).tolist()}: per-point ratio pyHarm-os / torsionkit "
            f"{per_p / per:.1f}x" + (" (target ≥ 3x)" if label == "monodromy" else "")
        )
    if "monodromy" in ours:
        n = ours["none"]["points"]
        cost = {
            k: (ours[k]["wall"] - ours["none"]["wall"]) / n * 1e3 for k in ("monodromy", "hill")
        }
        print(
            f"the stability's cost per point: monodromy {cost['monodromy']:.2f} ms, Hill "
            f"{cost['hill']:.2f} ms; with stability Hill / monodromy "
            f"{ours['hill']['wall'] / ours['monodromy']['wall']:.1f}x"
        )
    if old is not None:
        new = ours.get("monodromy", ours["hill"])
        for label, o in (("without stability", ours["none"]), ("with stability", new)):
            b = old["none" if label == "without stability" else "hill"]
            ratio = (b["wall"] / b["points"]) / (o["wall"] / o["points"])
            print(
                f"against the baseline tree, {label}: {1e3 * b['wall'] / b['points']:.2f} -> "
                f"{1e3 * o['wall'] / o['points']:.2f} ms/point ({ratio:.1f}x)"
            )
