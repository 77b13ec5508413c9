"""Manoeuvres for the coupled track model: YAML files, driver models and lap traces (issue 9).

A manoeuvre file (``configs/manoeuvres/*.yaml``)::

    name: skidpad_ramp
    type: constant_radius      # constant_radius | step_steer | sine_steer | lap
    duration_s: 20.0
    radius_m: 9.0              # constant_radius: + left turn, - right turn
    speed_start_m_per_s: 6.0   # constant_radius: speed ramp over the duration
    speed_end_m_per_s: 12.0
    road: {type: iso8608, road_class: B, seed: 1}   # optional wheelpan inputs (ISO 8608, two tracks)
    drive: {rate_hz: 200, pad_in_s: 1.0, pad_out_s: 1.0}   # drive-file options (rig replay)

``step_steer``: ``speed_m_per_s``, ``steer_deg`` (road-wheel angle), ``at_s``, ``rise_s``;
``sine_steer``: ``speed_m_per_s``, ``amplitude_deg``, ``frequency_hz``, ``cycles``, ``at_s``;
``lap``: ``trace`` (CSV with ``distance_m`` or ``t_s``, ``speed_m_per_s``, ``curvature_per_m``; ``#`` lines
are comments), ``max_gap_m``. Path manoeuvres (constant radius, lap) are driven by a path-following steer
controller; all manoeuvres hold speed with the vehicle's PI speed controller.

Each type is a :class:`Manoeuvre` subclass registered in :data:`MANOEUVRES` by its ``kind`` (the YAML
``type``), with its own parameter table (``PARAMS``), its own checks (:meth:`Manoeuvre.check`) and its
part of the driver model (:meth:`Manoeuvre.plan`); :func:`run_manoeuvre` does the rest for all of them.

Path-following steer (kinematic feed-forward plus understeer, and feedback on the course):

    delta = (L + K V^2 / g) kappa_path - k_psi e_psi - k_y e_y - k_i int e_y dt,
    k_y = wn^2 L / V^2,  k_psi = 2 zeta wn L / V,

where ``e_y`` is the offset from the path (left positive), ``e_psi`` the course-angle error (heading plus
sideslip minus path heading) and ``K`` the bicycle understeer gradient at the static loads. With the
kinematic yaw response ``r = V delta / L`` the error dynamics are ``s^2 + 2 zeta wn s + wn^2``.
A car that leaves the path by more than ``max_offset_m`` or whose sideslip passes ``max_sideslip_deg``
stops the run with a one-line :class:`rig.errors.ConfigError` naming the manoeuvre, time and distance.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rig.core.iso8608 import ISO8608_GD_N0_M3, ISO8608_N0_PER_M, ISO8608_WAVINESS
from rig.core.registry import Registry
from rig.core.schema import Param, check_mapping
from rig.errors import ConfigError
from rig.model.model import G_M_PER_S2
from rig.track.tire import read_yaml
from rig.track.vehicle import CoupledVehicle, Driver, InitialState, TrackResult, VehicleConfig

MAX_SPEED_M_PER_S = 120.0
MAX_CURVATURE_PER_M = 0.5  # a 2 m radius: tighter than any car's turning circle
PATH_DS_M = 0.25  # sampling of the reference path (constant radius, lap)

_COMMON = {
    "name": Param(str, default=None),
    "description": Param(str, default=""),
    "type": Param(str),
    "dt_s": Param(default=0.001, positive=True, max=0.01),
    "road": Param(dict, default=None),
    "drive": Param(dict, default=None),
    "max_offset_m": Param(default=2.0, positive=True),
    "max_sideslip_deg": Param(default=25.0, positive=True, max=90.0),
}
_DRIVE_PARAMS = {
    "rate_hz": Param(default=200.0, positive=True),
    "pad_in_s": Param(default=1.0, min=0.0),
    "pad_out_s": Param(default=1.0, min=0.0),
}
_ROAD_PARAMS = {
    "type": Param(str, default="iso8608", choices=("iso8608",)),
    "road_class": Param(str, choices=tuple(ISO8608_GD_N0_M3)),
    "seed": Param(int, default=0, min=0),
    "n_min_per_m": Param(default=0.02, positive=True),
    "n_max_per_m": Param(default=4.0, positive=True),
    "components": Param(int, default=200, min=8),
}


@dataclass(frozen=True)
class DriverPlan:
    """A manoeuvre type's part of a run: the driver, the initial state, how long the run lasts and how far
    the road must reach (m); ``path`` is the path-following driver whose progress and offset the run
    checks and records (None for open-loop steer)."""

    driver: Driver
    initial: InitialState
    duration_s: float
    length_m: float
    path: PathDriver | None = None


@dataclass(frozen=True)
class Manoeuvre:
    """A validated manoeuvre file; the base of the manoeuvre types (module docstring).

    ``p`` holds the parameters of the type's table (``PARAMS``, with the common keys) with defaults filled
    in. A type sets ``kind`` (the YAML ``type``) and ``PARAMS``, may add checks in :meth:`check` and
    gives its part of the driver model in :meth:`plan`; it is registered in :data:`MANOEUVRES`.
    """

    kind: ClassVar[str] = ""
    PARAMS: ClassVar[dict[str, Param]] = {}

    name: str
    source: str
    p: dict[str, Any]
    dt_s: float
    max_offset_m: float
    max_sideslip_deg: float
    drive: dict[str, float]
    road: dict[str, Any] | None = None
    description: str = ""

    @classmethod
    def check(cls, p: dict[str, Any], *, source: str) -> None:
        """The type's own checks of its validated parameters ``p`` (may normalise them; default none)."""

    def plan(self, vehicle: CoupledVehicle) -> DriverPlan:
        """The driver, initial state, duration and road length of this manoeuvre on ``vehicle``."""
        raise NotImplementedError


