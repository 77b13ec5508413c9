"""The track drive file on the rig (issue 9): the ``aero_replay`` signal renders the drive file, the limit
check offers a scale, and a short track-replay session runs end to end with the recorded actuator commands
equal to the drive file and the rig's load cells reproducing the track model's tyre loads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from rig.analysis.reader import read_session
from rig.controller.plans import geometry_from_car, load_plan
from rig.core.corners import CORNERS
from rig.core.rigspec import AeroSpec, RigSpec
from rig.model import load_car
from rig.session import SessionOptions, run_session
from rig.track.drive import check_drive_plan, drive_signals, read_drive_csv, write_drive_files
from rig.track.manoeuvre import manoeuvre_from_mapping, run_manoeuvre
from rig.track.vehicle import TrackResult, load_vehicle

ROOT = Path(__file__).resolve().parents[1]
FSAE = ROOT / "configs" / "cars" / "fsae.yaml"
STEP = {
    "name": "step_short",
    "type": "step_steer",
    "duration_s": 4.0,
    "speed_m_per_s": 15.0,
    "steer_deg": 3.0,
    "at_s": 1.0,
    "rise_s": 0.1,
}


@pytest.fixture(scope="module")
def track(tmp_path_factory):
    out = tmp_path_factory.mktemp("track")
    result = run_manoeuvre(manoeuvre_from_mapping(STEP, source=str(out / "m.yaml")), load_vehicle(FSAE))
    drive = write_drive_files(result, out, rate_hz=200.0, pad_in_s=1.0, pad_out_s=1.0)
    return result, drive


def test_aero_replay_plan_renders_the_drive_file(track):
    result, drive = track
    car = load_car(FSAE)
    plan = load_plan(drive.plan, geometry=geometry_from_car(car))
    traj = plan.render(200.0)
    t, forces = read_drive_csv(drive.aero, tuple(car.actuators))
    assert traj.t_s.size == t.size
    full = traj.fade == 1.0
    # same grid as the file: PCHIP through the samples returns them (to the file's 6 digits)
    np.testing.assert_allclose(traj.force_n[:, full], forces[:, full], atol=1e-9, rtol=0)
    # the manoeuvre starts unfaded at pad_in_s: the file holds the 1 kHz history resampled to 200 Hz
    k = np.searchsorted(t, drive.pad_in_s + 2.0)
    j = np.searchsorted(result.t_s, 2.0)
    np.testing.assert_allclose(forces[:, k], result["actuator_force_n"][:, j], rtol=1e-5)
    assert traj.position_m.max() == 0.0  # no road: the wheelpans stay at neutral


def test_limit_check_names_the_limit_and_offers_a_scale(track, tmp_path):
    result, drive = track
    car = load_car(FSAE)
    peak = float(np.max(result["actuator_force_n"]))
    tight = RigSpec(aero=AeroSpec(force_min_n=-10000.0, force_max_n=0.5 * peak))
    check = check_drive_plan(drive.plan, car=car, rig=tight)
    assert not check.ok
    assert "exceeds the force limit of aero_rear_right" in check.message
    assert 0.45 < check.suggested_scale < 0.5
    scaled = write_drive_files(result, tmp_path, scale=check.suggested_scale)
    assert check_drive_plan(scaled.plan, car=car, rig=tight).ok
    assert check_drive_plan(drive.plan, car=car, rig=RigSpec()).ok


@pytest.mark.realtime
def test_track_replay_session_reproduces_drive_file_and_tyre_loads(track, tmp_path):
    result, drive = track
    res = run_session(SessionOptions(plan=str(drive.plan), car=str(FSAE), outdir=tmp_path, analysis=False))
    assert res.exit_code == 0, res.problems
    session = read_session(tmp_path / "session.mcap")
    names = tuple(load_car(FSAE).actuators)
    t_cmd, cmd = session.aligned([f"cmd_aero_{n}" for n in names])
    t_file, forces = read_drive_csv(drive.aero, names)
    assert session.messages["RigAeroCmd"].lost == 0
    # 1) the commands the rig received are the drive file: the controller streams the plan on the file's
    # own 200 Hz grid (one frame per row), so the only error is RigAeroCmd's 0.5 N/bit quantisation
    plan_t = t_cmd - t_cmd[0]
    full = (plan_t >= drive.pad_in_s) & (plan_t <= drive.duration_s - drive.pad_out_s)
    expected = np.stack([np.interp(plan_t[full], t_file, f) for f in forces])
    assert np.max(np.abs(cmd[:, full] - expected)) <= 0.25 + 1e-6
    # 2) the rig's load cells (static + dynamic contact-patch load of the car on the rig) reproduce the
    # track model's tyre loads: same 7-DoF, but the forces pass the actuators' 20 Hz second-order force
    # loop and the CAN transport. Their delay is fitted (the car daemon may skip steps on a busy machine);
    # what remains is the loop's filtering of the 10.9 Hz roll ringing the steer step excites.
    t_load, loads = session.aligned([f"load_{c}" for c in CORNERS])
    fz = result["fz_n"]
    best = None
    for lag in np.arange(0.0, 0.3, 0.0025):
        t_track = result.t_s + drive.pad_in_s + t_cmd[0] + lag
        sel = (t_load >= t_track[0]) & (t_load <= t_track[-1])
        err = loads[:, sel] - np.stack([np.interp(t_load[sel], t_track, f) for f in fz])
        rms = float(np.sqrt(np.mean(err**2)))
        if best is None or rms < best[0]:
            best = (rms, lag, err, t_load[sel] - t_track[0])
    rms, lag, err, tau = best
    swing = float(np.max(fz.max(axis=1) - fz.min(axis=1)))  # about 265 N: lateral load transfer + ringing
    assert swing > 200.0
    # measured 2.5 N (lag 80 ms) and 5.3 N (lag 38 ms, load average 10) on this shared machine: the transient
    # residual grows when the car daemon skips steps under load, hence 5 % of the swing
    assert rms < 0.05 * swing
    steady = tau > 2.5  # 1.5 s after the steer step the ringing has decayed
    assert np.max(np.abs(err[:, steady])) < 5.0  # measured 0.65-0.9 N (0.5 N/bit load cells)


def test_shipped_track_replay_plan_is_valid():
    plan_path = ROOT / "configs" / "tests" / "track_replay.yaml"
    car = load_car(FSAE)
    plan = load_plan(plan_path, geometry=geometry_from_car(car))
    assert check_drive_plan(plan_path, car=car, rig=RigSpec()).ok
    doc = yaml.safe_load(plan_path.read_text())
    assert doc["aero"][0]["type"] == "aero_replay"
    assert plan.duration_s > 5.0


def _tone(y: np.ndarray, t: np.ndarray, f_hz: float) -> float:
    """Amplitude of the ``f_hz`` component of ``y`` by least squares on sin and cos."""
    basis = np.stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.hypot(*coef))


def test_drive_resampled_from_1_khz_to_200_hz_does_not_alias() -> None:
    """A 150 Hz tone in the 1 kHz run folds to 50 Hz when the 200 Hz drive picks samples; through the
    anti-aliasing filter it is gone (< 1 % of its amplitude), and a 5 Hz tone passes within 1 %."""
    t = np.arange(10_001) * 1e-3
    road = 0.01 * np.sin(2 * np.pi * 5.0 * t) + 0.004 * np.sin(2 * np.pi * 150.0 * t)
    result = TrackResult(
        t_s=t,
        channels={"zr_m": np.tile(road, (4, 1)), "actuator_force_n": np.tile(100.0 * road, (3, 1))},
        actuator_names=("front", "rear_left", "rear_right"),
        static_loads_n={},
        mass_kg=300.0,
        dt_s=1e-3,
    )
    t_d, zr, forces = drive_signals(result, rate_hz=200.0, pad_in_s=0.0, pad_out_s=0.0)
    assert t_d.size == 2001 and np.allclose(np.diff(t_d), 5e-3)
    inner = slice(200, -200)  # away from the filter's end padding
    for y, scale in ((zr[0], 1.0), (forces[2], 100.0)):
        assert _tone(y[inner], t_d[inner], 50.0) < 0.01 * 0.004 * scale
        assert _tone(y[inner], t_d[inner], 5.0) == pytest.approx(0.01 * scale, rel=0.01)


def test_a_1_khz_drive_file_replayed_at_200_hz_does_not_alias(tmp_path: Path) -> None:
    """The controller's ``replay`` of a 1 kHz drive file on a 200 Hz plan: the 150 Hz tone does not fold
    to 50 Hz (< 1 % of its amplitude), the 5 Hz tone keeps its amplitude within 1 %; played at the file's
    own rate, both tones are there as written."""
    t = np.arange(10_001) * 1e-3
    road = 0.01 * np.sin(2 * np.pi * 5.0 * t) + 0.004 * np.sin(2 * np.pi * 150.0 * t)
    with (tmp_path / "drive.csv").open("w") as f:
        f.write("t_s,fl,fr,rl,rr\n")
        f.writelines(f"{tk:.6f},{z:.9g},{z:.9g},{z:.9g},{z:.9g}\n" for tk, z in zip(t, road, strict=True))
    plan = tmp_path / "plan.yaml"
    plan.write_text(
        yaml.safe_dump(
            {
                "name": "r",
                "ramp_in_s": 0.0,
                "ramp_out_s": 0.0,
                "wheelpan": [{"type": "replay", "file": "drive.csv"}],
            }
        )
    )
    p = load_plan(plan)
    inner = slice(200, -200)
    slow = p.render(200.0)
    for y in (slow.position_m[0], slow.position_m[3]):
        assert _tone(y[inner], slow.t_s[inner], 50.0) < 0.01 * 0.004
        assert _tone(y[inner], slow.t_s[inner], 5.0) == pytest.approx(0.01, rel=0.01)
    fast = p.render(1000.0)
    assert _tone(fast.position_m[0], fast.t_s, 150.0) == pytest.approx(0.004, rel=1e-3)
