"""Excitation signals for the seven-post rig: wheelpan displacements and aero/inertial actuator forces.

Each signal is a :class:`Signal` subclass registered in :data:`SIGNALS` by its ``name``; a test plan
lists them by ``type``. A signal validates its parameters once (:func:`rig.core.schema.check_mapping`)
and evaluates analytically on a time grid: wheelpan signals return displacement (m, z up) and velocity
(m/s) per corner ``fl fr rl rr``; aero signals return force (N, downforce positive) and its rate
per actuator (front, rear left, rear right). Arrays are ``(channels, time)``.

Modes (seed 002, "Test procedure"): ``heave`` (all wheelpans in phase), ``pitch`` (front up, rear
down: nose up positive), ``roll`` (left up, right down), ``warp`` (fl and rr up, fr and rl down)
and the single corners ``fl fr rl rr``.
"""

from __future__ import annotations

import csv
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import scipy.signal
from scipy.interpolate import CubicSpline, PchipInterpolator

from rig.controller.profile import DISTANCE_UNITS_M, ELEVATION_UNITS_M, read_profile, uniform_grid
from rig.core.corners import CORNERS
from rig.core.iso8608 import ISO8608_GD_N0_M3, ISO8608_N0_PER_M, ISO8608_WAVINESS
from rig.core.registry import Registry
from rig.core.resample import polyphase
from rig.core.schema import Param, check_mapping
from rig.errors import ConfigError, PlanError

MODES: dict[str, tuple[float, float, float, float]] = {
    "heave": (1.0, 1.0, 1.0, 1.0),
    "pitch": (1.0, 1.0, -1.0, -1.0),
    "roll": (1.0, -1.0, 1.0, -1.0),
    "warp": (1.0, -1.0, -1.0, 1.0),
    "fl": (1.0, 0.0, 0.0, 0.0),
    "fr": (0.0, 1.0, 0.0, 0.0),
    "rl": (0.0, 0.0, 1.0, 0.0),
    "rr": (0.0, 0.0, 0.0, 1.0),
}


@dataclass(frozen=True)
class Geometry:
    """Car geometry a signal may need: wheelbase (road delay) and aero actuator attachment points.

    ``aero_x_m``/``aero_y_m`` are the actuators' x (forward) and y (left) positions from the CG, in
    the car config's actuator order (front, rear left, rear right).
    """

    wheelbase_m: float | None = None
    aero_names: tuple[str, ...] = ("aero_front", "aero_rear_left", "aero_rear_right")
    aero_x_m: tuple[float, ...] | None = None
    aero_y_m: tuple[float, ...] | None = None


SIGNALS: Registry[type[Signal]] = Registry("signal", error=PlanError)
"""Every excitation signal by ``name`` (``@SIGNALS.register`` on the class), in definition order."""


class Signal(ABC):
    """Base of every excitation: parameter validation, the active window and evaluation.

    A subclass sets ``name``, ``target`` (``"wheelpan"`` or ``"aero"``) and ``PARAMS``, implements
    :meth:`_evaluate` on the local time ``tau = t - start_s`` and is decorated with
    ``@SIGNALS.register`` (a plan can then name it). Outside its window
    ``[start_s, start_s + duration_s]`` a signal is zero; ``duration_s = None`` lasts the plan.
    """

    name: ClassVar[str]
    target: ClassVar[str]
    PARAMS: ClassVar[dict[str, Param]] = {}
    COMMON: ClassVar[dict[str, Param]] = {
        "type": Param(str),
        "start_s": Param(default=0.0, min=0.0, doc="start of the window in the plan"),
    }

    def __init__(self, spec: Mapping[str, Any], *, source: str, where: str, geometry: Geometry) -> None:
        self.source = source
        self.where = where
        self.geometry = geometry
        self.p = check_mapping(spec, {**self.COMMON, **self.PARAMS}, source=source, where=where)
        self.start_s: float = self.p["start_s"]
        self._setup()

    @property
    def channels(self) -> int:
        return 4 if self.target == "wheelpan" else len(self.geometry.aero_names)

    def _setup(self) -> None:  # noqa: B027 - optional hook, not abstract
        """Derived constants and cross-parameter checks (override as needed)."""

    def _fail(self, key: str, message: str) -> PlanError:
        return PlanError(f"{self.source}: {self.where}.{key}: {message}")

    def _file(self) -> Path:
        """The signal's ``file``, relative to the plan's directory unless absolute."""
        path = Path(self.p["file"])
        return path if path.is_absolute() else Path(self.source).parent / path

    def _wheelbase(self) -> float:
        wheelbase = self.p.get("wheelbase_m") or self.geometry.wheelbase_m
        if wheelbase is None:
            raise self._fail("wheelbase_m", "needed for the rear-axle delay: set it or pass --car")
        return float(wheelbase)

    @property
    def duration_s(self) -> float | None:
        """Length of the active window (s); ``None`` = until the plan ends."""
        return self.p.get("duration_s")

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and rate, each ``(channels, len(t_s))``, zero outside the active window."""
        tau = np.asarray(t_s, dtype=float) - self.start_s
        end = np.inf if self.duration_s is None else self.duration_s
        active = (tau >= 0.0) & (tau <= end)
        value = np.zeros((self.channels, tau.size))
        rate = np.zeros_like(value)
        if active.any():
            v, r = self._evaluate(tau[active])
            value[:, active] = v
            rate[:, active] = r
        return value, rate

    def frequency_hz(self, t_s: np.ndarray) -> np.ndarray:
        """Instantaneous excitation frequency (Hz), NaN where the signal has none."""
        return np.full(np.shape(t_s), np.nan)

    @abstractmethod
    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and rate on the local times ``tau`` (all inside the window)."""


