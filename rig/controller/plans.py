"""Test plans: YAML schema, rendering to a command trajectory, and actuator-limit checks.

A plan (``configs/tests/*.yaml``)::

    name: heave_sweep            # optional, default: file stem
    test_id: 1                   # RigControl.TestId
    ramp_in_s: 2.0               # cosine fade-in of every command
    ramp_out_s: 1.0              # cosine fade-out at the end
    rate_hz: 200                 # command stream rate (default: the DBC cycle of the commands)
    wheelbase_m: 3.1             # optional; else from --car
    limits: {stroke_m: 0.04}     # optional, only tighter than the rig's
    wheelpan: [ {type: swept_sine, mode: heave, ...} ]   # summed
    aero: [ {type: static_downforce, total_n: 4000} ]    # summed

Signals are summed per channel and multiplied by the fade w(t) (w = (1 - cos(pi t/T_in))/2 rising,
the mirror falling), the rate by the product rule: d(w x)/dt = w x' + w' x.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rig.controller.signals import MODES, Geometry, Signal, make_signal
from rig.core.corners import CORNERS
from rig.core.rigspec import RigSpec
from rig.core.schema import Param, check_mapping
from rig.errors import PlanError
from rig.model.config import CarConfig

MODE_CODES = {
    "idle": 0,
    "heave": 1,
    "pitch": 2,
    "roll": 3,
    "warp": 4,
    "single_corner": 5,
    "replay": 6,
    "custom": 7,
}

_PLAN_PARAMS = {
    "name": Param(str, default=None),
    "description": Param(str, default=""),
    "test_id": Param(int, default=1, min=0, max=65535),
    "ramp_in_s": Param(default=0.5, min=0.0),
    "ramp_out_s": Param(default=0.5, min=0.0),
    "rate_hz": Param(default=None, positive=True),
    "duration_s": Param(default=None, positive=True),
    "wheelbase_m": Param(default=None, positive=True),
    "limits": Param(dict, default=None),
    "wheelpan": Param(list, default=[]),
    "aero": Param(list, default=[]),
}
_LIMIT_PARAMS = {
    "stroke_m": Param(default=None, positive=True),
    "velocity_m_per_s": Param(default=None, positive=True),
    "acceleration_m_per_s2": Param(default=None, positive=True),
    "force_min_n": Param(default=None),
    "force_max_n": Param(default=None),
}


@dataclass(frozen=True)
class Limits:
    """What a plan may command: wheelpan stroke (+-), velocity, acceleration; aero force range."""

    stroke_m: float
    velocity_m_per_s: float
    acceleration_m_per_s2: float
    force_min_n: float
    force_max_n: float

    @classmethod
    def from_rig(cls, rig: RigSpec) -> Limits:
        return cls(
            stroke_m=rig.wheelpan.stroke_m,
            velocity_m_per_s=rig.wheelpan.velocity_m_per_s,
            acceleration_m_per_s2=rig.wheelpan.acceleration_m_per_s2,
            force_min_n=rig.aero.force_min_n,
            force_max_n=rig.aero.force_max_n,
        )


@dataclass(frozen=True)
class Trajectory:
    """A rendered plan on a uniform grid: time last, channels first.

    ``position_m``/``velocity_m_per_s``/``acceleration_m_per_s2``: (4, n) wheelpans fl fr rl rr;
    ``force_n``: (3, n) aero actuators; ``frequency_hz``: (n,) instantaneous excitation frequency
    of the first swept/dwell signal (NaN elsewhere); ``fade``: (n,) the ramp window.
    """

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_per_s: np.ndarray
    acceleration_m_per_s2: np.ndarray
    force_n: np.ndarray
    frequency_hz: np.ndarray
    fade: np.ndarray

    @property
    def rate_hz(self) -> float:
        return 1.0 / float(self.t_s[1] - self.t_s[0])


@dataclass(frozen=True)
class Plan:
    """A validated test plan; :meth:`render` evaluates it on a grid."""

    source: str
    name: str
    description: str
    test_id: int
    mode: str
    ramp_in_s: float
    ramp_out_s: float
    rate_hz: float | None
    duration_s: float
    limits: Mapping[str, float | None]
    wheelpan: tuple[Signal, ...]
    aero: tuple[Signal, ...]
    aero_names: tuple[str, ...]

    @property
    def mode_code(self) -> int:
        return MODE_CODES[self.mode]

    def fade(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ramp window w = w_in(t) w_out(D - t) and dw/dt = w_in' w_out - w_in w_out' (cosine ramps)."""
        w_in, dw_in = _cos_ramp(t_s, self.ramp_in_s)
        w_out, dw_out = _cos_ramp(self.duration_s - t_s, self.ramp_out_s)
        return w_in * w_out, dw_in * w_out - w_in * dw_out

    def render(self, rate_hz: float) -> Trajectory:
        """Evaluate every signal, sum per channel, apply the fade; grid t = k / rate_hz, k = 0..N."""
        n = round(self.duration_s * rate_hz) + 1
        t = np.arange(n) / rate_hz
        pos = np.zeros((4, n))
        vel = np.zeros((4, n))
        force = np.zeros((len(self.aero_names), n))
        dforce = np.zeros_like(force)
        freq = np.full(n, np.nan)
        for sig in self.wheelpan:
            x, v = sig.evaluate(t)
            pos += x
            vel += v
            f = sig.frequency_hz(t)
            freq = np.where(np.isnan(freq), f, freq)
        for sig in self.aero:
            f_n, df_n = sig.evaluate(t)
            force += f_n
            dforce += df_n
        w, dw = self.fade(t)
        vel = vel * w + pos * dw
        pos = pos * w
        force = force * w
        acc = np.gradient(vel, 1.0 / rate_hz, axis=-1)
        return Trajectory(
            t_s=t,
            position_m=pos,
            velocity_m_per_s=vel,
            acceleration_m_per_s2=acc,
            force_n=force,
            frequency_hz=freq,
            fade=w,
        )

    def effective_limits(self, rig: RigSpec) -> Limits:
        """The rig's limits, tightened (never widened) by the plan's ``limits`` section."""
        limits = Limits.from_rig(rig)
        changes: dict[str, float] = {}
        for key, value in self.limits.items():
            if value is None:
                continue
            rig_value = getattr(limits, key)
            tighter = max(value, rig_value) if key == "force_min_n" else min(value, rig_value)
            changes[key] = tighter
        return replace(limits, **changes)