MANOEUVRES: Registry[type[Manoeuvre]] = Registry("manoeuvre type", plural="types", key="kind")
"""The manoeuvre types by ``kind`` (the YAML ``type``; ``@MANOEUVRES.register`` on the class)."""


def load_manoeuvre(path: str | Path) -> Manoeuvre:
    """Read and validate a manoeuvre YAML (module docstring); one-line ConfigError on any problem."""
    return manoeuvre_from_mapping(read_yaml(path, what="manoeuvre"), source=str(path))


def manoeuvre_from_mapping(raw: Any, *, source: str = "<memory>") -> Manoeuvre:
    """Validate a manoeuvre mapping against its type's table (:data:`MANOEUVRES`); the type's instance."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping, got {type(raw).__name__}")
    if "type" not in raw:
        raise ConfigError(
            f"{source}: manoeuvre.type: missing required key; valid types: {', '.join(MANOEUVRES)}"
        )
    cls = MANOEUVRES.get(raw["type"], where=f"{source}: manoeuvre.type")
    p = check_mapping(raw, {**_COMMON, **cls.PARAMS}, source=source, where="manoeuvre", error=ConfigError)
    drive = check_mapping(
        p["drive"] or {}, _DRIVE_PARAMS, source=source, where="manoeuvre.drive", error=ConfigError
    )
    road = None
    if p["road"] is not None:
        road = check_mapping(
            p["road"], _ROAD_PARAMS, source=source, where="manoeuvre.road", error=ConfigError
        )
        if road["n_max_per_m"] <= road["n_min_per_m"]:
            raise ConfigError(f"{source}: manoeuvre.road.n_max_per_m: must exceed n_min_per_m")
    cls.check(p, source=source)
    return cls(
        name=p["name"] or Path(source).stem,
        source=source,
        p=p,
        dt_s=p["dt_s"],
        max_offset_m=p["max_offset_m"],
        max_sideslip_deg=p["max_sideslip_deg"],
        drive=drive,
        road=road,
        description=p["description"],
    )


# -- lap traces -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Trace:
    """A lap trace on increasing distance: speed (m/s) and path curvature (1/m, left turn positive)."""

    source: str
    distance_m: np.ndarray
    speed_m_per_s: np.ndarray
    curvature_per_m: np.ndarray
    rows: np.ndarray  # CSV line number of each sample (for messages)

    @property
    def lap_time_s(self) -> float:
        v = self.speed_m_per_s
        return float(np.sum(np.diff(self.distance_m) * 2.0 / (v[1:] + v[:-1])))


def load_trace(path: str | Path, *, max_gap_m: float = 5.0) -> Trace:
    """Read a speed/curvature CSV; one-line ConfigError for a missing column, a blank or non-finite cell,
    a non-increasing distance or time, a gap wider than ``max_gap_m`` and unphysical values."""
    source = str(path)
    try:
        with Path(path).open(newline="") as f:
            lines = [
                (i + 1, row)
                for i, row in enumerate(csv.reader(f))
                if row and not row[0].lstrip().startswith("#")
            ]
    except OSError as err:
        raise ConfigError(f"{source}: cannot read lap trace: {err.strerror or err}") from err
    if len(lines) < 3:
        raise ConfigError(
            f"{source}: lap trace needs a header and at least 2 rows, got {max(len(lines) - 1, 0)}"
        )
    header_line, header = lines[0]
    header = [h.strip() for h in header]
    axis = "distance_m" if "distance_m" in header else ("t_s" if "t_s" in header else None)
    missing = [c for c in ("speed_m_per_s", "curvature_per_m") if c not in header] + (
        [] if axis else ["distance_m|t_s"]
    )
    if missing:
        raise ConfigError(
            f"{source}: line {header_line}: header must name distance_m (or t_s), speed_m_per_s, "
            "curvature_per_m; "
            f"missing {', '.join(missing)}"
        )
    cols = {c: header.index(c) for c in (axis, "speed_m_per_s", "curvature_per_m")}
    data = np.empty((len(lines) - 1, 3))
    rows = np.empty(len(lines) - 1, dtype=int)
    for n, (line_no, row) in enumerate(lines[1:]):
        rows[n] = line_no
        for j, (name, col) in enumerate(cols.items()):
            cell = row[col].strip() if col < len(row) else ""
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ConfigError(f"{source}: line {line_no}: {name}: expected a finite number, got {cell!r}")
            data[n, j] = value
    x, speed, curv = data.T
    step = np.diff(x)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0])
        raise ConfigError(
            f"{source}: line {rows[i + 1]}: {axis} must increase, got {x[i + 1]:g} after {x[i]:g}"
        )
    bad_v = np.flatnonzero((speed <= 0) | (speed > MAX_SPEED_M_PER_S))
    if bad_v.size:
        i = int(bad_v[0])
        raise ConfigError(
            f"{source}: line {rows[i]}: speed_m_per_s: expected 0 < v <= {MAX_SPEED_M_PER_S:g}, "
            f"got {speed[i]:g}"
        )
    bad_k = np.flatnonzero(np.abs(curv) > MAX_CURVATURE_PER_M)
    if bad_k.size:
        i = int(bad_k[0])
        raise ConfigError(
            f"{source}: line {rows[i]}: curvature_per_m: |curvature| must be <= {MAX_CURVATURE_PER_M:g} 1/m "
            f"(radius >= {1 / MAX_CURVATURE_PER_M:g} m), got {curv[i]:g}"
        )
    distance = (
        x if axis == "distance_m" else np.concatenate([[0.0], np.cumsum(step * (speed[1:] + speed[:-1]) / 2)])
    )
    gaps = np.flatnonzero(np.diff(distance) > max_gap_m)
    if gaps.size:
        i = int(gaps[0])
        raise ConfigError(
            f"{source}: line {rows[i + 1]}: gap of {distance[i + 1] - distance[i]:.3g} m in the trace "
            f"(distance {distance[i]:.1f} -> {distance[i + 1]:.1f} m; max_gap_m {max_gap_m:g})"
        )
    return Trace(source, distance - distance[0], speed, curv, rows)


def check_trace_feasible(trace: Trace, vehicle: CoupledVehicle) -> None:
    """Refuse a lap whose required ``v^2 kappa`` exceeds the tyres' steady lateral capacity (first row)."""
    need = trace.speed_m_per_s**2 * np.abs(trace.curvature_per_m)
    cap = np.array([vehicle.lateral_capacity_m_per_s2(v) for v in trace.speed_m_per_s])
    bad = np.flatnonzero(need > cap)
    if bad.size:
        i = int(bad[0])
        raise ConfigError(
            f"{trace.source}: line {trace.rows[i]}: the tyres cannot hold this lap: "
            f"at {trace.distance_m[i]:.1f} m "
            f"v = {trace.speed_m_per_s[i]:.3g} m/s on curvature {trace.curvature_per_m[i]:.4g} 1/m needs "
            f"a_y = {need[i]:.3g} m/s^2, the car gives about {cap[i]:.3g} m/s^2"
        )


