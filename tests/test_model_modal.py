"""Modal analysis against the seeds' figures and closed forms (issue 2 "Must show")."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rig.model import build_model, load_car
from rig.model.modal import mode_by_name, modes, root_locus

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"


def test_bounce_pitch_2dof_seed_001_frequencies():
    """Seed 001: 5.14 and 6.53 rad/s (reported 5.1, 6.5); closed form from the 2x2 eigenproblem."""
    ms = modes(build_model(load_car(CARS / "bounce_pitch_2dof.yaml"), "bounce_pitch"))
    wn = sorted(2 * np.pi * m.fn_hz for m in ms)
    # independent: M^-1 K = [[60000/2000, 15000/2000], [15000/2500, 97500/2500]]
    tr, det = 30 + 39, 30 * 39 - 7.5 * 6
    ref = np.sqrt([(tr - np.sqrt(tr**2 - 4 * det)) / 2, (tr + np.sqrt(tr**2 - 4 * det)) / 2])
    assert wn == pytest.approx(ref, rel=1e-12)
    assert wn[0] == pytest.approx(5.14, rel=0.005) and wn[1] == pytest.approx(6.53, rel=0.005)
    assert {m.name for m in ms} == {"heave", "pitch"}


def test_fsae_heave_roll_pitch_match_seed_000():
    ms = modes(build_model(load_car(CARS / "fsae.yaml")))
    for name, target in (("heave", 3.31), ("roll", 10.88), ("pitch", 5.24)):
        assert mode_by_name(ms, name).fn_hz == pytest.approx(target, rel=0.01)


def _champ_quarter(c: float):
    car = load_car(CARS / "champcar_street.yaml").with_corner("front", tyre_c_n_s_per_m=0.0)
    return build_model(car.with_corner("front", damper_n_s_per_m=c), "quarter", corner="fl")


def test_quarter_champcar_front_corner_locks_the_shock():
    """Seed 002 Fig 2: at 8581 N s/m the wheel-hop poles are real, sprung zeta ~0.20, then zeta falls."""
    model = _champ_quarter(8581.0)
    assert model.M[0, 0] == pytest.approx(690 * 1.4 / 3.1 / 2, rel=1e-12)  # 155.8 kg
    ms = modes(model)
    hop, body = mode_by_name(ms, "wheel_hop_fl"), mode_by_name(ms, "heave")
    assert all(abs(p.imag) < 1e-9 for p in hop.poles) and hop.zeta >= 1.0
    assert body.zeta == pytest.approx(0.20, abs=0.01)
    # "locking the shock": 8581 N s/m sits at the top of the sprung-damping curve (the exact maximum, 0.2013
    # near 9500 N s/m, is within 0.003 of it) and more damping only lowers the sprung damping ratio.
    c = np.arange(8581.0, 30001.0, 500.0)
    zetas = np.array([mode_by_name(modes(_champ_quarter(ci)), "heave").zeta for ci in c])
    assert zetas.max() - body.zeta < 0.005
    peak = int(np.argmax(zetas))
    assert c[peak] < 10000 and np.all(np.diff(zetas[peak:]) < 0) and zetas[-1] < 0.12
    # well below 8581 N s/m the wheel-hop poles are still complex (they reach the real axis near 7100)
    assert any(abs(p.imag) > 1 for p in mode_by_name(modes(_champ_quarter(6500.0)), "wheel_hop_fl").poles)


def test_passenger_quarter_car_seed_002_table_2():
    ms = modes(build_model(load_car(CARS / "passenger_quarter.yaml"), "quarter"))
    assert mode_by_name(ms, "heave").zeta == pytest.approx(0.82, abs=0.02)
    assert mode_by_name(ms, "wheel_hop_fl").zeta >= 0.99


def test_quarter_car_closed_form_two_dof():
    """Undamped quarter car: w^2 roots of m_s m_u w^4 - (k m_u + (k + k_t) m_s) w^2 + k k_t = 0."""
    ms_, mu, k, kt = 155.80645161290323, 35.0, 251174.0, 315234.0
    a, b, c = ms_ * mu, -(k * mu + (k + kt) * ms_), k * kt
    w2 = np.sort(np.roots([a, b, c]).real)
    fn = sorted(m.fn_hz for m in modes(_champ_quarter(0.0)))
    assert np.array(fn) == pytest.approx(np.sqrt(w2) / (2 * np.pi), rel=1e-10)


def test_symmetric_car_decouples_roll_from_heave_and_pitch():
    for name in ("champcar_street", "fsae"):
        ms = modes(build_model(load_car(CARS / f"{name}.yaml")))
        for m in ms:
            roll_like = abs(m.shape["theta_r"]) + abs(m.shape["z_u_fl"] - m.shape["z_u_fr"])
            heave_like = (
                abs(m.shape["z_s"]) + abs(m.shape["theta_p"]) + abs(m.shape["z_u_fl"] + m.shape["z_u_fr"])
            )
            assert min(roll_like, heave_like) < 1e-9, m.name
        for n in ("heave", "pitch"):
            assert abs(mode_by_name(ms, n).shape["theta_r"]) < 1e-12
        assert abs(mode_by_name(ms, "roll").shape["z_s"]) < 1e-12
        assert abs(mode_by_name(ms, "roll").shape["theta_p"]) < 1e-12


def test_zero_damping_gives_purely_imaginary_poles():
    car = load_car(CARS / "fsae.yaml")
    for axle in ("front", "rear"):
        car = car.with_corner(axle, damper_n_s_per_m=0.0, tyre_c_n_s_per_m=0.0)
    model = build_model(car)
    lam = np.linalg.eigvals(model.state_space().A)
    assert np.max(np.abs(lam.real)) < 1e-9 * np.max(np.abs(lam))
    ms = modes(model)
    assert all(m.zeta == pytest.approx(0.0, abs=1e-10) for m in ms)
    assert all(m.fd_hz == pytest.approx(m.fn_hz, rel=1e-9) for m in ms)


def test_mode_shapes_are_normalised_and_energy_sums_to_one():
    ms = modes(build_model(load_car(CARS / "champcar_street.yaml")))
    assert len(ms) == 7 and len({m.name for m in ms}) == 7
    for m in ms:
        assert max(abs(v) for v in m.shape.values()) == pytest.approx(1.0)
        assert sum(m.energy.values()) == pytest.approx(1.0)
    assert [m.name for m in ms[:2]] == ["heave", "pitch"]


def test_root_locus_tracks_the_quarter_car():
    car = dataclasses.replace(load_car(CARS / "champcar_street.yaml")).with_corner(
        "front", tyre_c_n_s_per_m=0.0
    )
    c = np.array([0.0, 4000.0, 8581.0, 20000.0])
    locus = root_locus(car, "front", c, kind="quarter")
    assert locus.poles.shape == (4, 4)
    zeta = locus.to_json()["modes"]["heave"]["zeta"]
    assert zeta[0] == pytest.approx(0.0, abs=1e-12) and zeta[2] == pytest.approx(0.20, abs=0.01)
    assert zeta[3] < zeta[2]
