"""Engine controller: normalized torque request → cylinder controls, from maps the model builds.

**Mapping process** (the paper's): at each speed of a grid the engine model runs at steady state
over a grid of intake manifold pressures, the combustion phased for best torque (a search over
CA50; burn duration rising with speed and at light load) and the air-fuel ratio stoichiometric,
enriched towards full load (power enrichment); below the closed-throttle point, spark retard
lowers the torque further. Brake torque along these settings is inverted so that the normalized
request u ∈ [0, 1] maps linearly onto brake torque between the most retarded closed-throttle and
the full-load torque at that speed: brake torque rises monotonically with the request, and u = 1
is full load.

**Fuel cut** on overrun: with u = 0 and the speed above ``fuel_cut_above`` no cylinder fires;
fuel resumes below ``fuel_resume_below`` and stays on until the driver asks for torque again.
**Idle speed control**: a PI loop on the torque request
with anti-windup (the integrator holds while the request is saturated in the direction the error
drives it), active at or near idle.
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.engine.model import CylinderControl, EngineModel
from torsionkit.toolkit.engine_spec import Engine
from torsionkit.toolkit.outputs import write_text_atomic

RPM = math.pi / 30.0
WIEBE_CA50 = 0.518
"""CA50 as a fraction of the burn duration for a = 5, exponent 3 (the Wiebe function). [-]"""


def burn_duration(speed: float, intake_pressure: float) -> float:
    """Return the SI burn duration [rad] vs speed [rad/s] and manifold pressure [Pa]: 40-65°."""
    load = min(max(intake_pressure / 1.0e5, 0.0), 1.0)
    return math.radians(40.0 + 15.0 * min(speed / (6000 * RPM), 1.0) + 10.0 * (1.0 - load))


def air_fuel_ratio(stoichiometric: float, intake_pressure: float, p_max: float) -> float:
    """Stoichiometric, enriched linearly to λ = 0.88 over the top 10 % of manifold pressure. [-]"""
    start = 0.9 * p_max
    if intake_pressure <= start:
        return stoichiometric
    x = min((intake_pressure - start) / (p_max - start), 1.0)
    return stoichiometric * (1.0 - 0.12 * x)


@dataclass(frozen=True, eq=False)
class ControllerMaps:
    """Maps of the engine controller over speed and normalized request.

    Parameters
    ----------
    speeds : ndarray
        Speed grid. [rad/s]
    requests : ndarray
        Normalized torque request grid, 0 to 1. [-]
    intake_pressure : ndarray
        Manifold pressure per (speed, request). [Pa]
    air_fuel_ratio : ndarray
        Air-fuel ratio per (speed, request). [-]
    combustion_start : ndarray
        Start of combustion relative to firing TDC per (speed, request). [rad]
    burn_duration : ndarray
        Burn duration per (speed, request). [rad]
    brake_torque : ndarray
        Steady brake torque per (speed, request), rising with the request. [N·m]
    motored_torque : ndarray
        Brake torque with no cylinder firing (fuel cut) per speed, closed throttle. [N·m]
    engine : str
        Name of the engine the maps belong to.
    """

    speeds: NDArray
    requests: NDArray
    intake_pressure: NDArray
    air_fuel_ratio: NDArray
    combustion_start: NDArray
    burn_duration: NDArray
    brake_torque: NDArray
    motored_torque: NDArray
    engine: str = ""
    meta: dict = field(default_factory=dict)

    def _interp(self, table: NDArray, speed: float, request: float) -> float:
        """Bilinear interpolation, held flat outside the grid (plain Python: called per step)."""
        grid_s, grid_u = self._grids
        s = min(max(speed, grid_s[0]), grid_s[-1])
        u = min(max(request, 0.0), 1.0)
        i = min(max(bisect.bisect_right(grid_s, s) - 1, 0), len(grid_s) - 2)
        j = min(max(bisect.bisect_right(grid_u, u) - 1, 0), len(grid_u) - 2)
        ts = (s - grid_s[i]) / (grid_s[i + 1] - grid_s[i])
        tu = (u - grid_u[j]) / (grid_u[j + 1] - grid_u[j])
        return float(
            (1 - ts) * (1 - tu) * table[i, j]
            + ts * (1 - tu) * table[i + 1, j]
            + (1 - ts) * tu * table[i, j + 1]
            + ts * tu * table[i + 1, j + 1]
        )

    @property
    def _grids(self) -> tuple[list, list]:
        return self.speeds.tolist(), self.requests.tolist()

    def control(self, speed: float, request: float, firing: bool = True) -> CylinderControl:
        """Cylinder controls for a request u [-] at ``speed`` [rad/s] (bilinear in the maps).

        A diesel's maps are interpolated in the fuel per air, 1/AFR (its fuel quantity, to which
        the torque is nearly proportional), a petrol engine's in the air-fuel ratio.
        """
        if self.meta.get("kind") == "diesel":
            afr = 1.0 / self._interp(1.0 / self.air_fuel_ratio, speed, request)
        else:
            afr = self._interp(self.air_fuel_ratio, speed, request)
        return CylinderControl(
            intake_pressure=self._interp(self.intake_pressure, speed, request),
            air_fuel_ratio=afr,
            combustion_start=self._interp(self.combustion_start, speed, request),
            burn_duration=self._interp(self.burn_duration, speed, request),
            firing=firing,
        )

    def torque(self, speed: float, request: float) -> float:
        """Steady brake torque for request u at ``speed`` [rad/s]. [N·m]"""
        return self._interp(self.brake_torque, speed, request)

    def braking(self, speed: float, torque: float) -> bool:
        """Whether brake ``torque`` [N·m] at ``speed`` [rad/s] needs the fuel cut.

        Below the fired engine's closed-throttle torque only engine braking with the cylinders
        motored reaches it (coast-3's −25 N·m: motored −23.9 N·m at 1500 rpm, fired −2.8).
        """
        return torque < self.torque(speed, 0.0)

    def motored(self, speed: float) -> float:
        """Brake torque with the fuel cut (cylinders motored) at ``speed`` [rad/s]. [N·m]"""
        return float(np.interp(speed, self.speeds, self.motored_torque))

    def request_for(self, speed: float, torque: float) -> float:
        """Return the request giving brake ``torque`` [N·m] at ``speed`` (clipped to 0-1). [-]"""
        levels = np.array([self.torque(speed, u) for u in self.requests])
        return float(np.clip(np.interp(torque, levels, self.requests), 0.0, 1.0))

    def to_dict(self) -> dict:
        """JSON-ready maps (SI; speeds also in rpm)."""
        return {
            "engine": self.engine,
            "meta": self.meta,
            "speeds_rad_s": self.speeds.tolist(),
            "speeds_rpm": (self.speeds / RPM).tolist(),
            "requests": self.requests.tolist(),
            "intake_pressure_pa": self.intake_pressure.tolist(),
            "air_fuel_ratio": self.air_fuel_ratio.tolist(),
            "combustion_start_rad": self.combustion_start.tolist(),
            "burn_duration_rad": self.burn_duration.tolist(),
            "brake_torque_nm": self.brake_torque.tolist(),
            "motored_torque_nm": self.motored_torque.tolist(),
        }

    def save(self, path: str | Path) -> Path:
        """Write the maps as JSON, atomically."""
        return write_text_atomic(Path(path), json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> ControllerMaps:
        """Read maps written by :meth:`save`, checked: a ValueError says what is wrong.

        The grids must be increasing and finite, every map of their shape and finite.
        """
        path = Path(path)
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: not a maps file ({err})") from None
        if not isinstance(d, dict):
            raise ValueError(f"{path}: not a maps file (a JSON {type(d).__name__})")
        fields = {}
        for name, key in _MAP_KEYS.items():
            if key not in d:
                raise ValueError(f"{path}: no {key!r}")
            try:
                fields[name] = np.asarray(d[key], dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{path}: {key!r} is not an array of numbers") from None
        speeds, requests = fields["speeds"], fields["requests"]
        for name in ("speeds", "requests"):
            grid = fields[name]
            if grid.ndim != 1 or grid.size < 2 or not np.all(np.diff(grid) > 0):
                raise ValueError(f"{path}: {_MAP_KEYS[name]!r} is not an increasing grid")
        shapes = {"motored_torque": (speeds.size,)}
        for name, values in fields.items():
            want = shapes.get(name, (speeds.size, requests.size))
            if name not in ("speeds", "requests") and values.shape != want:
                raise ValueError(
                    f"{path}: {_MAP_KEYS[name]!r} has shape {values.shape}, the grids give {want}"
                )
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{path}: {_MAP_KEYS[name]!r} holds non-finite values")
        meta = d.get("meta", {})
        engine = d.get("engine", "")
        if not isinstance(meta, dict) or not isinstance(engine, str):
            raise ValueError(f"{path}: 'meta' or 'engine' of the wrong type")
        return cls(**fields, engine=engine, meta=meta)


_MAP_KEYS = {
    "speeds": "speeds_rad_s",
    "requests": "requests",
    "intake_pressure": "intake_pressure_pa",
    "air_fuel_ratio": "air_fuel_ratio",
    "combustion_start": "combustion_start_rad",
    "burn_duration": "burn_duration_rad",
    "brake_torque": "brake_torque_nm",
    "motored_torque": "motored_torque_nm",
}
"""Field → key of the maps file."""


MBT_SEARCH_DEG = (0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0)
"""CA50 candidates [deg ATDC] of the best-torque search; the best is refined by a parabola."""
RETARD_DEG = (40.0, 30.0, 20.0, 10.0)
"""Spark retard from best torque [deg] that extends the map below the closed-throttle torque."""


def build_maps(
    engine: Engine,
    speeds_rpm: NDArray | None = None,
    pressures: int = 9,
    requests: int = 11,
    model: EngineModel | None = None,
) -> ControllerMaps:
    """Build the controller maps by running the engine model at steady speeds (SI engines).

    At each speed and manifold pressure the combustion phasing of best torque (MBT) is searched
    (CA50 candidates, parabolic refinement); below the closed-throttle MBT torque the map goes on
    with spark retard, the idle controller's fast torque lever. The request u then maps linearly
    onto brake torque between the most retarded closed-throttle point and full load.
    """
    model = model or EngineModel(engine)
    if engine.kind == "diesel":
        return _build_diesel_maps(engine, model, speeds_rpm, requests)
    man = engine.manifolds
    if speeds_rpm is None:
        top = max(engine.friction.speed) / RPM if engine.friction else 6000.0
        speeds_rpm = np.linspace(600.0, top, 12)
    speeds = np.asarray(speeds_rpm, float) * RPM
    p_grid = np.linspace(man.intake_pressure_min, man.intake_pressure_max, pressures)
    u_grid = np.linspace(0.0, 1.0, requests)
    shape = (len(speeds), len(u_grid))
    out = {k: np.zeros(shape) for k in ("p", "afr", "start", "dur", "bt")}
    motored = np.zeros(len(speeds))
    stoich = engine.fuel.stoichiometric_afr
    for i, w in enumerate(speeds):
        settings = []  # (brake torque, pressure, ca50)
        for k, p in enumerate(p_grid):
            afr = air_fuel_ratio(stoich, p, man.intake_pressure_max)
            ca50, torque = _best_torque(model, w, p, afr)
            if k == 0:
                for retard in RETARD_DEG:
                    late = ca50 + math.radians(retard)
                    settings.append((_torque(model, w, p, afr, late), p, late))
            settings.append((torque, p, ca50))
        torque = np.array([x[0] for x in settings])
        if np.any(np.diff(torque) <= 0):
            raise ConfigurationError(
                f"brake torque does not rise along the map at {w / RPM:.0f} rpm: "
                f"{np.round(torque, 2).tolist()} N·m"
            )
        motored[i] = model.brake_torque(
            w, CylinderControl(p_grid[0], stoich, 0.0, 1.0, firing=False)
        )
        targets = torque[0] + u_grid * (torque[-1] - torque[0])
        position = np.interp(targets, torque, np.arange(len(settings)))
        pressure_at = np.array([x[1] for x in settings])
        ca50_at = np.array([x[2] for x in settings])
        for j, pos in enumerate(position):
            p = float(np.interp(pos, np.arange(len(settings)), pressure_at))
            ca50 = float(np.interp(pos, np.arange(len(settings)), ca50_at))
            duration = burn_duration(w, p)
            out["p"][i, j] = p
            out["afr"][i, j] = air_fuel_ratio(stoich, p, man.intake_pressure_max)
            out["start"][i, j] = ca50 - WIEBE_CA50 * duration
            out["dur"][i, j] = duration
            out["bt"][i, j] = targets[j]
    return ControllerMaps(
        speeds=speeds,
        requests=u_grid,
        intake_pressure=out["p"],
        air_fuel_ratio=out["afr"],
        combustion_start=out["start"],
        burn_duration=out["dur"],
        brake_torque=out["bt"],
        motored_torque=motored,
        engine=engine.name,
        meta={
            "pressures": pressures,
            "step_deg": math.degrees(model.step),
            "cycles": model.cycles,
            "phasing": "MBT search on CA50, spark retard below",
        },
    )


DIESEL_DURATION = math.radians(50.0)
"""Diesel burn duration (diffusion Wiebe) used by the maps. [rad]"""


DIESEL_STARTS_DEG = (-20.0, -15.0, -10.0, -5.0, 0.0)
"""Start-of-combustion candidates [deg ATDC] of the diesel's best-torque search."""
DIESEL_TORQUE_TOLERANCE = 0.05
"""Brake torque within which the diesel maps' fuel quantity meets its target. [N·m]"""


def _build_diesel_maps(engine, model, speeds_rpm, requests) -> ControllerMaps:
    """Build diesel maps: load control by the fuel quantity (no throttle), boost from its map.

    The request u maps linearly onto brake torque between zero (u = 0: the least fuel, the one
    that overcomes friction, pumping and the accessories) and full load (u = 1: the smoke limit,
    ``control.smoke_limit`` × stoichiometric, at full-load boost, capped by
    ``control.full_load_curve`` when given). The intake pressure at each point comes from the
    boost map at that load (u, the brake torque over full load), else the manifold's maximum;
    the fuel quantity that gives the target torque is found by the secant method; the start of
    combustion is the best-torque one at full load, held over the loads of that speed.
    """
    man = engine.manifolds
    control = engine.control
    boost = engine.boost
    smoke = control.smoke_limit if control is not None else 1.3
    curve = control.full_load_curve if control is not None else None
    if speeds_rpm is None:
        # ten speeds, and the breakpoints of the boost map and the full-load curve between them
        top = max(engine.friction.speed) / RPM if engine.friction else 4000.0
        corners = [*(boost.speed if boost else ()), *(curve.speed if curve else ())]
        inside = [w / RPM for w in corners if 600.0 < w / RPM < top]
        speeds_rpm = np.unique(np.round(np.concatenate([np.linspace(600.0, top, 10), inside])))
    speeds = np.asarray(speeds_rpm, float) * RPM
    u_grid = np.linspace(0.0, 1.0, requests)
    stoich = engine.fuel.stoichiometric_afr
    rich = 1.0 / (smoke * stoich)  # fuel per air at the smoke limit
    shape = (len(speeds), len(u_grid))
    p_tab, afr_tab, start_tab, dur_tab, bt = (np.zeros(shape) for _ in range(5))
    motored = np.zeros(len(speeds))

    def pressure(w, load):
        return man.intake_pressure_max if boost is None else boost.pressure(w, load)

    def torque(w, p, fuel, start):
        return model.brake_torque(w, CylinderControl(p, 1.0 / fuel, start, DIESEL_DURATION))

    for i, w in enumerate(speeds):
        p_full = pressure(w, 1.0)
        candidates = [(torque(w, p_full, rich, s), s) for s in np.radians(DIESEL_STARTS_DEG)]
        smoke_torque, start = max(candidates)
        full = smoke_torque if curve is None else min(smoke_torque, curve.at(w))
        for j, u in enumerate(u_grid):
            p = pressure(w, u)
            try:
                fuel, reached = _diesel_fuel(
                    lambda x, w=w, p=p, s=start: torque(w, p, x, s), u * full, rich
                )
            except ConfigurationError as exc:
                raise ConfigurationError(
                    f"engine {engine.name!r}: diesel maps at {w / RPM:.0f} rpm, request {u:.2f} "
                    f"(intake {p / 1e5:.3g} bar, control > smoke_limit {smoke:.3g}): {exc}; check "
                    "the boost map, control > full_load_curve and the friction table"
                ) from None
            p_tab[i, j], afr_tab[i, j] = p, 1.0 / fuel
            start_tab[i, j], dur_tab[i, j], bt[i, j] = start, DIESEL_DURATION, reached
        motored[i] = model.brake_torque(
            w, CylinderControl(pressure(w, 0.0), stoich, 0.0, 1.0, firing=False)
        )
        if np.any(np.diff(bt[i]) <= 0):
            raise ConfigurationError(
                f"engine {engine.name!r}: diesel brake torque does not rise with fuel at "
                f"{w / RPM:.0f} rpm: "
                f"{np.round(bt[i], 2).tolist()} N·m"
            )
    return ControllerMaps(
        speeds,
        u_grid,
        p_tab,
        afr_tab,
        start_tab,
        dur_tab,
        bt,
        motored,
        engine=engine.name,
        meta={"kind": "diesel", "fuel": "quantity for brake torque linear in u", "boost": "map"},
    )


def _diesel_fuel(torque, target: float, rich: float) -> tuple[float, float]:
    """Fuel per air [-] giving brake ``torque(fuel)`` = ``target`` [N·m], and that torque.

    The secant method from the smoke limit ``rich`` and a tenth of it (brake torque is nearly
    affine in the fuel quantity at a fixed charge), kept within (0, rich].

    Raises
    ------
    ConfigurationError
        The smoke limit does not reach ``target``, or the search does not converge.
    """
    x0, x1 = rich, 0.1 * rich
    f0, f1 = torque(x0) - target, torque(x1) - target
    if f0 < -DIESEL_TORQUE_TOLERANCE:
        raise ConfigurationError(
            f"the smoke limit gives {f0 + target:.4g} N·m, below the target {target:.4g} N·m"
        )
    for _ in range(30):
        if abs(f1) <= DIESEL_TORQUE_TOLERANCE:
            return x1, f1 + target
        if abs(f0) <= DIESEL_TORQUE_TOLERANCE:
            return x0, f0 + target
        x2 = x1 - f1 * (x1 - x0) / (f1 - f0)
        x2 = min(max(x2, 1e-4 * rich), rich)
        x0, f0 = x1, f1
        x1, f1 = x2, torque(x2) - target
    raise ConfigurationError(
        f"no fuel quantity found for {target:.4g} N·m (last {f1 + target:.4g})"
    )


def _torque(model: EngineModel, speed: float, pressure: float, afr: float, ca50: float) -> float:
    duration = burn_duration(speed, pressure)
    control = CylinderControl(pressure, afr, ca50 - WIEBE_CA50 * duration, duration)
    return model.brake_torque(speed, control)


def _best_torque(model, speed, pressure, afr) -> tuple[float, float]:
    """CA50 of best brake torque [rad] and that torque [N·m] (grid search + parabola)."""
    grid = np.radians(MBT_SEARCH_DEG)
    torque = np.array([_torque(model, speed, pressure, afr, c) for c in grid])
    k = int(np.argmax(torque))
    if 0 < k < len(grid) - 1:
        y0, y1, y2 = torque[k - 1 : k + 2]
        denominator = y0 - 2 * y1 + y2
        shift = 0.5 * (y0 - y2) / denominator if denominator < 0 else 0.0
        ca50 = grid[k] + shift * (grid[1] - grid[0])
        return float(ca50), _torque(model, speed, pressure, afr, float(ca50))
    return float(grid[k]), float(torque[k])


MAPS_VERSION = 2
"""Bumped whenever the mapping process changes, so that cached maps are rebuilt."""


def maps_for(engine: Engine, cache_dir: str | Path | None = None) -> ControllerMaps:
    """Return the maps of ``engine``, built once and cached on disk by a hash of its data.

    The cache folder is ``cache_dir``, else ``$TORSIONKIT_CACHE``, else ``~/.cache/torsionkit``.
    """
    payload = json.dumps([MAPS_VERSION, dataclasses.asdict(engine)], sort_keys=True, default=str)
    key = hashlib.sha256(payload.encode()).hexdigest()[:16]
    folder = Path(
        cache_dir or os.environ.get("TORSIONKIT_CACHE") or Path.home() / ".cache" / "torsionkit"
    )
    path = folder / f"maps-{engine.name}-{key}.json"
    if path.is_file():
        try:
            maps = ControllerMaps.load(path)
        except (ValueError, OSError):
            maps = None
        if maps is not None and maps.meta.get("cache_key") == key:
            return maps
        path.unlink(missing_ok=True)  # a damaged, foreign or older cache file is rebuilt
    maps = build_maps(engine)
    maps = dataclasses.replace(maps, meta={**maps.meta, "cache_key": key})
    with contextlib.suppress(OSError):  # a read-only home is no reason to fail
        maps.save(path)
    return maps


@dataclass
class IdleSpeedControl:
    """PI idle speed control on the normalized torque request, with anti-windup.

    Parameters
    ----------
    target : float
        Idle speed target. [rad/s]
    proportional : float
        Request per speed error. [1/(rad/s)]
    integral : float
        Request per integrated speed error. [1/rad]
    feedforward : float
        Request that holds the target at the expected load. [-]
    """

    target: float
    proportional: float = 0.008
    integral: float = 0.012
    feedforward: float = 0.0
    state: float = 0.0

    def request(self, speed: float, dt: float) -> float:
        """Update with the measured ``speed`` [rad/s] over ``dt`` [s]; return the request [-]."""
        error = self.target - speed
        raw = self.feedforward + self.proportional * error + self.integral * self.state
        saturated_high = raw >= 1.0 and error > 0
        saturated_low = raw <= 0.0 and error < 0
        if not (saturated_high or saturated_low):
            self.state += error * dt
        raw = self.feedforward + self.proportional * error + self.integral * self.state
        return float(min(max(raw, 0.0), 1.0))


@dataclass
class FuelCut:
    """Fuel cut on overrun: cut while the driver asks for nothing above ``cut_above``.

    Fuel resumes below ``resume_below`` and then stays on (idle speed control takes over) until
    the driver asks for torque again, which re-arms the cut for the next overrun. Without that
    latch, a single threshold (the reference vehicle's 1200 rpm for both) would chatter: the
    driveline's shuffle after the resume carries the engine speed back above the threshold, and
    each crossing would cut and resume again, pumping the shuffle.

    Parameters
    ----------
    cut_above : float
        Fuel is cut on overrun above this speed. [rad/s]
    resume_below : float
        Fuel resumes below this speed. [rad/s]
    """

    cut_above: float
    resume_below: float
    active: bool = False
    armed: bool = True

    def firing(self, speed: float, request: float) -> bool:
        """Whether the cylinders fire at ``speed`` [rad/s] and the driver's request u [-].

        The request is the driver's (or the maneuver's), not idle speed control's.
        """
        if request > 0.0:
            self.active = False
            self.armed = True
        elif self.active:
            if speed < self.resume_below:
                self.active = False
                self.armed = False
        elif self.armed and speed > self.cut_above:
            self.active = True
        return not self.active


@dataclass
class SpeedDriver(IdleSpeedControl):
    """A driver following a vehicle-speed target: PI on the torque request, with anti-windup.

    The default gains close the loop in about 1 s on the compact car in 3rd gear (a request of
    1 accelerates it at about 2 m/s²).

    Parameters
    ----------
    target : float
        Vehicle-speed target. [m/s]
    proportional : float
        Request per speed error. [1/(m/s)]
    integral : float
        Request per integrated speed error. [1/m]
    feedforward : float
        Request at the start. [-]
    """

    proportional: float = 0.5
    integral: float = 0.2
