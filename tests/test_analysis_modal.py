"""Modal identification against known poles: circle fit, half-power, decay fit; sdypy-EMA as a second method.

Synthetic systems: FRFs built from known poles (closed form), noise at 30 dB SNR (complex Gaussian
noise whose RMS is the FRF's RMS over the array / 10^(30/20), or output noise of the same ratio in the
time domain). Tolerances from the issue: circle fit fn within 0.5 %, zeta within 10 % (relative),
decay fit fn within 1 %, zeta within 5 %.
"""

import numpy as np
import pytest
from scipy import signal

from rig.analysis import modal_id as mi
from rig.analysis.frf import FrfOptions, estimate_frf

F_HZ = np.arange(0.05, 30.0, 0.05)
W = 2 * np.pi * F_HZ


def receptance(modes: list[tuple[float, float, float]]) -> np.ndarray:
    """Sum of viscous modes: A / (wr^2 - w^2 + 2j zeta wr w)."""
    return sum(a / ((2 * np.pi * f) ** 2 - W**2 + 2j * z * 2 * np.pi * f * W) for f, z, a in modes)


def noisy(h: np.ndarray, rng: np.random.Generator, snr_db: float = 30.0) -> np.ndarray:
    rms = np.sqrt(np.mean(np.abs(h) ** 2))
    return h + rms / 10 ** (snr_db / 20) * (
        rng.standard_normal(h.size) + 1j * rng.standard_normal(h.size)
    ) / np.sqrt(2)


@pytest.mark.parametrize("zeta", [0.01, 0.05, 0.2, 0.4])
def test_circle_fit_single_ideal_viscous_mode_is_exact(zeta: float) -> None:
    """One ideal mode: the mobility-circle formulas are exact, so this catches a reversed damping sign."""
    fits = mi.circle_fit(F_HZ, receptance([(10.0, zeta, 1.0)]), output_order=0)
    assert len(fits) == 1
    assert fits[0].zeta > 0
    assert fits[0].fn_hz == pytest.approx(10.0, rel=1e-6)
    assert fits[0].zeta == pytest.approx(zeta, rel=1e-6)
    assert fits[0].residual_rel < 1e-6


def test_circle_fit_single_ideal_hysteretic_mode_is_exact() -> None:
    eta = 0.04
    wr = 2 * np.pi * 8.0
    h = 1.0 / (wr**2 - W**2 + 1j * eta * wr**2)
    fits = mi.circle_fit(F_HZ, h, output_order=0, damping_form="hysteretic")
    assert fits[0].fn_hz == pytest.approx(8.0, rel=1e-6)
    assert fits[0].zeta == pytest.approx(eta / 2, rel=1e-6)


def test_circle_fit_accepts_acceleration_frf() -> None:
    """An accelerance is converted to mobility first: same answer as from the receptance."""
    h = receptance([(6.0, 0.08, 1.0)])
    fits = mi.circle_fit(F_HZ, -(W**2) * h, output_order=2)
    assert fits[0].fn_hz == pytest.approx(6.0, rel=1e-6)
    assert fits[0].zeta == pytest.approx(0.08, rel=1e-6)


def test_taubin_fit_is_not_biased_on_a_short_arc() -> None:
    """A 40-degree arc with noise: Taubin stays near the true radius where the Kasa fit shrinks."""
    rng = np.random.default_rng(3)
    th = np.linspace(0, np.radians(40), 30)
    z = 2.0 + 1j + 5.0 * np.exp(1j * th) + 0.05 * (rng.standard_normal(30) + 1j * rng.standard_normal(30))
    _, radius = mi.fit_circle_taubin(z)
    # Kasa: least squares of x^2 + y^2 + D x + E y + F = 0.
    a = np.column_stack([z.real, z.imag, np.ones(z.size)])
    d, e, f = np.linalg.lstsq(a, -(np.abs(z) ** 2), rcond=None)[0]
    kasa_r = np.sqrt(d * d / 4 + e * e / 4 - f)
    assert abs(radius - 5.0) < abs(kasa_r - 5.0)
    assert radius == pytest.approx(5.0, rel=0.1)


