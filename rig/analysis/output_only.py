"""Output-only modal analysis of car logs without a rig input (seed 000: hammer blows, drop tests and
bump runs).

A session imported from a car's DAQ (``rig import``) holds responses only: no wheelpan or actuator
channel to reference an FRF to. Everything here is identified from free responses.

Events are peaks of the combined unsprung-acceleration envelope ``sqrt(sum_c |hilbert(a_u,c)|^2)`` or
of the sprung accelerometers' (a body released from a lift barely moves the wheels), ``snr_min`` times
above the envelope's ``FLOOR_PERCENTILE`` percentile (or the ``event_times_s`` the user gives), classified by
:func:`classify_events`:

* a *hammer blow* on wheel ``c`` when that wheel's peak |a_u| within ``dominance_window_s`` of it is at
  least ``dominance_min`` times every other wheel's (the struck-wheel rule; the other wheels' responses
  are cross-talk through the anti-roll bar and the body and are not fitted);
* a *road event* (a bump run) when several wheels respond alike and the rear axle's wheel response
  replays the front's more than ``drop_max_lag_s`` later (the rear wheels meet the bump wheelbase /
  speed later; :func:`replay`);
* a *drop* (the car dropped or pushed down and released, at rest) when both axles peak together, and
  every event of a log with one wheel sensor (a quarter car: a blow and a drop look alike there) or
  without wheel sensors (a rig's rigid-wheel half car: the body's slow responses carry no axle lag).

Fits, each on the free responses that follow the events:

* per blow, the seed 000 single-DoF decay fit (rig.analysis.modal_id.fit_decay) of the struck
  wheel's acceleration from its peak until its envelope falls to ``end_level`` of it (at least
  ``min_decay_s``), 1-sigma from the fit covariance. The struck wheel's free response is a sum of
  all four wheel-hop modes of the car with comparable residues (zeta 0.3-0.7), so this is an
  effective frequency and damping, not one pole;
* wheel hop, over all blows together and over all drops together: the Eigensystem Realization
  Algorithm (Juang & Pappa 1985) on the free response of every accelerometer over the hop window from
  each event's peak (each event one initial condition; Hankel matrices side by side; channels scaled
  to unit RMS), the SVD truncated to each model order of ``era_orders``, poles ``ln(z) fs``. A pole is
  kept when it recurs within ``stable_fn_rel`` in fn and ``stable_zeta_rel`` in zeta in at least
  ``stable_fraction`` of the orders (stabilisation); fn and zeta are the medians over the orders, the
  uncertainty the larger of their spread over the orders and the leave-one-event-out jackknife spread.
  Each struck wheel's ERA row is the pole contributing most to its response in its own blow. Poles
  above ``max_fs_fraction`` of the sample rate are not looked for: a logger's anti-alias filter
  distorts the free response there (a 4-pole Butterworth at a quarter of 200 Hz moved a 32.9 Hz, zeta
  0.5 wheel-hop pole of the FSAE car to 36-38 Hz and blended it with its 28.6 Hz neighbour);
* body modes after road events and after drops: the same ERA on the body signals (sprung
  accelerometers, gyros; decimated to ``body_fs_hz``) over the body window from the plan's
  ``settle_s`` after each drop or after a road event's rear-axle strike (the wheel hop has died out by
  then). A body mode without such a pole is reported as not
  identifiable (the FSAE car's heave, zeta 0.34, and pitch, zeta 0.5, decay within a cycle under the
  road roughness). Transmissibility ratios body / unsprung are not circle-fitted: on a road run the
  rear wheels see the fronts' input delayed by wheelbase / speed, so the four unsprung motions span
  two road profiles and the ratios carry wheelbase-filter zeros (heave at ``f = v / 2L``, 3.9 Hz at
  12 m/s for a 1.53 m wheelbase) over the body modes.

Displacement sensors (``disp_sprung_<c>``, ``disp_unsprung_<c>``: a lab drop test with LVDTs) give the
accelerations where no accelerometer of that point is logged (:func:`derived_accelerations`): a zero-phase
4-pole Butterworth low-pass at ``derive_cutoff_fraction`` of the sample rate, then the central difference
twice. Both are linear and time-invariant, so a free response ``sum r_k exp(lambda_k t)`` stays one with
the same poles (only the residues change), and the ERA below sees the displacements' modes.

Where to look (:func:`search_plan`) follows from the nominal model's modes: the hop and body bands
reach ``BAND_MARGIN`` beyond the model's wheel (wheel hop, chassis twist) and body (heave, pitch, roll)
modes and meet at the geometric mean of the highest body and the lowest wheel mode; an ERA window is
``hop_cycles`` (``body_cycles``) periods of the lowest wheel (body) mode, its Hankel rows one period.
The model's kind follows from the channels (:func:`choose_kind`). Without a model: the generic
:data:`GENERIC_PLAN`.

Theoretical column: the nominal model's pole nearest the measured one among its wheel modes (wheel
rows) or body modes (body rows), ``|lambda| / 2 pi`` as in rig.analysis.pipeline.modal_table.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import signal

from rig.analysis.frf import FrfSet
from rig.analysis.modal_id import DecayFit, fit_decay
from rig.analysis.reader import Session
from rig.analysis.results import AnalysisSummary, FrfSettings, JsonFields, ModalRow, TheoryMode
from rig.core.corners import CORNERS
from rig.errors import ConfigError, RigError
from rig.model import CarConfig, Model, build_model
from rig.model.modal import Mode, modes

if TYPE_CHECKING:
    from rig.analysis.pipeline import Analysis

BODY_MODES = ("heave", "pitch", "roll")
"""Modes of the sprung body; every other mode (wheel hop, chassis twist, an element's own DoF) is a wheel
mode, looked for in the hop band."""
BAND_MARGIN = 1.5
TOL_HOP = 0.15
TOL_BODY = 0.25
"""A measured pole is a model mode's when within this fraction of its fn (wheel and body modes)."""
SPRUNG_POINTS = (*CORNERS, "front", "rear")
FLOOR_PERCENTILE = 10.0
"""Percentile of the response envelope taken as its noise floor (:func:`find_events`)."""
KIND_ORDER = ("full7", "bounce_pitch", "roll4", "quarter")


def choose_kind(car: CarConfig, roles: Iterable[str]) -> tuple[str, str]:
    """The model kind the session's channels observe, and the quarter car's corner: wheel (else sprung)
    accelerometers on both axles and both sides -> ``full7``, both axles -> ``bounce_pitch`` (a half-car
    rig), both sides -> ``roll4``, one corner -> ``quarter``; the first of these the car supports, in that
    order after the wanted one. The corner is the first instrumented one (``fl`` when none is)."""
    roles = set(roles)
    points = [c for c in CORNERS if f"acc_unsprung_{c}" in roles] or [
        p for p in SPRUNG_POINTS if f"acc_sprung_{p}" in roles
    ]
    axles = {p[0] for p in points}
    sides = {p[1] for p in points if p in CORNERS}
    if len(axles) == 2:
        wanted = "full7" if len(sides) == 2 else "bounce_pitch"
    else:
        wanted = "roll4" if len(sides) == 2 else "quarter"
    corner = next((p for p in points if p in CORNERS), None)
    if corner is None:
        corner = "rl" if points and points[0] == "rear" else "fl"
    kinds = [wanted, *(k for k in KIND_ORDER if k != wanted)]
    usable = [k for k in kinds if k in car.kinds and (k != "quarter" or car.front.has_wheel)]
    if not usable:
        raise ConfigError(f"{car.path}: kind: no model kind of {car.kinds} fits these channels")
    return usable[0], corner


def model_for(car: CarConfig, roles: Iterable[str]) -> Model:
    """The nominal model of the kind the channels observe (:func:`choose_kind`)."""
    kind, corner = choose_kind(car, roles)
    return build_model(car, kind, corner=corner)


@dataclass(frozen=True)
class SearchPlan(JsonFields):
    """Where the ERA looks (Hz) and over how long (s): the hop band (None: no wheel modes to look for),
    the body band, the windows and Hankel row spans of both, and ``basis``: what they were derived from."""

    hop_band_hz: tuple[float, float] | None
    body_band_hz: tuple[float, float]
    hop_window_s: float
    hop_rows_s: float
    body_window_s: float
    body_rows_s: float
    settle_s: float
    basis: str


GENERIC_PLAN = SearchPlan(
    hop_band_hz=(8.0, 60.0),
    body_band_hz=(0.5, 15.0),
    hop_window_s=5 / 12.0,
    hop_rows_s=1 / 12.0,
    body_window_s=4 / 0.75,
    body_rows_s=1 / 0.75,
    settle_s=0.2,
    basis="no model: generic bands (hop 8-60 Hz, body 0.5-15 Hz)",
)
"""Used only without a nominal model (``rig modal`` of a log without a car): road cars to race cars."""


def search_plan(theory: Sequence[Mode], *, options: OutputOnlyOptions | None = None) -> SearchPlan:
    """The search plan of a model's modes (module docstring): the modes' pole frequencies ``|lambda| /
    2 pi`` (underdamped modes; all when none is), split into body (:data:`BODY_MODES`) and wheel modes;
    the body windows start ``settle_taus`` of the slowest wheel mode's decay time ``1 / (zeta w)`` after
    an event (its wheel hop has died out; 0 without wheels); ``GENERIC_PLAN`` without modes."""
    o = options or OutputOnlyOptions()
    under = [m for m in theory if m.zeta < 1.0] or list(theory)
    body = sorted(m.wn_hz for m in under if m.name in BODY_MODES)
    wheel = sorted(m.wn_hz for m in under if m.name not in BODY_MODES)
    if not body and not wheel:
        return GENERIC_PLAN
    if body and wheel and body[-1] < wheel[0]:
        body_hi = hop_lo = math.sqrt(body[-1] * wheel[0])
    else:
        body_hi = body[-1] * BAND_MARGIN if body else wheel[0] / BAND_MARGIN
        hop_lo = wheel[0] / BAND_MARGIN if wheel else body_hi
    body_lo = body[0] / BAND_MARGIN if body else body_hi / BAND_MARGIN**2
    low_body = body[0] if body else body_lo * BAND_MARGIN
    low_wheel = wheel[0] if wheel else hop_lo * BAND_MARGIN
    names = ", ".join(f"{m.name} {m.wn_hz:.3g}" for m in under)
    return SearchPlan(
        hop_band_hz=(hop_lo, wheel[-1] * BAND_MARGIN) if wheel else None,
        body_band_hz=(body_lo, body_hi),
        hop_window_s=o.hop_cycles / low_wheel,
        hop_rows_s=1 / low_wheel,
        body_window_s=o.body_cycles / low_body,
        body_rows_s=1 / low_body,
        settle_s=o.settle_taus
        * max(
            (1 / (m.zeta * 2 * np.pi * m.wn_hz) for m in under if m.name not in BODY_MODES and m.zeta > 0),
            default=0.0,
        ),
        basis=f"the model's modes (Hz): {names}",
    )


@dataclass(frozen=True, kw_only=True)
class OutputOnlyOptions:
    """Options of the output-only analysis (module docstring)."""

    min_separation_s: float = 1.0
    snr_min: float = 10.0
    dominance_window_s: tuple[float, float] = (-0.05, 0.25)
    dominance_min: float = 3.0
    drop_max_lag_s: float = 0.03
    replay_min_corr: float = 0.9
    end_level: float = 0.03
    min_decay_s: float = 0.08
    max_decay_s: float = 0.3
    hop_cycles: float = 5.0
    body_cycles: float = 4.0
    settle_taus: float = 5.0
    era_orders: tuple[int, ...] = (10, 12, 14, 16, 18, 20)
    stable_fn_rel: float = 0.03
    stable_zeta_rel: float = 0.3
    body_fs_hz: float = 100.0
    stable_fraction: float = 0.6
    min_share: float = 0.05
    max_fs_fraction: float = 0.15
    derive_cutoff_fraction: float = 0.2
    event_times_s: tuple[float, ...] = ()


def derive_acceleration(x: np.ndarray, fs_hz: float, *, cutoff_hz: float) -> np.ndarray:
    """Acceleration (m/s^2) of a displacement ``x`` (m, time last): ``sosfiltfilt`` of a 4-pole Butterworth
    low-pass at ``cutoff_hz`` (|B|^2, zero phase), then ``np.gradient`` twice; in the interior the whole
    response is ``H(w) = -|B(w)|^2 (sin(w dt) / dt)^2`` (-w^2 at low frequency: 0.86 w^2 at 0.15 fs)."""
    sos = signal.butter(4, cutoff_hz, btype="lowpass", fs=fs_hz, output="sos")
    dt = 1.0 / fs_hz
    return np.gradient(np.gradient(signal.sosfiltfilt(sos, x, axis=-1), dt, axis=-1), dt, axis=-1)


def derived_accelerations(
    session: Session, options: OutputOnlyOptions | None = None
) -> tuple[Session, list[str]]:
    """The session with ``acc_sprung_<c>`` / ``acc_unsprung_<c>`` derived from ``disp_sprung_<c>`` /
    ``disp_unsprung_<c>`` where the accelerometer role is missing (:func:`derive_acceleration`, cutoff
    ``derive_cutoff_fraction`` of the displacement's rate), and the roles derived."""
    o = options or OutputOnlyOptions()
    channels = dict(session.channels)
    made = []
    for kind in ("sprung", "unsprung"):
        for c in CORNERS:
            disp, acc = f"disp_{kind}_{c}", f"acc_{kind}_{c}"
            if disp not in channels or acc in channels:
                continue
            ch = channels[disp]
            fs_hz = 1.0 / ch.dt_s
            values = derive_acceleration(ch.values, fs_hz, cutoff_hz=o.derive_cutoff_fraction * fs_hz)
            channels[acc] = dataclasses.replace(ch, role=acc, values=values)
            made.append(acc)
    if not made:
        return session, []
    return dataclasses.replace(session, channels=channels), made


@dataclass(frozen=True)
class Blow(JsonFields):
    """One hammer blow: ``start`` index of the struck wheel's peak, ``peaks_m_s2`` per wheel."""

    struck: str
    start: int
    t_s: float
    peaks_m_s2: dict[str, float]


@dataclass(frozen=True)
class StablePole(JsonFields):
    """A pole found at several ERA model orders: medians over the orders, 1-sigma uncertainties
    (spread over the orders or jackknife, :func:`jackknifed_poles`), its contribution per window and
    channel (m/s^2 or rad/s) and ``weight`` (contributions relative to each channel's peak, summed)."""

    fn_hz: float
    zeta: float
    fn_std_hz: float
    zeta_std: float
    n_orders: int
    contribution: list[dict[str, float]]
    weight: float


@dataclass(frozen=True, kw_only=True)
class OutputOnlyResult:
    """Events, fits and poles of one session: the struck-wheel decay fits by role, each blow's ERA pole
    dominant at its struck wheel (by role), every stable wheel-hop pole of the blows, the body poles
    after the road events and those events' times (s), the drops' times (s) with the wheel-hop and body
    poles of their free responses, and the search plan used."""

    blows: tuple[Blow, ...] = ()
    decays: dict[str, tuple[DecayFit, ...]] = field(default_factory=dict)
    wheel_poles: dict[str, tuple[StablePole, ...]] = field(default_factory=dict)
    hop_poles: tuple[StablePole, ...] = ()
    body_poles: tuple[StablePole, ...] = ()
    road_events_s: tuple[float, ...] = ()
    drop_events_s: tuple[float, ...] = ()
    drop_hop_poles: tuple[StablePole, ...] = ()
    drop_body_poles: tuple[StablePole, ...] = ()
    plan: SearchPlan = GENERIC_PLAN

    def to_json(self) -> dict[str, Any]:
        """summary.json's ``output_only`` block: everything but ``decays``, which summary.json lists
        as ``decay_fits`` (rig.analysis.results.AnalysisSummary)."""
        return {
            "blows": [b.to_json() for b in self.blows],
            "wheel_poles": {k: [p.to_json() for p in v] for k, v in self.wheel_poles.items()},
            "hop_poles": [p.to_json() for p in self.hop_poles],
            "body_poles": [p.to_json() for p in self.body_poles],
            "road_events_s": list(self.road_events_s),
            "drop_events_s": list(self.drop_events_s),
            "drop_hop_poles": [p.to_json() for p in self.drop_hop_poles],
            "drop_body_poles": [p.to_json() for p in self.drop_body_poles],
            "plan": self.plan.to_json(),
        }


def find_events(
    unsprung: np.ndarray, fs_hz: float, *, min_separation_s: float = 1.0, snr_min: float = 10.0
) -> np.ndarray:
    """Indices of peaks of the combined envelope ``sqrt(sum |hilbert(a)|^2)`` (channels x time), at least
    ``snr_min`` times its floor and ``min_separation_s`` apart. The floor is the envelope's
    ``FLOOR_PERCENTILE`` percentile (between events): its median counts most of a 4 s log holding one
    drop, whose body modes ring for seconds, as noise."""
    x = unsprung - np.median(unsprung, axis=-1, keepdims=True)
    env = np.sqrt(np.sum(np.abs(signal.hilbert(x, axis=-1)) ** 2, axis=0))
    floor = float(np.percentile(env, FLOOR_PERCENTILE))
    if not np.isfinite(floor) or env.max() <= 0:
        return np.zeros(0, dtype=int)
    peaks, _ = signal.find_peaks(
        env, height=max(snr_min * floor, 1e-300), distance=max(1, int(min_separation_s * fs_hz))
    )
    return peaks


@dataclass(frozen=True)
class Events:
    """The events of a log (:func:`classify_events`): hammer blows, drops as the index of their
    combined-envelope peak and road events as that of the later axle's strike (peak plus replay lag)."""

    blows: tuple[Blow, ...]
    drops: tuple[int, ...]
    road: tuple[int, ...]


def replay(
    front: np.ndarray, rear: np.ndarray, fs_hz: float, *, band_hz: tuple[float, float], max_lag_s: float
) -> tuple[float, float]:
    """(lag in s, normalised correlation) at which the rear axle's wheel response best replays the
    front's, both band-passed to the wheel-hop band (2-pole Butterworth, zero phase), over lags up to
    ``max_lag_s`` either way: a road bump replays at wheelbase / speed with a correlation near 1; a drop
    lands both axles at once (lag near 0), and a body released at one axle moves the other axle's wheels
    through the body only (no replay). Measured: 0.97-0.98 at 0.128 s on the shipped bump logs."""
    hi = min(band_hz[1], 0.45 * fs_hz)
    sos = signal.butter(2, [min(band_hz[0], 0.5 * hi), hi], btype="bandpass", fs=fs_hz, output="sos")
    f, r = (signal.sosfiltfilt(sos, x) for x in (front, rear))
    norm = float(np.sqrt(np.sum(f * f) * np.sum(r * r)))
    if norm <= 0:
        return 0.0, 0.0
    xc = signal.correlate(r, f, mode="full")
    lags = signal.correlation_lags(r.size, f.size, mode="full")
    sel = np.abs(lags) <= round(max_lag_s * fs_hz)
    k = int(np.argmax(np.abs(xc[sel])))
    return float(lags[sel][k] / fs_hz), float(abs(xc[sel][k]) / norm)


def merged_events(groups: Sequence[np.ndarray], fs_hz: float, options: OutputOnlyOptions) -> list[int]:
    """Events of several channel groups (:func:`find_events` of each: the wheels', the body's), one per
    ``min_separation_s`` (the earliest)."""
    found = sorted(
        int(p)
        for x in groups
        if x.size
        for p in find_events(x, fs_hz, min_separation_s=options.min_separation_s, snr_min=options.snr_min)
    )
    out: list[int] = []
    for p in found:
        if not out or p - out[-1] >= options.min_separation_s * fs_hz:
            out.append(p)
    return out


def given_events(x: np.ndarray, fs_hz: float, *, t0_s: float, options: OutputOnlyOptions) -> list[int]:
    """The events the user named (``event_times_s``, s on the session clock): each the index of the
    largest response (any channel of ``x``, channels x time) within ``dominance_window_s`` of its time;
    ConfigError for a time outside the data."""
    out = []
    for t in options.event_times_s:
        k = round((t - t0_s) * fs_hz)
        if not 0 <= k < x.shape[-1]:
            span = f"{t0_s:g} .. {t0_s + (x.shape[-1] - 1) / fs_hz:g} s"
            raise ConfigError(f"--event-time {t:g} s is outside the data ({span})")
        a = max(0, k + round(options.dominance_window_s[0] * fs_hz))
        b = max(a + 1, k + round(options.dominance_window_s[1] * fs_hz))
        out.append(a + int(np.argmax(np.abs(x[:, a:b]).max(axis=0))))
    return out


def classify_events(
    responses: dict[str, np.ndarray],
    fs_hz: float,
    *,
    wheels: bool,
    body: np.ndarray | None = None,
    band_hz: tuple[float, float] = GENERIC_PLAN.hop_band_hz,
    t0_s: float = 0.0,
    options: OutputOnlyOptions | None = None,
) -> Events:
    """Split the events of ``responses`` (point -> acceleration; the wheels' when ``wheels``, else the
    body's: then every event is a drop) and of ``body`` (the body's accelerations, channels x time: a
    body released from a lift barely moves the wheels), or at the ``event_times_s`` the user gave
    (:func:`given_events`), into hammer blows (one of several wheels
    dominant: the struck-wheel rule), road events (the rear axle replays the front's response
    ``drop_max_lag_s`` or more later, within half ``min_separation_s`` of the event, with a correlation
    of at least ``replay_min_corr`` in the hop band ``band_hz``: :func:`replay`) and drops (module
    docstring)."""
    o = options or OutputOnlyOptions()
    names = list(responses)
    x = np.stack([responses[c] for c in names])
    x = x - np.median(x, axis=-1, keepdims=True)
    extra = [] if body is None else [body - np.median(body, axis=-1, keepdims=True)]
    front = [i for i, p in enumerate(names) if p.startswith("f")]
    rear = [i for i, p in enumerate(names) if p.startswith("r")]
    blows, drops, road = [], [], []
    lo_n, hi_n = (round(s * fs_hz) for s in o.dominance_window_s)
    half = round(o.min_separation_s * fs_hz / 2)
    for p in given_events(x, fs_hz, t0_s=t0_s, options=o) or merged_events([x, *extra], fs_hz, o):
        a = max(0, p + lo_n)
        seg = np.abs(x[:, a : p + hi_n])
        peaks = seg.max(axis=-1)
        k = int(np.argmax(peaks))
        others = np.delete(peaks, k)
        lag, corr, w0 = 0.0, 0.0, max(0, p - half)
        if wheels and front and rear:
            win = x[:, w0 : p + half]
            lag, corr = replay(
                win[front].sum(axis=0), win[rear].sum(axis=0), fs_hz, band_hz=band_hz, max_lag_s=half / fs_hz
            )
        if wheels and others.size and peaks[k] >= o.dominance_min * others.max():
            start = a + int(np.argmax(seg[k]))
            blows.append(
                Blow(
                    struck=names[k],
                    start=start,
                    t_s=t0_s + start / fs_hz,
                    peaks_m_s2={c: float(v) for c, v in zip(names, peaks, strict=True)},
                )
            )
        elif abs(lag) > o.drop_max_lag_s and corr >= o.replay_min_corr:
            front_peak = w0 + int(np.argmax(np.abs(x[front, w0 : p + half]).max(axis=0)))
            road.append(front_peak + max(0, round(lag * fs_hz)))
        else:
            drops.append(a + int(np.argmax(seg.max(axis=0))))
    return Events(blows=tuple(blows), drops=tuple(drops), road=tuple(road))


def decay_window(
    x: np.ndarray, start: int, fs_hz: float, *, end_level: float, min_s: float, max_s: float
) -> int:
    """End index of a free decay from ``start``: where its envelope falls below ``end_level`` of its
    peak, but at least ``min_s`` and at most ``max_s`` long."""
    stop_cap = min(x.size, start + round(max_s * fs_hz))
    env = np.abs(signal.hilbert(x[start:stop_cap] - np.median(x)))
    below = np.flatnonzero(env < end_level * env.max())
    n = int(below[0]) if below.size else stop_cap - start
    return start + max(n, min(round(min_s * fs_hz), stop_cap - start))


def era(
    windows: list[np.ndarray], fs_hz: float, *, orders: tuple[int, ...], rows: int
) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Eigensystem Realization Algorithm (Juang & Pappa 1985) on free responses (each channels x
    time; several windows = several initial conditions, their Hankel matrices side by side), one
    SVD truncated to each model order.

    Returns per order ``(order, lambda, contribution)``: the continuous poles (rad/s) and each
    pole's contribution at each window's start per channel (windows x channels x poles),
    ``C psi_r (psi^-1 x0_w)_r``.
    """
    p = windows[0].shape[0]
    h0, h1, first = [], [], []
    for y in windows:
        cols = y.shape[-1] - rows - 1
        if cols < 1:
            raise ConfigError(f"ERA window of {y.shape[-1]} samples shorter than {rows + 2}")
        first.append(sum(h.shape[1] for h in h0))
        h0.append(np.vstack([y[:, i : i + cols] for i in range(rows)]))
        h1.append(np.vstack([y[:, i + 1 : i + 1 + cols] for i in range(rows)]))
    hh0, hh1 = np.hstack(h0), np.hstack(h1)
    if min(hh0.shape) < max(orders):
        raise ConfigError(f"ERA Hankel matrix {hh0.shape} too small for order {max(orders)}")
    u_all, s_all, vt_all = np.linalg.svd(hh0, full_matrices=False)
    out = []
    for order in orders:
        u, s, vt = u_all[:, :order], s_all[:order], vt_all[:order]
        if s[-1] <= 0:
            continue
        s_inv = np.diag(s**-0.5)
        a = s_inv @ u.T @ hh1 @ vt.T @ s_inv
        c = (u * np.sqrt(s))[:p]
        x0 = (np.sqrt(s)[:, None] * vt[:, first]).astype(complex)
        z, psi = np.linalg.eig(a)
        with np.errstate(divide="ignore"):
            lam = np.log(z.astype(complex)) * fs_hz
        try:
            q = np.linalg.solve(psi, x0)
        except np.linalg.LinAlgError:
            continue
        out.append((order, lam, (c @ psi)[None, :, :] * q.T[:, None, :]))
    return out


def stable_poles(
    windows: list[np.ndarray],
    fs_hz: float,
    channels: list[str],
    *,
    band_hz: tuple[float, float],
    rows: int,
    options: OutputOnlyOptions,
) -> list[StablePole]:
    """ERA at every order of ``options.era_orders`` (channels scaled to unit RMS over all windows);
    poles in the band recurring across orders within ``stable_fn_rel`` in fn and
    ``stable_zeta_rel`` in zeta (module docstring), by decreasing weight (summed contribution
    relative to each channel's peak), those whose weight per window and channel is at least
    ``min_share`` (a noise pole's is about 0.01, a mode's 0.07-0.7 on the sample logs and drop tests)."""
    rms = np.maximum(np.sqrt(np.mean(np.hstack(windows) ** 2, axis=-1, keepdims=True)), 1e-300)
    peak = np.maximum(np.max(np.abs(np.hstack(windows)), axis=-1), 1e-300)
    try:
        realised = era([w / rms for w in windows], fs_hz, orders=options.era_orders, rows=rows)
    except (ConfigError, np.linalg.LinAlgError):
        realised = []
    cands = []
    for order, lam, contr in realised:
        keep = np.flatnonzero(lam.imag > 0)
        wn = np.abs(lam[keep]) / (2 * np.pi)
        zeta = -lam[keep].real / np.abs(lam[keep])
        for j, k in enumerate(keep):
            if band_hz[0] <= wn[j] <= band_hz[1] and 0 < zeta[j] < 0.95:
                amp = np.abs(contr[:, :, k]) * rms[:, 0]
                cands.append((order, float(wn[j]), float(zeta[j]), amp))
    n_orders = len(options.era_orders)
    cands.sort(key=lambda c: -float(np.sum(c[3] / peak)))
    used = [False] * len(cands)
    out = []
    for i, (_o, fn, zeta, _a) in enumerate(cands):
        if used[i]:
            continue
        best: dict[int, int] = {}
        for j, (oj, fj, zj, _aj) in enumerate(cands):
            if used[j] or abs(fj - fn) > options.stable_fn_rel * fn:
                continue
            if abs(zj - zeta) > options.stable_zeta_rel * zeta + 0.005:
                continue
            if oj not in best or abs(fj - fn) < abs(cands[best[oj]][1] - fn):
                best[oj] = j
        if len(best) < options.stable_fraction * n_orders:
            used[i] = True
            continue
        members = [cands[j] for j in best.values()]
        for j in best.values():
            used[j] = True
        fns = np.array([m[1] for m in members])
        zetas = np.array([m[2] for m in members])
        contrib = np.median(np.stack([m[3] for m in members]), axis=0)
        if np.sum(contrib / peak) < options.min_share * contrib.size:
            continue
        out.append(
            StablePole(
                fn_hz=float(np.median(fns)),
                zeta=float(np.median(zetas)),
                fn_std_hz=float(np.std(fns)),
                zeta_std=float(np.std(zetas)),
                n_orders=len(members),
                contribution=[{c: float(v) for c, v in zip(channels, w, strict=True)} for w in contrib],
                weight=float(np.sum(contrib / peak)),
            )
        )
    return out


def jackknifed_poles(
    windows: list[np.ndarray],
    fs_hz: float,
    channels: list[str],
    *,
    band_hz: tuple[float, float],
    rows: int,
    options: OutputOnlyOptions,
) -> list[StablePole]:
    """:func:`stable_poles` of all windows, each pole's uncertainty the larger of its spread over
    model orders and its leave-one-window-out jackknife standard deviation
    ``sqrt((n - 1) / n * sum (theta_i - mean)^2)`` (subsets where it is not found within
    ``stable_fn_rel`` are skipped; with one window only the spread over orders)."""
    kw = {"band_hz": band_hz, "rows": rows, "options": options}
    full = stable_poles(windows, fs_hz, channels, **kw)
    if len(windows) < 3:
        return full
    subsets = [
        stable_poles(windows[:i] + windows[i + 1 :], fs_hz, channels, **kw) for i in range(len(windows))
    ]
    out = []
    for p in full:
        found = []
        for sub in subsets:
            near = [q for q in sub if abs(q.fn_hz - p.fn_hz) <= options.stable_fn_rel * p.fn_hz]
            if near:
                found.append(min(near, key=lambda q: abs(q.fn_hz - p.fn_hz)))
        if len(found) < 2:
            out.append(p)
            continue
        n = len(found)
        fns = np.array([q.fn_hz for q in found])
        zetas = np.array([q.zeta for q in found])
        jk_fn = float(np.sqrt((n - 1) / n * np.sum((fns - fns.mean()) ** 2)))
        jk_zeta = float(np.sqrt((n - 1) / n * np.sum((zetas - zetas.mean()) ** 2)))
        out.append(
            dataclasses.replace(p, fn_std_hz=max(p.fn_std_hz, jk_fn), zeta_std=max(p.zeta_std, jk_zeta))
        )
    return out


def _body_poles(
    sig: dict[str, np.ndarray],
    body: list[str],
    fs_hz: float,
    events: Sequence[int],
    plan: SearchPlan,
    o: OutputOnlyOptions,
) -> list[StablePole]:
    """ERA body poles of the free responses the plan's ``settle_s`` after ``events`` (module docstring):
    the body channels decimated to about ``max(body_fs_hz, 5 x the band's top)``."""
    if not body or not events:
        return []
    q = max(1, int(fs_hz // max(o.body_fs_hz, 5 * plan.body_band_hz[1])))
    yb = np.stack([sig[r] for r in body])
    yb = signal.decimate(yb, q, axis=-1, zero_phase=True) if q > 1 else yb
    fb = fs_hz / q
    nb = round(plan.body_window_s * fb)
    starts = [(p + round(plan.settle_s * fs_hz)) // q for p in events]
    wins = [yb[:, a : a + nb] for a in starts if a + nb <= yb.shape[-1]]
    if not wins:
        return []
    return jackknifed_poles(
        wins, fb, body, band_hz=plan.body_band_hz, rows=round(plan.body_rows_s * fb), options=o
    )


def identify(
    session: Session, plan: SearchPlan = GENERIC_PLAN, options: OutputOnlyOptions | None = None
) -> OutputOnlyResult:
    """Events, struck-wheel decay fits, ERA wheel-hop poles of blows and drops and ERA body poles of drops
    and road events (module docstring), searched where ``plan`` says (:func:`search_plan`); the result's
    plan is the one used, its hop band capped at ``max_fs_fraction`` of the sample rate."""
    o = options or OutputOnlyOptions()
    uns = [f"acc_unsprung_{c}" for c in CORNERS if f"acc_unsprung_{c}" in session.channels]
    sprung = [f"acc_sprung_{p}" for p in SPRUNG_POINTS if f"acc_sprung_{p}" in session.channels]
    body = sprung + [r for r in ("gyro_pitch", "gyro_roll") if r in session.channels]
    trigger = uns or sprung
    if not trigger:
        return OutputOnlyResult(plan=plan)
    roles = uns + body
    t, values = session.aligned(roles)
    fs_hz = 1.0 / float(t[1] - t[0])
    sig = dict(zip(roles, values - np.median(values, axis=-1, keepdims=True), strict=True))
    if plan.hop_band_hz is not None:  # the logger's anti-alias filter (module docstring)
        top = min(plan.hop_band_hz[1], o.max_fs_fraction * fs_hz)
        plan = dataclasses.replace(plan, hop_band_hz=(min(plan.hop_band_hz[0], top), top))
    events = classify_events(
        {r.rsplit("_", 1)[1]: sig[r] for r in trigger},
        fs_hz,
        wheels=bool(uns),
        body=np.stack([sig[r] for r in sprung]) if uns and sprung else None,
        band_hz=plan.hop_band_hz or GENERIC_PLAN.hop_band_hz,
        t0_s=float(t[0]),
        options=o,
    )
    acc = [r for r in roles if r.startswith("acc_")]
    y_all = np.stack([sig[r] for r in acc])
    n = round(plan.hop_window_s * fs_hz)
    decays: dict[str, list[DecayFit]] = {}
    for b in events.blows:
        role = f"acc_unsprung_{b.struck}"
        x = sig[role]
        stop = decay_window(
            x, b.start, fs_hz, end_level=o.end_level, min_s=o.min_decay_s, max_s=o.max_decay_s
        )
        with contextlib.suppress(ConfigError, ValueError, np.linalg.LinAlgError):
            decays.setdefault(role, []).append(fit_decay(x[b.start : stop], fs_hz, t_start_s=b.t_s))

    def hop(starts: Sequence[int]) -> list[StablePole]:
        full = [a for a in starts if a + n <= y_all.shape[-1]]
        if not uns or plan.hop_band_hz is None or not full:
            return []
        return jackknifed_poles(
            [y_all[:, a : a + n] for a in full],
            fs_hz,
            acc,
            band_hz=plan.hop_band_hz,
            rows=round(plan.hop_rows_s * fs_hz),
            options=o,
        )

    full_blows = [b for b in events.blows if b.start + n <= y_all.shape[-1]]
    hop_poles = hop([b.start for b in full_blows])
    wheel_poles: dict[str, list[StablePole]] = {}
    for w, b in enumerate(full_blows):
        role = f"acc_unsprung_{b.struck}"
        if hop_poles:
            top = max(hop_poles, key=lambda p, w=w, role=role: p.contribution[w][role])
            wheel_poles.setdefault(role, []).append(top)
    return OutputOnlyResult(
        blows=events.blows,
        decays={k: tuple(v) for k, v in decays.items()},
        wheel_poles={k: tuple(v) for k, v in wheel_poles.items()},
        hop_poles=tuple(hop_poles),
        body_poles=tuple(_body_poles(sig, body, fs_hz, events.road, plan, o)),
        road_events_s=tuple(float(t[p]) for p in events.road),
        drop_events_s=tuple(float(t[p]) for p in events.drops),
        drop_hop_poles=tuple(hop(events.drops)),
        drop_body_poles=tuple(_body_poles(sig, body, fs_hz, events.drops, plan, o)),
        plan=plan,
    )


def _nearest(theory: list[Mode], fn_hz: float) -> Mode | None:
    return min(theory, key=lambda m: abs(m.wn_hz - fn_hz)) if theory else None


def _row(mode: str, m: Mode | None, method: str, source: str, fits: Sequence[Any], note: str) -> ModalRow:
    """An output-only table row (rig.analysis.results.ModalRow): fn with its 1-sigma, and ``note`` saying
    what the numbers are, or why there are none (then the row's one unreliable reason)."""
    return ModalRow.of(
        mode,
        m,
        fits,
        method=method,
        source=source,
        reasons=() if fits else (note,),
        fn_std_hz=tuple(x.fn_std_hz for x in fits),
        note=note,
    )


def _assign(poles: list[StablePole], theory: list[Mode], *, tol: float) -> dict[str, StablePole]:
    """Each model mode -> the heaviest stable pole whose nearest model mode it is, within ``tol``."""
    out: dict[str, StablePole] = {}
    for p in sorted(poles, key=lambda p: -p.weight):
        m = _nearest(theory, p.fn_hz)
        if m is not None and m.name not in out and abs(p.fn_hz / m.wn_hz - 1) <= tol:
            out[m.name] = p
    return out


def _era_rows(
    poles: Sequence[StablePole],
    theory: list[Mode],
    *,
    tol: float,
    method: str,
    source: str,
    top_hz: float = math.inf,
) -> tuple[list[ModalRow], list[str]]:
    """One row per model mode of ``theory``: the heaviest stable pole assigned to it within ``tol``
    (:func:`_assign`), or why there is none (a row reason and a note): above the band's ``top_hz``, or
    no recurring pole."""
    fit = _assign(list(poles), theory, tol=tol)
    rows, notes = [], []
    for m in theory:
        sel = [fit[m.name]] if m.name in fit else []
        if sel:
            note = "pole recurring across ERA model orders (+- spread over the orders)"
        elif m.wn_hz > top_hz:
            note = (
                f"not looked for: the model's {m.wn_hz:.2f} Hz is above the hop band's {top_hz:.3g} Hz (a "
                "logger's anti-alias filter distorts the free response there; a faster sample rate sees it)"
            )
            notes.append(f"{m.name}: {note}")
        else:
            note = (
                f"not identifiable from this data: no ERA pole recurring across model orders within "
                f"{tol:.0%} of the model's {m.wn_hz:.2f} Hz (model zeta {m.zeta:.2f}: its free response "
                f"decays to 1/e in {1 / (2 * np.pi * max(m.zeta, 1e-6)):.1f} cycles)"
            )
            notes.append(f"{m.name}: {note}")
        rows.append(_row(m.name, m, method, source, sel, note))
    return rows, notes


def output_only_table(res: OutputOnlyResult, theory: list[Mode]) -> tuple[list[ModalRow], list[str]]:
    """Seed 000 table rows (output-only rows of rig.analysis.results.ModalRow: ``fn_std_hz`` and
    ``note``) and notes saying what each number is."""
    hops = [m for m in theory if m.name not in BODY_MODES]
    bodies = [m for m in theory if m.name in BODY_MODES]
    rows, notes = [], []
    for c in CORNERS:
        role = f"acc_unsprung_{c}"
        n_blows = sum(b.struck == c for b in res.blows)
        if not n_blows:
            continue
        for method, fits, note in (
            (
                "decay fit (SDoF, struck wheel)",
                res.decays.get(role, []),
                "seed 000 single-DoF fit of the struck wheel's acceleration (+- 1 sigma of the fit); an "
                "effective frequency and damping of the several wheel-hop modes in it",
            ),
            (
                "ERA, mode dominant at the struck wheel",
                res.wheel_poles.get(role, []),
                "of the ERA poles of all blows, the one contributing most to the struck wheel's response",
            ),
        ):
            m = _nearest(hops, float(np.median([f.fn_hz for f in fits]))) if fits else None
            label = f"wheel_{c}" + (f" (nearest {m.name})" if m else "")
            source = f"{role}, {n_blows} blow(s) on {c}" + (", poles of all blows" if "ERA" in method else "")
            rows.append(_row(label, m, method, source, fits, note))
    hop_top = res.plan.hop_band_hz[1] if res.plan.hop_band_hz else math.inf

    def era_rows(poles: Sequence[StablePole], *, hop: bool, method: str, suffix: str = "") -> None:
        """The ERA rows of a wheel-hop (``hop``) or body identification, with their notes."""
        more, why = _era_rows(
            poles,
            hops if hop else bodies,
            tol=TOL_HOP if hop else TOL_BODY,
            method=method,
            source="all accelerometers" if hop else "sprung accelerometers + gyros",
            top_hz=hop_top if hop else math.inf,
        )
        rows.extend(more)
        notes.extend(w + suffix for w in why)

    if res.blows:
        era_rows(res.hop_poles, hop=True, method="ERA free decay, all blows")
        notes.append(
            f"hammer: {len(res.blows)} blow(s) at "
            + ", ".join(f"{b.t_s:.2f} s on {b.struck}" for b in res.blows)
            + f"; struck wheel = largest unsprung peak (>= 3x the others); the other wheels' "
            f"{(len(CORNERS) - 1) * len(res.blows)} cross-talk responses are not fitted"
        )
        notes.append(
            "wheel rows: theoretical = the model pole nearest the measured fn among the wheel-hop modes; "
            "a struck wheel responds in all four wheel-hop modes with comparable amplitudes, so the SDoF "
            "decay fit gives an effective frequency and damping between them; the ERA rows separate them"
        )
    if res.drop_events_s:
        notes.append(
            f"drops (both axles at once, or one wheel sensor): {len(res.drop_events_s)} at "
            + ", ".join(f"{t:.2f} s" for t in res.drop_events_s)
            + "; wheel hop by ERA from each drop's peak (all accelerometers), body modes after it"
        )
        if res.plan.hop_band_hz:
            era_rows(res.drop_hop_poles, hop=True, method="ERA free decay, drops")
        era_rows(res.drop_body_poles, hop=False, method="ERA free decay, drops")
    if res.road_events_s:
        notes.append(
            f"road events (several wheels alike): {len(res.road_events_s)} at "
            + ", ".join(f"{t:.2f} s" for t in res.road_events_s)
            + "; body modes by ERA on the free responses after them (sprung accelerometers, gyros)"
        )
        era_rows(
            res.body_poles,
            hop=False,
            method="ERA free decay, road events",
            suffix=" under the road roughness",
        )
        notes.append(
            "no body / unsprung transmissibility circle fits: on a road run the rear inputs are the fronts' "
            "delayed by wheelbase / speed, so the four unsprung motions span two road profiles and the "
            "ratios carry wheelbase-filter zeros (heave at v / 2L) over the body modes"
        )
    if not res.blows and not res.road_events_s and not res.drop_events_s:
        notes.append("no hammer blow, drop or road event found in the accelerations: nothing to identify")
    notes.append(f"search plan: {res.plan.basis}")
    return rows, notes


def analyse_output_only(
    session: Session,
    *,
    car: CarConfig | None,
    model: Model | None,
    notes: list[str],
    band_hz: tuple[float, float],
    options: OutputOnlyOptions | None = None,
) -> Analysis:
    """rig.analysis.pipeline.Analysis of a session without input channels (module docstring): no
    FRFs, the modal table from blows, drops and road events. With a ``car`` the model is the car's of the
    kind the channels observe (:func:`model_for`), else ``model``; the search plan is its modes'."""
    from rig.analysis.pipeline import Analysis

    session, derived = derived_accelerations(session, options)
    wheels = any(r.startswith("acc_unsprung_") for r in session.channels)
    if not wheels and not (car is not None and not car.front.has_wheel):
        raise ConfigError(
            f"{session.path}: no input channels (wheelpan_<c>, cmd_wheelpan_<c>, cmd_aero_<a>) and no "
            f"acc_unsprung_<c> or disp_unsprung_<c> for an output-only analysis; "
            f"have {sorted(session.channels)}"
            + (
                "; damper_<c> is wheel-to-body travel: map a wheel or body LVDT as disp_unsprung_<c> or "
                "disp_sprung_<c>"
                if any(r.startswith("damper_") for r in session.channels)
                else ""
            )
        )
    theory: list[Mode] = []
    try:
        if car is not None:
            model = model_for(car, session.channels)
        if model is not None:
            theory = modes(model)
    except RigError as err:
        notes.append(f"model modes unavailable: {err}")
    notes.insert(
        0, "no input channels (car log): output-only analysis (rig/analysis/output_only.py), no FRFs"
    )
    if derived:
        o = options or OutputOnlyOptions()
        notes.insert(
            1,
            f"accelerations derived from the displacements: {', '.join(derived)} (zero-phase 4-pole "
            f"Butterworth low-pass at {o.derive_cutoff_fraction:g} fs, central difference twice)",
        )
    res = identify(session, search_plan(theory, options=options), options)
    table, extra = output_only_table(res, theory)
    notes.extend(extra)
    empty = FrfSet(
        f_hz=np.zeros(0),
        h1=np.zeros((0, 0, 0), complex),
        h2=np.zeros((0, 0, 0), complex),
        coherence=np.zeros((0, 0, 0)),
        g_xx=np.zeros((0, 0)),
        g_yy=np.zeros((0, 0)),
        input_names=(),
        output_names=(),
        input_orders=(),
        output_orders=(),
        fs_hz=0.0,
        nperseg=0,
        n_averages=0,
    )
    summary = AnalysisSummary(
        session=session.summary(),
        car=car.name if car else None,
        reference_input=None,
        input_quantity="none (output-only)",
        fs_hz=None,
        frf=FrfSettings(
            nperseg=0, n_averages=0, df_hz=float("nan"), overlap=None, window=None, band_hz=band_hz
        ),
        estimator=None,
        frfs={},
        modal_table=tuple(table),
        circle_fits={},
        half_power={},
        decay_fits=res.decays,
        output_only=res,
        theory_modes=tuple(TheoryMode.of(m) for m in theory),
        notes=tuple(notes),
    )
    return Analysis(
        session=session,
        car=car,
        model=model,
        frfs=empty,
        specs=[],
        shown={},
        coherence={},
        model_shown={},
        fit_frfs={},
        summary=summary,
    )
