"""Output-only modal analysis of car logs without a rig input (seed 000: hammer blows and bump runs).

A session imported from a car's DAQ (``rig import``) holds responses only: no wheelpan or actuator
channel to reference an FRF to. Everything here is identified from free responses.

Hammer blows (seed 000 Figs 5-6). Events are peaks of the combined unsprung-acceleration envelope
``sqrt(sum_c |hilbert(a_u,c)|^2)``. An event is a blow on wheel ``c`` when that wheel's peak |a_u|
within ``dominance_window_s`` of it is at least ``dominance_min`` times every other wheel's (the
struck-wheel rule); the other wheels' responses to that blow are cross-talk (through the anti-roll
bar and the body) and are not fitted. Events where several wheels respond alike (a road bump) are
road events, not blows. Two fits:

* per blow, the seed 000 single-DoF decay fit (rig.analysis.modal_id.fit_decay) of the struck
  wheel's acceleration from its peak until its envelope falls to ``end_level`` of it (at least
  ``min_decay_s``), 1-sigma from the fit covariance. The struck wheel's free response is a sum of
  all four wheel-hop modes of the car with comparable residues (zeta 0.3-0.7), so this is an
  effective frequency and damping, not one pole;
* over all blows together, the Eigensystem Realization Algorithm (Juang & Pappa 1985) on the free
  response of every accelerometer over ``era_window_s`` from each blow (each blow one initial
  condition; Hankel matrices side by side; channels scaled to unit RMS), the SVD truncated to each
  model order of ``era_orders``, poles ``ln(z) fs``. A pole is kept when it recurs within
  ``stable_fn_rel`` in fn and ``stable_zeta_rel`` in zeta in at least ``stable_fraction`` of the
  orders (stabilisation); fn and zeta are the medians over the orders, the uncertainty the larger of
  their spread over the orders and the leave-one-blow-out jackknife spread. Each wheel's ERA row is
  the pole contributing most to the struck wheel's response in its own blow.

Bump runs: after each road event the car vibrates freely (up to road roughness). The same ERA on the
body signals (sprung accelerometers, gyros; decimated to ``body_fs_hz``) over ``body_window_s`` from
``bump_settle_s`` after each event gives the body modes that recur across model orders; a body mode
without such a pole is reported as not identifiable (the FSAE car's heave, zeta 0.34, and pitch,
zeta 0.5, decay within a cycle under the roughness). Transmissibility ratios body / unsprung are not
circle-fitted: on a road run the rear wheels see the fronts' input delayed by wheelbase / speed, so
the four unsprung motions span two road profiles and the ratios carry wheelbase-filter zeros (heave
at ``f = v / 2L``, 3.9 Hz at 12 m/s for a 1.53 m wheelbase) over the body modes.

Theoretical column: the nominal model's pole nearest the measured one among its wheel-hop modes
(wheel rows) or body modes (body rows), ``|lambda| / 2 pi`` as in rig.analysis.pipeline.modal_table.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Sequence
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
from rig.model import CarConfig, Model
from rig.model.modal import Mode, modes

if TYPE_CHECKING:
    from rig.analysis.pipeline import Analysis

HOP_BAND_HZ = (12.0, 45.0)
BODY_BAND_HZ = (1.0, 14.0)
BODY_MODES = ("heave", "pitch", "roll")


@dataclass(frozen=True, kw_only=True)
class OutputOnlyOptions:
    """Options of the output-only analysis (module docstring)."""

    min_separation_s: float = 1.0
    snr_min: float = 10.0
    dominance_window_s: tuple[float, float] = (-0.05, 0.25)
    dominance_min: float = 3.0
    end_level: float = 0.03
    min_decay_s: float = 0.08
    max_decay_s: float = 0.3
    era_window_s: float = 0.3
    era_rows_s: float = 0.06
    body_window_s: float = 1.2
    body_rows_s: float = 0.3
    bump_settle_s: float = 0.2
    era_orders: tuple[int, ...] = (10, 12, 14, 16, 18, 20)
    stable_fn_rel: float = 0.03
    stable_zeta_rel: float = 0.3
    body_fs_hz: float = 100.0
    stable_fraction: float = 0.6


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
    """Blows, fits and poles of one session: the struck-wheel decay fits by role, each blow's ERA pole
    dominant at its struck wheel (by role), every stable wheel-hop pole of the blows, the body poles
    after the road events and those events' times (s)."""

    blows: tuple[Blow, ...] = ()
    decays: dict[str, tuple[DecayFit, ...]] = field(default_factory=dict)
    wheel_poles: dict[str, tuple[StablePole, ...]] = field(default_factory=dict)
    hop_poles: tuple[StablePole, ...] = ()
    body_poles: tuple[StablePole, ...] = ()
    road_events_s: tuple[float, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """summary.json's ``output_only`` block: everything but ``decays``, which summary.json lists
        as ``decay_fits`` (rig.analysis.results.AnalysisSummary)."""
        return {
            "blows": [b.to_json() for b in self.blows],
            "wheel_poles": {k: [p.to_json() for p in v] for k, v in self.wheel_poles.items()},
            "hop_poles": [p.to_json() for p in self.hop_poles],
            "body_poles": [p.to_json() for p in self.body_poles],
            "road_events_s": list(self.road_events_s),
        }


def find_events(
    unsprung: np.ndarray, fs_hz: float, *, min_separation_s: float = 1.0, snr_min: float = 10.0
) -> np.ndarray:
    """Indices of peaks of the combined envelope ``sqrt(sum |hilbert(a)|^2)`` (channels x time), at least
    ``snr_min`` times its median and ``min_separation_s`` apart."""
    x = unsprung - np.median(unsprung, axis=-1, keepdims=True)
    env = np.sqrt(np.sum(np.abs(signal.hilbert(x, axis=-1)) ** 2, axis=0))
    floor = float(np.median(env))
    if not np.isfinite(floor) or env.max() <= 0:
        return np.zeros(0, dtype=int)
    peaks, _ = signal.find_peaks(
        env, height=max(snr_min * floor, 1e-300), distance=max(1, int(min_separation_s * fs_hz))
    )
    return peaks


def classify_blows(
    unsprung: dict[str, np.ndarray],
    fs_hz: float,
    *,
    t0_s: float = 0.0,
    options: OutputOnlyOptions | None = None,
) -> tuple[list[Blow], list[int]]:
    """Split events into hammer blows (one wheel dominant: the struck-wheel rule) and road events."""
    o = options or OutputOnlyOptions()
    names = list(unsprung)
    x = np.stack([unsprung[c] for c in names])
    x = x - np.median(x, axis=-1, keepdims=True)
    blows, road = [], []
    lo_n, hi_n = (round(s * fs_hz) for s in o.dominance_window_s)
    for p in find_events(x, fs_hz, min_separation_s=o.min_separation_s, snr_min=o.snr_min):
        seg = np.abs(x[:, max(0, p + lo_n) : p + hi_n])
        peaks = seg.max(axis=-1)
        k = int(np.argmax(peaks))
        others = np.delete(peaks, k)
        if others.size and peaks[k] < o.dominance_min * others.max():
            road.append(int(p))
            continue
        start = max(0, p + lo_n) + int(np.argmax(seg[k]))
        blows.append(
            Blow(
                struck=names[k],
                start=start,
                t_s=t0_s + start / fs_hz,
                peaks_m_s2={c: float(v) for c, v in zip(names, peaks, strict=True)},
            )
        )
    return blows, road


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
    relative to each channel's peak)."""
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


def identify(session: Session, options: OutputOnlyOptions | None = None) -> OutputOnlyResult:
    """Blows, struck-wheel decay fits, ERA wheel poles and ERA body poles (module docstring)."""
    o = options or OutputOnlyOptions()
    uns = [f"acc_unsprung_{c}" for c in CORNERS if f"acc_unsprung_{c}" in session.channels]
    body = [
        r for r in (*(f"acc_sprung_{c}" for c in CORNERS), "gyro_pitch", "gyro_roll") if r in session.channels
    ]
    if not uns:
        return OutputOnlyResult()
    roles = uns + body
    t, values = session.aligned(roles)
    fs_hz = 1.0 / float(t[1] - t[0])
    sig = dict(zip(roles, values - np.median(values, axis=-1, keepdims=True), strict=True))
    blows, road = classify_blows(
        {r[len("acc_unsprung_") :]: sig[r] for r in uns}, fs_hz, t0_s=float(t[0]), options=o
    )
    acc = [r for r in roles if r.startswith("acc_")]
    y_all = np.stack([sig[r] for r in acc])
    n = round(o.era_window_s * fs_hz)
    decays: dict[str, list[DecayFit]] = {}
    for b in blows:
        role = f"acc_unsprung_{b.struck}"
        x = sig[role]
        stop = decay_window(
            x, b.start, fs_hz, end_level=o.end_level, min_s=o.min_decay_s, max_s=o.max_decay_s
        )
        with contextlib.suppress(ConfigError, ValueError, np.linalg.LinAlgError):
            decays.setdefault(role, []).append(fit_decay(x[b.start : stop], fs_hz, t_start_s=b.t_s))
    full = [b for b in blows if b.start + n <= y_all.shape[-1]]
    hop_poles: list[StablePole] = []
    wheel_poles: dict[str, list[StablePole]] = {}
    if full:
        hop_poles = jackknifed_poles(
            [y_all[:, b.start : b.start + n] for b in full],
            fs_hz,
            acc,
            band_hz=HOP_BAND_HZ,
            rows=round(o.era_rows_s * fs_hz),
            options=o,
        )
        for w, b in enumerate(full):
            role = f"acc_unsprung_{b.struck}"
            if hop_poles:
                top = max(hop_poles, key=lambda p, w=w, role=role: p.contribution[w][role])
                wheel_poles.setdefault(role, []).append(top)
    body_poles: list[StablePole] = []
    if body and road:
        q = max(1, int(fs_hz // o.body_fs_hz))
        yb = np.stack([sig[r] for r in body])
        yb = signal.decimate(yb, q, axis=-1, zero_phase=True) if q > 1 else yb
        fb = fs_hz / q
        nb = round(o.body_window_s * fb)
        starts = [(p + round(o.bump_settle_s * fs_hz)) // q for p in road]
        wins = [yb[:, a : a + nb] for a in starts if a + nb <= yb.shape[-1]]
        if wins:
            body_poles = jackknifed_poles(
                wins, fb, body, band_hz=BODY_BAND_HZ, rows=round(o.body_rows_s * fb), options=o
            )
    return OutputOnlyResult(
        blows=tuple(blows),
        decays={k: tuple(v) for k, v in decays.items()},
        wheel_poles={k: tuple(v) for k, v in wheel_poles.items()},
        hop_poles=tuple(hop_poles),
        body_poles=tuple(body_poles),
        road_events_s=tuple(float(t[p]) for p in road),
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


def output_only_table(res: OutputOnlyResult, theory: list[Mode]) -> tuple[list[ModalRow], list[str]]:
    """Seed 000 table rows (output-only rows of rig.analysis.results.ModalRow: ``fn_std_hz`` and
    ``note``) and notes saying what each number is."""
    hops = [m for m in theory if m.name.startswith("wheel_hop")]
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
    if res.blows:
        hop_fit = _assign(res.hop_poles, hops, tol=0.15)
        for m in hops:
            sel = [hop_fit[m.name]] if m.name in hop_fit else []
            if not sel:
                notes.append(f"{m.name}: not identified (no stable ERA pole within 15 % of {m.wn_hz:.2f} Hz)")
            rows.append(
                _row(
                    m.name,
                    m,
                    "ERA free decay, all blows",
                    "all accelerometers",
                    sel,
                    "pole recurring across ERA model orders (+- spread over the orders)"
                    if sel
                    else "not identified: no stable ERA pole within 15 % of the model's",
                )
            )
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
    if res.road_events_s:
        notes.append(
            f"road events (several wheels alike): {len(res.road_events_s)} at "
            + ", ".join(f"{t:.2f} s" for t in res.road_events_s)
            + "; body modes by ERA on the free responses after them (sprung accelerometers, gyros)"
        )
        body_fit = _assign(res.body_poles, bodies, tol=0.25)
        for m in bodies:
            sel = [body_fit[m.name]] if m.name in body_fit else []
            if sel:
                note = "pole recurring across ERA model orders (+- spread over the orders)"
            else:
                note = (
                    f"not identifiable from this data: no ERA pole recurring across model orders within "
                    f"25 % of the model's {m.wn_hz:.2f} Hz (model zeta {m.zeta:.2f}: its free response "
                    f"decays to 1/e in {1 / (2 * np.pi * max(m.zeta, 1e-6)):.1f} cycles, under the road "
                    "roughness)"
                )
                notes.append(f"{m.name}: {note}")
            rows.append(
                _row(m.name, m, "ERA free decay, road events", "sprung accelerometers + gyros", sel, note)
            )
        notes.append(
            "no body / unsprung transmissibility circle fits: on a road run the rear inputs are the fronts' "
            "delayed by wheelbase / speed, so the four unsprung motions span two road profiles and the "
            "ratios carry wheelbase-filter zeros (heave at v / 2L) over the body modes"
        )
    if not res.blows and not res.road_events_s:
        notes.append("no hammer blow or road event found in the unsprung accelerations: nothing to identify")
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
    FRFs, the modal table from blows and road events."""
    from rig.analysis.pipeline import Analysis

    if not any(r.startswith("acc_unsprung_") for r in session.channels):
        raise ConfigError(
            f"{session.path}: no input channels (wheelpan_<c>, cmd_wheelpan_<c>, cmd_aero_<a>) and no "
            f"acc_unsprung_<c> for an output-only analysis; have {sorted(session.channels)}"
        )
    theory: list[Mode] = []
    if model is not None:
        try:
            theory = modes(model)
        except RigError as err:
            notes.append(f"model modes unavailable: {err}")
    notes.insert(
        0, "no input channels (car log): output-only analysis (rig/analysis/output_only.py), no FRFs"
    )
    res = identify(session, options)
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