@pytest.mark.parametrize(
    ("seed", "truth"),
    [(s, [(10.0, 0.02, 1.0), (11.0, 0.03, 0.7)]) for s in range(5)]
    + [(s, [(10.48, 0.03, 1.0), (11.90, 0.04, 0.8)]) for s in range(3)],
)
def test_circle_fit_two_close_modes_frf_noise_30db(
    seed: int, truth: list[tuple[float, float, float]]
) -> None:
    """Two modes 10 % apart (10 and 11 Hz), and seed 000's split roll pair (10.48/11.90 Hz, same-sign
    residues), noise at 30 dB SNR: fn within 0.5 %, zeta within 10 %."""
    h = noisy(receptance(truth), np.random.default_rng(seed))
    fits = mi.circle_fit(F_HZ, h, output_order=0, band_hz=(5, 20))
    assert len(fits) == 2
    for fit, (fn, zeta, _) in zip(fits, truth, strict=True):
        assert fit.fn_hz == pytest.approx(fn, rel=0.005)
        assert fit.zeta == pytest.approx(zeta, rel=0.10)


def _two_dof_h1(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """Time-domain 2-DoF (M, C, K) under random force, output displacement + 30 dB noise, H1 by Welch."""
    m = np.diag([1.0, 1.0])
    k = np.array([[2.0e4, -1.0e4], [-1.0e4, 1.5e4]]) * 1.0
    c = 0.0008 * k + 0.05 * m
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(m, k), -np.linalg.solve(m, c)]])
    lam = np.linalg.eigvals(a)
    lam = lam[lam.imag > 0]
    poles = sorted((abs(p) / (2 * np.pi), -p.real / abs(p)) for p in lam)
    b = np.vstack([np.zeros((2, 1)), np.linalg.solve(m, np.array([[1.0], [0.0]]))])
    sys = signal.StateSpace(a, b, np.array([[1.0, 0, 0, 0]]), np.zeros((1, 1)))
    fs, n = 200.0, 200 * 600
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    dsys = sys.to_discrete(1 / fs, method="foh")
    _, y, _ = signal.dlsim(dsys, x)
    y = y[:, 0]
    y = y + np.std(y) / 10 ** (30 / 20) * rng.standard_normal(n)
    est = estimate_frf(x[None], y[None], fs, options=FrfOptions(nperseg=4096, overlap=0.5))
    return est.f_hz, est.h1[0, 0], est.coherence[0, 0], poles


def test_circle_fit_on_h1_of_simulated_2dof_with_output_noise() -> None:
    f, h, _, poles = _two_dof_h1(0)
    fits = mi.circle_fit(f, h, output_order=0, band_hz=(5, 40))
    assert len(fits) == 2
    for fit, (fn, zeta) in zip(fits, poles, strict=True):
        assert fit.fn_hz == pytest.approx(fn, rel=0.005)
        assert fit.zeta == pytest.approx(zeta, rel=0.10)


def test_half_power_baseline_on_light_damping() -> None:
    picks = mi.half_power(F_HZ, receptance([(10.0, 0.03, 1.0)]), output_order=0)
    assert picks[0].fn_hz == pytest.approx(10.0, rel=0.005)
    assert picks[0].zeta == pytest.approx(0.03, rel=0.05)


def test_circle_fit_agrees_with_sdypy_ema_lscf() -> None:
    """Independent implementation: sdypy-EMA's LSCF poles on the same noisy two-mode FRF."""
    ema = pytest.importorskip("sdypy.EMA")
    truth = [(10.0, 0.02, 1.0), (11.0, 0.03, 0.7)]
    h = noisy(receptance(truth), np.random.default_rng(0))
    model = ema.Model(frf=h[None, :], freq=F_HZ, lower=5, upper=20, pol_order_high=12, frf_form="receptance")
    model.get_poles(show_progress=False)
    p = np.asarray(model.all_poles[-1])
    p = p[p.imag > 0]
    fn_ema, zeta_ema = np.abs(p) / (2 * np.pi), -p.real / np.abs(p)
    fits = mi.circle_fit(F_HZ, h, output_order=0, band_hz=(5, 20))
    for fit in fits:
        j = int(np.argmin(np.abs(fn_ema - fit.fn_hz)))
        assert fit.fn_hz == pytest.approx(fn_ema[j], rel=0.005)
        assert fit.zeta == pytest.approx(zeta_ema[j], rel=0.10)


