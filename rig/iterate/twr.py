"""Time-waveform replication (time mode): the rig-plus-car FRF, its regularised inverse, the update.

1. FRF: a broadband run with an independent random drive per wheelpan (:func:`broadband_drive`:
   random-phase, velocity-flat spectrum over ``band_hz``, a different seed per wheelpan, so the input
   cross-spectral matrix is well conditioned) through the same runner as every iteration; the
   multi-input H1 (:func:`rig.analysis.frf.estimate_mimo_frf`, ``H = G_yx G_xx^-1`` per line) from
   the COMMANDED drive to the responses, so H holds the wheelpan servo, the car, the sensors' latency
   and gain. Lines the estimator rejects (ill-conditioned inputs) are set to 0; H is interpolated
   (real and imaginary parts, linearly) onto the iteration's Fourier grid.
2. Inverse, Tikhonov per line: ``H^+ = (H^H H + lambda^2 I)^-1 H^H`` with
   ``lambda = reg * sigma_max(H(f))``, which bounds the gain of the inverse at ``1 / (2 lambda)``
   along weak directions while leaving well-determined ones almost untouched (for a square,
   well-conditioned H, ``H^+ -> H^-1`` as ``reg -> 0``). Rows are first scaled by
   ``1 / RMS(target channel)`` (:func:`tikhonov_inverse`), so dampers (m) and accelerometers
   (m/s^2) count by their relative error; more channels than wheelpans give the least-squares fit.
3. Update in the frequency domain: ``D_{k+1} = D_k + gain * W(f) H^+(f) (T(f) - Y_k(f))`` with
   ``W`` the band mask of :func:`rig.iterate.report.band_weight`; ``D_1 = gain W H^+ T`` (plus the plain
   replay's content outside the band, ``(1 - W) D_replay``, when the target has wheelpans). The drive
   is brought back to time and tapered to rest over the outer half of each pad
   (:func:`rest_taper`), so it starts and ends at zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.analysis.frf import FrfOptions, estimate_mimo_frf
from rig.iterate.report import band_weight
from rig.iterate.runner import Drive, Response


def rest_taper(n: int, ramp: int) -> np.ndarray:
    """Window: cosine rise over the first ``ramp`` samples, 1, cosine fall over the last ``ramp``."""
    w = np.ones(n)
    if ramp > 0:
        rise = 0.5 * (1 - np.cos(np.pi * np.arange(ramp) / ramp))
        w[:ramp] = rise
        w[n - ramp :] = rise[::-1]
    return w


def broadband_drive(
    n: int, fs_hz: float, *, band_hz: tuple[float, float], v_rms_m_per_s: float, ramp_s: float, seed: int
) -> Drive:
    """Independent random drives per wheelpan: random phases, displacement amplitude ~ 1/f (flat
    velocity, seed 002's N = 1 road) under the band mask, scaled to ``v_rms_m_per_s`` each."""
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)
    amp = np.zeros(f.size)
    amp[1:] = band_weight(f[1:], band_hz) / f[1:]
    taper = rest_taper(n, round(ramp_s * fs_hz))
    out = np.empty((4, n))
    for c in range(4):
        spec = amp * np.exp(2j * np.pi * rng.uniform(size=f.size))
        x = np.fft.irfft(spec, n=n) * taper
        v = np.gradient(x, 1.0 / fs_hz)
        out[c] = x * v_rms_m_per_s / np.sqrt(np.mean(v**2))
    return Drive(fs_hz, out)


@dataclass
class TwrModel:
    """H on the iteration grid and its inverse: ``h`` (channels, 4, F), ``h_inv`` (4, channels, F)."""

    f_hz: np.ndarray
    h: np.ndarray
    h_inv: np.ndarray
    weight: np.ndarray
    condition: np.ndarray
    coherence: np.ndarray


def estimate_model(
    drive: Drive,
    response: Response,
    *,
    n_grid: int,
    band_hz: tuple[float, float],
    block_s: float,
    reg: float,
    channel_scale: np.ndarray | None = None,
) -> TwrModel:
    """MIMO H1 from a broadband run, put on the ``n_grid``-point Fourier grid and inverted (module doc)."""
    fs = drive.fs_hz
    nperseg = int(2 ** round(np.log2(block_s * fs)))
    opts = FrfOptions(nperseg=nperseg, f_min_hz=band_hz[0], f_max_hz=band_hz[1])
    mimo = estimate_mimo_frf(drive.position_m, response.values, fs, options=opts)
    f_est = mimo.frfs.f_hz
    h_est = np.nan_to_num(mimo.frfs.h1[:, :4, :], nan=0.0)
    f = np.fft.rfftfreq(n_grid, 1.0 / fs)
    flat = h_est.reshape(-1, f_est.size)
    h = np.array([np.interp(f, f_est, row.real) + 1j * np.interp(f, f_est, row.imag) for row in flat])
    h = h.reshape(h_est.shape[0], 4, f.size)
    h_inv = tikhonov_inverse(h, reg=reg, channel_scale=channel_scale)
    cond = np.interp(f, f_est, np.where(np.isfinite(mimo.condition), mimo.condition, 1e9))
    coh = np.array([np.interp(f, f_est, c) for c in mimo.multiple_coherence])
    return TwrModel(f, h, h_inv, band_weight(f, band_hz), cond, coh)


def tikhonov_inverse(h: np.ndarray, *, reg: float, channel_scale: np.ndarray | None = None) -> np.ndarray:
    """Per line ``(H_s^H H_s + lambda^2 I)^-1 H_s^H S``, ``H_s = S H``, ``lambda = reg sigma_max(H_s)``:
    (outputs, inputs, F) -> (inputs, outputs, F); lines where H is zero give zero.

    ``S = diag(channel_scale)`` (default 1) makes channels of different units comparable: with
    ``1 / RMS(target channel)`` every channel's error counts relative to its own level."""
    scale = np.ones(h.shape[0]) if channel_scale is None else np.asarray(channel_scale, dtype=float)
    hf = np.moveaxis(h * scale[:, None, None], -1, 0)  # (F, out, in)
    hh = np.conj(np.swapaxes(hf, 1, 2))  # (F, in, out)
    sigma = np.linalg.norm(hf, ord=2, axis=(1, 2))
    lam2 = (reg * sigma) ** 2
    gram = hh @ hf + lam2[:, None, None] * np.eye(h.shape[1])[None]
    out = np.zeros_like(hh)
    ok = sigma > 0
    out[ok] = np.linalg.solve(gram[ok], hh[ok])
    return np.moveaxis(out * scale[None, None, :], 0, -1)


def drive_update(model: TwrModel, error: np.ndarray, *, gain: float, fs_hz: float) -> np.ndarray:
    """``gain W H^+ E`` back in time: error (channels, n) -> drive correction (4, n)."""
    n = error.shape[-1]
    e_f = np.fft.rfft(error, axis=-1) * model.weight
    d_f = np.einsum("icf,cf->if", model.h_inv, e_f)
    return gain * np.fft.irfft(d_f, n=n, axis=-1)
