"""Isolator identification from a measured quasi-static torsion curve (convex fit with cvxpy).

The model of the curve is the toolkit's isolator law without viscous damping: on each side
(drive δ > 0, coast δ < 0) stages engage at angles a_j and add their stiffness k_j beyond them, and
half their loop width h_j as friction against the motion,

    T(δ, ±) = Σ_j k_j·r_j(δ) ± ½·Σ_j h_j·e_j(δ),

with r_j the ramp (δ − a_j)⁺ (drive) or (δ − a_j)⁻ (coast) and e_j its engagement indicator;
``+`` on loading (δ increasing), ``-`` on unloading.

1. **Sparse stage selection**: candidate engagement angles on a fine grid; a group-lasso convex
   fit (cvxpy) of (k_j, h_j) ≥ 0 per candidate, which leaves few candidates non-zero.
2. **Clustering**: neighbouring selected candidates merge into one stage (stiffness-weighted
   angle, summed stiffness and loop width); negligible ones are dropped.
3. **Refit**: the engagement angles are refined continuously (Nelder-Mead on the residual with
   the stage parameters solved for at each trial: non-negative least squares), then the final
   parameters come from a constrained least-squares fit (cvxpy) with stiffness ≥ 0, loop
   widths ≥ 0 and the angles ordered.

A side's last stage far stiffer than every other (``stop_ratio``) is its stop. Drive and
coast stages with equal stiffness and loop width (within ``pair_tolerance``) are paired into one
stage of the model (the pre-damper acting on both sides); residuals are reported per branch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize, nnls

from torsionkit.datasets.testdata import TestData
from torsionkit.errors import DataError, NumericalError, Problem
from torsionkit.toolkit.components import Isolator, IsolatorStage

DEG = math.pi / 180


@dataclass(frozen=True)
class SideStage:
    """A stage identified on one side.

    Parameters
    ----------
    side : str
        ``drive`` or ``coast``.
    angle : float
        Engagement angle (≥ 0 drive, ≤ 0 coast). [rad]
    stiffness : float
        Stiffness added beyond it. [N·m/rad]
    hysteresis : float
        Loop width added beyond it. [N·m]
    """

    side: str
    angle: float
    stiffness: float
    hysteresis: float


@dataclass(frozen=True)
class IsolatorFit:
    """Result of :func:`identify_isolator`.

    Parameters
    ----------
    stages : list of SideStage
        Identified stages per side, stops excluded, in order of engagement.
    stop_drive, stop_coast : float
        Stop angles (identified, or just beyond the measured range). [rad]
    stop_stiffness : float
        Stop stiffness (identified, or the given default). [N·m/rad]
    stops_identified : tuple of bool
        Whether the drive and coast stops were in the data.
    residual_rms : dict
        RMS residual per branch (``loading``, ``unloading``). [N·m]
    angle, torque, predicted, branch : ndarray
        The data and the fitted curve. [rad], [N·m]
    candidates : int
        Candidate engagement angles in the sparse selection. [-]
    notes : list of str
        What was assumed.
    """

    stages: list[SideStage]
    stop_drive: float
    stop_coast: float
    stop_stiffness: float
    stops_identified: tuple[bool, bool]
    residual_rms: dict[str, float]
    angle: NDArray
    torque: NDArray
    predicted: NDArray
    branch: NDArray
    candidates: int
    notes: list[str] = field(default_factory=list)

    def model_stages(self, pair_tolerance: float = 0.05) -> list[IsolatorStage]:
        """Stages of the model: drive and coast stages of equal stiffness and loop width paired."""
        drive = [s for s in self.stages if s.side == "drive"]
        coast = [s for s in self.stages if s.side == "coast"]
        used: set[int] = set()
        pairs: list[tuple[SideStage | None, SideStage | None]] = []
        last_coast = -1
        for d in drive:
            match = None
            for i, c in enumerate(coast):
                if i in used or i <= last_coast:
                    continue
                if _close(d.stiffness, c.stiffness, pair_tolerance) and _close(
                    d.hysteresis, c.hysteresis, pair_tolerance, floor=0.05
                ):
                    match = i
                    break
            if match is None:
                pairs.append((d, None))
            else:
                # the coast stages before the match come first
                for i in range(last_coast + 1, match):
                    if i not in used:
                        pairs.append((None, coast[i]))
                        used.add(i)
                pairs.append((d, coast[match]))
                used.add(match)
                last_coast = match
        pairs += [(None, c) for i, c in enumerate(coast) if i not in used]
        out = []
        for d, c in pairs:
            ref = d or c
            k = ref.stiffness if c is None or d is None else 0.5 * (d.stiffness + c.stiffness)
            h = ref.hysteresis if c is None or d is None else 0.5 * (d.hysteresis + c.hysteresis)
            out.append(
                IsolatorStage(
                    stiffness=k,
                    engage_drive=d.angle if d else None,
                    engage_coast=c.angle if c else None,
                    hysteresis=h,
                )
            )
        return out

    def isolator(
        self, name: str = "isolator", upstream: str = "clutch_disc", downstream: str = "hub"
    ) -> Isolator:
        """Return the identified isolator as a model component (no viscous damping)."""
        return Isolator(
            name=name,
            upstream=upstream,
            downstream=downstream,
            stages=tuple(self.model_stages()),
            stop_drive=self.stop_drive,
            stop_coast=self.stop_coast,
            stop_stiffness=self.stop_stiffness,
        )

    def to_toml(self, name="isolator", upstream="clutch_disc", downstream="hub") -> str:
        """Return the isolator as a model-file ``[[component]]`` block, in engineering units."""
        iso = self.isolator(name, upstream, downstream)
        lines = [
            "# identified by torsionkit identify-isolator; residual RMS "
            + ", ".join(f"{k} {v:.3g} N*m" for k, v in self.residual_rms.items()),
            "[[component]]",
            'type = "isolator"',
            f'name = "{name}"',
            f'upstream = "{upstream}"',
            f'downstream = "{downstream}"',
            f'stop_drive = "{iso.stop_drive / DEG:.4g} deg"'
            + ("" if self.stops_identified[0] else "  # beyond the measured range"),
            f'stop_coast = "{iso.stop_coast / DEG:.4g} deg"'
            + ("" if self.stops_identified[1] else "  # beyond the measured range"),
            f'stop_stiffness = "{iso.stop_stiffness:.6g} N*m/rad"'
            + ("" if any(self.stops_identified) else "  # not in the data: default"),
        ]
        for stage in iso.stages:
            lines += [
                "",
                "  [[component.stage]]",
                f'  stiffness = "{stage.stiffness * DEG:.5g} N*m/deg"',
            ]
            if stage.engage_drive is not None:
                lines.append(f'  engage_drive = "{stage.engage_drive / DEG:.4g} deg"')
            if stage.engage_coast is not None:
                lines.append(f'  engage_coast = "{stage.engage_coast / DEG:.4g} deg"')
            lines.append(f'  hysteresis = "{stage.hysteresis:.4g} N*m"')
        return "\n".join(lines) + "\n"

    def plot(self, ax=None):
        """Measured curve and identified law (see :mod:`torsionkit.reports.validation_plots`)."""
        from torsionkit.reports.validation_plots import isolator_fit

        return isolator_fit(self, ax=ax)

    def to_dict(self) -> dict:
        """JSON-ready summary in SI."""
        return {
            "stages": [vars(s) for s in self.stages],
            "stop_drive_rad": self.stop_drive,
            "stop_coast_rad": self.stop_coast,
            "stop_stiffness": self.stop_stiffness,
            "stops_identified": list(self.stops_identified),
            "residual_rms_n_m": self.residual_rms,
            "candidates": self.candidates,
            "notes": self.notes,
        }


def _close(a: float, b: float, rel: float, floor: float = 0.0) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b)) + floor * rel


def _basis(angle: NDArray, sign: NDArray, side: str, a: NDArray) -> tuple[NDArray, NDArray]:
    """Ramp and friction columns of the candidates ``a`` on one side."""
    d = angle[:, None]
    if side == "drive":
        on = (d > a[None, :]) & (d > 0)
        ramp = np.where(on, d - a[None, :], 0.0)
    else:
        on = (d < a[None, :]) & (d < 0)
        ramp = np.where(on, d - a[None, :], 0.0)
    return ramp, 0.5 * sign[:, None] * on


def _design(angle, sign, drive_a, coast_a) -> NDArray:
    cols = []
    for side, a in (("drive", drive_a), ("coast", coast_a)):
        if len(a):
            ramp, fric = _basis(angle, sign, side, np.asarray(a, float))
            cols += [ramp, fric]
    return np.hstack(cols) if cols else np.zeros((angle.size, 0))


def _split(x: NDArray, nd: int, nc: int):
    kd, hd = x[:nd], x[nd : 2 * nd]
    kc, hc = x[2 * nd : 2 * nd + nc], x[2 * nd + nc :]
    return kd, hd, kc, hc


def _sparse_select(angle, torque, sign, grid_d, grid_c, weight):
    # deferred: cvxpy loads only to identify an isolator
    import cvxpy as cp

    a = _design(angle, sign, grid_d, grid_c)
    nd, nc = len(grid_d), len(grid_c)
    scale_t = float(np.std(torque)) or 1.0
    col = np.linalg.norm(a, axis=0)
    col[col == 0] = 1.0
    x = cp.Variable(a.shape[1], nonneg=True)
    an = a / col
    kd, hd, kc, hc = _split(x, nd, nc)
    groups = []
    if nd:
        groups.append(cp.sum(cp.norm(cp.vstack([kd, hd]), 2, axis=0)))
    if nc:
        groups.append(cp.sum(cp.norm(cp.vstack([kc, hc]), 2, axis=0)))
    lam = weight * math.sqrt(angle.size)
    objective = cp.sum_squares(an @ x - torque / scale_t) + lam * sum(groups)
    problem = cp.Problem(cp.Minimize(objective))
    problem.solve()
    if problem.status != "optimal" or x.value is None:
        raise NumericalError(f"isolator identification: sparse selection {problem.status}")
    return np.maximum(x.value, 0.0) * scale_t / col


def _clusters(grid: NDArray, k: NDArray, h: NDArray, k_scale: float, h_scale: float):
    """Merge neighbouring active candidates: (angle, stiffness, loop width) per cluster."""
    active = (k > 0.02 * k_scale) | (h > 0.02 * h_scale)
    out = []
    i = 0
    while i < grid.size:
        if not active[i]:
            i += 1
            continue
        j = i
        while j + 1 < grid.size and (active[j + 1] or (j + 2 < grid.size and active[j + 2])):
            j += 1
        sl = slice(i, j + 1)
        w = k[sl] + h[sl] * (k_scale / max(h_scale, 1e-12))
        angle = float(np.sum(grid[sl] * w) / np.sum(w)) if np.sum(w) > 0 else float(grid[i])
        out.append((angle, float(k[sl].sum()), float(h[sl].sum())))
        i = j + 1
    return out


def _binned(angle, torque, sign, width):
    """Branch-wise means of the curve in angle bins of ``width`` (the selection's data)."""
    out_a, out_t, out_s = [], [], []
    for s in (1.0, -1.0):
        sel = sign == s
        key = np.floor(angle[sel] / width)
        uniq, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        out_a.append(np.bincount(inverse, angle[sel]) / counts)
        out_t.append(np.bincount(inverse, torque[sel]) / counts)
        out_s.append(np.full(uniq.size, s))
    return np.concatenate(out_a), np.concatenate(out_t), np.concatenate(out_s)


def _nnls_residual(angle, torque, sign, drive_a, coast_a):
    a = _design(angle, sign, drive_a, coast_a)
    x, rnorm = nnls(a, torque)
    return x, rnorm


def identify_isolator(
    data: TestData,
    *,
    grid: float = 0.1 * DEG,
    sparsity: float = 0.002,
    stop_ratio: float = 10.0,
    stop_stiffness: float = 50_000.0,
    pair_tolerance: float = 0.05,
) -> IsolatorFit:
    """Identify stages, engagement angles, loop widths and stops from a torsion curve.

    Parameters
    ----------
    data : TestData
        A torsion curve (``angle``, ``torque``, ``branch``).
    grid : float
        Spacing of the candidate engagement angles. [rad]
    sparsity : float
        Weight of the group-lasso term relative to the data (larger: fewer stages). [-]
    stop_ratio : float
        A side's last stage stiffer than this times every other stage is that side's stop. [-]
    stop_stiffness : float
        Stop stiffness used when no stop is in the data. [N·m/rad]
    pair_tolerance : float
        Relative tolerance for pairing drive and coast stages into one model stage. [-]
    """
    if data.kind != "torsion-curve":
        raise DataError(data.source, [Problem("", f"needs a torsion curve, not {data.kind}")])
    angle, torque = data["angle"], data["torque"]
    sign = np.where(data["branch"] == "loading", 1.0, -1.0)
    if angle.size < 20:
        raise DataError(data.source, [Problem("", f"too few samples ({angle.size}) to identify")])
    if not ((sign > 0).any() and (sign < 0).any()):
        raise DataError(
            data.source, [Problem("column 'branch'", "needs both loading and unloading samples")]
        )
    top, bottom = float(angle.max()), float(angle.min())
    grid_d = np.arange(0.0, top, grid) if top > 0 else np.zeros(0)
    grid_c = -np.arange(0.0, -bottom, grid) if bottom < 0 else np.zeros(0)
    ba, bt, bs = _binned(angle, torque, sign, 0.5 * grid)
    x = _sparse_select(ba, bt, bs, grid_d, grid_c, sparsity)
    kd, hd, kc, hc = _split(x, grid_d.size, grid_c.size)
    k_scale = max(float(x[: grid_d.size].max(initial=0)), float(kc.max(initial=0)), 1e-9)
    h_scale = max(float(hd.max(initial=0)), float(hc.max(initial=0)), 1e-9)
    drive = _clusters(grid_d, kd, hd, k_scale, h_scale)
    coast = _clusters(grid_c, kc, hc, k_scale, h_scale)
    candidates = grid_d.size + grid_c.size
    # refine the angles continuously (the first drive/coast angles at 0 stay at 0 when selected)
    start = np.array([a for a, _, _ in drive] + [a for a, _, _ in coast])
    nd = len(drive)

    def unpack(p):
        return np.sort(np.clip(p[:nd], 0.0, top)), np.sort(np.clip(p[nd:], bottom, 0.0))[::-1]

    def cost(p):
        d, c = unpack(p)
        return _nnls_residual(angle, torque, sign, d, c)[1]

    if start.size:
        best = minimize(
            cost,
            start,
            method="Nelder-Mead",
            options={"xatol": 1e-5 * DEG, "fatol": 1e-10, "maxiter": 4000},
        )
        p = best.x
    else:
        p = start
    drive_a, coast_a = unpack(p)
    k_d, h_d, k_c, h_c, predicted = _final_fit(angle, torque, sign, drive_a, coast_a)
    stages = [
        SideStage("drive", float(a), float(k), float(h))
        for a, k, h in zip(drive_a, k_d, h_d, strict=True)
    ]
    stages += [
        SideStage("coast", float(a), float(k), float(h))
        for a, k, h in zip(coast_a, k_c, h_c, strict=True)
    ]
    stages = [s for s in stages if s.stiffness > 1e-3 * k_scale or s.hysteresis > 1e-3 * h_scale]
    notes = [
        f"{candidates} candidate angles every {grid / DEG:g} deg; group-lasso weight {sparsity:g}",
        "viscous damping is not identifiable from a quasi-static curve (left at 0)",
    ]
    stops = []
    identified = []
    lasts = [[s for s in stages if s.side == side][-1:] for side in ("drive", "coast")]
    inner = [s.stiffness for s in stages if all(s not in last for last in lasts)]
    for side, limit in (("drive", top), ("coast", bottom)):
        mine = [s for s in stages if s.side == side]
        if len(mine) >= 2 and mine[-1].stiffness > stop_ratio * max(inner, default=0.0):
            stops.append((mine[-1].angle, mine[-1].stiffness))
            stages.remove(mine[-1])
            identified.append(True)
        else:
            beyond = limit + math.copysign(
                0.5 * DEG, limit if limit else (1 if side == "drive" else -1)
            )
            stops.append((beyond, None))
            identified.append(False)
    found = [k for _, k in stops if k is not None]
    stiff = float(np.mean(found)) if found else stop_stiffness
    if not all(identified):
        notes.append(
            "a stop outside the measured range is placed 0.5 deg beyond it"
            + ("" if found else f" with the default stiffness {stop_stiffness:g} N·m/rad")
        )
    residual = torque - predicted
    rms = {
        b: float(np.sqrt(np.mean(residual[sign == s] ** 2)))
        for b, s in (("loading", 1.0), ("unloading", -1.0))
    }
    return IsolatorFit(
        stages,
        stops[0][0],
        stops[1][0],
        stiff,
        (identified[0], identified[1]),
        rms,
        angle,
        torque,
        predicted,
        data["branch"],
        candidates,
        notes,
    )


def _final_fit(angle, torque, sign, drive_a, coast_a):
    """Constrained least squares (cvxpy) of the stage parameters at fixed, ordered angles."""
    # deferred: cvxpy loads only to identify an isolator
    import cvxpy as cp

    a = _design(angle, sign, drive_a, coast_a)
    nd, nc = len(drive_a), len(coast_a)
    col = np.linalg.norm(a, axis=0)
    col[col == 0] = 1.0
    scale_t = float(np.std(torque)) or 1.0
    x = cp.Variable(a.shape[1], nonneg=True)
    problem = cp.Problem(cp.Minimize(cp.sum_squares((a / col) @ x - torque / scale_t)))
    problem.solve()
    if problem.status != "optimal" or x.value is None:
        raise NumericalError(f"isolator identification: final fit {problem.status}")
    value = np.maximum(x.value, 0.0) * scale_t / col
    kd, hd, kc, hc = _split(value, nd, nc)
    return kd, hd, kc, hc, a @ value