def _cos_ramp(tau: np.ndarray, ramp_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(1 - cos(pi tau / T)) / 2 on [0, T] (1 after; 1 everywhere for T = 0) and its derivative."""
    if ramp_s <= 0:
        return np.ones_like(tau), np.zeros_like(tau)
    u = np.clip(tau / ramp_s, 0.0, 1.0)
    inside = (tau > 0) & (tau < ramp_s)
    return 0.5 * (1 - np.cos(np.pi * u)), np.where(inside, 0.5 * np.pi / ramp_s * np.sin(np.pi * u), 0.0)


def _plan_mode(wheelpan: tuple[Signal, ...]) -> str:
    modes = {sig.p.get("mode") for sig in wheelpan}
    if not wheelpan:
        return "idle"
    if len(modes) == 1 and None not in modes:
        mode = modes.pop()
        return "single_corner" if mode in CORNERS else mode
    if all(sig.name == "replay" for sig in wheelpan):
        return "replay"
    return "custom"


def load_plan(path: str | Path, *, geometry: Geometry | None = None) -> Plan:
    """Read and validate a plan YAML; PlanError (one line naming file and key) on any problem."""
    path = Path(path)
    source = str(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as err:
        raise PlanError(f"{source}: cannot read plan: {err.strerror}") from err
    except yaml.YAMLError as err:
        raise PlanError(f"{source}: not valid YAML: {str(err).splitlines()[0]}") from err
    return plan_from_mapping(raw, source=source, geometry=geometry)


def plan_from_mapping(raw: Any, *, source: str, geometry: Geometry | None = None) -> Plan:
    """Validate a plan mapping (see module docstring)."""
    p = check_mapping(raw, _PLAN_PARAMS, source=source, where="plan")
    limits = check_mapping(p["limits"] or {}, _LIMIT_PARAMS, source=source, where="plan.limits")
    geometry = geometry or Geometry()
    if p["wheelbase_m"] is not None:
        geometry = replace(geometry, wheelbase_m=p["wheelbase_m"])
    wheelpan = tuple(
        make_signal(spec, source=source, where=f"plan.wheelpan[{i}]", geometry=geometry, target="wheelpan")
        for i, spec in enumerate(p["wheelpan"])
    )
    aero = tuple(
        make_signal(spec, source=source, where=f"plan.aero[{i}]", geometry=geometry, target="aero")
        for i, spec in enumerate(p["aero"])
    )
    if not wheelpan and not aero:
        raise PlanError(f"{source}: plan.wheelpan: a plan needs at least one wheelpan or aero signal")
    ends = [s.start_s + s.duration_s for s in (*wheelpan, *aero) if s.duration_s is not None]
    duration = p["duration_s"] or (max(ends) if ends else None)
    if duration is None:
        raise PlanError(f"{source}: plan.duration_s: no signal has a finite duration: set duration_s")
    if p["ramp_in_s"] > duration or p["ramp_out_s"] > duration:
        raise PlanError(
            f"{source}: plan.ramp_in_s: ramps ({p['ramp_in_s']:g} s, {p['ramp_out_s']:g} s) "
            f"exceed the plan duration {duration:g} s"
        )
    name = p["name"] or Path(source).stem
    return Plan(
        source=source,
        name=name,
        description=p["description"],
        test_id=p["test_id"],
        mode=_plan_mode(wheelpan),
        ramp_in_s=p["ramp_in_s"],
        ramp_out_s=p["ramp_out_s"],
        rate_hz=p["rate_hz"],
        duration_s=float(duration),
        limits=limits,
        wheelpan=wheelpan,
        aero=aero,
        aero_names=geometry.aero_names,
    )


def check_limits(traj: Trajectory, limits: Limits, *, source: str, aero_names: tuple[str, ...]) -> None:
    """Refuse a trajectory that exceeds any limit: PlanError naming the limit, actuator, time and values.

    Of all violations the earliest in time is reported.
    """
    checks: list[tuple[float, str]] = []

    def first_violation(
        values: np.ndarray, bound: float, above: bool, limit: str, names: tuple[str, ...], unit: str
    ) -> None:
        bad = values > bound if above else values < bound
        if not bad.any():
            return
        rows, cols = np.nonzero(bad)
        k = int(np.argmin(cols))
        row, col = int(rows[k]), int(cols[k])
        t = float(traj.t_s[col])
        relation = ">" if above else "<"
        checks.append(
            (
                t,
                f"{source}: plan exceeds the {limit} limit of {names[row]} at t={t:.3f} s: "
                f"{values[row, col]:.4g} {unit} {relation} {bound:.4g} {unit}",
            )
        )

    wheelpans = tuple(f"wheelpan_{c}" for c in CORNERS)
    first_violation(np.abs(traj.position_m), limits.stroke_m, True, "stroke", wheelpans, "m")
    first_violation(
        np.abs(traj.velocity_m_per_s), limits.velocity_m_per_s, True, "velocity", wheelpans, "m/s"
    )
    first_violation(
        np.abs(traj.acceleration_m_per_s2),
        limits.acceleration_m_per_s2,
        True,
        "acceleration",
        wheelpans,
        "m/s^2",
    )
    first_violation(traj.force_n, limits.force_max_n, True, "force", aero_names, "N")
    first_violation(traj.force_n, limits.force_min_n, False, "force", aero_names, "N")
    if checks:
        raise PlanError(min(checks)[1])


def peaks(traj: Trajectory) -> dict[str, float]:
    """Peak absolute command per quantity (for ``rig controller --check``)."""
    return {
        "stroke_m": float(np.abs(traj.position_m).max()),
        "velocity_m_per_s": float(np.abs(traj.velocity_m_per_s).max()),
        "acceleration_m_per_s2": float(np.abs(traj.acceleration_m_per_s2).max()),
        "force_max_n": float(traj.force_n.max()) if traj.force_n.size else 0.0,
        "force_min_n": float(traj.force_n.min()) if traj.force_n.size else 0.0,
    }


__all__ = [
    "MODES",
    "MODE_CODES",
    "Limits",
    "Plan",
    "Trajectory",
    "check_limits",
    "load_plan",
    "peaks",
    "plan_from_mapping",
    "sweep_report",
]


def sweep_report(
    traj: Trajectory, t_s: np.ndarray, achieved_m: np.ndarray, *, corner: int = 0, bins: int = 24
) -> list[dict[str, float]]:
    """Commanded vs achieved wheelpan motion per frequency band of a swept or dwell plan.

    ``achieved_m`` (n,) is one corner's position feedback on times ``t_s``; render ``traj`` on the
    same grid (interpolating a coarser command grid would bias the fit). Per log-spaced band of
    the instantaneous frequency (full-amplitude part only, fade = 1): the peak commanded velocity,
    and the achieved complex gain from a least-squares fit x_ach = a x_cmd + b x_q, where
    x_q = v_cmd / (2 pi f) is the command's quadrature (A cos phi for x_cmd = A sin phi), so
    gain = |a + jb| and phase = atan2(b, a); the achieved peak velocity is gain x commanded.
    """
    freq = traj.frequency_hz
    full = (traj.fade >= 1.0 - 1e-12) & np.isfinite(freq)
    if not full.any():
        return []
    x_cmd = np.interp(t_s, traj.t_s, traj.position_m[corner])
    v_cmd = np.interp(t_s, traj.t_s, traj.velocity_m_per_s[corner])
    f_on = np.interp(t_s, traj.t_s, np.where(full, freq, np.nan))
    edges = np.geomspace(np.nanmin(freq[full]), np.nanmax(freq[full]) * (1 + 1e-9), bins + 1)
    out = []
    for lo, hi in itertools.pairwise(edges):
        sel_cmd = full & (freq >= lo) & (freq < hi)
        sel = np.isfinite(f_on) & (f_on >= lo) & (f_on < hi)
        if sel_cmd.sum() < 4 or sel.sum() < 8:
            continue
        quad = v_cmd[sel] / (2 * np.pi * f_on[sel])
        (a, b), *_ = np.linalg.lstsq(np.stack([x_cmd[sel], quad], axis=1), achieved_m[sel], rcond=None)
        gain = float(np.hypot(a, b))
        v_peak = float(np.abs(traj.velocity_m_per_s[corner, sel_cmd]).max())
        out.append(
            {
                "f_lo_hz": float(lo),
                "f_hi_hz": float(hi),
                "f_hz": float(np.sqrt(lo * hi)),
                "cmd_peak_velocity_m_per_s": v_peak,
                "achieved_peak_velocity_m_per_s": gain * v_peak,
                "gain": gain,
                "phase_deg": float(np.degrees(np.arctan2(b, a))),
            }
        )
    return out


def geometry_from_car(car: CarConfig) -> Geometry:
    """The plan geometry of a car: wheelbase (rear road delay) and aero actuator attachment points."""
    names = tuple(car.actuators)
    return Geometry(
        wheelbase_m=car.wheelbase_m,
        aero_names=names,
        aero_x_m=tuple(car.actuators[n].x_m for n in names),
        aero_y_m=tuple(car.actuators[n].y_m for n in names),
    )


def prepare_plan(
    plan_path: str | Path,
    *,
    car: CarConfig | None,
    rig: RigSpec,
    rate_hz: float | None,
    cycle_s: float,
) -> tuple[Plan, Trajectory, Any]:
    """Load, render and limit-check a plan; :class:`PlanError` before anything starts.

    The streaming rate is ``rate_hz``, else the plan's own, else ``1 / cycle_s`` (the DBC command
    cycle). Returns the plan, its rendered trajectory and the limits it was checked against.
    """
    plan = load_plan(plan_path, geometry=geometry_from_car(car) if car is not None else None)
    traj = plan.render(rate_hz or plan.rate_hz or 1.0 / cycle_s)
    limits = plan.effective_limits(rig)
    check_limits(traj, limits, source=plan.source, aero_names=plan.aero_names)
    return plan, traj, limits
