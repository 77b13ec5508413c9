"""The streaming Welch accumulator equals scipy's whole-record welch/csd, and the FRF estimators built on it
equal H1 computed from scipy's spectra of the whole arrays (to 1e-10 relative)."""

import numpy as np
import pytest
from scipy import signal

from rig.analysis.frf import (
    FrfOptions,
    WelchAccumulator,
    differentiate,
    differentiator_response,
    estimate_frf,
    estimate_mimo_frf,
    welch_spectra,
)
from rig.errors import ConfigError

FS = 200.0
TOL = 1e-10


def _close(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape
    assert np.max(np.abs(a - b)) <= TOL * np.max(np.abs(b))


def _record(n: int, channels: int = 4, seed: int = 1) -> np.ndarray:
    """Correlated channels with offsets and a trend (so the per-block detrend matters)."""
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((2, n))
    mix = rng.standard_normal((channels, 2))
    x = mix @ base + 0.3 * rng.standard_normal((channels, n))
    return x + np.arange(channels)[:, None] * 5.0 + np.linspace(0, 2, n)[None]


@pytest.mark.parametrize(
    ("nperseg", "overlap", "detrend"),
    [(256, 0.75, "constant"), (255, 0.5, "constant"), (64, 0.0, "linear"), (100, 0.9, False)],
)
def test_accumulator_fed_in_uneven_blocks_equals_scipy(
    nperseg: int, overlap: float, detrend: str | bool
) -> None:
    x = _record(20_011)
    kw = FrfOptions(nperseg=nperseg, overlap=overlap, detrend=detrend).welch_kwargs(FS, x.shape[1])
    acc = WelchAccumulator(x.shape[0], 2, kw)
    rng = np.random.default_rng(7)
    cuts = np.sort(rng.choice(np.arange(1, x.shape[1]), size=60, replace=False))
    for block in np.split(x, cuts, axis=1):  # lengths from 1 sample to several blocks
        acc.add(block)
        assert acc.tail.shape[1] < nperseg  # never more than one partial block held
    got = acc.spectra()
    f, pxx = signal.welch(x, **kw)
    np.testing.assert_array_equal(got.f_hz, f)
    _close(got.auto, pxx)
    for i in range(2):
        for k in range(x.shape[0]):
            _close(got.cross[i, k], signal.csd(x[i], x[k], **kw)[1])
    assert got.n_segments == (x.shape[1] - kw["noverlap"]) // (nperseg - kw["noverlap"])


def test_welch_spectra_of_a_short_record_is_one_block() -> None:
    x = _record(300, channels=2)
    kw = FrfOptions(nperseg=300).welch_kwargs(FS, 300)
    got = welch_spectra(list(x), 1, kw, block_samples=7)
    _close(got.cross[0, 1], signal.csd(x[0], x[1], **kw)[1])
    assert got.n_segments == 1
    with pytest.raises(ConfigError, match="fewer than nperseg = 300"):
        WelchAccumulator(2, 1, kw).spectra()


def test_estimate_frf_equals_h1_of_scipy_spectra_of_the_whole_arrays() -> None:
    x = _record(30_000, channels=1, seed=3)
    y = _record(30_000, channels=5, seed=4) + signal.lfilter([0.2, 0.3], [1, -0.5], x[0])[None]
    opts = FrfOptions(block_s=2.0)
    est = estimate_frf(x, list(y), FS, options=opts)
    kw = opts.welch_kwargs(FS, x.shape[1])
    xq = differentiate(x, FS, opts.differentiate_input)
    f, gxx = signal.welch(xq[0], **kw)
    _, gyy = signal.welch(y, **kw)
    _, gxy = signal.csd(xq[0][None], y, **kw)
    d = differentiator_response(f, FS, opts.differentiate_input)
    _close(est.h1[:, 0], gxy / gxx * d)
    _close(est.coherence[:, 0], np.abs(gxy) ** 2 / (gxx * gyy))
    _close(est.g_yy, gyy)
    assert est.n_averages == (x.shape[1] - kw["noverlap"]) // (kw["nperseg"] - kw["noverlap"])
    np.testing.assert_array_equal(estimate_frf(x, y, FS, options=opts).h1, est.h1)


def test_estimate_mimo_frf_equals_the_solve_of_scipy_spectra() -> None:
    x = _record(30_000, channels=3, seed=5)
    y = np.stack([x[0] - 0.5 * x[1] + 0.2 * x[2], 0.3 * x[2]]) + 0.1 * _record(30_000, channels=2, seed=6)
    opts = FrfOptions(block_s=2.0, differentiate_input=0)
    est = estimate_mimo_frf(x, list(y), FS, options=opts)
    kw = opts.welch_kwargs(FS, x.shape[1])
    _, gxx = signal.csd(x[:, None, :], x[None, :, :], **kw)
    _, gxy = signal.csd(x[:, None, :], y[None, :, :], **kw)
    h_t = np.linalg.solve(np.moveaxis(gxx, -1, 0), np.moveaxis(gxy, -1, 0))  # (F, in, out)
    expected = np.moveaxis(h_t, 0, -1).transpose(1, 0, 2)
    valid = est.valid
    assert valid.sum() > 0.9 * valid.size
    _close(est.frfs.h1[:, :3, valid], expected[:, :, valid])
    _close(est.g_xx_matrix, gxx)