# -- paths and drivers ------------------------------------------------------------------------------------


@dataclass
class Path2D:
    """A reference path sampled every ``ds_m`` from 0: position, heading (unwrapped) and curvature."""

    ds_m: float
    x_m: list[float]
    y_m: list[float]
    psi_rad: list[float]
    kappa_per_m: list[float]

    @classmethod
    def from_curvature(cls, kappa_per_m: np.ndarray, ds_m: float) -> Path2D:
        """Integrate ``psi' = kappa``, ``x' = cos psi``, ``y' = sin psi`` over distance (trapezoidal)."""
        k = np.asarray(kappa_per_m, float)
        psi = np.concatenate([[0.0], np.cumsum((k[1:] + k[:-1]) / 2 * ds_m)])
        # exact for constant curvature over each step: chord at the mean heading
        mid = (psi[1:] + psi[:-1]) / 2
        half = (psi[1:] - psi[:-1]) / 2
        chord = ds_m * np.where(np.abs(half) > 1e-12, np.sin(half) / np.where(half == 0, 1, half), 1.0)
        x = np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
        y = np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
        return cls(ds_m, x.tolist(), y.tolist(), psi.tolist(), k.tolist())

    @property
    def length_m(self) -> float:
        return self.ds_m * (len(self.x_m) - 1)


