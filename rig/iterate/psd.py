"""PSD matching (psd mode): seed 002's choice of wheelpan input, automated.

Seed 002 ("Test procedure", "Road input model"): the wheelpan input amplitude is varied until the
PSD of the damper signals on the rig resembles the track's. Here each wheelpan gets a random-phase
multisine (phases fixed for the whole iteration, seeded; displacement amplitude ~ 1/f, the N = 1
road of eq. 23) whose amplitude is set per third-octave band (``g[c, b]``, bands of
:func:`rig.iterate.report.third_octave_bands` over 0.5-20 Hz; lines outside the bands are zero),
periodic over the target window (:class:`PsdShaper`), so the response's band PSDs, estimated by one
boxcar window over the target window (exact for one period), hold only their own band's lines. The
target's band PSDs come from the same estimator.

Shape: a broadband run with an independent random drive per wheelpan (the time mode's FRF run)
gives the MIMO H1 ``H`` (:func:`rig.iterate.twr.estimate_model`) and the shares below; the first
drive is the inverse-filtered target ``H^+ T`` on the period's lines (:meth:`PsdShaper.set_shape`),
so the drive's cross-spectra, not only its band levels, follow the target's (a road target's rear
wheelpans replay the front; with independent phases per wheelpan the dampers' PSDs cannot all be
matched). The band gains then act on that shape. (A multisine with independent phases on the
same lines for all four wheelpans cannot give H: per line its inputs are coherent.)

Update, multiplicative per band: with measured band PSDs ``R_i`` (channel i) and targets ``T_i``,
the shares ``w_ij`` of wheelpan j in channel i's band power come from the MIMO H1 of the first run
(four independent random phases) and the current drive band PSDs ``s_j``:
``w_ij = A_ij s_j / sum_j A_ij s_j``, ``A_ij`` = band mean of ``|H_ij|^2``. Since
``R_i = sum_j A_ij s_j``, ``w_ij = d log R_i / d log s_j``: a Gauss-Newton step in the log domain
gives the power factors, ``log r = (W^T W + mu I)^-1 W^T log(T / R)``, ``mu = MU * ||W||_2^2``
(Tikhonov: at low frequency W is nearly rank one, the dampers seeing mostly warp), and
``g[j, b] <- g[j, b] r_j^(gain / 2)`` (r clipped to [1/16, 16] per step). With one channel per
wheelpan and no coupling this is the textbook ``g <- g sqrt(T / R)``; a ratio common to all
channels moves every wheelpan by the same factor.
"""

from __future__ import annotations

import numpy as np

from rig.analysis.frf import FrfOptions, estimate_mimo_frf
from rig.iterate.report import band_mean, band_psd, third_octave_bands
from rig.iterate.runner import Drive
from rig.iterate.twr import rest_taper

R_CLIP = (1 / 16, 16.0)
MU = 0.02
WINDOW = "boxcar"
"""The PSD estimator's window in psd mode: one period of a periodic response, exact (PsdShaper)."""


class PsdShaper:
    """Band gains per wheelpan and the periodic multisine they make.

    The multisine has period ``n_period`` samples (the target window) on the lines ``k fs / n_period``
    and is laid cyclically over the whole ``n``-sample grid, window starting at ``start``, then
    tapered to rest over ``ramp`` samples at both ends: inside the window the steady-state response is
    periodic, so a single-window periodogram of it puts each line's power in its own band (no
    leakage between bands through the estimator, which would otherwise tie a weak band to its
    neighbours)."""

    def __init__(
        self, n: int, fs_hz: float, *, n_period: int, start: int, v_rms_m_per_s: float, ramp: int, seed: int
    ) -> None:
        self.n, self.fs_hz, self.n_period = n, fs_hz, n_period
        self.bands = third_octave_bands()
        self.f_hz = np.fft.rfftfreq(n_period, 1.0 / fs_hz)
        self.band_of = np.full(self.f_hz.size, -1)
        for b in range(self.bands.shape[1]):
            self.band_of[(self.f_hz >= self.bands[0, b]) & (self.f_hz < self.bands[2, b])] = b
        rng = np.random.default_rng(seed)
        self.phase = np.exp(2j * np.pi * rng.uniform(size=(4, self.f_hz.size)))
        self.index = (np.arange(n) - start) % n_period
        self.taper = rest_taper(n, ramp)
        self.gains = np.ones((4, self.bands.shape[1]))
        base = np.zeros(self.f_hz.size)
        on = self.band_of >= 0
        base[on] = 1.0 / self.f_hz[on]
        self.base = base
        v = np.gradient(self._synth(), 1.0 / fs_hz, axis=-1)
        self.base *= v_rms_m_per_s / np.sqrt(np.mean(v**2))
        self.shares: np.ndarray | None = None

    def _synth(self) -> np.ndarray:
        g = np.where(self.band_of >= 0, self.gains[:, np.maximum(self.band_of, 0)], 0.0)
        period = np.fft.irfft(g * self.base * self.phase, n=self.n_period, axis=-1)
        return period[:, self.index] * self.taper

    def drive(self) -> Drive:
        return Drive(self.fs_hz, self._synth())

    def learn(self, drive: Drive, response: np.ndarray, *, nperseg: int) -> None:
        """|H|^2 band means (channels, 4, bands) from one run's MIMO H1 (first run)."""
        opts = FrfOptions(nperseg=nperseg, f_min_hz=self.bands[0, 0], f_max_hz=self.bands[2, -1])
        mimo = estimate_mimo_frf(drive.position_m, response, self.fs_hz, options=opts)
        h2 = np.abs(np.nan_to_num(mimo.frfs.h1[:, :4, :], nan=0.0)) ** 2
        self.shares = band_mean(mimo.frfs.f_hz, h2, self.bands)

    def update(
        self, drive: Drive, measured: np.ndarray, target: np.ndarray, *, gain: float, nperseg: int
    ) -> None:
        """Multiplicative band update (module docstring); ``measured``/``target``: (channels, bands)."""
        assert self.shares is not None
        s = band_psd(drive.position_m, self.fs_hz, nperseg=nperseg, bands=self.bands, window=WINDOW)
        for b in range(self.bands.shape[1]):
            contrib = self.shares[:, :, b] * s[None, :, b]
            total = contrib.sum(axis=1, keepdims=True)
            w = np.divide(contrib, total, out=np.zeros_like(contrib), where=total > 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                log_ratio = np.nan_to_num(
                    np.log(target[:, b] / measured[:, b]), nan=0.0, posinf=0.0, neginf=0.0
                )
            mu = MU * np.linalg.norm(w, 2) ** 2
            log_r = np.linalg.solve(w.T @ w + (mu + 1e-12) * np.eye(4), w.T @ log_ratio)
            r = np.clip(np.exp(log_r), *R_CLIP)
            self.gains[:, b] *= r ** (gain / 2)

    def set_shape(self, spectrum: np.ndarray) -> None:
        """Start the band gains (reset to 1) from a drive spectrum ``(4, lines)`` on the period's
        lines, e.g. the inverse-filtered target ``H^+ T``: its phases carry the target's coherence
        between wheelpans (a road's rear replays its front), which independent phases cannot."""
        on = self.base > 0
        self.phase = np.where(on, spectrum / np.where(on, self.base, 1.0), 0.0)
        self.gains[:] = 1.0

    def scaled(self, factor: float) -> None:
        self.gains *= factor
