"""7-DoF model assembly against independent references: statics, a hand-built half car, FRF limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from rig.model import build_model, load_car
from rig.model.frf import damping_sweep_state_space, frf, frf_batch_modal, input_vectors, stacked_state_space
from rig.model.model import G_M_PER_S2
from rig.model.simulate import simulate

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"


@pytest.fixture(scope="module")
def fsae():
    return load_car(CARS / "fsae.yaml")


def test_static_deflection_under_front_downforce_is_series_springs(fsae):
    """A downforce F on the centre line at the front axle loads each front corner with F/2 through the wheel
    rate k MR^2 and the tyre k_t in series; the rear is unloaded (statically determinate by symmetry)."""
    model = build_model(fsae)
    force = 1500.0
    q = model.static_deflection({"aero_front": force}) - model.static_deflection()
    dof = {n: q[i] for i, n in enumerate(model.dof_names)}
    kw, kt = fsae.front.wheel_rate_n_per_m, fsae.front.tyre_k_n_per_m
    front_body = dof["z_s"] + fsae.a_m * dof["theta_p"]
    rear_body = dof["z_s"] - fsae.b_m * dof["theta_p"]
    assert front_body == pytest.approx(-force / 2 * (1 / kw + 1 / kt), rel=1e-10)
    assert dof["z_u_fl"] == pytest.approx(-force / 2 / kt, rel=1e-10)
    assert abs(rear_body) < 1e-12 and abs(dof["z_u_rl"]) < 1e-12 and abs(dof["theta_r"]) < 1e-15


def test_static_corner_loads_sum_to_weight_plus_downforce(fsae):
    model = build_model(fsae)
    weight = (fsae.sprung_kg + 2 * fsae.front.unsprung_kg + 2 * fsae.rear.unsprung_kg) * G_M_PER_S2
    loads = model.static_corner_loads_n()
    assert sum(loads.values()) == pytest.approx(weight, rel=1e-12)
    front = (
        fsae.sprung_kg * G_M_PER_S2 * fsae.b_m / fsae.wheelbase_m / 2 + fsae.front.unsprung_kg * G_M_PER_S2
    )
    assert loads["fl"] == pytest.approx(front, rel=1e-12) and loads["fl"] == pytest.approx(loads["fr"])
    aero = {"aero_front": 400.0, "aero_rear_left": 300.0, "aero_rear_right": 300.0}
    assert sum(model.static_corner_loads_n(aero).values()) == pytest.approx(weight + 1000.0, rel=1e-12)


def _hand_half_car(car):
    """Bounce-pitch half car with wheels, [z_s, theta_p, z_uf, z_ur], axle values = 2 x corner values,
    written from Lagrange's equations directly (seed 002 eqs 8-10 with roll locked, left = right)."""
    a, b = car.a_m, car.b_m
    kf, kr = 2 * car.front.wheel_rate_n_per_m, 2 * car.rear.wheel_rate_n_per_m
    cf, cr = 2 * car.front.wheel_damping_n_s_per_m, 2 * car.rear.wheel_damping_n_s_per_m
    ktf, ktr = 2 * car.front.tyre_k_n_per_m, 2 * car.rear.tyre_k_n_per_m
    ctf, ctr = 2 * car.front.tyre_c_n_s_per_m, 2 * car.rear.tyre_c_n_s_per_m
    m = np.diag([car.sprung_kg, car.pitch_inertia_kg_m2, 2 * car.front.unsprung_kg, 2 * car.rear.unsprung_kg])

    def mat(f, r, tf, tr):
        return np.array(
            [
                [f + r, a * f - b * r, -f, -r],
                [a * f - b * r, a * a * f + b * b * r, -a * f, b * r],
                [-f, -a * f, f + tf, 0.0],
                [-r, b * r, 0.0, r + tr],
            ]
        )

    k, c = mat(kf, kr, ktf, ktr), mat(cf, cr, ctf, ctr)
    # heave input: zr at both axles, vr = zr'
    bk = np.array([0.0, 0.0, ktf + 0.0, ktr])
    bc = np.array([0.0, 0.0, ctf, ctr])
    return m, c, k, bk, bc