class PathDriver:
    """Path-following steer + a speed target from ``speed(t, s) -> (v, dv/dt)`` (module docstring).

    ``command`` is a closure over the path lists (the loop calls it every step); the progress ``s_m`` is
    advanced by projecting the car's position onto the path tangent once per step, and ``log`` collects
    ``(s, e_y)`` per step.
    """

    def __init__(
        self,
        path: Path2D,
        speed: Callable[[float, float], tuple[float, float]],
        wheelbase_m: float,
        understeer_rad: float,
        end_m: float,
        *,
        wn_rad_per_s: float = 2.5,
        zeta: float = 0.9,
        ki_ratio_per_s: float = 0.3,
        preview_s: float = 0.05,
        max_steer_rad: float = 0.5,
    ) -> None:
        self.path, self.end_m = path, end_m
        self.log: list[tuple[float, float]] = []
        state = [0.0, 0.0, 0.0, 0.0]  # s, e_y, integral of e_y, last t
        self._state = state
        xs, ys, hs, ks = path.x_m, path.y_m, path.psi_rad, path.kappa_per_m
        inv_ds, last = 1.0 / path.ds_m, len(xs) - 2
        big_l, wn2, two_zw = wheelbase_m, wn_rad_per_s**2, 2 * zeta * wn_rad_per_s
        us_per_g = understeer_rad / G_M_PER_S2
        cos, sin, atan2, pi, two_pi = math.cos, math.sin, math.atan2, math.pi, 2 * math.pi
        log = self.log.append

        def command(
            t_s: float, x_m: float, y_m: float, psi_rad: float, vx: float, vy: float, r: float
        ) -> tuple[float, float, float, bool]:
            s_m = state[0]
            u = s_m * inv_ds
            i = int(u)
            i = 0 if i < 0 else (last if i > last else i)
            f = u - i
            ph = hs[i] + f * (hs[i + 1] - hs[i])
            dx = x_m - (xs[i] + f * (xs[i + 1] - xs[i]))
            dy = y_m - (ys[i] + f * (ys[i + 1] - ys[i]))
            c, s = cos(ph), sin(ph)
            s_m += dx * c + dy * s
            e_y = dy * c - dx * s  # perpendicular offset: unchanged to first order by the along-track step
            v = vx if vx > 5.0 else 5.0
            u = (s_m + preview_s * v) * inv_ds
            j = int(u)
            j = 0 if j < 0 else (last if j > last else j)
            k_prev = ks[j] + (u - j) * (ks[j + 1] - ks[j])
            e_psi = psi_rad + atan2(vy, vx if vx > 0.1 else 0.1) - ph
            e_psi = (e_psi + pi) % two_pi - pi
            k_y = wn2 * big_l / (v * v)
            integ = state[2] + e_y * (t_s - state[3])
            lim = 0.04 / (k_y * ki_ratio_per_s)  # the integral term is limited to about 2.3 deg
            integ = lim if integ > lim else (-lim if integ < -lim else integ)
            delta = (
                (big_l + us_per_g * v * v) * k_prev
                - two_zw * big_l / v * e_psi
                - k_y * (e_y + ki_ratio_per_s * integ)
            )
            delta = (
                max_steer_rad
                if delta > max_steer_rad
                else (-max_steer_rad if delta < -max_steer_rad else delta)
            )
            state[0], state[1], state[2], state[3] = s_m, e_y, integ, t_s
            v_t, a_ff = speed(t_s, s_m)
            log((s_m, e_y))
            return delta, v_t, a_ff, s_m >= end_m

        self.command = command

    @property
    def s_m(self) -> float:
        """Progress along the path (m)."""
        return self._state[0]

    @property
    def e_y_m(self) -> float:
        """Offset from the path, left positive (m)."""
        return self._state[1]


