"""Test plans and excitation signals: schema errors, closed forms, limits, the seed 002 sweep."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.signal import welch

from rig.controller.plans import Limits, check_limits, load_plan, plan_from_mapping, sweep_report
from rig.controller.signals import ISO8608_GD_N0_M3, Geometry, make_signal
from rig.core.rigspec import RigSpec
from rig.errors import PlanError

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "configs" / "tests"
CHAMPCAR = ROOT / "configs" / "cars" / "champcar_street.yaml"
GEOM = Geometry(wheelbase_m=3.1, aero_x_m=(1.7, -1.4, -1.4), aero_y_m=(0.0, 0.4, -0.4))


def _plan(wheelpan=(), aero=(), **top):
    return plan_from_mapping(
        {"wheelpan": list(wheelpan), "aero": list(aero), **top}, source="p.yaml", geometry=GEOM
    )


@pytest.mark.parametrize("name", ["heave_sweep", "pitch_sweep", "roll_sweep", "random_road", "smoke"])
def test_shipped_plans_load_and_fit_the_default_rig(name):
    plan = load_plan(TESTS / f"{name}.yaml", geometry=GEOM)
    traj = plan.render(200.0)
    check_limits(traj, plan.effective_limits(RigSpec()), source=plan.source, aero_names=plan.aero_names)
    assert traj.position_m.shape == (4, traj.t_s.size)
    if name == "smoke":
        assert plan.duration_s <= 5.0


@pytest.mark.parametrize(
    "spec, match",
    [
        (
            {
                "wheelpan": [
                    {
                        "type": "swept_sine",
                        "mode": "heave",
                        "f_start_hz": 1,
                        "f_stop_hz": 2,
                        "v_peak_m_per_s": 0.1,
                        "sweep_s": 1,
                        "sweeep": "log",
                    }
                ]
            },
            r"p.yaml: plan.wheelpan\[0\].sweeep: unknown key \(did you mean 'sweep'\?\)",
        ),
        (
            {
                "wheelpan": [
                    {
                        "type": "swept_sine",
                        "mode": "heave",
                        "f_start_hz": 1,
                        "v_peak_m_per_s": 0.1,
                        "sweep_s": 1,
                    }
                ]
            },
            r"plan.wheelpan\[0\].f_stop_hz: missing required key",
        ),
        (
            {
                "wheelpan": [
                    {
                        "type": "sine_dwell",
                        "mode": "heave",
                        "frequency_hz": "fast",
                        "amplitude_m": 0.01,
                        "duration_s": 1,
                    }
                ]
            },
            r"frequency_hz: expected a number, got 'fast'",
        ),
        (
            {
                "wheelpan": [
                    {
                        "type": "sine_dwell",
                        "mode": "heavy",
                        "frequency_hz": 1,
                        "amplitude_m": 0.01,
                        "duration_s": 1,
                    }
                ]
            },
            r"mode: expected one of .* got 'heavy' \(did you mean 'heave'\?\)",
        ),
        (
            {
                "wheelpan": [
                    {
                        "type": "sine_dwell",
                        "mode": "heave",
                        "frequency_hz": -1,
                        "amplitude_m": 0.01,
                        "duration_s": 1,
                    }
                ]
            },
            r"frequency_hz: expected a value > 0, got -1",
        ),
        (
            {"wheelpan": [{"type": "swept", "mode": "heave"}]},
            r"p\.yaml: plan\.wheelpan\[0\]\.type: unknown wheelpan signal 'swept' "
            r"\(did you mean 'swept_sine'\?\); valid wheelpan signals: swept_sine, sine_dwell, step, bump, "
            r"iso8608_road, wong_road, road_profile, replay$",
        ),
        (
            {"wheelpan": [{"type": "static_downforce", "total_n": 100.0}]},
            r"plan\.wheelpan\[0\]\.type: unknown wheelpan signal 'static_downforce'; "
            r"valid wheelpan signals: swept_sine, sine_dwell, step, bump, iso8608_road, wong_road, "
            r"road_profile, replay$",
        ),
        (
            {"wheelpan": [], "aero": [{"type": "bump"}]},
            r"plan\.aero\[0\]\.type: unknown aero signal 'bump'; valid aero signals: static_downforce, "
            r"speed_downforce, pitch_moment, roll_moment, aero_replay$",
        ),
        ({"wheelpan": [], "rampin_s": 1}, r"plan.rampin_s: unknown key \(did you mean 'ramp_in_s'\?\)"),
        ({"wheelpan": []}, r"needs at least one wheelpan or aero signal"),
    ],
)
def test_schema_errors_are_one_line_naming_file_and_key(spec, match):
    with pytest.raises(PlanError, match=match) as info:
        plan_from_mapping(spec, source="p.yaml", geometry=GEOM)
    assert "\n" not in str(info.value)


def test_swept_sine_constant_peak_velocity_and_consistent_derivative():
    sig = make_signal(
        {
            "type": "swept_sine",
            "mode": "pitch",
            "f_start_hz": 0.5,
            "f_stop_hz": 20,
            "v_peak_m_per_s": 0.1,
            "sweep_s": 40,
        },
        source="p",
        where="w",
        geometry=GEOM,
        target="wheelpan",
    )
    t = np.linspace(0, 40, 400_001)
    x, v = sig.evaluate(t)
    # the analytic velocity is the derivative of the displacement (central differences, O(dt^2))
    np.testing.assert_allclose(np.gradient(x[0], t)[1:-1], v[0, 1:-1], atol=2e-4)
    # amplitude = v_peak / (2 pi f): the envelope of x * 2 pi f is v_peak (to the slow A' term)
    f = sig.frequency_hz(t)
    assert f[0] == pytest.approx(0.5) and f[-1] == pytest.approx(20.0)
    assert np.abs(v).max() == pytest.approx(0.1, rel=1e-3)
    # pitch mode: front up, rear down
    np.testing.assert_array_equal(x[2], -x[0])


def test_iso8608_road_psd_rear_delay_and_class_table():
    assert ISO8608_GD_N0_M3["A"] == 16e-6 and ISO8608_GD_N0_M3["H"] == 262144e-6
    speed, wheelbase = 20.0, 3.1
    plan = _plan(
        [
            {
                "type": "iso8608_road",
                "road_class": "C",
                "speed_m_per_s": speed,
                "duration_s": 120,
                "f_min_hz": 0.5,
                "f_max_hz": 25.0,
                "seed": 3,
                "components": 600,
            }
        ],
        ramp_in_s=0,
        ramp_out_s=0,
    )
    fs = 200.0
    traj = plan.render(fs)
    f, pxx = welch(traj.position_m[0], fs=fs, nperseg=4096)
    band = (f > 1.0) & (f < 20.0)
    n = f[band] / speed  # cycles/m
    # temporal PSD of a spatial PSD at speed V: G_t(f) = G_d(f / V) / V
    expected = ISO8608_GD_N0_M3["C"] * (n / 0.1) ** -2 / speed
    ratio = pxx[band] / expected
    assert np.median(ratio) == pytest.approx(1.0, abs=0.15)
    delay = round(wheelbase / speed * fs)
    np.testing.assert_allclose(traj.position_m[2, delay:], traj.position_m[0, :-delay], atol=1e-9)
    assert np.corrcoef(traj.position_m[0], traj.position_m[1])[0, 1] < 0.2


def test_wong_road_is_the_seed_002_psd():
    speed = 15.0
    plan = _plan(
        [
            {
                "type": "wong_road",
                "csp": 4.8e-7,
                "waviness": 2.1,
                "speed_m_per_s": speed,
                "duration_s": 120,
                "f_min_hz": 0.5,
                "f_max_hz": 25,
                "seed": 1,
                "components": 600,
            }
        ],
        ramp_in_s=0,
        ramp_out_s=0,
    )
    traj = plan.render(100.0)
    f, pxx = welch(traj.position_m[1], fs=100.0, nperseg=4096)
    band = (f > 1.0) & (f < 20.0)
    expected = 4.8e-7 * (f[band] / speed) ** -2.1 / speed  # eq. 22: S(f) = Csp (f/V)^-N, per Hz: / V
    assert np.median(pxx[band] / expected) == pytest.approx(1.0, abs=0.15)


def test_step_bump_replay_and_ramps(tmp_path):
    plan = _plan(
        [{"type": "step", "mode": "fl", "amplitude_m": 0.01, "at_s": 1.0, "rise_s": 0.1}],
        duration_s=3,
        ramp_in_s=0.5,
        ramp_out_s=0.5,
    )
    traj = plan.render(1000.0)
    assert traj.position_m[0, 1500] == pytest.approx(0.01)
    assert traj.position_m[1:, :].max() == 0.0
    assert traj.position_m[0, -1] == pytest.approx(0.0, abs=1e-12)  # ramped out
    bump = _plan(
        [{"type": "bump", "height_m": 0.02, "length_m": 1.0, "speed_m_per_s": 10.0, "side": "left"}],
        duration_s=1.0,
        ramp_in_s=0,
        ramp_out_s=0,
    ).render(1000.0)
    assert bump.position_m[0].max() == pytest.approx(0.02, rel=1e-4)
    assert bump.position_m[1].max() == 0.0
    assert np.argmax(bump.position_m[2]) - np.argmax(bump.position_m[0]) == 310  # wheelbase / speed
    drive = tmp_path / "drive.csv"
    t = np.arange(0, 2.001, 0.01)
    rows = ["t_s,fl,fr,rl,rr"] + [f"{a:.3f},{np.sin(a):.6f},0,0,{-np.sin(a):.6f}" for a in t]
    drive.write_text("\n".join(rows))
    (tmp_path / "replay.yaml").write_text(
        yaml.safe_dump(
            {
                "ramp_in_s": 0,
                "ramp_out_s": 0,
                "wheelpan": [{"type": "replay", "file": "drive.csv", "units": "mm"}],
            }
        )
    )
    replay = load_plan(tmp_path / "replay.yaml").render(1000.0)
    np.testing.assert_allclose(replay.position_m[0], 1e-3 * np.sin(replay.t_s), atol=1e-8)
    # PCHIP flattens its slopes near extrema: velocity within 0.5 % of the amplitude
    np.testing.assert_allclose(replay.velocity_m_per_s[0], 1e-3 * np.cos(replay.t_s), atol=5e-6)


def test_aero_loads_split_speed_and_moments():
    static = _plan(
        aero=[{"type": "static_downforce", "total_n": 3000, "front_fraction": 0.4}],
        duration_s=2,
        ramp_in_s=0,
        ramp_out_s=0,
    ).render(100.0)
    np.testing.assert_allclose(static.force_n[:, 50], [1200, 900, 900])
    speed = _plan(
        aero=[
            {
                "type": "speed_downforce",
                "cl_area_m2": 3.0,
                "speed_start_m_per_s": 0,
                "speed_end_m_per_s": 50,
                "duration_s": 5,
            }
        ],
        ramp_in_s=0,
        ramp_out_s=0,
    ).render(100.0)
    assert speed.force_n[:, -1].sum() == pytest.approx(0.5 * 1.225 * 3.0 * 50**2)
    pitch = (
        _plan(aero=[{"type": "pitch_moment", "moment_nm": 1000}], duration_s=1, ramp_in_s=0, ramp_out_s=0)
        .render(100.0)
        .force_n[:, 10]
    )
    x = np.array(GEOM.aero_x_m)
    assert pitch.sum() == pytest.approx(0.0, abs=1e-9)
    assert -(pitch * x).sum() == pytest.approx(1000.0)  # nose-up moment = -sum F x
    roll = (
        _plan(aero=[{"type": "roll_moment", "moment_nm": -500}], duration_s=1, ramp_in_s=0, ramp_out_s=0)
        .render(100.0)
        .force_n[:, 10]
    )
    assert roll.sum() == pytest.approx(0.0, abs=1e-9)
    assert -(roll * np.array(GEOM.aero_y_m)).sum() == pytest.approx(-500.0)  # left-up moment = -sum F y


@pytest.mark.parametrize(
    "signal, limit, actuator, when",
    [
        (
            {
                "type": "sine_dwell",
                "mode": "heave",
                "frequency_hz": 1.0,
                "amplitude_m": 0.06,
                "duration_s": 4,
            },
            "stroke",
            "wheelpan_fl",
            0.9,
        ),
        (
            {"type": "sine_dwell", "mode": "rr", "frequency_hz": 10.0, "amplitude_m": 0.02, "duration_s": 2},
            "velocity",
            "wheelpan_rr",
            0.6,
        ),
        (
            {
                "type": "sine_dwell",
                "mode": "roll",
                "frequency_hz": 40.0,
                "amplitude_m": 0.003,
                "duration_s": 2,
            },
            "acceleration",
            "wheelpan_fl",
            0.5,
        ),
    ],
)
def test_plan_exceeding_a_limit_is_refused_naming_limit_actuator_and_time(signal, limit, actuator, when):
    plan = _plan([signal], ramp_in_s=1.0, ramp_out_s=0.5)
    traj = plan.render(1000.0)
    with pytest.raises(PlanError) as info:
        check_limits(traj, plan.effective_limits(RigSpec()), source="p.yaml", aero_names=plan.aero_names)
    text = str(info.value)
    assert f"the {limit} limit of {actuator} at t=" in text
    t_reported = float(text.split("at t=")[1].split(" s")[0])
    assert when - 0.35 < t_reported < when + 0.35


def test_force_limit_and_plan_limits_only_tighten():
    plan = _plan(aero=[{"type": "static_downforce", "total_n": 30000, "front_fraction": 0.45}], duration_s=2)
    with pytest.raises(PlanError, match=r"force limit of aero_front at t=.* > 1e\+04 N"):
        check_limits(
            plan.render(100.0), plan.effective_limits(RigSpec()), source="p", aero_names=plan.aero_names
        )
    tight = _plan(
        aero=[{"type": "static_downforce", "total_n": 100}],
        duration_s=1,
        limits={"stroke_m": 0.01, "velocity_m_per_s": 5.0},
    )
    limits = tight.effective_limits(RigSpec())
    assert limits == Limits(
        stroke_m=0.01,
        velocity_m_per_s=1.0,
        acceleration_m_per_s2=150.0,
        force_min_n=-10000.0,
        force_max_n=10000.0,
    )


def test_seed002_heave_sweep_velocity_per_frequency_on_the_champcar_rig():
    """Commanded peak velocity 100 mm/s +- 2 % in every band of 0.5-20 Hz; achieved from position feedback.

    The daemon's own command path (second-order hold of the 200 Hz command frames, 1 kHz servo
    loops) is run offline; the achieved gain is checked against the servo's closed-loop transfer
    function (wn^2 + 2 zeta wn s) / (s^2 + 2 zeta wn s + wn^2), the independent reference: within
    0.5 % below 10 Hz, and within 5 % up to 20 Hz, where the 200 Hz command hold adds its error
    (about (w T)^3 / 6 = 3 % at 20 Hz).
    """
    from rig.car.daemon import replay_commands
    from rig.controller.plans import geometry_from_car
    from rig.model import load_car

    plan = load_plan(TESTS / "heave_sweep.yaml", geometry=geometry_from_car(load_car(CHAMPCAR)))
    cmd = plan.render(200.0)
    rig = RigSpec()
    t, pos, _ = replay_commands(cmd.t_s, cmd.position_m, cmd.velocity_m_per_s, rig=rig)
    feedback = np.round(pos[0] / 5e-6) * 5e-6  # CarWheelpanF scaling, 5 um/bit
    report = sweep_report(plan.render(1000.0), t, feedback, bins=20)
    assert report[0]["f_lo_hz"] == pytest.approx(0.5) and report[-1]["f_hi_hz"] == pytest.approx(20.0)
    wn, zeta = 2 * np.pi * rig.wheelpan.bandwidth_hz, rig.wheelpan.damping
    print("\n  f_hz  cmd_v_mm/s  achieved_v_mm/s  gain  servo_tf")
    for band in report:
        s = 2j * np.pi * band["f_hz"]
        tf = abs((wn**2 + 2 * zeta * wn * s) / (s**2 + 2 * zeta * wn * s + wn**2))
        print(
            f"  {band['f_hz']:5.2f}  {band['cmd_peak_velocity_m_per_s'] * 1e3:9.2f}  "
            f"{band['achieved_peak_velocity_m_per_s'] * 1e3:14.2f}  {band['gain']:.4f}  {tf:.4f}"
        )
        assert band["cmd_peak_velocity_m_per_s"] == pytest.approx(0.100, rel=0.02)
        assert band["gain"] == pytest.approx(tf, rel=0.005 if band["f_hz"] < 10 else 0.05)
