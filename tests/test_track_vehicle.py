"""Double-track model coupled to the 7-DoF (issue 9): closed forms for yaw gain, understeer, load sums and
lateral load transfer; the manoeuvres; one-line errors for bad traces and bad car sections."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rig.errors import ConfigError
from rig.model.model import G_M_PER_S2
from rig.track.manoeuvre import load_trace, manoeuvre_from_mapping, run_manoeuvre
from rig.track.vehicle import CoupledVehicle, TabulatedTire, vehicle_from_mapping

ROOT = Path(__file__).resolve().parents[1]
FSAE = ROOT / "configs" / "cars" / "fsae.yaml"
RAW = yaml.safe_load(FSAE.read_text())


def _vehicle(*, c_front=14.0, c_rear=20.0, aero=False, diff=None, source=str(FSAE)):
    raw = copy.deepcopy(RAW)
    raw["tires"] = {
        "front": {"model": "linear", "c_alpha_n_per_rad_per_n": c_front, "c_kappa_per_n": 30.0},
        "rear": {"model": "linear", "c_alpha_n_per_rad_per_n": c_rear, "c_kappa_per_n": 30.0},
    }
    raw["vehicle"]["rolling_resistance"] = 0.0
    if not aero:
        raw["vehicle"]["aero"] = {"cl_area_m2": 0.0, "cd_area_m2": 0.0}
    raw["driveline"]["differential"] = diff or {"kind": "open"}
    return vehicle_from_mapping(raw, source=source)


def _run(vehicle, **spec):
    return run_manoeuvre(manoeuvre_from_mapping(spec, source="test.yaml"), CoupledVehicle(vehicle))


@pytest.mark.parametrize("speed", [10.0, 20.0])
def test_yaw_rate_gain_and_understeer_gradient_match_bicycle_closed_form(speed):
    # Load-proportional linear tyres (C_alpha = c Fz): an axle's cornering stiffness is c x axle load
    # whatever the lateral load transfer, so the bicycle closed form applies exactly to the double track.
    # K = Wf/Cf - Wr/Cr = 1/c_f - 1/c_r (rad per g); r/delta = (V/L) / (1 + K V^2 / (g L)).
    veh = _vehicle(c_front=14.0, c_rear=20.0)
    delta = math.radians(0.4)
    res = _run(veh, type="step_steer", duration_s=5.0, speed_m_per_s=speed, steer_deg=0.4, at_s=0.5)
    c = CoupledVehicle(veh)
    big_l = c.wheelbase_m
    k_closed = 1 / 14.0 - 1 / 20.0
    assert c.understeer_gradient_rad() == pytest.approx(k_closed, rel=1e-12)
    tail = res.t_s > 4.0
    r = float(np.mean(res["yaw_rate_rad_per_s"][0, tail]))
    v = float(np.mean(res["vx_m_per_s"][0, tail]))
    ay = float(np.mean(res["ay_m_per_s2"][0, tail]))
    assert ay / G_M_PER_S2 < 0.3  # small lateral acceleration: the linear range
    gain_closed = (v / big_l) / (1 + k_closed * v * v / (G_M_PER_S2 * big_l))
    assert r / delta == pytest.approx(gain_closed, rel=0.02)
    k_measured = (delta - big_l * r / v) * G_M_PER_S2 / (r * v)
    assert k_measured == pytest.approx(k_closed, rel=0.02)
    # measured: gain error 0.001 % / 0.07 %, K error 0.006 % / 0.2 % at 10 / 20 m/s (the closed form
    # neglects sin(delta), the track-width terms of the wheel slip angles and the drive force)


def test_tyre_loads_sum_to_weight_plus_downforce_at_steady_state():
    veh = _vehicle(aero=True)
    res = _run(veh, type="step_steer", duration_s=4.0, speed_m_per_s=22.0, steer_deg=0.0, at_s=0.5)
    c = CoupledVehicle(veh)
    tail = res.t_s > 3.0
    fz_sum = res["fz_n"][:, tail].sum(axis=0)
    weight = c.mass_kg * G_M_PER_S2
    downforce = 0.5 * 1.225 * veh.aero.cl_area_m2 * res["vx_m_per_s"][0, tail] ** 2
    assert downforce.mean() > 600.0
    # the actuator forces sum to the downforce by construction and the 7-DoF passes it to the tyres at
    # steady state; measured relative error 6e-10 (the speed, hence the downforce, is constant)
    np.testing.assert_allclose(fz_sum, weight + downforce, rtol=1e-6)
    # front/rear split follows the aero balance plus the drag pitch moment
    front = res["fz_n"][:2, tail].sum(axis=0).mean() - c.static_loads_n["fl"] - c.static_loads_n["fr"]
    drag = 0.5 * 1.225 * veh.aero.cd_area_m2 * 22.0**2
    expected = veh.aero.front_fraction * downforce.mean() - drag * veh.aero.cp_height_m / c.wheelbase_m
    # the PI's drive force at the ground adds -m a_x h / L = 0 at constant speed
    assert front == pytest.approx(expected, rel=0.01)


def test_lateral_load_transfer_equals_closed_form_split_by_roll_stiffness():
    veh = _vehicle(c_front=18.0, c_rear=20.0)
    res = _run(
        veh,
        type="constant_radius",
        duration_s=6.0,
        radius_m=20.0,
        speed_start_m_per_s=12.0,
        speed_end_m_per_s=12.0,
        settle_s=0.0,
    )
    tail = res.t_s > 4.0
    ay = float(np.mean(res["ay_m_per_s2"][0, tail]))
    assert ay == pytest.approx(12.0**2 / 20.0, rel=0.02)
    car = veh.car
    # closed form from the car file (independent of the model code): the axle's roll stiffness is the
    # springs (wheel rate k MR^2 at +-t/2) plus the bar, in series with the tyres (k_t at +-t/2)
    stiff = []
    for corner, track, arb in (
        (car.front, car.track_front_m, car.arb_front_n_m_per_rad),
        (car.rear, car.track_rear_m, car.arb_rear_n_m_per_rad),
    ):
        k_s = corner.spring_n_per_m * corner.motion_ratio**2 * track**2 / 2 + arb
        k_t = corner.tyre_k_n_per_m * track**2 / 2
        stiff.append(1 / (1 / k_s + 1 / k_t))
    mass = car.sprung_kg + 2 * car.front.unsprung_kg + 2 * car.rear.unsprung_kg
    moment = mass * ay * car.cg_height_m
    fz = res["fz_n"][:, tail].mean(axis=1)
    for (left, right), track, k_axle in (
        ((0, 1), car.track_front_m, stiff[0]),
        ((2, 3), car.track_rear_m, stiff[1]),
    ):
        transfer = (fz[right] - fz[left]) / 2  # left turn: the right side is loaded
        closed = moment * k_axle / sum(stiff) / track
        # linear 7-DoF at steady state: exact up to the decaying roll transient (measured 6e-7); 0.1 %
        # leaves room for a slower decay on another car file
        assert transfer == pytest.approx(closed, rel=1e-3)


def test_locked_differential_keeps_rear_wheel_speeds_equal_and_lsd_sits_on_its_bias_line():
    spool = _vehicle(diff={"kind": "locked"})
    res = _run(spool, type="step_steer", duration_s=3.0, speed_m_per_s=15.0, steer_deg=3.0, at_s=0.5)
    w = res["wheel_speed_rad_per_s"]
    assert np.all(res["diff_locked"] == 1.0)
    np.testing.assert_allclose(w[2], w[3], rtol=1e-9)
    lsd = _vehicle(diff={"kind": "lsd", "bias_ratio": 2.0, "preload_n_m": 5.0})
    res = _run(lsd, type="step_steer", duration_s=3.0, speed_m_per_s=15.0, steer_deg=3.0, at_s=0.5)
    slipping = res["diff_locked"][0] == 0.0
    assert slipping.sum() > 1000  # steady cornering: the inner and outer wheels want different speeds
    t_drive = res["drive_torque_n_m"][0, slipping]
    d_t = (res["diff_t_left_n_m"] - res["diff_t_right_n_m"])[0, slipping]
    np.testing.assert_allclose(np.abs(d_t), 5.0 + (2.0 - 1) / (2.0 + 1) * np.abs(t_drive), rtol=1e-9)


def test_pacejka_table_matches_direct_tyre_within_one_percent_of_load():
    veh = vehicle_from_mapping(copy.deepcopy(RAW), source=str(FSAE))
    table = TabulatedTire.from_tire(veh.tire_front, fz_max_n=3000.0).force_fn()
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(500):
        a, k, z = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(100.0, 2500.0)
        fx, fy = veh.tire_front.forces(a, k, z)
        gx, gy = table(a, k, z)
        worst = max(worst, abs(fx - gx) / z, abs(fy - gy) / z)
    assert worst < 0.01


def test_constant_radius_with_pacejka_tyres_follows_the_path():
    veh = vehicle_from_mapping(copy.deepcopy(RAW), source=str(FSAE))
    res = _run(
        veh,
        type="constant_radius",
        duration_s=8.0,
        radius_m=15.25,
        speed_start_m_per_s=6.0,
        speed_end_m_per_s=12.0,
        settle_s=1.0,
    )
    assert np.max(np.abs(res["path_offset_m"])) < 0.2
    v_end = res["vx_m_per_s"][0, -1]
    assert v_end == pytest.approx(12.0, abs=0.2)
    assert res["ay_m_per_s2"][0, -1] == pytest.approx(v_end**2 / 15.25, rel=0.03)


def test_short_lap_from_trace(tmp_path):
    s = np.arange(0.0, 240.0, 2.0)
    kappa = np.where((s > 60) & (s < 120), 1 / 15.0, 0.0)
    kappa = np.where((s > 160) & (s < 200), -1 / 12.0, kappa)
    speed = np.where(kappa != 0, 9.0, 14.0)
    speed = np.convolve(np.pad(speed, 10, mode="edge"), np.ones(21) / 21, mode="same")[10:-10]
    trace = tmp_path / "lap.csv"
    trace.write_text(
        "distance_m,speed_m_per_s,curvature_per_m\n"
        + "".join(f"{a},{b:.4f},{c:.5f}\n" for a, b, c in zip(s, speed, kappa, strict=True))
    )
    veh = vehicle_from_mapping(copy.deepcopy(RAW), source=str(FSAE))
    man = manoeuvre_from_mapping({"type": "lap", "trace": str(trace)}, source=str(tmp_path / "m.yaml"))
    res = run_manoeuvre(man, veh)
    assert res["path_s_m"][0, -1] > 230.0
    assert np.max(np.abs(res["path_offset_m"])) < 0.5
    assert np.max(np.abs(res["speed_target_m_per_s"] - res["vx_m_per_s"])) < 0.6


# -- bad inputs: one line each ----------------------------------------------------------------------------

_HEADER = "distance_m,speed_m_per_s,curvature_per_m\n"


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("0,10,0\n2,10,0\n50,10,0\n52,10,0\n", r"line 4: gap of 48 m"),
        ("0,10,0\n2,10,nan\n4,10,0\n", r"line 3: curvature_per_m: expected a finite number, got 'nan'"),
        ("0,10,0\n2,,0\n4,10,0\n", r"line 3: speed_m_per_s: expected a finite number, got ''"),
        ("0,10,0\n4,10,0\n2,10,0\n", r"line 4: distance_m must increase, got 2 after 4"),
        ("0,10,0\n2,10,0.9\n4,10,0\n", r"line 3: curvature_per_m: \|curvature\| must be <= 0.5"),
        ("0,10,0\n2,-3,0\n4,10,0\n", r"line 3: speed_m_per_s: expected 0 < v <= 120"),
    ],
)
def test_bad_trace_gives_one_line_error(tmp_path, body, match):
    path = tmp_path / "lap.csv"
    path.write_text(_HEADER + body)
    with pytest.raises(ConfigError, match=match) as err:
        load_trace(path)
    assert "\n" not in str(err.value)


def test_impossible_lap_is_refused_before_running(tmp_path):
    path = tmp_path / "lap.csv"
    path.write_text(_HEADER + "".join(f"{d},25,0.1\n" for d in range(0, 40, 2)))
    man = manoeuvre_from_mapping({"type": "lap", "trace": str(path)}, source=str(tmp_path / "m.yaml"))
    veh = vehicle_from_mapping(copy.deepcopy(RAW), source=str(FSAE))
    with pytest.raises(
        ConfigError, match=r"the tyres cannot hold this lap: .* needs a_y = 62.5 m/s\^2"
    ) as err:
        run_manoeuvre(man, veh)
    assert "\n" not in str(err.value)


def test_car_that_leaves_the_path_or_spins_stops_with_one_line():
    veh = vehicle_from_mapping(copy.deepcopy(RAW), source=str(FSAE))
    ramp = {"type": "constant_radius", "duration_s": 12.0, "radius_m": 15.0}
    with pytest.raises(ConfigError, match=r"the car left the path at t = .* exceeds max_offset_m 2") as err:
        _run(veh, **ramp, speed_start_m_per_s=8.0, speed_end_m_per_s=20.0)  # needs 26.7 m/s^2
    assert "\n" not in str(err.value)
    raw = copy.deepcopy(RAW)
    raw["tires"]["rear"] = {
        "model": "linear",
        "c_alpha_n_per_rad_per_n": 20.0,
        "c_kappa_per_n": 30.0,
        "mu": 0.5,
    }
    loose = vehicle_from_mapping(raw, source=str(FSAE))
    spec = {"type": "step_steer", "duration_s": 3.0, "speed_m_per_s": 20.0, "steer_deg": 6.0, "at_s": 0.2}
    with pytest.raises(
        ConfigError, match=r"the car spun at t = .* sideslip .* exceeds max_sideslip_deg"
    ) as err:
        _run(loose, **spec)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("vehicle", "wheel_radius_m"), -0.2, r"vehicle.wheel_radius_m: expected a value > 0, got -0.2"),
        (("vehicle", "aero", "front_fraction"), 1.4, r"vehicle.aero.front_fraction: expected a value <= 1"),
        (
            ("driveline", "differential", "bias_ratio"),
            0.5,
            r"driveline.differential.bias_ratio: must be >= 1",
        ),
        (
            ("tires", "front"),
            {"model": "linear", "c_alpha_n_per_rad_per_n": 0.0, "c_kappa_per_n": 20.0},
            r"tires.front.c_alpha_n_per_rad_per_n: expected a value > 0",
        ),
        (("driveline", "max_drive_torque"), 1.0, r"driveline.max_drive_torque: unknown key"),
    ],
)
def test_bad_car_track_sections_give_one_line_errors(path, value, match):
    raw = copy.deepcopy(RAW)
    node = raw
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=match) as err:
        vehicle_from_mapping(raw, source="car.yaml")
    assert "\n" not in str(err.value)


_STEP = {"type": "step_steer", "duration_s": 3.0, "speed_m_per_s": 20.0, "steer_deg": 3.0}


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        (
            {"type": "skidpad"},
            r"^m\.yaml: manoeuvre\.type: unknown manoeuvre type 'skidpad'; "
            r"valid types: constant_radius, step_steer, sine_steer, lap$",
        ),
        (
            {"type": "sine_stear"},
            r"^m\.yaml: manoeuvre\.type: unknown manoeuvre type 'sine_stear' \(did you mean 'sine_steer'",
        ),
        (
            {"duration_s": 3.0},
            r"^m\.yaml: manoeuvre\.type: missing required key; "
            r"valid types: constant_radius, step_steer, sine_steer, lap$",
        ),
        ({**_STEP, "radius_m": 9.0}, r"^m\.yaml: manoeuvre\.radius_m: unknown key"),  # another type's key
        ({**_STEP, "steer_deg": 45.0}, r"^m\.yaml: manoeuvre\.steer_deg: expected a value <= 30, got 45"),
        (
            {"type": "sine_steer", "duration_s": 3.0, "speed_m_per_s": 20.0, "amplitude_deg": 2.0},
            r"^m\.yaml: manoeuvre\.frequency_hz: missing required key$",
        ),
        (
            {
                "type": "constant_radius",
                "duration_s": 5.0,
                "radius_m": -1.5,
                "speed_start_m_per_s": 5.0,
                "speed_end_m_per_s": 6.0,
            },
            r"^m\.yaml: manoeuvre\.radius_m: \|radius\| must be >= 2 m, got -1\.5$",
        ),
        ({"type": "lap"}, r"^m\.yaml: manoeuvre\.trace: missing required key$"),
    ],
)
def test_each_manoeuvre_type_checks_its_own_table_with_one_line(spec, match):
    with pytest.raises(ConfigError, match=match) as err:
        manoeuvre_from_mapping(spec, source="m.yaml")
    assert "\n" not in str(err.value)


def test_manoeuvre_types_are_registered_classes_with_their_own_parameters(tmp_path):
    from rig.track.manoeuvre import MANOEUVRES, ConstantRadius, Lap, Manoeuvre, SineSteer, StepSteer

    assert dict(MANOEUVRES.items()) == {
        "constant_radius": ConstantRadius,
        "step_steer": StepSteer,
        "sine_steer": SineSteer,
        "lap": Lap,
    }
    assert all(issubclass(cls, Manoeuvre) and cls.kind == name for name, cls in MANOEUVRES.items())
    man = manoeuvre_from_mapping(_STEP, source=str(tmp_path / "m.yaml"))
    assert type(man) is StepSteer and man.kind == "step_steer" and man.name == "m"
    assert man.p["at_s"] == 1.0 and man.p["rise_s"] == 0.1  # the type's defaults
    lap = manoeuvre_from_mapping({"type": "lap", "trace": "laps/a.csv"}, source=str(tmp_path / "m.yaml"))
    assert lap.p["trace"] == str(tmp_path / "laps" / "a.csv")  # relative to the manoeuvre file
