"""Modal identification: circle fit, half-power peak picking, single-DoF decay fits (seed 000).

Circle fit (Kennedy-Pancu, Ewins, *Modal Testing*, 2nd ed., sec 4.3)
--------------------------------------------------------------------
Near an isolated mode the FRF is a circle in the Nyquist plane when it is written in the form
that makes the modal term exactly circular:

* viscous damping -> mobility (velocity response): ``Y = j w A / (wr^2 - w^2 + 2 j zeta wr w)``.
  With ``u = (w^2 - wr^2)/(2 zeta wr w) = sinh(ln w - ln wr) / zeta`` the angle swept from the
  resonance point, measured at the circle's centre, is ``theta = 2 atan(u)``: symmetric in
  ``ln w``, so fn is where ``d theta / d ln w`` is largest, and for a point ``a`` above and ``b``
  below resonance ``zeta = (wa^2 - wb^2) / (2 wr (wa tan(theta_a/2) + wb tan(theta_b/2)))``.
* hysteretic damping -> receptance (displacement response): ``alpha = A / (wr^2 - w^2 + j eta wr^2)``,
  ``theta = 2 atan((w^2/wr^2 - 1)/eta)``, fn where ``d theta / d w^2`` is largest and
  ``eta = (wa^2 - wb^2) / (wr^2 (tan(theta_a/2) + tan(theta_b/2)))``, ``zeta = eta / 2``.

Both formulas are exact for their own model (derivation: the central angle is twice the phase of
``1/(1 + j u)``). The input is a displacement or a force; an FRF measured as acceleration or
displacement output is converted to the chosen form in the frequency domain first.

The circle itself is fitted by Taubin's algebraic fit (SVD form, Chernov 2010), which is not biased
towards small circles on short arcs the way the Kasa fit is, then refined by geometric least
squares (scipy.optimize.least_squares). Each mode is fitted on its own arc only: the band between
the magnitude minima separating it from neighbouring peaks, trimmed to the points above a fraction
of its peak magnitude, which separates closely spaced modes (seed 000's 10.48/11.90 Hz roll pair).

Decay fit: ``x(t) = A exp(-zeta wn t) cos(wn sqrt(1 - zeta^2) t + phi) + c`` by least squares,
with standard deviations from the covariance ``s^2 (J^T J)^-1`` (seed 000 Figs 5-6).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import fft as sp_fft
from scipy import optimize, signal

from rig.analysis.frf import convert_order
from rig.analysis.results import JsonFields
from rig.errors import ConfigError

DAMPING_FORMS = ("viscous", "hysteretic")


@dataclass(frozen=True)
class CircleFit(JsonFields):
    """One mode from the circle fit. ``zeta_std``: spread of the per-pair estimates;
    ``residual_rel``: RMS distance of the arc points from the circle over its radius. JSON: the fields,
    ``center`` and ``diameter`` as ``[re, im]``."""

    fn_hz: float
    zeta: float
    zeta_std: float
    n_pairs: int
    center: complex
    radius: float
    f_lo_hz: float
    f_hi_hz: float
    n_points: int
    damping_form: str
    diameter: complex
    residual_rel: float = 0.0


@dataclass(frozen=True)
class PeakPick(JsonFields):
    """Half-power (-3 dB) estimate of one peak: zeta = (f2 - f1) / (2 fn).

    ``f1_hz``/``f2_hz``: the half-power points, None where the magnitude does not fall to half power
    inside the band on that side; ``zeta`` is None unless both were found.
    """

    fn_hz: float
    zeta: float | None
    peak_magnitude: float
    f1_hz: float | None
    f2_hz: float | None


@dataclass(frozen=True)
class DecayFit(JsonFields):
    """Single-DoF free-decay fit of one blow, with 1-sigma uncertainties from the covariance."""

    fn_hz: float
    zeta: float
    fn_std_hz: float
    zeta_std: float
    amplitude: float
    phase_rad: float
    offset: float
    t_start_s: float
    duration_s: float
    n_samples: int
    rms_residual: float


def fit_circle_taubin(z: np.ndarray) -> tuple[complex, float]:
    """Taubin's algebraic circle fit of complex points (SVD form); returns (centre, radius).

    Minimises ``sum (A |p|^2 + B x + C y + D)^2`` subject to Taubin's gradient-weighted
    normalisation, solved as the smallest right singular vector of ``[Z0, x, y]`` with
    ``Z0 = (|p|^2 - mean|p|^2) / (2 sqrt(mean|p|^2))`` after centring.
    """
    z = np.asarray(z, dtype=complex)
    if z.size < 3:
        raise ConfigError(f"circle fit needs at least 3 points, got {z.size}")
    c0 = z.mean()
    x, y = (z - c0).real, (z - c0).imag
    zz = x * x + y * y
    zm = zz.mean()
    if zm == 0:
        raise ConfigError("circle fit points are all identical")
    z0 = (zz - zm) / (2.0 * np.sqrt(zm))
    _, _, vt = np.linalg.svd(np.column_stack([z0, x, y]), full_matrices=False)
    a0, a1, a2 = vt[-1]
    a0 = a0 / (2.0 * np.sqrt(zm))
    a3 = -zm * a0
    if a0 == 0:
        raise ConfigError("circle fit points are collinear")
    centre = complex(-a1 / (2 * a0), -a2 / (2 * a0)) + c0
    radius = float(np.sqrt(a1 * a1 + a2 * a2 - 4 * a0 * a3) / (2 * abs(a0)))
    return centre, radius


def refine_circle(z: np.ndarray, centre: complex, radius: float) -> tuple[complex, float]:
    """Geometric least-squares refinement: minimise ``sum (|p - c| - R)^2``."""

    def residual(p: np.ndarray) -> np.ndarray:
        return np.abs(z - complex(p[0], p[1])) - p[2]

    sol = optimize.least_squares(residual, [centre.real, centre.imag, radius], x_scale="jac")
    return complex(sol.x[0], sol.x[1]), float(abs(sol.x[2]))


def to_form(
    h: np.ndarray, f_hz: np.ndarray, *, output_order: int, input_order: int = 0, damping_form: str = "viscous"
) -> np.ndarray:
    """Convert an FRF (output order p over input order q) to mobility (viscous) or receptance form.

    Orders: displacement 0, velocity 1, acceleration 2; the input is displacement/force-like
    (order 0): mobility has net order 1, receptance 0. ``H' = H (j w)^(target - (p - q))``.
    """
    if damping_form not in DAMPING_FORMS:
        raise ConfigError(f"unknown damping form {damping_form!r}; expected one of {list(DAMPING_FORMS)}")
    target = 1 if damping_form == "viscous" else 0
    return convert_order(h, f_hz, output_shift=target - (output_order - input_order))


def find_peaks(
    f_hz: np.ndarray,
    h: np.ndarray,
    *,
    band_hz: tuple[float, float] | None = None,
    valid: np.ndarray | None = None,
    prominence_rel: float = 0.1,
    max_peaks: int = 6,
) -> list[int]:
    """Indices of interior magnitude peaks in the band (valid lines only), the ``max_peaks`` most
    prominent, sorted by frequency.

    A peak is a strict local maximum whose two neighbours are valid lines inside the band: the first
    or last line of the band (or of a run of valid lines) is never a peak, however large, because a
    magnitude still rising at the band edge is no resonance.
    """
    mask = analysis_mask(f_hz, h, band_hz=band_hz, valid=valid)
    if mask.sum() < 3:
        return []
    m = np.where(mask, np.abs(h), 0.0)
    peaks, props = signal.find_peaks(m, prominence=prominence_rel * m.max())
    interior = (peaks > 0) & (peaks < m.size - 1)
    interior[interior] = mask[peaks[interior] - 1] & mask[peaks[interior] + 1]
    peaks, prominences = peaks[interior], props["prominences"][interior]
    order = np.argsort(prominences)[::-1][:max_peaks]
    return sorted(int(p) for p in peaks[order])


def analysis_mask(
    f_hz: np.ndarray,
    h: np.ndarray,
    *,
    band_hz: tuple[float, float] | None = None,
    valid: np.ndarray | None = None,
) -> np.ndarray:
    """Lines used for modal identification: finite, positive frequency, in the band, valid."""
    f_hz = np.asarray(f_hz, dtype=float)
    mask = np.isfinite(h) & (f_hz > 0)
    if band_hz is not None:
        mask &= (f_hz >= band_hz[0]) & (f_hz <= band_hz[1])
    if valid is not None:
        mask &= valid
    return mask


def _arc(mag: np.ndarray, peak: int, lo_bound: int, hi_bound: int, level: float) -> tuple[int, int]:
    """Contiguous index range around ``peak`` within bounds where ``mag >= level * mag[peak]``."""
    thr = level * mag[peak]
    lo = peak
    while lo - 1 >= lo_bound and mag[lo - 1] >= thr:
        lo -= 1
    hi = peak
    while hi + 1 <= hi_bound and mag[hi + 1] >= thr:
        hi += 1
    return lo, hi


def _refine_resonance(
    s: np.ndarray, psi: np.ndarray, s_r: float, psi_r: float, damping_form: str
) -> tuple[float, float]:
    """Locate the sweep-rate maximum with every arc point: least squares of the angle curve.

    Viscous mobility: ``psi = psi_r + 2 atan(sinh(s - s_r) / zeta)`` with ``s = ln w``;
    hysteretic receptance: ``psi = psi_r + 2 atan((s / s_r - 1) / eta)`` with ``s = w^2``. The
    curve's inflection (largest sweep rate) is ``s_r``; the damping parameter of this fit is not
    used (zeta comes from the point pairs), only the resonance location and angle.
    """
    span = float(s[-1] - s[0])
    width0 = max(float(np.ptp(s)) / 4.0, 1e-9)

    def curve(p: np.ndarray) -> np.ndarray:
        if damping_form == "viscous":
            return p[1] + 2 * np.arctan(np.sinh(s - p[0]) / p[2])
        return p[1] + 2 * np.arctan((s / p[0] - 1.0) / p[2])

    scale = width0 if damping_form == "viscous" else width0 / s_r
    sol = optimize.least_squares(
        lambda p: curve(p) - psi,
        [s_r, psi_r, scale],
        x_scale="jac",
        bounds=([s[0], -np.inf, 1e-6], [s[-1], np.inf, np.inf]),
    )
    if not sol.success or abs(sol.x[0] - s_r) > span:
        return s_r, psi_r
    return float(sol.x[0]), float(sol.x[1])


def circle_fit_arc(
    f_hz: np.ndarray,
    h: np.ndarray,
    *,
    damping_form: str = "viscous",
    refine: bool = True,
    angle_range_deg: tuple[float, float] = (10.0, 150.0),
) -> CircleFit:
    """Circle fit of one mode on the given arc (already in the form of ``damping_form``).

    fn: maximum of the angle swept per ``ln w`` (viscous) or per ``w^2`` (hysteretic), located by
    parabolic interpolation of the per-interval sweep rates; zeta: mean over all pairs (a above,
    b below) whose angles from resonance lie in ``angle_range_deg`` (module docstring formulas).
    """
    f_hz = np.asarray(f_hz, dtype=float)
    if f_hz.size < 5:
        raise ConfigError(f"circle fit arc needs >= 5 points, got {f_hz.size}")
    centre, radius = fit_circle_taubin(h)
    if refine:
        centre, radius = refine_circle(h, centre, radius)
    w = 2 * np.pi * f_hz
    phi = np.unwrap(np.angle(h - centre))
    sweep = np.sign(phi[-1] - phi[0]) or -1.0
    psi = sweep * (phi - phi[0])
    s = np.log(w) if damping_form == "viscous" else w**2
    rate = np.diff(psi) / np.diff(s)
    mid = 0.5 * (s[1:] + s[:-1])
    k = int(np.argmax(rate))
    s_r = mid[k]
    if 0 < k < rate.size - 1:
        y0, y1, y2 = rate[k - 1], rate[k], rate[k + 1]
        denom = y0 - 2 * y1 + y2
        if denom < 0:
            delta = 0.5 * (y0 - y2) / denom
            s_r = mid[k] + delta * (0.5 * (mid[k + 1] - mid[k - 1]))
    psi_r = float(np.interp(s_r, s, psi))
    if refine:
        s_r, psi_r = _refine_resonance(s, psi, s_r, psi_r, damping_form)
    w_r = float(np.exp(s_r) if damping_form == "viscous" else np.sqrt(s_r))
    diameter = 2 * radius * np.exp(1j * (phi[0] + sweep * psi_r))
    theta = psi - psi_r
    lo, hi = np.radians(angle_range_deg)
    above = np.flatnonzero((w > w_r) & (theta >= lo) & (theta <= hi))
    below = np.flatnonzero((w < w_r) & (-theta >= lo) & (-theta <= hi))
    if above.size == 0 or below.size == 0:
        above = np.flatnonzero((w > w_r) & (theta > 0) & (theta < np.pi))
        below = np.flatnonzero((w < w_r) & (theta < 0) & (theta > -np.pi))
    if above.size == 0 or below.size == 0:
        raise ConfigError(f"circle fit near {w_r / 2 / np.pi:.3f} Hz: no points on both sides of resonance")
    wa, wb = w[above][:, None], w[below][None, :]
    ta, tb = np.tan(theta[above] / 2)[:, None], np.tan(-theta[below] / 2)[None, :]
    if damping_form == "viscous":
        zetas = (wa**2 - wb**2) / (2 * w_r * (wa * ta + wb * tb))
    else:
        zetas = 0.5 * (wa**2 - wb**2) / (w_r**2 * (ta + tb))
    zetas = zetas.ravel()
    return CircleFit(
        fn_hz=w_r / (2 * np.pi),
        zeta=float(np.mean(zetas)),
        zeta_std=float(np.std(zetas)),
        n_pairs=int(zetas.size),
        center=complex(centre),
        radius=radius,
        f_lo_hz=float(f_hz[0]),
        f_hi_hz=float(f_hz[-1]),
        n_points=int(f_hz.size),
        damping_form=damping_form,
        diameter=complex(diameter),
        residual_rel=float(np.sqrt(np.mean((np.abs(h - centre) - radius) ** 2)) / radius),
    )


def modal_term(fit: CircleFit, f_hz: np.ndarray) -> np.ndarray:
    """The fitted mode's own term in the fit's form, from its circle (used to separate close modes).

    Viscous mobility: ``D 2j zeta wr w / (wr^2 - w^2 + 2j zeta wr w)``; hysteretic receptance:
    ``D j eta wr^2 / (wr^2 - w^2 + j eta wr^2)``, with ``D`` the diameter vector from the point
    opposite resonance to the resonance point (the term equals ``D`` at ``w = wr``).
    """
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    wr = 2 * np.pi * fit.fn_hz
    if fit.damping_form == "viscous":
        num = 2j * fit.zeta * wr * w
    else:
        num = 2j * fit.zeta * wr**2 * np.ones_like(w)
    return fit.diameter * num / (wr**2 - w**2 + num)


def circle_fit(
    f_hz: np.ndarray,
    h: np.ndarray,
    *,
    output_order: int,
    input_order: int = 0,
    damping_form: str = "viscous",
    band_hz: tuple[float, float] | None = None,
    valid: np.ndarray | None = None,
    arc_level: float = 0.4,
    prominence_rel: float = 0.1,
    refine: bool = True,
    max_modes: int = 6,
    n_iter: int = 4,
) -> list[CircleFit]:
    """Circle fit of every mode in the band, each on its own arc (module docstring).

    ``h``: FRF ``(freq,)`` with the given output/input derivative orders; ``valid``: lines to
    trust (e.g. coherence above a threshold); arcs use only valid lines inside ``band_hz``. First
    pass: each mode on the arc around its peak bounded by the magnitude minima between peaks. Then
    ``n_iter`` passes refit each mode after subtracting the other modes' fitted terms
    (:func:`modal_term`), which removes the bias the neighbours' tails put on a close mode's arc.
    Modes with fewer than 5 arc points are skipped, and fits that end up on the same mode (fn within
    one line spacing) are merged (:func:`_distinct`).
    """
    f_hz = np.asarray(f_hz, dtype=float)
    hf = to_form(
        np.asarray(h), f_hz, output_order=output_order, input_order=input_order, damping_form=damping_form
    )
    ok = analysis_mask(f_hz, hf, band_hz=band_hz, valid=valid)
    peaks = find_peaks(
        f_hz, hf, band_hz=band_hz, valid=ok, prominence_rel=prominence_rel, max_peaks=max_modes
    )
    mag = np.where(ok, np.abs(hf), 0.0)
    bounds = [0] + [p0 + int(np.argmin(mag[p0 : p1 + 1])) for p0, p1 in itertools.pairwise(peaks)]
    bounds.append(f_hz.size - 1)

    def fit_on(hc: np.ndarray, p: int, lo_b: int, hi_b: int) -> CircleFit | None:
        m = np.where(ok, np.abs(hc), 0.0)
        lo, hi = _arc(m, p, lo_b, hi_b, arc_level)
        sel = np.arange(lo, hi + 1)[ok[lo : hi + 1]]
        if sel.size < 5:
            return None
        try:
            return circle_fit_arc(f_hz[sel], hc[sel], damping_form=damping_form, refine=refine)
        except ConfigError:
            return None

    fits = [fit_on(hf, p, bounds[i], bounds[i + 1]) for i, p in enumerate(peaks)]
    keep = [(p, i) for i, p in enumerate(peaks) if fits[i] is not None]
    fits = [fits[i] for _, i in keep]
    if len(fits) > 1:
        hf0 = np.where(ok, hf, 0.0)
        for _ in range(n_iter):
            terms = [modal_term(fit, f_hz) for fit in fits]
            new = []
            for k, (_p, i) in enumerate(keep):
                hc = hf0 - sum(t for j, t in enumerate(terms) if j != k)
                p_c = bounds[i] + int(np.argmax(np.abs(hc[bounds[i] : bounds[i + 1] + 1])))
                new.append(fit_on(hc, p_c, 0, f_hz.size - 1) or fits[k])
            fits = new
    return _distinct(fits, float(np.min(np.diff(f_hz))) if f_hz.size > 1 else 0.0)


def _distinct(fits: list[CircleFit], df_hz: float) -> list[CircleFit]:
    """Drop fits that converged onto another fit's mode (fn within one line spacing): the refit
    passes can pull two peaks of one mode's ragged arc onto the same circle; the fit with more arc
    points is kept."""
    kept: list[CircleFit] = []
    for fit in sorted(fits, key=lambda c: -c.n_points):
        if all(abs(fit.fn_hz - k.fn_hz) > df_hz for k in kept):
            kept.append(fit)
    return sorted(kept, key=lambda c: c.fn_hz)


def half_power(
    f_hz: np.ndarray,
    h: np.ndarray,
    *,
    output_order: int,
    input_order: int = 0,
    band_hz: tuple[float, float] | None = None,
    valid: np.ndarray | None = None,
    prominence_rel: float = 0.1,
    max_modes: int = 6,
) -> list[PeakPick]:
    """Peak picking with half-power damping on the mobility magnitude (peak exactly at wr for viscous).

    Peaks: interior local maxima in the band (:func:`find_peaks`). fn by parabolic interpolation of
    |Y| through the peak line and its two neighbours (so fn stays between them); f1, f2 where |Y|
    crosses ``peak / sqrt(2)``, by linear interpolation between two adjacent valid in-band lines.
    When the magnitude does not fall to half power on one side before the band edge or an invalid
    line, that point and zeta are None (``f1_hz``/``f2_hz``), never extrapolated. Biased above
    zeta ~ 0.07 and for close modes: a baseline.
    """
    f_hz = np.asarray(f_hz, dtype=float)
    y = to_form(np.asarray(h), f_hz, output_order=output_order, input_order=input_order)
    mask = analysis_mask(f_hz, y, band_hz=band_hz, valid=valid)
    mag = np.where(mask, np.abs(y), 0.0)
    out = []
    for p in find_peaks(
        f_hz, y, band_hz=band_hz, valid=mask, prominence_rel=prominence_rel, max_peaks=max_modes
    ):
        fn, peak = float(f_hz[p]), float(mag[p])
        y0, y1, y2 = mag[p - 1], mag[p], mag[p + 1]
        denom = y0 - 2 * y1 + y2
        if denom < 0:
            d = float(np.clip(0.5 * (y0 - y2) / denom, -0.5, 0.5))
            fn = float(f_hz[p] + d * (f_hz[p + 1] - f_hz[p] if d > 0 else f_hz[p] - f_hz[p - 1]))
            peak = float(y1 - 0.25 * (y0 - y2) * d)
        half = peak / np.sqrt(2.0)
        lo = p
        while lo - 1 >= 0 and mask[lo - 1] and mag[lo] >= half:
            lo -= 1
        hi = p
        while hi + 1 < f_hz.size and mask[hi + 1] and mag[hi] >= half:
            hi += 1
        f1 = f2 = None
        if mag[lo] < half:
            f1 = float(np.interp(half, [mag[lo], mag[lo + 1]], [f_hz[lo], f_hz[lo + 1]]))
        if mag[hi] < half:
            f2 = float(np.interp(half, [mag[hi], mag[hi - 1]], [f_hz[hi], f_hz[hi - 1]]))
        zeta = (f2 - f1) / (2 * fn) if f1 is not None and f2 is not None else None
        out.append(PeakPick(fn_hz=fn, zeta=zeta, peak_magnitude=peak, f1_hz=f1, f2_hz=f2))
    return out


def _envelope(x: np.ndarray, fs_hz: float, smooth_s: float) -> np.ndarray:
    """|analytic signal| of ``x`` (scipy.signal.hilbert's, its spectrum weighted and inverted in place:
    the same values, a long record's spectrum held once), moving-averaged over ``smooth_s``."""
    n = x.shape[-1]
    spec = sp_fft.fft(x)
    spec[1 : (n + 1) // 2] *= 2.0  # scipy's weights: 1 at DC (and Nyquist), 2 below, 0 above
    spec[n // 2 + 1 :] = 0.0
    env = np.abs(sp_fft.ifft(spec, overwrite_x=True))
    del spec
    n = max(1, round(smooth_s * fs_hz))
    return np.convolve(env, np.ones(n) / n, mode="same") if n > 1 else env


def detect_blows(
    x: np.ndarray,
    fs_hz: float,
    *,
    min_separation_s: float = 1.0,
    snr_min: float = 10.0,
    max_window_s: float = 5.0,
    end_level: float = 0.05,
) -> list[tuple[int, int]]:
    """Find hammer blows in a record and the free-decay window after each, as (start, stop) indices.

    A blow is a peak of the (lightly smoothed) Hilbert envelope at least ``snr_min`` times the
    record's median envelope (the floor between blows) and ``min_separation_s`` from the next.
    The window starts at the first extremum of |x| after the envelope peak (past the contact) and
    ends where the envelope has fallen to ``max(end_level * peak, 3 * floor)``, before the next
    blow, or after ``max_window_s``.
    """
    x = np.asarray(x, dtype=float)
    x = x - np.median(x)
    env = _envelope(x, fs_hz, 0.01)
    floor = float(np.median(env))
    if not np.isfinite(floor) or env.max() <= 0:
        return []
    height = max(snr_min * floor, 1e-300)
    peaks, _ = signal.find_peaks(env, height=height, distance=max(1, int(min_separation_s * fs_hz)))
    windows = []
    for i, p in enumerate(peaks):
        nxt = peaks[i + 1] if i + 1 < peaks.size else x.size
        stop_cap = min(nxt - int(0.05 * fs_hz), p + int(max_window_s * fs_hz), x.size)
        thr = max(end_level * env[p], 3 * floor)
        below = np.flatnonzero(env[p:stop_cap] < thr)
        stop = p + int(below[0]) if below.size else stop_cap
        seg = np.abs(x[p:stop])
        ext = signal.argrelmax(seg)[0]
        start = p + int(ext[0]) if ext.size else p
        if stop - start >= 20:
            windows.append((int(start), int(stop)))
    return windows


def _decay_model(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    amp, fn, zeta, phase, offset = p
    wn = 2 * np.pi * fn
    wd = wn * np.sqrt(max(1.0 - zeta * zeta, 1e-12))
    return amp * np.exp(-zeta * wn * t) * np.cos(wd * t + phase) + offset


def fit_decay(x: np.ndarray, fs_hz: float, *, t_start_s: float = 0.0) -> DecayFit:
    """Least-squares SDoF free-decay fit of one window (seed 000 Fig 5).

    Start values: fd from the zero-padded FFT peak, sigma from the slope of the log Hilbert
    envelope, phase by a coarse scan; then ``least_squares`` on (A, fn, zeta, phi, c). The
    1-sigma uncertainties are ``sqrt(diag(s^2 (J^T J)^-1))`` with ``s^2 = SSR / (n - 5)``.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 20:
        raise ConfigError(f"decay fit needs >= 20 samples, got {n}")
    t = np.arange(n) / fs_hz
    xc = x - x.mean()
    nfft = int(2 ** np.ceil(np.log2(8 * n)))
    spec = np.abs(np.fft.rfft(xc * np.hanning(n), nfft))
    spec[0] = 0.0
    fd0 = float(np.fft.rfftfreq(nfft, 1 / fs_hz)[np.argmax(spec)])
    env = np.abs(signal.hilbert(xc))
    use = env > 0.1 * env.max()
    use[: max(1, n // 20)] = False
    use[-max(1, n // 10) :] = False
    slope = np.polyfit(t[use], np.log(env[use]), 1)[0] if use.sum() >= 3 else -0.2 * np.pi * fd0
    sigma0 = max(-slope, 1e-3)
    wn0 = np.hypot(sigma0, 2 * np.pi * fd0)
    zeta0 = float(np.clip(sigma0 / wn0, 1e-4, 0.9))
    fn0 = wn0 / (2 * np.pi)
    amp0 = float(env[: max(3, n // 20)].max())
    best = None
    for phase0 in np.linspace(-np.pi, np.pi, 8, endpoint=False):
        p0 = np.array([amp0, fn0, zeta0, phase0, x.mean()])
        cost = float(np.sum((_decay_model(p0, t) - x) ** 2))
        if best is None or cost < best[0]:
            best = (cost, p0)
    sol = optimize.least_squares(
        lambda p: _decay_model(p, t) - x,
        best[1],
        x_scale="jac",
        bounds=([-np.inf, 0.0, 0.0, -np.inf, -np.inf], [np.inf, fs_hz / 2, 0.99, np.inf, np.inf]),
    )
    amp, fn, zeta, phase, offset = sol.x
    if amp < 0:
        amp, phase = -amp, phase + np.pi
    ssr = float(np.sum(sol.fun**2))
    dof = max(n - 5, 1)
    jtj = sol.jac.T @ sol.jac
    try:
        cov = np.linalg.inv(jtj) * ssr / dof
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std = np.full(5, np.nan)
    return DecayFit(
        fn_hz=float(fn),
        zeta=float(zeta),
        fn_std_hz=float(std[1]),
        zeta_std=float(std[2]),
        amplitude=float(amp),
        phase_rad=float(np.angle(np.exp(1j * phase))),
        offset=float(offset),
        t_start_s=float(t_start_s),
        duration_s=n / fs_hz,
        n_samples=n,
        rms_residual=float(np.sqrt(ssr / n)),
    )


def fit_decays(x: np.ndarray, fs_hz: float, *, t0_s: float = 0.0, **detect_kw: float) -> list[DecayFit]:
    """Detect every blow in ``x`` and fit each free decay; windows that fail to fit are skipped."""
    fits = []
    for start, stop in detect_blows(x, fs_hz, **detect_kw):
        try:
            fits.append(fit_decay(x[start:stop], fs_hz, t_start_s=t0_s + start / fs_hz))
        except (ConfigError, ValueError, np.linalg.LinAlgError):
            continue
    return fits
