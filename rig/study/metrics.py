"""Study inputs and metrics, from analytic FRFs (linear cars) or from simulated records (non-linear cars).

Inputs (``--input``):

- ``heave`` | ``pitch`` | ``roll``: seed 002's swept sine (case study: 0.5-20 Hz at a constant peak wheelpan
  velocity ``V0`` = 100 mm/s, the N = 1 road of eqs 20-23), log sweep (equal time per octave) over the
  frequency band. The named input moves the wheelpans as :func:`rig.model.frf.input_vectors` (heave 1 m on
  all four; pitch 1 rad of road about the CG; roll 1 rad). Its amplitude at frequency f is
  ``X(f) = V0 / (2 pi f g)`` with ``g`` the largest wheelpan weight (1 for heave, max(a, b) for pitch,
  t/2 for roll), so the fastest wheelpan peaks at ``V0``.
- ``ISO8608:CLASS:SPEED``: an ISO 8608 road (class A-H, m/s), ``Gd(n) = Gd(n0) (n / n0)^-2``,
  ``n0 = 0.1`` cycles/m; temporal one-sided PSD ``G(f) = Gd(f / V) / V`` (m^2/Hz); independent left and
  right tracks, the rear wheels see the front's road ``tau = wheelbase / V`` later (as the
  ``iso8608_road`` test plan).

Metrics (all minimised):

- ``peak_heave``, ``peak_pitch``, ``peak_roll``: the peak over the band of ``|H|`` from the named input to
  ``z_s``, ``theta_p``, ``theta_r`` (seed 002 eqs 17-18: m/m and rad/m for heave; per rad for pitch and
  roll inputs). For an ISO road, the peak of the road-to-body gain ``sqrt((|H_L|^2 + |H_R|^2) / 2)`` with
  ``H_L = H_FL + H_RL e^{-j w tau}`` (the heave transmissibility when both tracks are equal).
- ``cplv_front``, ``cplv_rear``: contact-patch load variation, the standard deviation of the dynamic tyre
  load ``f_cp_<c>`` over the corner's static load (gravity only), RMS of the axle's two corners.
- ``body_accel_rms``: RMS vertical acceleration (m/s^2) at seed 002's two centre-line accelerometers
  (``acc_front``, ``acc_rear``, eqs 13-14), RMS of the two.

Variances from FRFs: ``var(y) = int S(f) |H_y(f)|^2 df`` (trapezoid on the frequency grid). For the ISO road
``S = G`` per track (``|H_yL|^2 + |H_yR|^2``). For the swept sine the defined spectrum is the time average
of a slow log sweep: the response at f is a sinusoid of mean square ``|H X|^2 / 2`` and the sweep spends
``dt / df = 1 / (f ln(f2 / f1))`` of its time per Hz, so ``S(f) = X(f)^2 / (2 f ln(f2 / f1))``.
From a simulated record the same metrics are the sample statistics (standard deviation, RMS) and the
peaks of H1 estimates (seed 002 eq 12, Welch averaging, Hann window) against the named input (for the ISO
road: against each track's front wheelpan, the RMS of the two tracks' peaks; a random record gives a noisy
estimate of the analytic peak, biased upwards by the noise at the maximum).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rig.core.corners import CORNERS
from rig.core.iso8608 import ISO8608_GD_N0_M3, ISO8608_N0_PER_M, ISO8608_WAVINESS
from rig.errors import ConfigError

METRICS = ("peak_heave", "peak_pitch", "peak_roll", "cplv_front", "cplv_rear", "body_accel_rms")
SHORT = {
    "peak_heave": "heave",
    "peak_pitch": "pitch",
    "peak_roll": "roll",
    "cplv_front": "front CPLV",
    "cplv_rear": "rear CPLV",
    "body_accel_rms": "body accel",
}
SWEPT_INPUTS = ("heave", "pitch", "roll")
ISO_CORNERS = tuple(c.upper() for c in CORNERS)
_OUTPUTS = {
    "peak_heave": ("z_s",),
    "peak_pitch": ("theta_p",),
    "peak_roll": ("theta_r",),
    "cplv_front": ("f_cp_fl", "f_cp_fr"),
    "cplv_rear": ("f_cp_rl", "f_cp_rr"),
    "body_accel_rms": ("acc_front", "acc_rear"),
}


@dataclass(frozen=True)
class InputSpec:
    """The study input: ``kind`` heave | pitch | roll | iso8608; ISO class and speed; sweep peak velocity."""

    kind: str
    road_class: str | None = None
    speed_m_per_s: float | None = None
    v_peak_m_per_s: float = 0.1

    @property
    def label(self) -> str:
        if self.kind == "iso8608":
            return f"ISO8608:{self.road_class}:{self.speed_m_per_s:g}"
        return self.kind

    @property
    def frf_inputs(self) -> tuple[str, ...]:
        return ISO_CORNERS if self.kind == "iso8608" else (self.kind,)


def parse_input(text: str, *, v_peak_m_per_s: float = 0.1) -> InputSpec:
    """``heave|pitch|roll`` or ``ISO8608:CLASS:SPEED`` (speed in m/s)."""
    if text in SWEPT_INPUTS:
        if not (v_peak_m_per_s > 0 and np.isfinite(v_peak_m_per_s)):
            raise ConfigError(f"--v-peak: must be > 0 m/s, got {v_peak_m_per_s!r}")
        return InputSpec(text, v_peak_m_per_s=v_peak_m_per_s)
    parts = text.split(":")
    if parts[0].upper() != "ISO8608":
        raise ConfigError(f"--input {text!r}: unknown; valid: heave, pitch, roll, ISO8608:CLASS:SPEED")
    if len(parts) != 3 or parts[1].upper() not in ISO8608_GD_N0_M3:
        raise ConfigError(
            f"--input {text!r}: expected ISO8608:CLASS:SPEED with CLASS in {''.join(ISO8608_GD_N0_M3)}"
        )
    try:
        speed = float(parts[2])
    except ValueError:
        raise ConfigError(f"--input {text!r}: speed {parts[2]!r} is not a number (m/s)") from None
    if not (speed > 0 and np.isfinite(speed)):
        raise ConfigError(f"--input {text!r}: speed must be > 0 m/s, got {speed:g}")
    return InputSpec("iso8608", road_class=parts[1].upper(), speed_m_per_s=speed)


def parse_metrics(text: str | Sequence[str]) -> tuple[str, ...]:
    names = [s.strip() for s in (text.split(",") if isinstance(text, str) else text) if s.strip()]
    if not names:
        raise ConfigError(f"--metrics: empty; valid: {', '.join(METRICS)}")
    for n in names:
        if n not in METRICS:
            import difflib

            guess = difflib.get_close_matches(n, METRICS, n=1)
            hint = f" (did you mean {guess[0]!r}?)" if guess else ""
            raise ConfigError(f"--metrics: unknown metric {n!r}{hint}; valid: {', '.join(METRICS)}")
    return tuple(dict.fromkeys(names))


def metric_unit(metric: str, inp: InputSpec) -> str:
    if metric.startswith("cplv"):
        return "1"
    if metric == "body_accel_rms":
        return "m/s^2"
    per = "rad" if inp.kind in ("pitch", "roll") else "m"
    return f"{'m' if metric == 'peak_heave' else 'rad'}/{per}"


def outputs_for(metrics: Sequence[str]) -> tuple[str, ...]:
    """Model output names the metrics need, in a fixed order."""
    return tuple(dict.fromkeys(o for m in metrics for o in _OUTPUTS[m]))


def input_gain(inp: InputSpec, a_m: float, b_m: float, track_f_m: float, track_r_m: float) -> float:
    """The largest wheelpan displacement per unit named input (``g`` in the module docstring)."""
    if inp.kind == "pitch":
        return max(a_m, b_m)
    if inp.kind == "roll":
        return max(track_f_m, track_r_m) / 2
    return 1.0


def input_psd(inp: InputSpec, f_hz: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """One-sided PSD (setups, freq) of the named input (swept) or of each track (ISO): module docstring."""
    f = np.asarray(f_hz, dtype=float)
    g = np.asarray(gain, dtype=float)[:, None]
    if inp.kind == "iso8608":
        v = inp.speed_m_per_s
        s = ISO8608_GD_N0_M3[inp.road_class] * (f / v / ISO8608_N0_PER_M) ** -ISO8608_WAVINESS / v
        return np.broadcast_to(s, (g.shape[0], f.size))
    x = inp.v_peak_m_per_s / (2 * np.pi * f[None] * g)
    return x**2 / (2 * f[None] * np.log(f[-1] / f[0]))


def metrics_from_frf(
    h: np.ndarray,
    f_hz: np.ndarray,
    *,
    outputs: Sequence[str],
    metrics: Sequence[str],
    inp: InputSpec,
    static_n: dict[str, np.ndarray],
    gain: np.ndarray,
    wheelbase_m: np.ndarray,
) -> np.ndarray:
    """Metrics (setups, metrics) from FRFs ``h`` (setups, outputs, inputs, freq) of ``inp.frf_inputs``."""
    f = np.asarray(f_hz, dtype=float)
    if inp.kind == "iso8608":
        delay = np.exp(-2j * np.pi * f[None, :] * (np.asarray(wheelbase_m)[:, None] / inp.speed_m_per_s))
        left = h[:, :, 0] + h[:, :, 2] * delay[:, None]
        right = h[:, :, 1] + h[:, :, 3] * delay[:, None]
        power = (_abs2(left) + _abs2(right)) / 2  # (S, p, F), mean over the two tracks
        s_in = 2 * input_psd(inp, f, gain)
    else:
        power = _abs2(h[:, :, 0])
        s_in = input_psd(inp, f, gain)
    # trapezoid weights folded into the input spectrum: var = sum_f power * S * w_f
    wf = np.zeros_like(f)
    wf[1:] += np.diff(f) / 2
    wf[:-1] += np.diff(f) / 2
    idx = {o: i for i, o in enumerate(outputs)}
    out = np.empty((h.shape[0], len(metrics)))
    weights = s_in * wf
    for j, m in enumerate(metrics):
        rows = [idx[n] for n in _OUTPUTS[m]]
        if m.startswith("peak_"):
            out[:, j] = np.sqrt(power[:, rows[0]].max(axis=-1))
            continue
        var = np.einsum("spf,sf->sp", power[:, rows], weights)
        if m.startswith("cplv"):
            var = var / np.stack([static_n[_OUTPUTS[m][r][5:]] for r in range(len(rows))], axis=1) ** 2
        out[:, j] = np.sqrt(var.mean(axis=1))
    return out


def _abs2(z: np.ndarray) -> np.ndarray:
    return z.real**2 + z.imag**2


def swept_signal(inp: InputSpec, t_s: np.ndarray, f1_hz: float, f2_hz: float, gain: float) -> np.ndarray:
    """The named input (t) of a log sweep f1 -> f2 over the record at peak wheelpan velocity V0."""
    dur = t_s[-1] - t_s[0] + (t_s[1] - t_s[0])
    r = np.log(f2_hz / f1_hz)
    phase = 2 * np.pi * f1_hz * dur / r * (np.exp(r * t_s / dur) - 1.0)
    f_inst = f1_hz * np.exp(r * t_s / dur)
    return inp.v_peak_m_per_s / (2 * np.pi * f_inst * gain) * np.sin(phase)


def iso_tracks(
    inp: InputSpec, n_samples: int, dt_s: float, f1_hz: float, f2_hz: float, wheelbase_m: float, *, seed: int
) -> np.ndarray:
    """ISO 8608 wheelpan displacements (4: fl, fr, rl, rr) x time: random-phase synthesis on the record's
    FFT lines in [f1, f2] (amplitude ``sqrt(2 G df)``), left and right independent (seeded), the rear the
    front delayed by ``wheelbase / V`` (a phase shift of each line)."""
    f = np.fft.rfftfreq(n_samples, dt_s)
    df = f[1] - f[0]
    band = (f >= f1_hz) & (f <= f2_hz)
    amp = np.zeros_like(f)
    amp[band] = np.sqrt(2 * input_psd(inp, f[band], np.ones(1))[0] * df)
    rng = np.random.default_rng(seed)
    delay = np.exp(-2j * np.pi * f * wheelbase_m / inp.speed_m_per_s)
    out = np.empty((4, n_samples))
    for side in range(2):
        spec = amp * np.exp(2j * np.pi * rng.random(f.size)) * n_samples / 2
        out[side] = np.fft.irfft(spec, n_samples)
        out[2 + side] = np.fft.irfft(spec * delay, n_samples)
    return out


def h1_peak(x: np.ndarray, y: np.ndarray, fs_hz: float, f1_hz: float, f2_hz: float) -> float:
    """Peak in [f1, f2] of the H1 estimate ``G_xy / G_xx`` (seed 002 eq 12), Hann window, 50 % overlap,
    4 s segments (or the whole record when shorter)."""
    import scipy.signal  # here: FRF sweeps and `rig sweep --help` need not load it

    nper = min(x.size, round(4.0 * fs_hz))
    f, gxy = scipy.signal.csd(x, y, fs=fs_hz, nperseg=nper)
    _, gxx = scipy.signal.welch(x, fs=fs_hz, nperseg=nper)
    band = (f >= f1_hz) & (f <= f2_hz) & (gxx > 0)
    if not band.any():
        raise ConfigError(f"record too short for an FRF in {f1_hz:g}-{f2_hz:g} Hz (resolution {f[1]:g} Hz)")
    return float(np.max(np.abs(gxy[band] / gxx[band])))


def metrics_from_record(
    y: dict[str, np.ndarray],
    refs: Sequence[np.ndarray],
    *,
    metrics: Sequence[str],
    fs_hz: float,
    f1_hz: float,
    f2_hz: float,
    static_n: dict[str, float],
) -> np.ndarray:
    """Metrics (metrics,) from simulated outputs ``y`` (name -> time) and the reference input(s)."""
    out = np.empty(len(metrics))
    for j, m in enumerate(metrics):
        names = _OUTPUTS[m]
        if m.startswith("peak_"):
            peaks = [h1_peak(r, y[names[0]], fs_hz, f1_hz, f2_hz) for r in refs]
            out[j] = np.sqrt(np.mean(np.square(peaks)))
        elif m.startswith("cplv"):
            out[j] = np.sqrt(np.mean([(np.std(y[n]) / static_n[n[5:]]) ** 2 for n in names]))
        else:
            out[j] = np.sqrt(np.mean([np.mean(y[n] ** 2) for n in names]))
    return out
