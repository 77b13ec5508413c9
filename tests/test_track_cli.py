"""``rig track``: outputs, the drive file and its plan, limit warnings, exit 2 with one line on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rig.cli import main
from rig.controller.plans import prepare_plan
from rig.core.rigspec import RigSpec
from rig.model import load_car

ROOT = Path(__file__).resolve().parents[1]
FSAE = str(ROOT / "configs" / "cars" / "fsae.yaml")
SINE = str(ROOT / "configs" / "manoeuvres" / "sine_steer.yaml")


def _short_sine(tmp_path: Path) -> Path:
    spec = yaml.safe_load(Path(SINE).read_text())
    spec.update(duration_s=2.5, at_s=0.5, frequency_hz=1.0, cycles=1)
    path = tmp_path / "sine.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _track(manoeuvre: Path, out: Path, *options: str, car: str = FSAE) -> int:
    """``rig track MANOEUVRE --car CAR -o OUT [options]`` in process; the exit code."""
    return main(["track", str(manoeuvre), "--car", car, "-o", str(out), *options])


def test_rig_track_writes_histories_plots_and_a_valid_drive_plan(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "rig", "track", str(_short_sine(tmp_path)), "--car", FSAE, "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    for name in (
        "track.npz",
        "track_summary.json",
        "track_overview.png",
        "track_path.png",
        "drive_wheelpan.csv",
        "drive_aero.csv",
        "track_replay.yaml",
    ):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "track_summary.json").read_text())
    assert summary["drive"]["within_limits"] is True
    assert set(summary["tyre_load_n"]) == {"fl", "fr", "rl", "rr"}
    assert 0.0 <= summary["diff_locked_fraction"] <= 1.0
    hist = np.load(out / "track.npz")
    assert hist["fz_n"].shape == (4, hist["t_s"].size)
    assert hist["actuator_force_n"].shape == (3, hist["t_s"].size)
    # the manoeuvre names an ISO 8608 road: the wheelpan drive file is not zero, and the controller
    # accepts the plan within the rig's limits
    header = (out / "drive_wheelpan.csv").read_text().splitlines()[0]
    assert header == "t_s,fl,fr,rl,rr"
    car = load_car(FSAE)
    _, traj, _ = prepare_plan(out / "track_replay.yaml", car=car, rig=RigSpec(), rate_hz=None, cycle_s=0.005)
    assert 1e-4 < np.abs(traj.position_m).max() < 0.05
    assert np.abs(traj.force_n).max() > 100.0


def test_rig_track_warns_and_suggests_a_scale_when_the_rig_is_too_small(tmp_path, capsys):
    rig = tmp_path / "rig.yaml"
    rig.write_text("rig:\n  aero: {force_min_n: -300.0, force_max_n: 300.0}\n")
    code = _track(_short_sine(tmp_path), tmp_path / "o", "--rig", str(rig), "--no-plots")
    err = capsys.readouterr().err
    assert code == 1
    assert "exceeds the rig's limits" in err and "--aero-scale" in err
    scale = float(err.split("--aero-scale ")[1].split()[0])
    assert 0.0 < scale < 1.0
    code = _track(
        _short_sine(tmp_path), tmp_path / "o2", "--rig", str(rig), "--no-plots", "--aero-scale", str(scale)
    )
    assert code == 0


@pytest.mark.parametrize(
    ("trace", "manoeuvre", "match"),
    [
        ("distance_m,speed_m_per_s,curvature_per_m\n0,10,0\n2,10,0\n40,10,0\n", {}, "gap of 38 m"),
        (
            "distance_m,speed_m_per_s,curvature_per_m\n0,10,0\n2,10,\n",
            {},
            "curvature_per_m: expected a finite",
        ),
        (
            "distance_m,speed_m_per_s,curvature_per_m\n" + "".join(f"{d},30,0.1\n" for d in range(0, 20, 2)),
            {},
            "the tyres cannot hold this lap",
        ),
        (
            "distance_m,speed_m_per_s,curvature_per_m\n0,10,0\n2,10,0\n",
            {"max_offset_m": -1.0},
            "manoeuvre.max_offset_m: expected a value > 0",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, trace, manoeuvre, match):
    (tmp_path / "lap.csv").write_text(trace)
    path = tmp_path / "lap.yaml"
    path.write_text(yaml.safe_dump({"type": "lap", "trace": "lap.csv", **manoeuvre}))
    code = _track(path, tmp_path / "out", "--no-plots")
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rig: error: ") and match in lines[0], err


def test_car_without_track_sections_is_a_one_line_error(tmp_path, capsys):
    car = ROOT / "configs" / "cars" / "champcar_street.yaml"
    code = _track(_short_sine(tmp_path), tmp_path / "o", car=str(car))
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "missing section (needed by rig track)" in err
