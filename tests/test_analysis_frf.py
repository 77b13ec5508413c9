"""FRF estimation: the phase convention, kind conversion, seed 002 transforms (pure heave -> zero pitch)."""

from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from rig.analysis.frf import (
    BodyGeometry,
    FrfOptions,
    convert_order,
    derived_signals,
    differentiate,
    differentiator_response,
    estimate_frf,
    heave_pitch,
)
from rig.errors import ConfigError
from rig.model import build_model, load_car
from rig.model.frf import frf as model_frf

CAR = Path(__file__).resolve().parents[1] / "configs" / "cars" / "champcar_street.yaml"
FS = 200.0


def _lowpass_pair(
    seed: int = 0, noise: float = 0.0
) -> tuple[np.ndarray, np.ndarray, signal.TransferFunction]:
    """x white, y = second-order low-pass (4 Hz, zeta 0.2) of x, via exact bilinear-free lsim at 10x rate."""
    rng = np.random.default_rng(seed)
    sys = signal.TransferFunction([(2 * np.pi * 4) ** 2], [1, 2 * 0.2 * 2 * np.pi * 4, (2 * np.pi * 4) ** 2])
    n = int(FS * 300)
    x = rng.standard_normal(n)
    d = signal.cont2discrete((sys.num, sys.den), 1 / FS, method="foh")
    y = signal.lfilter(np.ravel(d[0]), np.ravel(d[1]), x)
    return x, y + noise * np.std(y) * rng.standard_normal(n), d


def test_h1_phase_convention_is_input_first() -> None:
    """A low-pass lags: H1 phase must be negative (a swapped csd gives a positive phase)."""
    x, y, d = _lowpass_pair()
    est = estimate_frf(x[None], y[None], FS, options=FrfOptions(nperseg=2048, differentiate_input=0))
    _, h_true = signal.freqz(np.ravel(d[0]), np.ravel(d[1]), worN=est.f_hz, fs=FS)
    k = np.argmin(np.abs(est.f_hz - 4.0))
    assert np.angle(est.h1[0, 0, k]) < 0
    band = (est.f_hz > 0.5) & (est.f_hz < 20)
    assert np.allclose(
        est.h1[0, 0, band], h_true[band], rtol=0.03, atol=5e-3
    )  # leakage + variance, 10 s blocks
    assert est.h1.shape == est.h2.shape == est.coherence.shape == (1, 1, est.f_hz.size)


def test_h2_over_estimates_and_coherence_drops_with_output_noise() -> None:
    x, y, _ = _lowpass_pair(noise=0.3)
    est = estimate_frf(x[None], y[None], FS, options=FrfOptions(nperseg=1024))
    band = (est.f_hz > 0.5) & (est.f_hz < 20)
    assert np.all(np.abs(est.h2[0, 0, band]) >= np.abs(est.h1[0, 0, band]) * (1 - 1e-9))
    ratio = np.abs(est.h1[0, 0, band]) / np.abs(est.h2[0, 0, band])  # H1 / H2 = coherence
    assert np.allclose(ratio, est.coherence[0, 0, band])
    assert est.coherence[0, 0, band].min() < 0.99


def test_differentiated_input_gives_the_same_frf() -> None:
    """Estimating against the Savitzky-Golay acceleration and converting back by its response.

    (With this white input the differentiated input is the steep one, so the lowest lines are
    compared from 2 Hz; the option exists for the opposite case, a rig's displacement input.)"""
    x, y, _ = _lowpass_pair()
    a = estimate_frf(x[None], y[None], FS, options=FrfOptions(nperseg=2048, differentiate_input=0))
    b = estimate_frf(x[None], y[None], FS, options=FrfOptions(nperseg=2048, differentiate_input=2))
    band = (a.f_hz > 2.0) & (a.f_hz < 20)
    assert np.allclose(a.h1[0, 0, band], b.h1[0, 0, band], rtol=0.03, atol=2e-3)
    f = np.array([1.0, 10.0, 20.0])
    assert np.allclose(differentiator_response(f, FS, 2), (2j * np.pi * f) ** 2, rtol=2e-3)
    t = np.arange(2000) / FS
    assert np.allclose(
        differentiate(np.sin(2 * np.pi * 3 * t), FS, 1)[20:-20],
        2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t)[20:-20],
        rtol=0,
        atol=1e-3,
    )