def test_equal_wheelpan_input_matches_hand_built_half_car(fsae):
    m, c, k, bk, bc = _hand_half_car(fsae)
    model = build_model(fsae)
    f = np.linspace(0.0, 40.0, 161)
    w = 2 * np.pi * f
    z = -(w[:, None, None] ** 2) * m + 1j * w[:, None, None] * c + k
    ref = np.linalg.solve(z, (bk + 1j * w[:, None] * bc)[..., None])[..., 0]
    h = frf(model, f, inputs=["heave"], outputs=["z_s", "theta_p", "theta_r", "z_u_fl", "z_u_rr"])[:, 0]
    assert np.abs(h[0] - ref[:, 0]).max() < 1e-10 * np.abs(ref[:, 0]).max()
    assert np.abs(h[1] - ref[:, 1]).max() < 1e-10 * np.abs(ref[:, 1]).max()
    assert np.abs(h[2]).max() < 1e-14
    assert np.abs(h[3] - ref[:, 2]).max() < 1e-10 * np.abs(ref[:, 2]).max()
    assert np.abs(h[4] - ref[:, 3]).max() < 1e-10 * np.abs(ref[:, 3]).max()
    # time domain too: lsim of the hand model vs simulate of the 7-DoF model under a heave sweep
    dt, n = 1e-3, 3000
    t = np.arange(n) * dt
    zr = 0.01 * np.sin(2 * np.pi * (0.5 * t + 2.0 * t**2))
    vr = 0.01 * np.cos(2 * np.pi * (0.5 * t + 2.0 * t**2)) * 2 * np.pi * (0.5 + 4.0 * t)
    u = np.zeros((len(model.input_names), n))
    u[0:4], u[4:8] = zr, vr
    y = simulate(model, u, dt)
    minv = np.linalg.inv(m)
    a_ss = np.block([[np.zeros((4, 4)), np.eye(4)], [-minv @ k, -minv @ c]])
    b_ss = np.vstack([np.zeros((4, 2)), minv @ np.column_stack([bk, bc])])
    _, yh, _ = scipy.signal.lsim((a_ss, b_ss, np.eye(8), np.zeros((8, 2))), np.column_stack([zr, vr]), t)
    for i, name in enumerate(["z_s", "theta_p", "z_u_fl", "z_u_rl"]):
        ours = y[model.output_index(name)]
        assert np.abs(ours - yh[:, i]).max() < 1e-8 * np.abs(yh[:, i]).max(), name
    # and the bounce_pitch kind of the same car is exactly that half car
    bp = build_model(fsae, "bounce_pitch")
    assert np.allclose(bp.M, m, rtol=1e-14) and np.allclose(bp.K, k, rtol=1e-14) and np.allclose(bp.C, c)


def test_wheelpan_to_heave_frf_tends_to_one_at_zero_frequency():
    for name in ("fsae", "champcar_street"):
        model = build_model(load_car(CARS / f"{name}.yaml"))
        h = frf(
            model,
            np.array([0.0, 1e-3]),
            inputs=["heave", "pitch", "roll"],
            outputs=["z_s", "theta_p", "theta_r", "z_u_fl"],
        )
        assert h[0, 0, 0] == pytest.approx(1.0, abs=1e-12)
        assert h[1, 1, 0] == pytest.approx(1.0, abs=1e-12)  # road pitch -> body pitch (rigid)
        assert h[2, 2, 0] == pytest.approx(1.0, abs=1e-12)  # road roll -> body roll
        assert h[3, 0, 0] == pytest.approx(1.0, abs=1e-12)
        assert abs(h[0, 0, 1] - 1) < 1e-4


def test_modal_superposition_equals_direct_solve():
    rng = np.random.default_rng(2)
    outputs = [
        "z_s",
        "theta_p",
        "theta_r",
        "acc_front",
        "acc_rr",
        "damper_v_fl",
        "damper_x_rr",
        "f_cp_fl",
        "z_u_rl_dd",
    ]
    inputs = ["heave", "pitch", "roll", "FL", "RR", "f_aero_front", "f_aero_rear_left"]
    for name in ("fsae", "champcar_street"):
        model = build_model(load_car(CARS / f"{name}.yaml"))
        f = np.sort(rng.uniform(0.0, 50.0, 300))
        direct = frf(model, f, inputs=inputs, outputs=outputs)
        modal = frf(model, f, inputs=inputs, outputs=outputs, method="modal")
        assert direct.shape == (len(outputs), len(inputs), 300)
        # relative to each output's largest response over all inputs and frequencies (entries that are exactly
        # zero by symmetry, e.g. roll under heave, are ~1e-16 in both methods)
        scale = np.abs(direct).max(axis=(1, 2), keepdims=True)
        assert np.max(np.abs(direct - modal) / scale) < 1e-9