@dataclass
class OpenLoopDriver:
    """Steer from a function of time, speed held constant."""

    steer: Callable[[float], float]
    speed_m_per_s: float

    def command(
        self, t_s: float, x_m: float, y_m: float, psi_rad: float, vx: float, vy: float, r: float
    ) -> tuple[float, float, float, bool]:
        return self.steer(t_s), self.speed_m_per_s, 0.0, False


# -- roads -------------------------------------------------------------------------------------------------


def road_function(
    spec: dict[str, Any], *, wheelbase_m: float, length_m: float
) -> Callable[[float], tuple[list[float], list[float]]]:
    """ISO 8608 road (two independent tracks) as ``road(distance) -> (zr (4), dz/dx (4))``.

    z(x) = sum A_i cos(2 pi n_i x + phi_i), A_i = sqrt(2 G(n_i) dn_i), G = Gd(n0) (n/n0)^-2 (as the rig's
    ``iso8608_road`` signal, but on distance); sampled every 0.05 m over the run, linearly interpolated.
    The front axle is at the travelled distance + wheelbase (so the rear starts at 0).
    """
    ds = 0.05
    xs = np.arange(0.0, length_m + wheelbase_m + 10.0, ds)
    edges = np.geomspace(spec["n_min_per_m"], spec["n_max_per_m"], spec["components"] + 1)
    n = np.sqrt(edges[:-1] * edges[1:])
    gd = ISO8608_GD_N0_M3[spec["road_class"]] * (n / ISO8608_N0_PER_M) ** -ISO8608_WAVINESS
    amp = np.sqrt(2 * gd * np.diff(edges))
    rng = np.random.default_rng(spec["seed"])
    tracks = []
    for _ in range(2):
        phase = rng.uniform(0, 2 * np.pi, n.size)
        arg = 2 * np.pi * np.outer(xs, n) + phase
        z = np.cos(arg) @ amp
        dz = -(np.sin(arg) * (2 * np.pi * n)) @ amp
        tracks.append((z.tolist(), dz.tolist()))
    (zl, dl), (zr_, dr) = tracks
    last = len(xs) - 2

    def road(distance: float) -> tuple[list[float], list[float]]:
        out_z, out_d = [], []
        for x, (z, d) in (
            (distance + wheelbase_m, (zl, dl)),
            (distance + wheelbase_m, (zr_, dr)),
            (distance, (zl, dl)),
            (distance, (zr_, dr)),
        ):
            u = x / ds
            i = min(int(u), last)
            f = u - i
            out_z.append(z[i] + f * (z[i + 1] - z[i]))
            out_d.append(d[i] + f * (d[i + 1] - d[i]))
        return out_z, out_d

    return road


# -- manoeuvre types ---------------------------------------------------------------------------------------


@MANOEUVRES.register
class ConstantRadius(Manoeuvre):
    """Constant radius (``radius_m``, + left): the start speed held for ``settle_s``, then ramped linearly to
    the end speed at ``duration_s``; path-following steer on the circle."""

    kind: ClassVar[str] = "constant_radius"
    PARAMS: ClassVar[dict[str, Param]] = {
        "duration_s": Param(positive=True),
        "radius_m": Param(),
        "speed_start_m_per_s": Param(positive=True, max=MAX_SPEED_M_PER_S),
        "speed_end_m_per_s": Param(positive=True, max=MAX_SPEED_M_PER_S),
        "settle_s": Param(default=1.0, min=0.0, doc="hold the start speed before the ramp"),
    }

    @classmethod
    def check(cls, p: dict[str, Any], *, source: str) -> None:
        if abs(p["radius_m"]) < 1.0 / MAX_CURVATURE_PER_M:
            raise ConfigError(
                f"{source}: manoeuvre.radius_m: |radius| must be >= {1 / MAX_CURVATURE_PER_M:g} m, "
                f"got {p['radius_m']!r}"
            )

    def plan(self, vehicle: CoupledVehicle) -> DriverPlan:
        p, ds = self.p, PATH_DS_M
        v0, v1, settle, duration = (
            p["speed_start_m_per_s"],
            p["speed_end_m_per_s"],
            p["settle_s"],
            p["duration_s"],
        )
        length = max(v0, v1) * duration * 1.2 + 50.0
        kappa = 1.0 / p["radius_m"]
        path = Path2D.from_curvature(np.full(int(length / ds) + 2, kappa), ds)
        ramp = max(duration - settle, 1e-9)

        def speed(t: float, s: float) -> tuple[float, float]:
            if t <= settle:
                return v0, 0.0
            u = min((t - settle) / ramp, 1.0)
            return v0 + (v1 - v0) * u, (v1 - v0) / ramp if u < 1.0 else 0.0

        driver = PathDriver(
            path, speed, vehicle.wheelbase_m, vehicle.understeer_gradient_rad(), end_m=path.length_m - 1.0
        )
        return DriverPlan(driver, vehicle.steady_initial(v0, kappa), duration, length, driver)