def test_convert_order_between_kinds() -> None:
    f = np.array([0.0, 1.0, 2.0])
    h = np.ones(3, dtype=complex)
    acc_per_disp = convert_order(h, f, output_shift=2)
    assert acc_per_disp[1] == pytest.approx(-((2 * np.pi) ** 2))
    back = convert_order(acc_per_disp, f, output_shift=-2)
    assert np.isnan(back[0]) and np.allclose(back[1:], 1.0)
    assert convert_order(h, f, input_shift=1)[2] == pytest.approx(1 / (2j * np.pi * 2))


def test_options_are_validated() -> None:
    with pytest.raises(ConfigError, match="overlap"):
        FrfOptions(overlap=1.0)
    with pytest.raises(ConfigError, match="band"):
        FrfOptions(f_min_hz=5, f_max_hz=1)


GEOM = BodyGeometry(a_m=1.7, b_m=1.4, track_front_m=1.7, track_rear_m=1.64)


def test_pure_heave_gives_zero_pitch_and_roll() -> None:
    """Must-show: identical front/rear (and left/right) accelerations -> pitch and roll exactly 0."""
    z = np.random.default_rng(1).standard_normal(1000)
    sig = {f"acc_sprung_{p}": z.copy() for p in ("fl", "fr", "rl", "rr", "front", "rear")}
    d = derived_signals(sig, GEOM)
    assert np.allclose(d["heave_acc"], z, rtol=1e-15, atol=0)
    assert np.all(d["pitch_acc"] == 0) and np.all(d["roll_acc"] == 0)


def test_rigid_body_motion_is_recovered_with_the_team_signs() -> None:
    """front = z + a theta_p, rear = z - b theta_p (nose up); left = z + t/2 theta_r (left up)."""
    rng = np.random.default_rng(2)
    z, tp, tr = rng.standard_normal((3, 500))
    sig = {"acc_sprung_front": z + GEOM.a_m * tp, "acc_sprung_rear": z - GEOM.b_m * tp}
    for c, x, t in (
        ("fl", GEOM.a_m, GEOM.track_front_m),
        ("fr", GEOM.a_m, -GEOM.track_front_m),
        ("rl", -GEOM.b_m, GEOM.track_rear_m),
        ("rr", -GEOM.b_m, -GEOM.track_rear_m),
    ):
        sig[f"acc_sprung_{c}"] = z + x * tp + t / 2 * tr
    d = derived_signals(sig, GEOM)
    assert (
        np.allclose(d["heave_acc"], z) and np.allclose(d["pitch_acc"], tp) and np.allclose(d["roll_acc"], tr)
    )
    _, pitch = heave_pitch(sig["acc_sprung_front"], sig["acc_sprung_rear"], GEOM)
    assert np.allclose(pitch, tp)


def test_symmetric_car_under_heave_input_has_no_pitch_from_eqs_13_14() -> None:
    """The model's centre-line accelerometers of a car with a = b and equal axles, heave input: the
    seed 002 pitch transform is zero to rounding at every frequency."""
    import dataclasses

    car = load_car(CAR)
    sym = dataclasses.replace(
        car,
        a_m=1.5,
        b_m=1.5,
        rear=car.front,
        track_rear_m=car.track_front_m,
        sensors={
            **car.sensors,
            "front": dataclasses.replace(car.sensors["front"], x_m=1.5),
            "rear": dataclasses.replace(car.sensors["rear"], x_m=-1.5),
        },
    )
    model = build_model(sym, "full7")
    f = np.linspace(0.5, 20, 80)
    h = model_frf(model, f, inputs=["heave"], outputs=["acc_front", "acc_rear", "z_s_dd"])[:, 0]
    geom = BodyGeometry(a_m=1.5, b_m=1.5, track_front_m=1.7, track_rear_m=1.7)
    heave, pitch = heave_pitch(h[0], h[1], geom)
    assert np.max(np.abs(pitch)) < 1e-9 * np.max(np.abs(heave))
    assert np.allclose(heave, h[2])
