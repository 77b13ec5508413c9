"""Sweep metrics against per-setup direct computations (rig.model.frf on each built setup)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.model import build_model, car_from_dict, car_to_dict, load_car
from rig.model.frf import frf
from rig.study import SweepOptions, apply, parse_input, parse_vary, run_sweep
from rig.study.sweep import _poles, _split, _state_spaces, evaluate_frf, evaluate_time

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"
ALL = ("peak_heave", "peak_pitch", "peak_roll", "cplv_front", "cplv_rear", "body_accel_rms")


@pytest.fixture(scope="module")
def car():
    return load_car(CARS / "champcar_street.yaml")


def _direct(car, inp: str, f: np.ndarray, v_peak: float = 0.1) -> np.ndarray:
    """The six metrics from first principles: frf() per corner/named input, trapezoid by hand."""
    model = build_model(car)
    outs = ["z_s", "theta_p", "theta_r", "f_cp_fl", "f_cp_fr", "f_cp_rl", "f_cp_rr", "acc_front", "acc_rear"]
    static = model.static_corner_loads_n()
    if inp.startswith("ISO"):
        _, cls, speed = inp.split(":")
        v = float(speed)
        h = frf(model, f, inputs=["FL", "FR", "RL", "RR"], outputs=outs)
        lag = np.exp(-2j * np.pi * f * car.wheelbase_m / v)
        hl, hr = h[:, 0] + h[:, 2] * lag, h[:, 1] + h[:, 3] * lag
        gain2 = (np.abs(hl) ** 2 + np.abs(hr) ** 2) / 2
        gd0 = {"A": 16e-6, "B": 64e-6, "C": 256e-6}[cls]
        psd = 2 * gd0 * (f / v / 0.1) ** -2 / v  # two tracks
    else:
        h = frf(model, f, inputs=[inp], outputs=outs)[:, 0]
        gain2 = np.abs(h) ** 2
        g = {
            "heave": 1.0,
            "pitch": max(car.a_m, car.b_m),
            "roll": max(car.track_front_m, car.track_rear_m) / 2,
        }[inp]
        x = v_peak / (2 * np.pi * f * g)
        psd = x**2 / 2 / (f * np.log(f[-1] / f[0]))
    std = np.sqrt(np.trapezoid(gain2 * psd, f, axis=-1))
    peaks = np.sqrt(gain2.max(axis=-1))
    cp = std[3:7] / np.array([static[c] for c in ("fl", "fr", "rl", "rr")])
    return np.array(
        [
            peaks[0],
            peaks[1],
            peaks[2],
            np.sqrt(np.mean(cp[:2] ** 2)),
            np.sqrt(np.mean(cp[2:] ** 2)),
            np.sqrt(np.mean(std[7:] ** 2)),
        ]
    )


@pytest.mark.parametrize("inp", ["heave", "pitch", "roll", "ISO8608:B:20"])
def test_sweep_equals_direct_per_setup(car, inp):
    params = [
        parse_vary(car, "front_damping=2000:16000:4"),
        parse_vary(car, "rear_damping=2000:14000:3"),
        parse_vary(car, "front_spring=200000,300000"),
    ]
    opts = SweepOptions(input=parse_input(inp), metrics=ALL, n_freq=300, chunk=8)
    res = run_sweep(car, params, opts)
    assert res.metrics.shape == (24, 6) and res.assembly == "additive" and res.method == "frf"
    for s in (0, 5, 13, 23):
        ref = _direct(apply(car, res.paths, res.values[s]), inp, opts.f_hz)
        np.testing.assert_allclose(res.metrics[s], ref, rtol=1e-8, atol=1e-9 * ref.max())
    ref0 = _direct(car, inp, opts.f_hz)
    np.testing.assert_allclose(res.start_metrics, ref0, rtol=1e-8, atol=1e-9 * ref0.max())


def test_interacting_parameters_fall_back_to_per_setup_builds(car):
    # damper rate x motion ratio of the same corner is not additive: every setup is built
    params = [parse_vary(car, "front_damping=4000:12000:3"), parse_vary(car, "front_motion_ratio=0.8:1.2:3")]
    opts = SweepOptions(metrics=ALL, n_freq=200)
    res = run_sweep(car, params, opts)
    assert res.assembly == "per-setup"
    for s in (0, 4, 8):
        ref = _direct(apply(car, res.paths, res.values[s]), "heave", opts.f_hz)
        np.testing.assert_allclose(res.metrics[s], ref, rtol=1e-8, atol=1e-9 * ref.max())


def test_block_poles_equal_full_eigenvalues(car):
    from rig.study.sweep import _assemble

    vals = np.array([[3000.0, 4000.0], [9000.0, 12000.0], [15000.0, 2000.0]])
    paths = ["corners.front.damper_n_s_per_m", "corners.rear.damper_n_s_per_m"]
    x, _ = _assemble(car, paths, vals, ["z_s"], ["heave"])
    a, b, _, _ = _state_spaces(x)
    split = _split(a, b)
    assert split is not None and split[0].shape[1] == 8  # heave reaches 8 of the 14 states
    lam = _poles(a, split)
    for s in range(3):
        ref = np.linalg.eigvals(a[s])
        np.testing.assert_allclose(np.sort_complex(lam[s]), np.sort_complex(ref), rtol=1e-8, atol=1e-8)


def test_time_domain_matches_frf_for_a_linear_car(car):
    # 40 s log sweep: the record's standard deviations approach the defined spectrum's (slow-sweep limit)
    opts = SweepOptions(metrics=ALL[:2] + ALL[3:], method="time", duration_s=40.0)
    paths = ["corners.front.damper_n_s_per_m"]
    t = evaluate_time(car, paths, np.array([[8581.0]]), opts)[0]
    f, _ = evaluate_frf(car, paths, np.array([[8581.0]]), opts)
    np.testing.assert_allclose(t[2:], f[0, 2:], rtol=0.01)  # CPLV and body acceleration
    np.testing.assert_allclose(t[:2], f[0, :2], rtol=0.06)  # H1 peaks, 0.25 Hz Welch resolution


def test_nonlinear_car_runs_in_the_time_domain(car):
    # a "bilinear" damper with equal bump and rebound is linear: the time-domain sweep of the non-linear
    # car must match the FRF metrics of the same car with that damping added to the linear dampers
    tree = car_to_dict(car)
    tree["elements"] = [
        {"type": "bilinear_damper", "corner": "all", "bump_n_s_per_m": 1500.0, "rebound_n_s_per_m": 1500.0}
    ]
    nl = car_from_dict(tree, "nl.yaml")
    opts = SweepOptions(metrics=("cplv_front", "cplv_rear", "body_accel_rms"), duration_s=15.0)
    res = run_sweep(nl, [parse_vary(nl, "rear_damping=3650,6650")], opts)
    assert res.method == "time"
    lin = car.with_corner("front", damper_n_s_per_m=8581.0 + 1500.0)
    ref, _ = evaluate_frf(lin, ["corners.rear.damper_n_s_per_m"], np.array([[5150.0], [8150.0]]), opts)
    np.testing.assert_allclose(res.metrics, ref, rtol=0.02)


@pytest.mark.parametrize(
    ("varies", "method"),
    [
        (("front_damping=1000:20000:7", "rear_damping=1000:20000:6"), "affine"),
        (("front_damping=2000:16000:4", "front_spring=150000:350000:3", "rear_damping=3e3:9e3:2"), "affine"),
        (("front_damping=4000:12000:3", "front_motion_ratio=0.8:1.2:3"), "modal"),  # C ~ MR^2: not affine
    ],
)
def test_sweep_frfs_equal_the_direct_solve_of_each_built_setup(car, varies, method):
    from rig.study.params import grid
    from rig.study.sweep import _assemble, sweep_frfs

    params = [parse_vary(car, v) for v in varies]
    paths, values = [p.path for p in params], grid(params)
    outs = ["z_s", "theta_p", "f_cp_fl", "f_cp_fr", "f_cp_rl", "f_cp_rr"]
    f = np.geomspace(0.5, 25.0, 400)
    x, _ = _assemble(car, paths, values, outs, ["heave", "FL"])
    h, how = sweep_frfs(x, values, f, paths=paths)
    assert how == method and h.shape == (len(values), len(outs), 2, len(f))
    for s in (1, len(values) // 3, len(values) - 2):
        ref = frf(build_model(apply(car, paths, values[s])), f, inputs=["heave", "FL"], outputs=outs)
        scale = np.abs(ref).max(axis=-1, keepdims=True)
        assert np.max(np.abs(h[s] - ref) / scale) < 1e-9


def test_contour_plots_carry_units_on_axes_colour_bar_and_legend(car):
    from rig.study.report import contour_figure, overlay_figure

    params = [parse_vary(car, "front_damping=4000:12000:3"), parse_vary(car, "rear_motion_ratio=0.8:1.2:3")]
    res = run_sweep(car, params, SweepOptions(metrics=("peak_heave", "peak_pitch"), n_freq=50))
    fig = contour_figure(res, "peak_pitch", "imperial")
    ax, bar = fig.axes
    # seed 002 layout: the second parameter on x, the first on y
    assert ax.get_xlabel() == "rear_motion_ratio (1)" and ax.get_ylabel() == "front_damping (lb/in/s)"
    assert bar.get_ylabel() == "peak_pitch (rad/m)"
    overlay = overlay_figure(res, "si").axes[0]
    assert overlay.get_ylabel() == "front_damping (N s/m)"
    labels = [t.get_text() for t in overlay.get_legend().get_texts()]
    assert labels[:2] == [
        "peak_heave (m/m; arrow: steepest improvement)",
        "peak_pitch (rad/m; arrow: steepest improvement)",
    ]