class _OpenLoopSteer(Manoeuvre):
    """Steer from a function of time (:meth:`steer`) at a constant speed from a straight-line start."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "duration_s": Param(positive=True),
        "speed_m_per_s": Param(positive=True, max=MAX_SPEED_M_PER_S),
    }

    def steer(self) -> Callable[[float], float]:
        """Road-wheel angle (rad) as a function of time (s)."""
        raise NotImplementedError

    def plan(self, vehicle: CoupledVehicle) -> DriverPlan:
        speed, duration = self.p["speed_m_per_s"], self.p["duration_s"]
        return DriverPlan(
            OpenLoopDriver(self.steer(), speed), vehicle.steady_initial(speed), duration, speed * duration
        )


@MANOEUVRES.register
class StepSteer(_OpenLoopSteer):
    """Step steer: ``steer_deg`` at ``at_s`` with a cosine rise over ``rise_s``, then held."""

    kind: ClassVar[str] = "step_steer"
    PARAMS: ClassVar[dict[str, Param]] = {
        **_OpenLoopSteer.PARAMS,
        "steer_deg": Param(min=-30.0, max=30.0),
        "at_s": Param(default=1.0, min=0.0),
        "rise_s": Param(default=0.1, positive=True),
    }

    def steer(self) -> Callable[[float], float]:
        amp, at, rise = math.radians(self.p["steer_deg"]), self.p["at_s"], self.p["rise_s"]

        def steer(t: float) -> float:
            u = (t - at) / rise
            if u <= 0.0:
                return 0.0
            return amp if u >= 1.0 else amp * 0.5 * (1.0 - math.cos(math.pi * u))

        return steer


@MANOEUVRES.register
class SineSteer(_OpenLoopSteer):
    """Sine steer: ``cycles`` periods of ``amplitude_deg`` at ``frequency_hz`` from ``at_s``."""

    kind: ClassVar[str] = "sine_steer"
    PARAMS: ClassVar[dict[str, Param]] = {
        **_OpenLoopSteer.PARAMS,
        "amplitude_deg": Param(positive=True, max=30.0),
        "frequency_hz": Param(positive=True, max=10.0),
        "cycles": Param(default=1.0, positive=True),
        "at_s": Param(default=1.0, min=0.0),
    }

    def steer(self) -> Callable[[float], float]:
        amp, at, f = math.radians(self.p["amplitude_deg"]), self.p["at_s"], self.p["frequency_hz"]
        end = at + self.p["cycles"] / f

        def steer(t: float) -> float:
            return amp * math.sin(2 * math.pi * f * (t - at)) if at < t < end else 0.0

        return steer


@MANOEUVRES.register
class Lap(Manoeuvre):
    """A lap of a speed/curvature trace (:func:`load_trace`): path-following steer on the trace's
    curvature, the trace's speed (and its derivative as feed-forward) as the target."""

    kind: ClassVar[str] = "lap"
    PARAMS: ClassVar[dict[str, Param]] = {
        "trace": Param(str),
        "max_gap_m": Param(default=5.0, positive=True),
        "duration_s": Param(default=None, positive=True, doc="default 1.5 x the trace's lap time"),
    }

    @classmethod
    def check(cls, p: dict[str, Any], *, source: str) -> None:
        """A relative ``trace`` is relative to the manoeuvre file."""
        trace = Path(p["trace"])
        p["trace"] = str(trace if trace.is_absolute() else Path(source).parent / trace)

    def plan(self, vehicle: CoupledVehicle) -> DriverPlan:
        p, ds = self.p, PATH_DS_M
        trace = load_trace(p["trace"], max_gap_m=p["max_gap_m"])
        check_trace_feasible(trace, vehicle)
        grid = np.arange(0.0, trace.distance_m[-1] + ds, ds)
        kappa_g = np.interp(grid, trace.distance_m, trace.curvature_per_m)
        speed_g = np.interp(grid, trace.distance_m, trace.speed_m_per_s)
        acc_g = speed_g * np.gradient(speed_g, ds)
        path = Path2D.from_curvature(kappa_g, ds)
        sp, ac, n_last = speed_g.tolist(), acc_g.tolist(), len(grid) - 2

        def speed(t: float, s: float) -> tuple[float, float]:
            u = (s if s > 0.0 else 0.0) / ds
            i = min(int(u), n_last)
            f = u - i
            return sp[i] + f * (sp[i + 1] - sp[i]), ac[i] + f * (ac[i + 1] - ac[i])

        driver = PathDriver(
            path, speed, vehicle.wheelbase_m, vehicle.understeer_gradient_rad(), end_m=path.length_m - 0.5
        )
        v0, k0 = float(trace.speed_m_per_s[0]), float(trace.curvature_per_m[0])
        duration = p["duration_s"] or 1.5 * trace.lap_time_s + 5.0
        return DriverPlan(
            driver, vehicle.steady_initial(v0, k0), duration, float(trace.distance_m[-1]) * 1.5, driver
        )