def _blows(fs: float, fn: float, zeta: float, times: list[float], rng: np.random.Generator) -> np.ndarray:
    t = np.arange(int(12 * fs)) / fs
    x = np.zeros_like(t)
    wn = 2 * np.pi * fn
    for i, tb in enumerate(times):
        tt = t - tb
        on = tt >= 0
        x[on] += (2.0 + i) * np.exp(-zeta * wn * tt[on]) * np.sin(wn * np.sqrt(1 - zeta**2) * tt[on])
    rms = np.sqrt(np.mean(x[np.abs(x) > 1e-3 * np.abs(x).max()] ** 2))
    return x + 0.3 + rms / 10 ** (30 / 20) * rng.standard_normal(t.size)


@pytest.mark.parametrize(("fn", "zeta"), [(14.0, 0.08), (3.5, 0.25), (18.0, 0.03)])
def test_decay_fit_finds_each_blow_within_1_and_5_percent(fn: float, zeta: float) -> None:
    fs = 500.0
    x = _blows(fs, fn, zeta, [1.0, 4.5, 8.2], np.random.default_rng(7))
    fits = mi.fit_decays(x, fs)
    assert len(fits) == 3
    for fit, tb in zip(fits, [1.0, 4.5, 8.2], strict=True):
        assert fit.t_start_s == pytest.approx(tb, abs=0.2)
        assert fit.fn_hz == pytest.approx(fn, rel=0.01)
        assert fit.zeta == pytest.approx(zeta, rel=0.05)
        assert 0 < fit.zeta_std < 0.05 * zeta
        assert 0 < fit.fn_std_hz < 0.01 * fn


def test_no_blows_in_a_steady_sine() -> None:
    t = np.arange(5000) / 500.0
    assert mi.detect_blows(np.sin(2 * np.pi * 3 * t), 500.0) == []


def test_half_power_takes_only_interior_peaks_and_never_extrapolates() -> None:
    """A mobility still rising at the band's lower edge (a mode at 0.3 Hz, below the 0.5-20 Hz band)
    is no peak; a 1.0 Hz mode whose lower half-power point (0.82 Hz) is below a 0.9 Hz band edge keeps
    its fn but gets no zeta; a clean 10 Hz mode is unchanged. Every fn lies inside the band."""
    f = np.arange(0.0, 30.0, 0.2217)
    w = 2 * np.pi * f
    h = sum(a / ((2 * np.pi * fr) ** 2 - w**2 + 2j * z * 2 * np.pi * fr * w) for fr, z, a in (
        (0.3, 0.5, 60.0), (10.0, 0.03, 100.0)
    ))
    with np.errstate(divide="ignore", invalid="ignore"):
        picks = mi.half_power(f, h, output_order=0, band_hz=(0.5, 20.0))
    assert [round(p.fn_hz, 1) for p in picks] == [10.0]
    assert all(0.5 < p.fn_hz < 20.0 for p in picks)
    assert picks[0].zeta == pytest.approx(0.03, rel=0.2)
    one = receptance([(1.0, 0.2, 1.0)])
    [pick] = mi.half_power(F_HZ, one, output_order=0, band_hz=(0.9, 20.0))
    assert pick.fn_hz == pytest.approx(1.0, abs=0.01)
    assert pick.f1_hz is None and pick.zeta is None
    assert pick.f2_hz == pytest.approx(1.22, abs=0.01)
    [full] = mi.half_power(F_HZ, one, output_order=0, band_hz=(0.1, 20.0))
    assert full.f1_hz == pytest.approx(0.82, abs=0.01) and full.zeta == pytest.approx(0.2, rel=0.05)
