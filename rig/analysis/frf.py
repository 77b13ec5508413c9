"""FRF estimation by Welch averaging: H1, H2 and coherence (seed 002 eqs 11-12).

Conventions
-----------
* scipy's ``csd(x, y)`` is ``conj(X) * Y`` averaged over blocks, so with the input first
  ``H1 = G_xy / G_xx = csd(x, y) / welch(x)`` and ``H2 = G_yy / G_yx = welch(y) / csd(y, x)``
  (``G_yx = conj(G_xy)``, computed once). ``coherence = |G_xy|^2 / (G_xx G_yy)``. H1 is the
  estimator of seed 002 eq 12 (noise on the output only, right for a rig whose input is the
  controller's command); ``H1 <= H2`` in magnitude, with equality where coherence is 1.
* Arrays: FRFs are ``(outputs, inputs, freq)``, spectra ``(channels, freq)``, time signals
  ``(channels, time)``: frequency or time is always the LAST axis and nothing is squeezed.
* Quantity kinds are derivative orders: displacement 0, velocity 1, acceleration 2 (forces are
  order 0 of their own unit). An FRF measured with output order ``p`` and input order ``q`` is
  converted in the frequency domain, ``H[p', q'] = H[p, q] (j w)^((p' - p) - (q' - q))``, exact
  for steady-state spectra; lines where ``w = 0`` and the exponent is negative become NaN.

Derived channels (seed 002 eqs 13-16, signs per TEAM.md: z up, pitch nose up, roll left up):
``heave = (b front + a rear) / (a + b)``, ``pitch = (front - rear) / (a + b)`` from the
centre-line accelerometers on the axle lines (or from the mean of each axle's corners when the
centre-line sensors are absent), ``roll = mean((fl - fr) / t_f, (rl - rr) / t_r)``; contact-patch
load = wheelpan load cell minus its mean (the dynamic load); contact-patch load magnification
(eq 16) = dynamic load / input acceleration.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import signal

from rig.analysis import streams
from rig.analysis.streams import Filtered, Signal
from rig.core.corners import CORNERS
from rig.errors import ConfigError

KIND_ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}
COHERENCE_MIN = 0.8
"""Coherence a line needs to be trusted (peaks, modal fits, gap metric; grey below it in the plots)."""


@dataclass(frozen=True, kw_only=True)
class FrfOptions:
    """Welch/H1 settings (all keyword-only).

    ``nperseg``: block length in samples (None: the power of two nearest ``block_s * fs``);
    ``overlap``: fraction of a block shared with the next (0.75 by default: with a Hann window it
    halves the variance of 0.5 for the same record, measured in tests/test_analysis_session.py);
    ``window``: scipy window name (Hann per seed 002); ``f_min_hz``/``f_max_hz``: the analysis
    band (peaks, modal fits, gap metric; seed 002's sweep is 0.5-20 Hz); ``coherence_min``: lines
    below it are not trusted (peaks, modal fits, gap metric); ``differentiate_input``: derivative
    order the input is raised by before averaging (see :func:`estimate_frf`).
    """

    nperseg: int | None = None
    block_s: float = 8.0
    overlap: float = 0.75
    window: str = "hann"
    detrend: str = "constant"
    f_min_hz: float = 0.5
    f_max_hz: float = 20.0
    coherence_min: float = COHERENCE_MIN
    differentiate_input: int = 2

    def __post_init__(self) -> None:
        if self.differentiate_input not in (0, 1, 2):
            raise ConfigError(
                f"FrfOptions.differentiate_input must be 0, 1 or 2, got {self.differentiate_input}"
            )
        if not 0.0 <= self.overlap < 1.0:
            raise ConfigError(f"FrfOptions.overlap must be in [0, 1), got {self.overlap}")
        if self.nperseg is not None and self.nperseg < 8:
            raise ConfigError(f"FrfOptions.nperseg must be >= 8, got {self.nperseg}")
        if self.block_s <= 0:
            raise ConfigError(f"FrfOptions.block_s must be > 0, got {self.block_s}")
        if not 0.0 <= self.f_min_hz < self.f_max_hz:
            raise ConfigError(
                f"FrfOptions band must satisfy 0 <= f_min_hz < f_max_hz, got {self.f_min_hz}..{self.f_max_hz}"
            )

    def block_length(self, fs_hz: float, n_samples: int) -> int:
        """Block length in samples for a record of ``n_samples`` at ``fs_hz``."""
        if self.nperseg is not None:
            nperseg = self.nperseg
        else:
            nperseg = int(2 ** round(np.log2(max(self.block_s * fs_hz, 8.0))))
        return int(min(nperseg, n_samples))

    def welch_kwargs(self, fs_hz: float, n_samples: int) -> dict[str, Any]:
        """The keyword arguments of ``scipy.signal.welch``/``csd`` for a record of ``n_samples``."""
        nperseg = self.block_length(fs_hz, n_samples)
        return {
            "fs": fs_hz,
            "window": self.window,
            "nperseg": nperseg,
            "noverlap": round(self.overlap * nperseg),
            "detrend": self.detrend,
            "scaling": "density",
        }


@dataclass(frozen=True)
class FrfSet:
    """H1, H2 and coherence of every (output, input) pair on one frequency axis.

    ``h1``, ``h2``, ``coherence``: ``(outputs, inputs, freq)``; ``g_xx``: ``(inputs, freq)``,
    ``g_yy``: ``(outputs, freq)`` one-sided PSDs (unit^2/Hz). ``output_orders``/``input_orders``:
    derivative order of each channel as measured (see module docstring).
    """

    f_hz: np.ndarray
    h1: np.ndarray
    h2: np.ndarray
    coherence: np.ndarray
    g_xx: np.ndarray
    g_yy: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    input_orders: tuple[int, ...]
    output_orders: tuple[int, ...]
    fs_hz: float
    nperseg: int
    n_averages: int
    units: dict[str, str] = field(default_factory=dict)

    def index(self, output: str, input_name: str) -> tuple[int, int]:
        """Indices of one (output, input) pair; ConfigError names the valid ones."""
        if output not in self.output_names:
            raise ConfigError(f"FRF output {output!r} not estimated; have {list(self.output_names)}")
        if input_name not in self.input_names:
            raise ConfigError(f"FRF input {input_name!r} not estimated; have {list(self.input_names)}")
        return self.output_names.index(output), self.input_names.index(input_name)


def kind_order(kind: str) -> int:
    """Derivative order of a quantity kind name; ConfigError lists the valid names."""
    try:
        return KIND_ORDER[kind]
    except KeyError:
        raise ConfigError(f"unknown quantity kind {kind!r}; expected one of {list(KIND_ORDER)}") from None


def convert_order(
    h: np.ndarray, f_hz: np.ndarray, *, output_shift: int = 0, input_shift: int = 0
) -> np.ndarray:
    """Change the kind of an FRF in the frequency domain (frequency on the last axis).

    ``output_shift`` = new output order - old (e.g. -2: acceleration -> displacement);
    ``input_shift`` = new input order - old. ``H' = H (j w)^(output_shift - input_shift)``.
    """
    exponent = output_shift - input_shift
    jw = 2j * np.pi * np.asarray(f_hz, dtype=float)
    if exponent >= 0:
        return h * jw**exponent
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.where(jw == 0, np.nan, 1.0 / np.where(jw == 0, 1.0, jw) ** (-exponent))
    return h * factor


SAVGOL_WINDOW = 11
SAVGOL_ORDER = 8


def differentiate(x: np.ndarray | Signal, fs_hz: float, order: int) -> Any:
    """Time derivative of ``order`` (1 or 2) along the last axis by a zero-phase Savitzky-Golay filter
    (11 points, polynomial order 8): magnitude error < 0.2 % below 0.125 fs; its exact response is
    :func:`differentiator_response`. Of a :class:`rig.analysis.streams.Signal`, a signal filtered
    block by block (with the window's 5 samples either side; the record ends as scipy's ``interp``)."""

    def savgol(v: np.ndarray) -> np.ndarray:
        return signal.savgol_filter(v, SAVGOL_WINDOW, SAVGOL_ORDER, deriv=order, delta=1.0 / fs_hz, axis=-1)

    if isinstance(x, Signal):
        return Filtered(x, savgol, halo=SAVGOL_WINDOW // 2, min_length=SAVGOL_WINDOW)
    return savgol(x)


def differentiator_response(f_hz: np.ndarray, fs_hz: float, order: int) -> np.ndarray:
    """Frequency response of :func:`differentiate` (about ``(j w)^order``), on ``f_hz``."""
    c = signal.savgol_coeffs(SAVGOL_WINDOW, SAVGOL_ORDER, deriv=order, delta=1.0 / fs_hz, use="conv")
    k = np.arange(SAVGOL_WINDOW) - SAVGOL_WINDOW // 2
    return np.exp(-2j * np.pi * np.outer(np.asarray(f_hz, dtype=float), k) / fs_hz) @ c


def as_channels(a: np.ndarray | Signal | Sequence[np.ndarray | Signal]) -> list[Any]:
    """Time signals as a list of 1-D float arrays or :class:`rig.analysis.streams.Signal` (rows of a 2-D
    array are views, never copied; a 1-D array or one Signal is one channel)."""
    if isinstance(a, Signal):
        return [a]
    if isinstance(a, np.ndarray):
        return list(np.atleast_2d(a.astype(float, copy=False)))
    rows = [v if isinstance(v, Signal) else np.asarray(v, dtype=float) for v in a]
    if rows and rows[0].ndim == 0:
        return [np.asarray(rows, dtype=float)]
    return rows


def _prepare(
    x: np.ndarray | Sequence[np.ndarray], y: np.ndarray | Sequence[np.ndarray], fs_hz: float, opts: FrfOptions
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], dict[str, Any]]:
    """Checked inputs ``x`` and outputs ``y`` as lists of 1-D channels (:func:`as_channels`, never stacked:
    a long session holds many); the inputs differentiated ``opts.differentiate_input`` times, each on its
    own (``xq``, ``x`` itself when not); the Welch keyword arguments. Shared by both FRF estimators."""
    xs, ys = as_channels(x), as_channels(y)
    n = xs[0].shape[-1]
    bad = [v.shape[-1] for v in [*xs, *ys] if v.shape != (n,)]
    if bad:
        raise ConfigError(f"FRF input and output lengths differ: {n} vs {bad[0]} samples")
    if n < 8:
        raise ConfigError(f"FRF needs at least 8 samples, got {n}")
    q = opts.differentiate_input
    xq = [differentiate(c, fs_hz, q) for c in xs] if q and n > SAVGOL_WINDOW else xs
    return xs, ys, xq, opts.welch_kwargs(fs_hz, n)


@dataclass(frozen=True)
class Spectra:
    """Welch averages of channels ``c_0 .. c_{C-1}``: ``auto`` ``(C, freq)`` one-sided PSDs (real),
    ``cross`` ``(R, C, freq)`` one-sided cross-spectra of the first ``R`` channels against all,
    ``cross[i, k] = csd(c_i, c_k) = E[conj(C_i) C_k]`` (scipy's convention), on ``f_hz``, from
    ``n_segments`` blocks."""

    f_hz: np.ndarray
    auto: np.ndarray
    cross: np.ndarray
    n_segments: int


class WelchAccumulator:
    """Welch averages (scipy.signal.welch / csd: ``detrend`` per block by scipy.signal.detrend, window,
    one-sided density scaling ``2 / (fs sum(w^2))``, mean over blocks ``k * (nperseg - noverlap)``,
    blocks inside the record only) of ``n_channels`` time signals fed block by block (:meth:`add`, any
    block lengths): per Welch block, the FFT of every channel, its power added to ``auto`` and its
    cross-products with the first ``n_ref`` channels to ``cross``. Memory: the partial block carried
    over plus one batch of blocks, whatever the record length; the result equals scipy's on the whole
    record to rounding (tests/test_analysis_welch_stream.py)."""

    def __init__(self, n_channels: int, n_ref: int, kw: Mapping[str, Any], *, batch_values: int = 1 << 19):
        self.n_channels, self.n_ref = n_channels, n_ref
        self.fs_hz = float(kw["fs"])
        self.nperseg = int(kw["nperseg"])
        self.step = self.nperseg - int(kw["noverlap"])
        self.detrend = kw["detrend"]
        self.window = signal.get_window(kw["window"], self.nperseg)
        self.batch = max(1, batch_values // max(1, n_channels * self.nperseg))
        n_f = self.nperseg // 2 + 1
        self.auto = np.zeros((n_channels, n_f))
        self.cross = np.zeros((n_ref, n_channels, n_f), dtype=complex)
        self.n_segments = 0
        self.tail = np.empty((n_channels, 0))

    def add(self, block: np.ndarray) -> None:
        """Feed the next ``(n_channels, m)`` samples."""
        buf = np.concatenate([self.tail, np.asarray(block, dtype=float)], axis=1)
        n_seg = (buf.shape[1] - self.nperseg) // self.step + 1 if buf.shape[1] >= self.nperseg else 0
        if n_seg:
            blocks = np.lib.stride_tricks.sliding_window_view(buf, self.nperseg, axis=1)[:, :: self.step]
            for k in range(0, n_seg, self.batch):
                seg = blocks[:, k : min(k + self.batch, n_seg)]  # (C, b, nperseg)
                if self.detrend:
                    seg = signal.detrend(seg, type=self.detrend, axis=-1)
                spec = np.fft.rfft(seg * self.window, axis=-1)
                self.auto += np.sum(spec.real**2 + spec.imag**2, axis=1)
                for i in range(self.n_ref):
                    self.cross[i] += np.sum(np.conj(spec[i])[None] * spec, axis=1)
            self.n_segments += n_seg
        self.tail = buf[:, n_seg * self.step :].copy()

    def spectra(self) -> Spectra:
        """The averages so far (ConfigError before the first full block)."""
        if self.n_segments == 0:
            raise ConfigError(f"Welch average of no blocks: fewer than nperseg = {self.nperseg} samples fed")
        scale = np.full(self.nperseg // 2 + 1, 2.0 / (self.fs_hz * float(np.sum(self.window**2))))
        scale[0] /= 2
        if self.nperseg % 2 == 0:
            scale[-1] /= 2
        scale /= self.n_segments
        f_hz = np.fft.rfftfreq(self.nperseg, 1.0 / self.fs_hz)
        return Spectra(f_hz, self.auto * scale, self.cross * scale, self.n_segments)


def welch_spectra(
    channels: Sequence[np.ndarray | Signal], n_ref: int, kw: Mapping[str, Any], *, block_samples: int = 0
) -> Spectra:
    """:class:`WelchAccumulator` over equal-length 1-D ``channels`` (arrays or
    :class:`rig.analysis.streams.Signal`), fed ``block_samples`` (default
    :data:`rig.analysis.streams.BLOCK`) at a time: no copy of the whole record, a Signal never whole."""
    n = channels[0].shape[-1]
    step = block_samples or streams.BLOCK
    acc = WelchAccumulator(len(channels), n_ref, kw)
    for start in range(0, n, step):
        acc.add(np.stack([c[start : start + step] for c in channels]))
    return acc.spectra()


def estimate_frf(
    x: np.ndarray | Sequence[np.ndarray],
    y: np.ndarray | Sequence[np.ndarray],
    fs_hz: float,
    *,
    options: FrfOptions | None = None,
    input_names: Sequence[str] | None = None,
    output_names: Sequence[str] | None = None,
    input_orders: Sequence[int] | None = None,
    output_orders: Sequence[int] | None = None,
    units: Mapping[str, str] | None = None,
) -> FrfSet:
    """H1/H2/coherence of each output against each input (SISO per pair, seed 002 eq 12).

    ``x``: inputs ``(n_in, n)``; ``y``: outputs ``(n_out, n)`` (either also a sequence of ``(n,)``
    channels, not stacked), sampled together at ``fs_hz``. Spectra by :func:`welch_spectra` (scipy's
    Welch, block by block).
    Each pair is the ordinary single-input estimate; with several correlated inputs (a heave
    test drives four identical wheelpans) it is the FRF relative to that one input, which is what
    seed 002 eqs 17-18 use.

    Leakage: a rig displacement input has a steep spectrum (1/f^2 for a constant-velocity road,
    seed 002) while accelerometer outputs rise as f^2, so Hann-window leakage biases H1 at low
    frequency. With ``options.differentiate_input = q`` the input is differentiated q times in the
    time domain (:func:`differentiate`) before averaging, and the FRF is converted back to the
    original input by the differentiator's exact response ``D(f)``: ``H = H1[x^(q)] D(f)``; the
    coherence is that of the differentiated pair. q = 0 gives the textbook estimate.
    """
    opts = options or FrfOptions()
    xs, ys, xq, kw = _prepare(x, y, fs_hz, opts)
    n_in, q = len(xs), opts.differentiate_input
    spec = welch_spectra([*xq, *ys], n_in, kw)
    f_hz, g_xx, g_yy = spec.f_hz, spec.auto[:n_in], spec.auto[n_in:]
    g_xy = np.swapaxes(spec.cross[:, n_in:], 0, 1)  # (out, in, F): [o, i] = csd(x_i, y_o)
    with np.errstate(divide="ignore", invalid="ignore"):
        h1 = g_xy / g_xx[None, :, :]
        h2 = g_yy[:, None, :] / np.conj(g_xy)
        coherence = np.abs(g_xy) ** 2 / (g_xx[None, :, :] * g_yy[:, None, :])
        if xq is not xs:
            d = differentiator_response(f_hz, fs_hz, q)
            h1, h2 = h1 * d, h2 * d
            g_xx = g_xx / np.abs(d) ** 2
    coherence = np.nan_to_num(np.clip(coherence, 0.0, 1.0), nan=0.0)
    names_in = tuple(input_names) if input_names is not None else tuple(f"x{i}" for i in range(n_in))
    names_out = tuple(output_names) if output_names is not None else tuple(f"y{i}" for i in range(len(ys)))
    return FrfSet(
        f_hz=f_hz,
        h1=h1,
        h2=h2,
        coherence=coherence,
        g_xx=g_xx,
        g_yy=g_yy,
        input_names=names_in,
        output_names=names_out,
        input_orders=tuple(input_orders) if input_orders is not None else (0,) * n_in,
        output_orders=tuple(output_orders) if output_orders is not None else (0,) * len(ys),
        fs_hz=float(fs_hz),
        nperseg=kw["nperseg"],
        n_averages=spec.n_segments,
        units=dict(units or {}),
    )


@dataclass(frozen=True, kw_only=True)
class BodyGeometry:
    """Sensor geometry for the seed 002 transforms (m): CG to front/rear axle, track widths."""

    a_m: float
    b_m: float
    track_front_m: float
    track_rear_m: float


def heave_pitch(front: np.ndarray, rear: np.ndarray, geometry: BodyGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Seed 002 eqs 13-14: heave = (b F + a R)/(a + b), pitch = (F - R)/(a + b) (nose up positive).

    Exact for a rigid body with F at x = +a and R at x = -b on the centre line:
    F = z + a theta, R = z - b theta.
    """
    a, b = geometry.a_m, geometry.b_m
    return (b * front + a * rear) / (a + b), (front - rear) / (a + b)


def roll(left: Sequence[np.ndarray], right: Sequence[np.ndarray], tracks_m: Sequence[float]) -> np.ndarray:
    """Roll (left side up positive) from left/right pairs: mean over pairs of (L - R)/track."""
    terms = [(lft - rgt) / t for lft, rgt, t in zip(left, right, tracks_m, strict=True)]
    return functools.reduce(operator.add, terms) / len(terms)  # np.mean(terms, axis=0), signals too


def derived_signals(signals: Mapping[str, Any], geometry: BodyGeometry | None) -> dict[str, Any]:
    """Body and corner channels for the FRFs, from role-keyed signals (SI units): arrays, or
    :class:`rig.analysis.streams.Signal` evaluated block by block.

    Without a geometry (no nominal car) the body channels are left out.

    Returns (when their sources exist): ``heave_acc`` (m/s^2), ``pitch_acc`` and ``roll_acc``
    (rad/s^2), ``acc_sprung_<c>``, ``acc_unsprung_<c>`` (m/s^2), ``cp_load_<c>`` (N, dynamic
    wheelpan load), ``damper_<c>`` (m, compression positive, mean removed).
    """
    out: dict[str, np.ndarray] = {}
    if geometry is None:
        front = rear = None
    elif "acc_sprung_front" in signals and "acc_sprung_rear" in signals:
        front, rear = signals["acc_sprung_front"], signals["acc_sprung_rear"]
    elif all(f"acc_sprung_{c}" in signals for c in CORNERS):
        front = 0.5 * (signals["acc_sprung_fl"] + signals["acc_sprung_fr"])
        rear = 0.5 * (signals["acc_sprung_rl"] + signals["acc_sprung_rr"])
    else:
        front = rear = None
    if front is not None:
        out["heave_acc"], out["pitch_acc"] = heave_pitch(front, rear, geometry)
    pairs = (
        [
            (f"acc_sprung_{lft}", f"acc_sprung_{rgt}", t)
            for lft, rgt, t in (("fl", "fr", geometry.track_front_m), ("rl", "rr", geometry.track_rear_m))
            if f"acc_sprung_{lft}" in signals and f"acc_sprung_{rgt}" in signals
        ]
        if geometry is not None
        else []
    )
    if pairs:
        out["roll_acc"] = roll(
            [signals[p[0]] for p in pairs], [signals[p[1]] for p in pairs], [p[2] for p in pairs]
        )
    for c in CORNERS:
        for role in (f"acc_sprung_{c}", f"acc_unsprung_{c}"):
            if role in signals:
                out[role] = as_channels(signals[role])[0]
        if f"load_{c}" in signals:
            load = as_channels(signals[f"load_{c}"])[0]
            out[f"cp_load_{c}"] = load - load.mean()
        if f"damper_{c}" in signals:
            pos = as_channels(signals[f"damper_{c}"])[0]
            out[f"damper_{c}"] = pos - pos.mean()
    return out


@dataclass(frozen=True)
class FrfSpec:
    """One presented FRF: which derived channel, as measured and as shown, and its model twin.

    Orders are derivative orders (module docstring). ``model_output``/``model_order`` name the
    rig.model output (and its order) that gives the same FRF analytically. ``dof``: the output's degree
    of freedom in body axes (rig.model: x forward, y left, z up): ``z`` (vertical translation),
    ``pitch`` (nose up) or ``roll`` (left side up); ``quantity``: ``motion`` or ``force``.
    """

    name: str
    channel: str
    measured_order: int
    shown_output_order: int
    shown_input_order: int
    unit: str
    label: str
    model_output: str
    model_order: int
    dof: str = "z"
    quantity: str = "motion"


def frf_specs(channels: Sequence[str], *, input_quantity: str = "displacement") -> list[FrfSpec]:
    """The standard FRF list (seed 002) for the channels present.

    For a wheelpan (displacement) input: heave and corner transmissibility (m/m, eq 17), pitch
    and roll per input (rad/m, eq 18), contact-patch load magnification (N per m/s^2 of input,
    eq 16), damper velocity per input velocity. For a force input (aero actuator) every
    output is shown per newton.
    """
    disp = input_quantity == "displacement"
    # name, channel, measured order, shown output and input orders, unit, label, model output, its order
    rows: list[tuple[str, str, int, int, int, str, str, str, int]] = [
        ("heave", "heave_acc", 2, 0, 0, "m/m", "heave / input (eq 13, 17)", "z_s", 0),
        ("pitch", "pitch_acc", 2, 0, 0, "rad/m", "pitch / input (eq 14, 18)", "theta_p", 0),
        ("roll", "roll_acc", 2, 0, 0, "rad/m", "roll / input", "theta_r", 0),
    ]
    for c in CORNERS:
        rows += [
            (f"sprung_{c}", f"acc_sprung_{c}", 2, 0, 0, "m/m", f"sprung {c} / input", f"acc_{c}", 2),
            (f"unsprung_{c}", f"acc_unsprung_{c}", 2, 0, 0, "m/m", f"unsprung {c} / input", f"acc_u_{c}", 2),
            (
                f"cp_load_{c}",
                f"cp_load_{c}",
                0,
                0,
                2,
                "N/(m/s^2)",
                f"contact-patch load {c} / input acc (eq 16)",
                f"f_cp_{c}",
                0,
            ),
            (
                f"damper_vel_{c}",
                f"damper_{c}",
                0,
                1,
                1,
                "(m/s)/(m/s)",
                f"damper velocity {c} / input velocity",
                f"damper_v_{c}",
                1,
            ),
        ]
    return [
        FrfSpec(
            name=name,
            channel=channel,
            measured_order=measured,
            shown_output_order=out_order,
            shown_input_order=in_order if disp else 0,
            unit=unit if disp else unit.split("/")[0] + "/N",
            label=label,
            model_output=model_output,
            model_order=model_order,
            dof=name if name in ("pitch", "roll") else "z",
            quantity="force" if name.startswith("cp_load") else "motion",
        )
        for name, channel, measured, out_order, in_order, unit, label, model_output, model_order in rows
        if channel in channels
    ]


def shown_frf(frfs: FrfSet, spec: FrfSpec, input_name: str, *, estimator: str = "h1") -> np.ndarray:
    """One FRF of ``spec`` converted to its shown kind, shape ``(freq,)``."""
    i_out, i_in = frfs.index(spec.channel, input_name)
    h = getattr(frfs, estimator)[i_out, i_in]
    return convert_order(
        h,
        frfs.f_hz,
        output_shift=spec.shown_output_order - spec.measured_order,
        input_shift=spec.shown_input_order - frfs.input_orders[i_in],
    )


INPUT_COHERENT_MIN = 0.99
INPUT_COND_MAX = 100.0


@dataclass(frozen=True)
class MimoFrfSet:
    """Multi-input H1 (Bendat & Piersol ch. 7) and its conditioning, on one frequency axis.

    ``frfs``: an :class:`FrfSet` whose inputs are the measured inputs (partial FRFs) followed by the
    named input combinations; its ``coherence`` is the multiple coherence of each output (the same
    for every input), 0 and ``h1`` NaN on excluded lines; ``h2`` is NaN (no MIMO H2 here).
    ``g_xx_matrix``: ``(inputs, inputs, freq)`` input cross-spectra (``[i, k] = csd(x_i, x_k)``);
    ``input_coherence``: ``(inputs, inputs, freq)`` ordinary coherence of each input pair;
    ``condition``: ``(freq,)`` condition number of the input coherence matrix
    ``D^-1/2 G_xx D^-1/2``; ``valid``: ``(freq,)`` lines with ``condition <= cond_max`` (the others
    are excluded: the inputs there are too nearly dependent to separate).
    """

    frfs: FrfSet
    multiple_coherence: np.ndarray
    g_xx_matrix: np.ndarray
    input_coherence: np.ndarray
    condition: np.ndarray
    valid: np.ndarray
    cond_max: float
    combinations: dict[str, np.ndarray] = field(default_factory=dict)


def inputs_fully_coherent(
    input_coherence: np.ndarray,
    f_hz: np.ndarray,
    *,
    band_hz: tuple[float, float],
    threshold: float = INPUT_COHERENT_MIN,
) -> tuple[bool, float]:
    """Whether every input pair is coherent (median ordinary coherence over the band >= ``threshold``,
    robust to the few lines a sweep leaves without energy); returns (verdict, lowest pair median)."""
    n = input_coherence.shape[0]
    band = (f_hz >= band_hz[0]) & (f_hz <= band_hz[1])
    medians = [float(np.median(input_coherence[i, k, band])) for i in range(n) for k in range(i + 1, n)]
    low = min(medians, default=1.0)
    return low >= threshold, low


def estimate_mimo_frf(
    x: np.ndarray | Sequence[np.ndarray],
    y: np.ndarray | Sequence[np.ndarray],
    fs_hz: float,
    *,
    options: FrfOptions | None = None,
    input_names: Sequence[str] | None = None,
    output_names: Sequence[str] | None = None,
    input_orders: Sequence[int] | None = None,
    output_orders: Sequence[int] | None = None,
    combinations: Mapping[str, np.ndarray] | None = None,
    cond_max: float = INPUT_COND_MAX,
) -> MimoFrfSet:
    """Multi-input H1 from the Welch cross-spectral matrix (same window/blocks as :func:`estimate_frf`;
    ``y`` likewise an array or a sequence of channels).

    With scipy's convention ``G_xy[i, o] = csd(x_i, y_o) = E[conj(X_i) Y_o]`` and ``Y = H X``,
    ``G_xy = G_xx H^T``, so per line ``H^T = G_xx^-1 G_xy`` (Bendat & Piersol's ``H = G_yx G_xx^-1``);
    each row of ``H`` holds the partial FRFs of one output (the response to one input with the others
    held still). Multiple coherence: ``gamma^2_y = Re(sum_i conj(H_i) G_{x_i y}) / G_yy``.
    ``combinations``: name -> vector over the inputs (e.g. heave = all ones); its FRF is ``H u``.
    Lines whose input coherence matrix has a condition number above ``cond_max`` are excluded
    (NaN FRF, coherence 0). Inputs are differentiated ``options.differentiate_input`` times as in
    :func:`estimate_frf` and the FRFs corrected by the differentiator's response.
    """
    opts = options or FrfOptions()
    xs, ys, xq, kw = _prepare(x, y, fs_hz, opts)
    n_in = len(xs)
    combos = {k: np.asarray(v, dtype=complex) for k, v in (combinations or {}).items()}
    for name, u in combos.items():
        if u.shape != (n_in,):
            raise ConfigError(f"MIMO combination {name!r}: expected {n_in} weights, got shape {u.shape}")
    q = opts.differentiate_input
    spec = welch_spectra([*xq, *ys], n_in, kw)
    f_hz, g_yy = spec.f_hz, spec.auto[n_in:]
    g_xx, g_xy = spec.cross[:, :n_in], spec.cross[:, n_in:]  # (in, in, F), (in, out, F)
    d = np.real(np.einsum("iif->if", g_xx))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = 1.0 / np.sqrt(d)
        r = g_xx * scale[:, None, :] * scale[None, :, :]
        in_coh = np.nan_to_num(np.clip(np.abs(r) ** 2, 0.0, 1.0), nan=0.0)
    r_f = np.moveaxis(np.nan_to_num(r), -1, 0)  # (F, in, in)
    eig = np.linalg.eigvalsh(0.5 * (r_f + np.conj(np.swapaxes(r_f, 1, 2))))
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(eig[:, 0] > 0, eig[:, -1] / np.where(eig[:, 0] > 0, eig[:, 0], 1.0), np.inf)
    valid = np.isfinite(cond) & (cond <= cond_max) & (d > 0).all(axis=0)
    n_out = len(ys)
    h = np.full((n_out, n_in, f_hz.size), np.nan, dtype=complex)
    gm = np.moveaxis(g_xx[:, :, valid], -1, 0)
    sol = np.linalg.solve(gm, np.moveaxis(g_xy[:, :, valid], -1, 0))  # (Fv, in, out) = H^T
    h[:, :, valid] = np.moveaxis(sol, 0, -1).transpose(1, 0, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        explained = np.real(np.einsum("oif,iof->of", np.conj(h), g_xy))
        mult = np.where(valid[None], explained / g_yy, 0.0)
    mult = np.nan_to_num(np.clip(mult, 0.0, 1.0), nan=0.0)
    power = np.ones(f_hz.size)
    if xq is not xs:
        resp = differentiator_response(f_hz, fs_hz, q)
        h = h * resp
        with np.errstate(divide="ignore"):  # the differentiator's response is 0 at DC: no input there
            power = 1.0 / np.abs(resp) ** 2
    names_in = tuple(input_names) if input_names is not None else tuple(f"x{i}" for i in range(n_in))
    names_out = tuple(output_names) if output_names is not None else tuple(f"y{i}" for i in range(n_out))
    orders_in = tuple(input_orders) if input_orders is not None else (0,) * n_in
    h_all = [h] + [np.einsum("oif,i->of", h, u)[:, None, :] for u in combos.values()]
    g_all = [d * power] + [
        (np.real(np.einsum("i,ikf,k->f", np.conj(u), g_xx, u)) * power)[None] for u in combos.values()
    ]
    h_all_arr = np.concatenate(h_all, axis=1)
    frfs = FrfSet(
        f_hz=f_hz,
        h1=h_all_arr,
        h2=np.full_like(h_all_arr, np.nan),
        coherence=np.repeat(mult[:, None, :], h_all_arr.shape[1], axis=1),
        g_xx=np.concatenate(g_all, axis=0),
        g_yy=g_yy,
        input_names=names_in + tuple(combos),
        output_names=names_out,
        input_orders=orders_in + (orders_in[0] if orders_in else 0,) * len(combos),
        output_orders=tuple(output_orders) if output_orders is not None else (0,) * n_out,
        fs_hz=float(fs_hz),
        nperseg=kw["nperseg"],
        n_averages=spec.n_segments,
    )
    return MimoFrfSet(
        frfs=frfs,
        multiple_coherence=mult,
        g_xx_matrix=g_xx,
        input_coherence=in_coh,
        condition=cond,
        valid=valid,
        cond_max=float(cond_max),
        combinations=combos,
    )


def independent_inputs(
    x: np.ndarray | Sequence[np.ndarray],
    names: Sequence[str],
    fs_hz: float,
    options: FrfOptions,
    in_band: np.ndarray,
) -> tuple[list[str], list[str]]:
    """Reduced-rank input selection for :func:`estimate_mimo_frf`: a greedy well-conditioned subset of the
    inputs ``x`` (inputs, time; or a sequence of channels) named ``names``. An input joins when the
    band-median (``in_band``: mask of the Welch lines) condition number of the subset's input coherence
    matrix stays within ``INPUT_COND_MAX``. Inputs driven at least half as hard as the strongest come
    first in their given order (a road keeps its front wheelpans), then the rest. Returns (selected,
    dependent) names."""
    xs = as_channels(x)
    spread = np.array([np.std(c) for c in xs])
    order = sorted(range(len(names)), key=lambda i: (bool(spread[i] < 0.5 * spread.max()), i))
    keep = [order[0]]
    for i in order[1:]:
        trial = [*keep, i]
        probe = estimate_mimo_frf([xs[k] for k in trial], xs[trial[0]], fs_hz, options=options)
        if np.median(probe.condition[in_band]) <= probe.cond_max:
            keep = trial
    keep.sort()
    return [names[i] for i in keep], [w for i, w in enumerate(names) if i not in keep]