# -- running -----------------------------------------------------------------------------------------------


def run_manoeuvre(manoeuvre: Manoeuvre, vehicle: VehicleConfig | CoupledVehicle) -> TrackResult:
    """Run ``manoeuvre`` on the coupled model; ConfigError (one line) for a lap the car cannot hold."""
    veh = vehicle if isinstance(vehicle, CoupledVehicle) else CoupledVehicle(vehicle, dt_s=manoeuvre.dt_s)
    plan = manoeuvre.plan(veh)
    path_driver = plan.path
    road = None
    if manoeuvre.road is not None:
        road = road_function(manoeuvre.road, wheelbase_m=veh.wheelbase_m, length_m=plan.length_m)
    max_beta = math.radians(manoeuvre.max_sideslip_deg)
    max_off = manoeuvre.max_offset_m
    src = manoeuvre.source

    def check(t: float, vx: float, vy: float, r: float, speed_now: float) -> None:
        beta = math.atan2(vy, vx if vx > 0.1 else 0.1)
        if abs(beta) > max_beta:
            where = f" at {path_driver.s_m:.1f} m" if path_driver is not None else ""
            raise ConfigError(
                f"{src}: the car spun at t = {t:.2f} s{where}: sideslip {math.degrees(beta):.1f} deg exceeds "
                f"max_sideslip_deg {manoeuvre.max_sideslip_deg:g} (the tyres cannot hold it)"
            )
        if path_driver is not None and abs(path_driver.e_y_m) > max_off:
            raise ConfigError(
                f"{src}: the car left the path at t = {t:.2f} s, {path_driver.s_m:.1f} m: offset "
                f"{path_driver.e_y_m:+.2f} m exceeds max_offset_m {max_off:g} (lateral acceleration "
                f"{speed_now * r:.3g} m/s^2; the car gives about "
                f"{veh.lateral_capacity_m_per_s2(speed_now):.3g})"
            )

    result = veh.run(plan.driver, plan.initial, duration_s=plan.duration_s, road=road, check=check)
    if path_driver is not None:
        log = np.array(path_driver.log[: result.t_s.size]).T
        result.channels["path_s_m"] = log[:1]
        result.channels["path_offset_m"] = log[1:2]
    result.info.update({"manoeuvre": manoeuvre.name, "type": manoeuvre.kind, "source": src})
    return result


__all__ = [
    "MANOEUVRES",
    "ConstantRadius",
    "DriverPlan",
    "Lap",
    "Manoeuvre",
    "OpenLoopDriver",
    "Path2D",
    "PathDriver",
    "SineSteer",
    "StepSteer",
    "Trace",
    "check_trace_feasible",
    "load_manoeuvre",
    "load_trace",
    "manoeuvre_from_mapping",
    "road_function",
    "run_manoeuvre",
]