def test_damping_sweep_state_space_matches_rebuilt_models(fsae):
    model = build_model(fsae)
    cf, cr = np.array([500.0, 1300.0, 4000.0]), np.array([2500.0, 0.0, 1720.0])
    a, b, c, d = damping_sweep_state_space(model, cf, cr)
    ref = stacked_state_space(
        [
            build_model(fsae.with_corner("front", damper_n_s_per_m=x).with_corner("rear", damper_n_s_per_m=y))
            for x, y in zip(cf, cr, strict=True)
        ]
    )
    for ours, theirs in zip((a, b, c, d), ref, strict=True):
        assert np.allclose(ours, theirs, rtol=1e-12, atol=1e-9)
    # batched modal FRFs (with the exact reachable-subspace reduction: 8 symmetric states under heave, 6
    # antisymmetric under roll, none for a single corner) equal a direct solve of the rebuilt model
    w = 2 * np.pi * np.linspace(0.1, 25, 50)
    rebuilt = build_model(
        fsae.with_corner("front", damper_n_s_per_m=4000.0).with_corner("rear", damper_n_s_per_m=1720.0)
    )
    names = ["z_s", "theta_r", "acc_fl", "f_cp_rr"]
    a, b, c, d = damping_sweep_state_space(model, cf, cr, outputs=names)
    for inputs in (["heave"], ["roll"], ["FL", "pitch"]):
        u0, u1 = input_vectors(model, inputs)
        h = frf_batch_modal(a, b, c, d, u0, u1, w)
        direct = frf(rebuilt, w / (2 * np.pi), inputs=inputs, outputs=names)
        # per-output scale, floored for the outputs that are zero by symmetry (theta_r under heave)
        scale = np.maximum(np.abs(direct).max(axis=(1, 2), keepdims=True), 1e-3)
        assert np.max(np.abs(h[2] - direct) / scale) < 1e-9, inputs


def test_motion_ratio_and_anti_roll_bar_closed_forms(fsae):
    model = build_model(fsae, "roll4")
    # roll4 locks pitch: roll stiffness of suspension about the body with wheels held =
    # sum over axles of (k MR^2 t^2 / 2 + K_arb)
    i = model.dof_names.index("theta_r")
    ref = sum(
        c.wheel_rate_n_per_m * t**2 / 2
        for c, t in ((fsae.front, fsae.track_front_m), (fsae.rear, fsae.track_rear_m))
    )
    ref += fsae.arb_front_n_m_per_rad + fsae.arb_rear_n_m_per_rad
    assert model.K[i, i] == pytest.approx(ref, rel=1e-12)
    full = build_model(fsae)
    j = full.dof_names.index("z_u_fl")
    assert full.K[j, j] == pytest.approx(
        fsae.front.spring_n_per_m * 0.81
        + fsae.front.tyre_k_n_per_m
        + fsae.arb_front_n_m_per_rad / fsae.track_front_m**2,
        rel=1e-12,
    )


def test_damper_and_contact_patch_outputs_signs(fsae):
    """Wheelpan up (compression): damper travel = MR x wheel travel relative to body, load up."""
    model = build_model(fsae)
    h = frf(model, np.array([0.0]), inputs=["FL"], outputs=["damper_x_fl", "f_cp_fl", "z_u_fl", "z_s"])[
        :, 0, 0
    ]
    body_fl = frf(model, np.array([0.0]), inputs=["FL"], outputs=["acc_fl"])  # zero at DC (acceleration)
    assert abs(body_fl[0, 0, 0]) < 1e-12
    assert h[0].real > 0 and h[1].real > 0
    # at DC the tyre load equals the damper-axis force balance: f_cp = k_t (zr - z_u)
    assert h[1].real == pytest.approx(fsae.front.tyre_k_n_per_m * (1 - h[2].real), rel=1e-10)