def make_signal(spec: Any, *, source: str, where: str, geometry: Geometry, target: str) -> Signal:
    """Build the signal of :data:`SIGNALS` named by ``spec['type']``; it must drive ``target``."""
    if not isinstance(spec, Mapping) or "type" not in spec:
        raise PlanError(f"{source}: {where}.type: missing required key")
    kind = spec["type"]
    if kind not in SIGNALS or SIGNALS[kind].target != target:
        raise PlanError(
            SIGNALS.unknown(
                kind,
                where=f"{source}: {where}.type",
                among=lambda n: SIGNALS[n].target == target,
                qualifier=target,
            )
        )
    return SIGNALS[kind](spec, source=source, where=where, geometry=geometry)


def _mode_vector(mode: str) -> np.ndarray:
    return np.asarray(MODES[mode], dtype=float)[:, None]


_MODE = Param(str, choices=tuple(MODES), doc="heave, pitch, roll, warp or one corner")


@SIGNALS.register
class SweptSine(Signal):
    """Constant-peak-velocity swept sine (seed 002: 0.5-20 Hz at 100 mm/s, the N = 1 road of eq. 23).

    x(t) = A(t) sin(phi(t)), A = v_peak / (2 pi f(t)), phi' = 2 pi f(t), so
    v(t) = A'(t) sin(phi) + v_peak cos(phi) with A' = -v_peak f' / (2 pi f^2).
    Log sweep: f = f0 (f1/f0)^(s/T), phi = 2 pi f0 T ((f1/f0)^(s/T) - 1) / ln(f1/f0);
    linear: f = f0 + (f1 - f0) s/T, phi = 2 pi (f0 s + (f1 - f0) s^2 / (2 T)).
    ``lead_s``/``tail_s`` dwell at f0/f1 before and after the sweep (room for the plan's ramps).
    """

    name = "swept_sine"
    target = "wheelpan"
    PARAMS: ClassVar[dict[str, Param]] = {
        "mode": _MODE,
        "f_start_hz": Param(positive=True),
        "f_stop_hz": Param(positive=True),
        "v_peak_m_per_s": Param(positive=True),
        "sweep_s": Param(positive=True),
        "sweep": Param(str, default="log", choices=("log", "linear")),
        "lead_s": Param(default=0.0, min=0.0),
        "tail_s": Param(default=0.0, min=0.0),
    }

    def _setup(self) -> None:
        if self.p["f_stop_hz"] == self.p["f_start_hz"]:
            raise self._fail("f_stop_hz", f"must differ from f_start_hz={self.p['f_start_hz']:g}")

    @property
    def duration_s(self) -> float:
        return self.p["lead_s"] + self.p["sweep_s"] + self.p["tail_s"]

    def _freq_phase(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """f(tau), df/dtau and phi(tau) (phase 0 at tau = 0)."""
        f0, f1, sweep_s, lead_s = (
            self.p["f_start_hz"],
            self.p["f_stop_hz"],
            self.p["sweep_s"],
            self.p["lead_s"],
        )
        s = np.clip(tau - lead_s, 0.0, sweep_s)
        in_sweep = (tau > lead_s) & (tau < lead_s + sweep_s)
        if self.p["sweep"] == "log":
            ratio = math.log(f1 / f0)
            f = f0 * np.exp(ratio * s / sweep_s)
            dfdt = np.where(in_sweep, f * ratio / sweep_s, 0.0)
            phase_sweep = 2 * np.pi * f0 * sweep_s * (np.exp(ratio * s / sweep_s) - 1.0) / ratio
        else:
            f = f0 + (f1 - f0) * s / sweep_s
            dfdt = np.where(in_sweep, (f1 - f0) / sweep_s, 0.0)
            phase_sweep = 2 * np.pi * (f0 * s + (f1 - f0) * s**2 / (2 * sweep_s))
        lead = np.minimum(tau, lead_s)
        tail = np.maximum(tau - lead_s - sweep_s, 0.0)
        phase = 2 * np.pi * f0 * lead + phase_sweep + 2 * np.pi * f1 * tail
        return f, dfdt, phase

    def frequency_hz(self, t_s: np.ndarray) -> np.ndarray:
        tau = np.asarray(t_s, dtype=float) - self.start_s
        f, _, _ = self._freq_phase(tau)
        return np.where((tau >= 0) & (tau <= self.duration_s), f, np.nan)

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v_peak = self.p["v_peak_m_per_s"]
        f, dfdt, phase = self._freq_phase(tau)
        amp = v_peak / (2 * np.pi * f)
        damp = -v_peak * dfdt / (2 * np.pi * f**2)
        x = amp * np.sin(phase)
        v = damp * np.sin(phase) + v_peak * np.cos(phase)
        mode = _mode_vector(self.p["mode"])
        return mode * x, mode * v


@SIGNALS.register
class SineDwell(Signal):
    """Sine at one frequency: give either ``amplitude_m`` or ``v_peak_m_per_s`` (= 2 pi f A)."""

    name = "sine_dwell"
    target = "wheelpan"
    PARAMS: ClassVar[dict[str, Param]] = {
        "mode": _MODE,
        "frequency_hz": Param(positive=True),
        "amplitude_m": Param(default=None, positive=True),
        "v_peak_m_per_s": Param(default=None, positive=True),
        "duration_s": Param(positive=True),
    }

    def _setup(self) -> None:
        if (self.p["amplitude_m"] is None) == (self.p["v_peak_m_per_s"] is None):
            raise self._fail("amplitude_m", "give exactly one of amplitude_m and v_peak_m_per_s")
        omega = 2 * np.pi * self.p["frequency_hz"]
        self.amplitude_m = self.p["amplitude_m"] or self.p["v_peak_m_per_s"] / omega

    def frequency_hz(self, t_s: np.ndarray) -> np.ndarray:
        tau = np.asarray(t_s, dtype=float) - self.start_s
        return np.where((tau >= 0) & (tau <= self.duration_s), self.p["frequency_hz"], np.nan)

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        omega = 2 * np.pi * self.p["frequency_hz"]
        mode = _mode_vector(self.p["mode"])
        return (
            mode * self.amplitude_m * np.sin(omega * tau),
            mode * self.amplitude_m * omega * np.cos(omega * tau),
        )


def _cosine_rise(tau: np.ndarray, rise_s: float) -> tuple[np.ndarray, np.ndarray]:
    """s = (1 - cos(pi tau / T)) / 2 on [0, T], 0 before, 1 after; and ds/dtau."""
    u = np.clip(tau / rise_s, 0.0, 1.0)
    inside = (tau > 0) & (tau < rise_s)
    return 0.5 * (1 - np.cos(np.pi * u)), np.where(inside, 0.5 * np.pi / rise_s * np.sin(np.pi * u), 0.0)


@SIGNALS.register
class Step(Signal):
    """Step of ``amplitude_m`` at ``at_s`` with a cosine rise over ``rise_s``, held to the window end."""

    name = "step"
    target = "wheelpan"
    PARAMS: ClassVar[dict[str, Param]] = {
        "mode": _MODE,
        "amplitude_m": Param(),
        "at_s": Param(default=0.0, min=0.0),
        "rise_s": Param(default=0.05, positive=True),
        "duration_s": Param(default=None, positive=True),
    }

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s, ds = _cosine_rise(tau - self.p["at_s"], self.p["rise_s"])
        mode = _mode_vector(self.p["mode"]) * self.p["amplitude_m"]
        return mode * s, mode * ds


@SIGNALS.register
class Bump(Signal):
    """A (1 - cos) bump of ``height_m`` and ``length_m`` driven over at ``speed_m_per_s``.

    z(x) = h/2 (1 - cos(2 pi x / L)) for 0 <= x <= L; the front axle meets it at ``at_s``, the
    rear axle ``wheelbase / speed`` later; ``side`` picks both tracks or one.
    """

    name = "bump"
    target = "wheelpan"
    PARAMS: ClassVar[dict[str, Param]] = {
        "height_m": Param(),
        "length_m": Param(positive=True),
        "speed_m_per_s": Param(positive=True),
        "side": Param(str, default="both", choices=("both", "left", "right")),
        "at_s": Param(default=0.0, min=0.0),
        "wheelbase_m": Param(default=None, positive=True),
        "duration_s": Param(default=None, positive=True),
    }

    def _setup(self) -> None:
        self.delay_s = self._wheelbase() / self.p["speed_m_per_s"]
        sides = {"both": (1, 1), "left": (1, 0), "right": (0, 1)}[self.p["side"]]
        self.gain = np.asarray(sides * 2, dtype=float)[:, None]

    def _profile(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        speed, length, height = self.p["speed_m_per_s"], self.p["length_m"], self.p["height_m"]
        x = speed * tau
        on = (x >= 0) & (x <= length)
        k = 2 * np.pi / length
        return (
            np.where(on, 0.5 * height * (1 - np.cos(k * x)), 0.0),
            np.where(on, 0.5 * height * k * speed * np.sin(k * x), 0.0),
        )

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        local = tau - self.p["at_s"]
        zf, vf = self._profile(local)
        zr, vr = self._profile(local - self.delay_s)
        return (self.gain * np.stack([zf, zf, zr, zr]), self.gain * np.stack([vf, vf, vr, vr]))


class SpectralRoad(Signal):
    """Random road from a one-sided displacement PSD G(n) (m^3, n in cycles/m), as a sum of sines.

    z(x) = sum_i A_i cos(2 pi n_i x + phi_i), A_i = sqrt(2 G(n_i) dn_i), random phases (seeded);
    one n_i in each of ``components`` log-spaced bins dn_i over [f_min/V, f_max/V], drawn
    log-uniformly inside its bin. Left and right tracks are independent (``tracks: independent``:
    their own frequencies and phases, so no frequency line is shared and a multi-input FRF can
    separate them) or equal (``identical``); the rear axle sees the front's profile
    ``wheelbase / V`` later (x = V t).
    """

    target = "wheelpan"
    ROAD_PARAMS: ClassVar[dict[str, Param]] = {
        "speed_m_per_s": Param(positive=True),
        "duration_s": Param(positive=True),
        "seed": Param(int, default=0, min=0),
        "f_min_hz": Param(default=0.5, positive=True),
        "f_max_hz": Param(default=30.0, positive=True),
        "components": Param(int, default=400, min=8),
        "tracks": Param(str, default="independent", choices=("independent", "identical")),
        "wheelbase_m": Param(default=None, positive=True),
    }

    @abstractmethod
    def psd_m3(self, n_per_m: np.ndarray) -> np.ndarray:
        """One-sided displacement PSD G(n), m^2 per (cycle/m)."""

    def _setup(self) -> None:
        if self.p["f_max_hz"] <= self.p["f_min_hz"]:
            raise self._fail(
                "f_max_hz", f"must exceed f_min_hz={self.p['f_min_hz']:g}, got {self.p['f_max_hz']:g}"
            )
        speed = self.p["speed_m_per_s"]
        edges = np.geomspace(self.p["f_min_hz"] / speed, self.p["f_max_hz"] / speed, self.p["components"] + 1)
        rng = np.random.default_rng(self.p["seed"])

        def track() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            n_per_m = edges[:-1] * (edges[1:] / edges[:-1]) ** rng.uniform(size=edges.size - 1)
            phase = rng.uniform(0, 2 * np.pi, n_per_m.size)
            return n_per_m, np.sqrt(2 * self.psd_m3(n_per_m) * np.diff(edges)), phase

        left = track()
        self.tracks = (left, left if self.p["tracks"] == "identical" else track())
        self.delay_s = self._wheelbase() / speed

    def _track(
        self, tau: np.ndarray, track: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """z and dz/dt of one track (n_i, A_i, phi_i). On a uniform grid, per block of B samples
        starting at t0: z = Re(E c), c_i = A_i exp(j (w_i t0 + phi_i)), E_ji = exp(j w_i j dt)
        (computed once), so each block is one complex matrix-vector product instead of B x N cosines."""
        n_per_m, amp_m, phase = track
        omega = 2 * np.pi * n_per_m * self.p["speed_m_per_s"]
        coef = amp_m * np.exp(1j * phase)
        z = np.empty(tau.size)
        v = np.empty(tau.size)
        block = 2048
        steps = np.diff(tau)
        if tau.size > 2 and np.allclose(steps, steps[0], rtol=0, atol=1e-12):
            e = np.exp(1j * np.outer(np.arange(min(block, tau.size)) * steps[0], omega))
            for i in range(0, tau.size, block):
                m = min(block, tau.size - i)
                c = coef * np.exp(1j * omega * tau[i])
                z[i : i + m] = (e[:m] @ c).real
                v[i : i + m] = (e[:m] @ (1j * omega * c)).real
            return z, v
        for i in range(0, tau.size, block):
            rot = np.exp(1j * np.outer(tau[i : i + block], omega))
            z[i : i + block] = (rot @ coef).real
            v[i : i + block] = (rot @ (1j * omega * coef)).real
        return z, v

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        left, right = self.tracks
        zfl, vfl = self._track(tau, left)
        zfr, vfr = self._track(tau, right)
        zrl, vrl = self._track(tau - self.delay_s, left)
        zrr, vrr = self._track(tau - self.delay_s, right)
        return np.stack([zfl, zfr, zrl, zrr]), np.stack([vfl, vfr, vrl, vrr])


@SIGNALS.register
class Iso8608Road(SpectralRoad):
    """ISO 8608 road of class A-H: Gd(n) = Gd(n0) (n / n0)^-w, n0 = 0.1 cycles/m, w = 2."""

    name = "iso8608_road"
    PARAMS: ClassVar[dict[str, Param]] = {
        "road_class": Param(str, choices=tuple(ISO8608_GD_N0_M3)),
        **SpectralRoad.ROAD_PARAMS,
    }

    def psd_m3(self, n_per_m: np.ndarray) -> np.ndarray:
        gd_n0 = ISO8608_GD_N0_M3[self.p["road_class"]]
        return gd_n0 * (n_per_m / ISO8608_N0_PER_M) ** -ISO8608_WAVINESS


@SIGNALS.register
class WongRoad(SpectralRoad):
    """Wong's road PSD (seed 002 eq. 20): S(Omega) = Csp Omega^-N, Omega in cycles/m, S in m^3."""

    name = "wong_road"
    PARAMS: ClassVar[dict[str, Param]] = {
        "csp": Param(positive=True, doc="Csp, m^2/(cycles/m)^(1-N)"),
        "waviness": Param(positive=True, doc="N, 1 to about 4"),
        **SpectralRoad.ROAD_PARAMS,
    }

    def psd_m3(self, n_per_m: np.ndarray) -> np.ndarray:
        return self.p["csp"] * n_per_m ** -self.p["waviness"]


@SIGNALS.register
class MeasuredRoad(Signal):
    """A measured road profile (:func:`rig.controller.profile.read_profile`) driven over at ``speed_m_per_s``.

    Front wheelpans follow the left and right tracks at x(tau) = x0 + V tau, the rear ones the same
    tracks a wheelbase behind, i.e. ``wheelbase / V`` later: z_rear(tau) = z_front(tau - L / V).
    Each track is a cubic spline on distance (not PCHIP, whose slope is zero at every sampled local
    extremum and so misstates the velocity of a rough road): z and dz/dt = V dz/dx are smooth; beyond
    the profile's ends a track holds its end value. The window runs from ``start_m`` (default: the
    first sample) over ``length_m`` (default: to the last sample), duration length / V.
    ``detrend`` removes each track's least-squares line (``linear``: grade and offset) or mean over
    that window, so the wheelpans move about their mid-stroke; ``scale`` multiplies the elevations.
    ``f_min_hz`` and ``f_max_hz`` (optional) keep the rig's band: each track is put on a uniform grid of
    its median spacing and high-passed at the wavenumber f_min / V, low-passed at f_max / V (4th-order
    Butterworth run forward and back: zero phase, -6 dB at each cut-off), so wavelengths longer than
    V / f_min (grades, hills) and shorter than V / f_max do not reach the wheelpans.
    """

    name = "road_profile"
    target = "wheelpan"
    PARAMS: ClassVar[dict[str, Param]] = {
        "file": Param(str),
        "speed_m_per_s": Param(positive=True),
        "distance_column": Param(str, default="distance"),
        "left_column": Param(str, default="left"),
        "right_column": Param(str, default="right"),
        "distance_units": Param(str, default="m", choices=tuple(DISTANCE_UNITS_M)),
        "elevation_units": Param(str, default="m", choices=tuple(ELEVATION_UNITS_M)),
        "start_m": Param(default=None, doc="profile distance where the front axle starts"),
        "length_m": Param(default=None, positive=True),
        "detrend": Param(str, default="linear", choices=("linear", "mean", "none")),
        "scale": Param(default=1.0),
        "f_min_hz": Param(default=None, positive=True, doc="high-pass cut-off at the driving speed"),
        "f_max_hz": Param(default=None, positive=True, doc="low-pass cut-off at the driving speed"),
        "wheelbase_m": Param(default=None, positive=True),
    }

    def _setup(self) -> None:
        path = self._file()
        try:
            profile = read_profile(
                path,
                distance=self.p["distance_column"],
                left=self.p["left_column"],
                right=self.p["right_column"],
                distance_units=self.p["distance_units"],
                elevation_units=self.p["elevation_units"],
            )
        except ConfigError as err:
            raise self._fail("file", str(err)) from err
        x, tracks = profile.distance_m, profile.tracks
        if self.p["f_min_hz"] is not None or self.p["f_max_hz"] is not None:
            x, tracks = self._band(x, tracks)
        x0 = x[0] if self.p["start_m"] is None else float(self.p["start_m"])
        x1 = x[-1] if self.p["length_m"] is None else x0 + float(self.p["length_m"])
        if not x[0] <= x0 < x1 <= x[-1] + 1e-9:
            raise self._fail(
                "start_m", f"window {x0:g}..{x1:g} m is not inside the profile {x[0]:g}..{x[-1]:g} m"
            )
        inside = (x >= x0) & (x <= x1)
        if inside.sum() < 2:
            raise self._fail("length_m", f"window {x0:g}..{x1:g} m holds fewer than 2 profile samples")
        detrended = []
        for z in tracks:
            z = z * self.p["scale"]
            if self.p["detrend"] == "linear":
                z = z - np.polyval(np.polyfit(x[inside], z[inside], 1), x)
            elif self.p["detrend"] == "mean":
                z = z - z[inside].mean()
            detrended.append(z)
        self.x0_m = float(x0)
        self._duration_s = float(x1 - x0) / self.p["speed_m_per_s"]
        self.delay_s = self._wheelbase() / self.p["speed_m_per_s"]
        self.x_range_m = (float(x[0]), float(x[-1]))
        self.spline = CubicSpline(x, np.stack(detrended), axis=1)

    def _band(
        self, x: np.ndarray, tracks: tuple[np.ndarray, np.ndarray]
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Both tracks on the uniform grid, band-limited to f_min / V .. f_max / V cycles/m (class doc)."""
        (dx, left), (_, right) = (uniform_grid(x, z) for z in tracks)
        speed, f_min, f_max = self.p["speed_m_per_s"], self.p["f_min_hz"], self.p["f_max_hz"]
        nyquist = 0.5 / dx
        for key, f in (("f_min_hz", f_min), ("f_max_hz", f_max)):
            if f is not None and f / speed >= nyquist:
                raise self._fail(
                    key,
                    f"{f:g} Hz at {speed:g} m/s is above the profile's Nyquist wavenumber {nyquist:g} "
                    f"cycles/m (spacing {dx:g} m)",
                )
        if f_min is not None and f_max is not None and f_min >= f_max:
            raise self._fail("f_max_hz", f"must exceed f_min_hz={f_min:g}, got {f_max:g}")
        stages = [("highpass", f_min), ("lowpass", f_max)]
        sos = np.concatenate(
            [
                scipy.signal.butter(4, f / speed, btype=kind, fs=1.0 / dx, output="sos")
                for kind, f in stages
                if f
            ]
        )
        grid = x[0] + dx * np.arange(left.size)
        return grid, (scipy.signal.sosfiltfilt(sos, left), scipy.signal.sosfiltfilt(sos, right))

    @property
    def duration_s(self) -> float:
        return self._duration_s

    def _tracks(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) z and dz/dt at the front-axle times ``tau``: dz/dt = V dz/dx, 0 off the profile."""
        speed = self.p["speed_m_per_s"]
        x = self.x0_m + speed * tau
        xc = np.clip(x, *self.x_range_m)
        on = (x >= self.x_range_m[0]) & (x <= self.x_range_m[1])
        return self.spline(xc), np.where(on, speed * self.spline(xc, 1), 0.0)

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        zf, vf = self._tracks(tau)
        zr, vr = self._tracks(tau - self.delay_s)
        return np.concatenate([zf, zr]), np.concatenate([vf, vr])


class _DriveFile:
    """Shared reader of the drive-file signals (:class:`Replay`, :class:`AeroReplay`): a CSV with a
    header naming ``t_s`` and the channels (``#`` lines and blank rows skipped), played by PCHIP
    interpolation (value and rate between samples) from its first time stamp.

    Played on a uniform grid coarser than a uniformly sampled file (a 1 kHz drive on the 200 Hz
    controller), the file first passes the anti-aliasing polyphase filter of rig.core.resample down to
    the grid's rate, so its content above the grid's Nyquist frequency is removed instead of folded into
    the band (150 Hz would play as 50 Hz)."""

    def _load_drive(self: Any, wanted: tuple[str, ...], *, gain: float, what: str) -> None:
        path = self._file()
        try:
            with path.open(newline="") as f:
                rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
        except OSError as err:
            raise self._fail("file", f"cannot read {what} {path}: {err.strerror}") from err
        header = [h.strip() for h in rows[0]] if rows else []
        missing = [c for c in wanted if c not in header]
        if missing:
            raise self._fail(
                "file", f"{path}: header must name {','.join(wanted)}, missing {','.join(missing)}"
            )
        cols = [header.index(c) for c in wanted]
        try:
            data = np.array([[float(r[c]) for c in cols] for r in rows[1:]], dtype=float)
        except (ValueError, IndexError) as err:
            raise self._fail("file", f"{path}: non-numeric or short row: {err}") from err
        if data.shape[0] < 2 or not np.all(np.diff(data[:, 0]) > 0) or not np.isfinite(data).all():
            raise self._fail("file", f"{path}: need >= 2 rows of finite values with increasing t_s")
        self.t0_s = float(data[0, 0])
        self.values = data[:, 1:] * gain
        self.spline = PchipInterpolator(data[:, 0] - self.t0_s, self.values, axis=0)
        self._duration_s = float(data[-1, 0] - self.t0_s)
        step = np.diff(data[:, 0])
        uniform = np.allclose(step, np.median(step), rtol=1e-3, atol=1e-7)
        self.file_rate_hz = 1.0 / float(np.median(step)) if uniform else None
        self._filtered: dict[float, PchipInterpolator] = {}

    @property
    def duration_s(self) -> float:
        return self._duration_s

    def _spline_for(self, tau: np.ndarray) -> PchipInterpolator:
        """The file's spline, or on a uniform grid coarser than the file that of the file filtered and
        resampled to the grid's rate (class docstring)."""
        if self.file_rate_hz is None or tau.size < 3:
            return self.spline
        step = np.diff(tau)
        rate_hz = 1.0 / float(step[0])
        if not np.allclose(step, step[0], rtol=1e-6) or rate_hz >= self.file_rate_hz * (1 - 1e-6):
            return self.spline
        key = round(rate_hz, 6)
        if key not in self._filtered:
            y, _, _ = polyphase(self.values.T, self.file_rate_hz, rate_hz)
            self._filtered[key] = PchipInterpolator(np.arange(y.shape[-1]) / rate_hz, y.T, axis=0)
        return self._filtered[key]

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        spline = self._spline_for(tau)
        return spline(tau).T, spline(tau, 1).T


@SIGNALS.register
class Replay(_DriveFile, Signal):
    """Replay of a wheelpan drive file: CSV with a header ``t_s,fl,fr,rl,rr`` (metres, or ``units: mm``).

    Shape-preserving cubic (PCHIP) interpolation gives displacement and velocity between samples.
    """

    name = "replay"
    target = "wheelpan"
    PARAMS: ClassVar[dict[str, Param]] = {
        "file": Param(str),
        "units": Param(str, default="m", choices=("m", "mm")),
        "scale": Param(default=1.0),
    }

    def _setup(self) -> None:
        gain = self.p["scale"] * (1e-3 if self.p["units"] == "mm" else 1.0)
        self._load_drive(("t_s", *CORNERS), gain=gain, what="drive file")


class AeroSignal(Signal):
    """Base of the aero/inertial load signals: splits a force or moment over the three actuators."""

    target = "aero"

    def _front_rear(self, total: np.ndarray, rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Front actuator takes ``front_fraction``, each rear actuator half the rest."""
        split = np.array(
            [self.p["front_fraction"], (1 - self.p["front_fraction"]) / 2, (1 - self.p["front_fraction"]) / 2]
        )[:, None]
        return split * total, split * rate

    def _xy(self, key: str) -> tuple[float, ...]:
        values = self.geometry.aero_x_m if key == "x" else self.geometry.aero_y_m
        if values is None:
            raise self._fail("type", f"needs the aero actuator {key} positions: pass --car")
        return values


_FRONT_FRACTION = Param(default=0.4, min=0.0, max=1.0, doc="share of the front actuator")


@SIGNALS.register
class StaticDownforce(AeroSignal):
    """Constant downforce ``total_n`` split front/rear by ``front_fraction``."""

    name = "static_downforce"
    PARAMS: ClassVar[dict[str, Param]] = {
        "total_n": Param(),
        "front_fraction": _FRONT_FRACTION,
        "duration_s": Param(default=None, positive=True),
    }

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        total = np.full(tau.size, self.p["total_n"])
        return self._front_rear(total, np.zeros(tau.size))


@SIGNALS.register
class SpeedDownforce(AeroSignal):
    """Speed-dependent downforce F = 0.5 rho Cl A v^2, v linear from ``speed_start`` to ``speed_end``."""

    name = "speed_downforce"
    PARAMS: ClassVar[dict[str, Param]] = {
        "cl_area_m2": Param(doc="lift coefficient x reference area, downforce positive"),
        "rho_kg_per_m3": Param(default=1.225, positive=True),
        "speed_start_m_per_s": Param(min=0.0),
        "speed_end_m_per_s": Param(min=0.0),
        "duration_s": Param(positive=True),
        "front_fraction": _FRONT_FRACTION,
    }

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v0, v1, duration = self.p["speed_start_m_per_s"], self.p["speed_end_m_per_s"], self.p["duration_s"]
        speed = v0 + (v1 - v0) * tau / duration
        q = 0.5 * self.p["rho_kg_per_m3"] * self.p["cl_area_m2"]
        return self._front_rear(q * speed**2, 2 * q * speed * (v1 - v0) / duration)


@SIGNALS.register
class PitchMoment(AeroSignal):
    """Pitch moment (N m, nose up positive) as a force pair with zero net force.

    Downforce F_i at x_i gives a nose-up moment M = -sum F_i x_i; front +dF and each rear -dF/2
    give M = -dF (x_front - x_rear_mean), so dF = -M / (x_front - x_rear_mean).
    """

    name = "pitch_moment"
    PARAMS: ClassVar[dict[str, Param]] = {
        "moment_nm": Param(),
        "duration_s": Param(default=None, positive=True),
    }

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = self._xy("x")
        d_force = -self.p["moment_nm"] / (x[0] - 0.5 * (x[1] + x[2]))
        pattern = np.array([d_force, -d_force / 2, -d_force / 2])[:, None]
        return pattern * np.ones(tau.size), np.zeros((3, tau.size))


@SIGNALS.register
class RollMoment(AeroSignal):
    """Roll moment (N m, left side up positive) on the two rear actuators: M = -sum F_i y_i."""

    name = "roll_moment"
    PARAMS: ClassVar[dict[str, Param]] = {
        "moment_nm": Param(),
        "duration_s": Param(default=None, positive=True),
    }

    def _evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = self._xy("y")
        d_force = -self.p["moment_nm"] / (y[1] - y[2])
        pattern = np.array([0.0, d_force, -d_force])[:, None]
        return pattern * np.ones(tau.size), np.zeros((3, tau.size))


@SIGNALS.register
class AeroReplay(_DriveFile, AeroSignal):
    """Replay of an aero/inertial drive file (``rig track``): CSV header ``t_s`` + one column per actuator.

    The columns are named as the car's actuators (default ``aero_front,aero_rear_left,aero_rear_right``),
    forces in N, downforce positive; PCHIP interpolation between samples gives force and rate; ``scale``
    multiplies every force (to bring a lap inside the actuator limits).
    """

    name = "aero_replay"
    PARAMS: ClassVar[dict[str, Param]] = {
        "file": Param(str),
        "scale": Param(default=1.0),
    }

    def _setup(self) -> None:
        self._load_drive(("t_s", *self.geometry.aero_names), gain=self.p["scale"], what="aero drive file")
