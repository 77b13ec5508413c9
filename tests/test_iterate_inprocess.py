"""rig iterate through the in-process runner (the car daemon's Supervisor + ServoBank + Stepper + SensorBank,
unpaced): psd mode to within 1 dB per third-octave band, and a target the actuator limits cannot reach."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rig.cli import main
from rig.iterate import InProcessRunner, IterateOptions, run_iterate
from rig.iterate.runner import check_plan
from rig.iterate.twr import broadband_drive

CAR = "configs/cars/fsae.yaml"
RIG = "configs/tests/iterate_rig.yaml"
TIGHT_RIG = "configs/tests/iterate_tight_rig.yaml"
DAMPERS = ("damper_fl", "damper_fr", "damper_rl", "damper_rr")
CHANNELS = (*DAMPERS, "acc_sprung_fl", "acc_sprung_fr", "acc_sprung_rl", "acc_sprung_rr")


def _make_target(directory: Path, *, seconds: float, band_hz: tuple[float, float], seed: int) -> Path:
    """A target session: the rig's response (noise, servo, truth) to a known random drive."""
    runner = InProcessRunner(car=CAR, rig=RIG, channels=CHANNELS)
    runner.record_sessions = True
    known = broadband_drive(
        round(seconds * runner.fs_hz),
        runner.fs_hz,
        band_hz=band_hz,
        v_rms_m_per_s=0.05,
        ramp_s=1.0,
        seed=seed,
    )
    runner.run(known, directory, label="target")
    return directory / "session.mcap"


@pytest.fixture(scope="module")
def psd_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("iterate_psd")
    target = _make_target(base / "target", seconds=20.0, band_hz=(0.5, 25.0), seed=5)
    result = run_iterate(
        target,
        car=CAR,
        rig=RIG,
        outdir=base / "out",
        channels=DAMPERS,
        runner="inprocess",
        options=IterateOptions(mode="psd", max_iter=10, tol=1.0),
    )
    return result


def test_psd_mode_matches_the_target_within_1_db_per_band(psd_run):
    result = psd_run
    best = result.best_record()
    print((result.outdir / "convergence.md").read_text())
    assert result.converged, result.reason
    assert result.exit_code == 0
    # every channel, every third-octave band 0.5-20 Hz (17 bands), within 1 dB of the target
    bands = best.extra["psd_band_db"]
    assert set(bands) == set(DAMPERS)
    assert all(len(v) == 17 for v in bands.values())
    assert max(abs(x) for v in bands.values() for x in v) <= 1.0
    assert best.max_psd_error_db <= 1.0
    summary = json.loads((result.outdir / "summary.json").read_text())
    assert summary["converged"] is True and summary["stop"] == "converged"


@pytest.fixture(scope="module")
def unreachable(tmp_path_factory):
    base = tmp_path_factory.mktemp("iterate_limit")
    target = _make_target(base / "target", seconds=6.0, band_hz=(1.0, 20.0), seed=42)
    return base, target


def test_target_beyond_the_limits_stops_cleanly_with_the_best_drive(unreachable, capsys):
    base, target = unreachable
    out = base / "out"
    code = main(
        [
            "iterate",
            str(target),
            "--car",
            CAR,
            "--rig",
            TIGHT_RIG,
            "--mode",
            "time",
            "--channels",
            ",".join(CHANNELS),
            "--runner",
            "inprocess",
            "-o",
            str(out),
            "--json",
        ]
    )
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert code == 1
    assert summary["converged"] is False and summary["stop"] == "limit"
    assert "stroke limit of wheelpan_" in summary["reason"]
    assert "kept the best drive" in summary["reason"]
    assert "stopped without converging" in captured.err and "stroke limit" in captured.err
    # the best drive is on disk, within the tight rig's limits (the controller's own check passes)
    from rig.can import Codec, load_database
    from rig.core.rigspec import load_rig_file

    plan = Path(summary["files"]["plan"])
    traj = check_plan(plan, car_path=CAR, rig=load_rig_file(TIGHT_RIG).rig, codec=Codec(load_database()))
    assert np.abs(traj.position_m).max() <= 0.005
    assert summary["best_iteration"] is not None
