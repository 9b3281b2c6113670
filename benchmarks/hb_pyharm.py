"""The clearance oscillator sweep against pyHarm-os (a benchmark-only dependency).

Comparin-Singh clearance oscillator x'' + 2ζx' + f(x) = F_m + F_a·cos(Ωτ) (ζ = 0.05, F_m = 0.1,
F_a = 0.05, f the dead-zone spring of unit half-gap), Ω 0.2-1.4, H = 15, N = 1024 time samples,
both started from the same in-contact solution at Ω = 0.2 and stepped to about 400 points; both
measured in this run (pyHarm-os after a warm-up run that compiles its kernels). Equal accuracy:
the same basis and samples; the largest first-harmonic amplitude and the fold frequencies of
both are printed side by side. Run with ``make bench`` (it installs pyHarm-os into
``.venv-bench``).
"""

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


if __name__ == "__main__":
    from torsionkit.nonlinear.harmonic.stability import hill_stability

    pyharm_run(0.02)  # warm-up: numba compilation of pyHarm-os's kernels
    ours_run(0.02, None)
    wall_p, n_p, amp_p, folds_p = pyharm_run(0.00345)
    wall_o, n_o, amp_o, folds_o = ours_run(0.0040, None)
    wall_s, n_s, _, _ = ours_run(0.0040, hill_stability)
    print(
        f"pyHarm-os: {n_p} points in {wall_p:.2f} s ({1e3 * wall_p / n_p:.2f} ms/point), "
        f"max amplitude {amp_p:.6f}, turning points {np.round(folds_p, 4).tolist()}"
    )
    print(
        f"torsionkit: {n_o} points in {wall_o:.2f} s ({1e3 * wall_o / n_o:.2f} ms/point), "
        f"max amplitude {amp_o:.6f}, folds {np.round(folds_o, 4).tolist()}; with Hill "
        f"stability {n_s} points in {wall_s:.2f} s"
    )
    ratio = (wall_p / n_p) / (wall_o / n_o)
    print(f"per-point ratio pyHarm-os / torsionkit: {ratio:.1f}x (target ≥ 2x)")
