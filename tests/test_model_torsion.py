"""Chassis torsional compliance (rig.model.library.ChassisTorsion): an element that adds a DoF.

Checked against an independent reference (the same car written directly in the front and rear body-roll
coordinates ``phi_f``, ``phi_r``), against the rigid car as ``k_t -> inf``, and for its signature (an extra
twist mode between roll and wheel hop; front and rear body roll differ under a warp input).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import yaml

from rig.errors import ConfigError
from rig.model import build_model, car_from_dict, load_car
from rig.model.frf import frf
from rig.model.library import ChassisTorsion
from rig.model.modal import modes
from rig.model.simulate import simulate

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"
N_M_PER_DEG = 180.0 / np.pi  # N m/rad per N m/deg
CORNERS = ("fl", "fr", "rl", "rr")


def _torsion_car(path: Path, k_t: float, **extra: float):
    data = yaml.safe_load(path.read_text())
    data["elements"] = [{"type": "chassis_torsion", "k_t_n_m_per_rad": k_t, **extra}]
    return car_from_dict(data, str(path))


def _reference_frequencies_hz(car, k_t: float, share: float) -> np.ndarray:
    """Undamped frequencies of the 8-DoF car in coordinates q = [z_s, theta_p, phi_f, phi_r, z_u_fl..rr],
    assembled here from the energies (the front corners ride on the front body half, the rear on the rear):
    T = (m z_s'^2 + I_p theta_p'^2 + s I phi_f'^2 + (1 - s) I phi_r'^2 + sum m_u z_u'^2) / 2,
    U = sum k MR^2 (z_u - z_body)^2 / 2 + bars + tyres + k_t (phi_f - phi_r)^2 / 2."""
    n = 8
    idx = {
        "z_s": 0,
        "theta_p": 1,
        "phi_f": 2,
        "phi_r": 3,
        **{f"z_u_{c}": 4 + i for i, c in enumerate(CORNERS)},
    }
    i_roll = car.roll_inertia_kg_m2
    m = np.diag(
        [
            car.sprung_kg,
            car.pitch_inertia_kg_m2,
            share * i_roll,
            (1 - share) * i_roll,
            *(car.corner(c).unsprung_kg for c in CORNERS),
        ]
    )
    k = np.zeros((n, n))

    def travel(c: str) -> np.ndarray:  # wheel minus body point, at the wheel
        p = car.corner_point(c)
        d = np.zeros(n)
        d[idx[f"z_u_{c}"]] = 1.0
        d[idx["z_s"]] -= 1.0
        d[idx["theta_p"]] -= p.x_m
        d[idx["phi_f" if c[0] == "f" else "phi_r"]] -= p.y_m
        return d

    for c in CORNERS:
        cc = car.corner(c)
        d = travel(c)
        k += cc.spring_n_per_m * cc.motion_ratio**2 * np.outer(d, d)
        k[idx[f"z_u_{c}"], idx[f"z_u_{c}"]] += cc.tyre_k_n_per_m
    for (lft, rgt), bar, track in (
        (("fl", "fr"), car.arb_front_n_m_per_rad, car.track_front_m),
        (("rl", "rr"), car.arb_rear_n_m_per_rad, car.track_rear_m),
    ):
        d = travel(lft) - travel(rgt)
        k += bar / track**2 * np.outer(d, d)
    d = np.zeros(n)
    d[idx["phi_f"]], d[idx["phi_r"]] = 1.0, -1.0
    k += k_t * np.outer(d, d)
    w2 = scipy.linalg.eigh(k, m, eigvals_only=True)
    return np.sqrt(w2) / (2 * np.pi)


@pytest.mark.parametrize("car_file", ["fsae.yaml", "champcar_street.yaml"])
@pytest.mark.parametrize("k_t_deg", [150.0, 2000.0])
def test_matches_front_rear_roll_reference(car_file, k_t_deg):
    """The model's (theta_r, theta_t) coordinates are a change of variables of the two-half chassis:
    the undamped frequencies agree with the direct (phi_f, phi_r) assembly to rounding."""
    car = load_car(CARS / car_file)
    k_t = k_t_deg * N_M_PER_DEG
    model = build_model(car, elements=[ChassisTorsion("tor", k_t)])
    assert model.dof_names[-1] == "theta_t" and model.n_dof == 8
    got = np.sort(np.sqrt(scipy.linalg.eigh(model.K, model.M, eigvals_only=True)) / (2 * np.pi))
    ref = np.sort(_reference_frequencies_hz(car, k_t, car.b_m / car.wheelbase_m))
    np.testing.assert_allclose(got, ref, rtol=1e-9)


@pytest.mark.parametrize("car_file", ["fsae.yaml", "champcar_street.yaml"])
def test_stiff_torsion_spring_converges_to_the_rigid_car(car_file):
    """k_t -> large: every rigid mode (damped pole |lambda|, undamped fn, zeta) within 1e-3 relative at
    k_t = 1e9 N m/rad, the twist mode far above them, and the FRFs alike. The error is first order in
    1 / k_t (a compliance in series with the warp stiffness of tyres and bars, of order 1e6 N m/rad):
    ten times stiffer, ten times closer."""
    car = load_car(CARS / car_file)
    rigid = {m.name: m for m in modes(build_model(car))}

    def worst(k_t: float) -> tuple[float, dict]:
        stiff = {m.name: m for m in modes(build_model(car, elements=[ChassisTorsion("tor", k_t)]))}
        assert set(stiff) == {*rigid, "twist"}
        err = max(
            abs(getattr(stiff[name], key) / getattr(m, key) - 1)
            for name, m in rigid.items()
            for key in ("wn_hz", "fn_hz", "zeta")
        )
        return err, stiff

    err9, stiff = worst(1e9)
    err10, _ = worst(1e10)
    assert err9 < 1e-3
    assert 8.0 < err9 / err10 < 12.0
    assert stiff["twist"].wn_hz > 10 * max(m.wn_hz for m in rigid.values())
    f = np.linspace(0.5, 25.0, 50)
    kw = {"inputs": ["zr_fl", "zr_rr"], "outputs": ["acc_fl", "acc_rr", "theta_r", "f_cp_fl"]}
    h0 = frf(build_model(car), f, **kw)
    h1 = frf(build_model(car, elements=[ChassisTorsion("tor", 1e9)]), f, **kw)
    np.testing.assert_allclose(h1, h0, rtol=1e-3, atol=1e-9 * np.abs(h0).max())


def test_yaml_element_kinds_outputs_and_static_loads():
    """From YAML: the full car gains theta_t (and its outputs), the other kinds drop the element; a twist
    does not change the static loads of a laterally symmetric car; the Stepper runs with 8 DoFs."""
    car = _torsion_car(CARS / "fsae.yaml", 1500 * N_M_PER_DEG, c_t_n_m_s_per_rad=5.0)
    rigid = load_car(CARS / "fsae.yaml")
    model = build_model(car)
    assert model.dof_names == (*build_model(rigid).dof_names, "theta_t")
    assert {"theta_t", "theta_t_d", "theta_t_dd"} <= set(model.output_names)
    for kind in ("bounce_pitch", "roll4", "quarter"):
        assert build_model(car, kind).dof_names == build_model(rigid, kind).dof_names
    loads, loads0 = model.static_corner_loads_n(), build_model(rigid).static_corner_loads_n()
    for c in CORNERS:
        assert loads[c] == pytest.approx(loads0[c], rel=1e-12)
    u = np.zeros((len(model.input_names), 400))
    u[model.input_index("zr_fl")] = 0.005 * np.sin(2 * np.pi * 15.0 * np.arange(400) * 1e-3)
    y = simulate(model, u, 1e-3)
    assert y.shape == (len(model.output_names), 400) and np.all(np.isfinite(y))
    assert np.abs(y[model.output_index("theta_t")]).max() > 0
    data = yaml.safe_load((CARS / "fsae.yaml").read_text())
    data["elements"] = [{"type": "chassis_torsion", "axle": "front", "k_t_n_m_per_rad": 1e5}]
    with pytest.raises(ConfigError, match="axle"):
        car_from_dict(data, "bad.yaml")


def test_signature_split_roll_mode_and_warp_response():
    """A soft chassis (150 N m/deg on the FSAE car): the roll mode and a twist mode close above it (seed
    000's measured 10.48/11.90 Hz pattern); under a warp input (FL and RR up, FR and RL down) front and
    rear body roll differ, which the rigid car cannot do."""
    car = load_car(CARS / "fsae.yaml")
    soft = build_model(car, elements=[ChassisTorsion("tor", 150 * N_M_PER_DEG)])
    ms = {m.name: m for m in modes(soft)}
    rigid_roll = next(m for m in modes(build_model(car)) if m.name == "roll")
    assert ms["roll"].wn_hz < rigid_roll.wn_hz < ms["twist"].wn_hz
    assert ms["twist"].wn_hz < min(m.wn_hz for n, m in ms.items() if n.startswith("wheel_hop"))
    f = np.linspace(5.0, 20.0, 301)
    inputs = ["zr_fl", "zr_fr", "zr_rl", "zr_rr"]
    outs = ["acc_fl", "acc_fr", "acc_rl", "acc_rr"]
    warp = np.array([0.5, -0.5, -0.5, 0.5])
    twist = {}
    for label, model in (("rigid", build_model(car)), ("soft", soft)):
        h = np.einsum("oif,i->of", frf(model, f, inputs=inputs, outputs=outs), warp)
        front, rear = (h[0] - h[1]) / car.track_front_m, (h[2] - h[3]) / car.track_rear_m
        twist[label] = np.abs(front - rear).max() / np.abs(front).max()  # (phi_f - phi_r)'' / phi_f''
    assert twist["rigid"] < 1e-9 and twist["soft"] > 0.5, twist
    # two peaks in the body roll FRF (mean of the axles' roll, as rig.analysis derives it) under one wheelpan
    # (FL; a pure roll input hardly excites the twist of this nearly balanced car): the split roll mode
    h = frf(soft, f, inputs=inputs, outputs=outs)[:, 0]
    mag = np.abs(0.5 * ((h[0] - h[1]) / car.track_front_m + (h[2] - h[3]) / car.track_rear_m))
    peaks = f[1:-1][(mag[1:-1] > mag[:-2]) & (mag[1:-1] > mag[2:])]
    assert len(peaks) == 2, peaks
    np.testing.assert_allclose(peaks, [ms["roll"].fd_hz, ms["twist"].fd_hz], atol=0.25)
    with pytest.raises(ConfigError, match="roll_inertia"):
        build_model(dataclasses.replace(car, roll_inertia_kg_m2=0.0), elements=[ChassisTorsion("tor", 1e4)])
