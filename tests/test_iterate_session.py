"""rig iterate time mode through REAL sessions (bridge, car daemon, logger, controller; real time).

The target is the virtual rig's response to a known drive (independent random drives per wheelpan,
1-20 Hz, flat velocity) on configs/tests/iterate_rig.yaml (sensor noise, offsets, a damper gain error
and latency; wheelpan servo 40 Hz). Must show: <= 5 % in-band RMS error on every target channel within
8 iterations, the known drive recovered within 10 % (band 1-20 Hz), and plain replay of the target's
measured wheelpan motion not good enough (the servo acts twice).

The drive error is about 2.2x the response error left (the inverse FRF amplifies what the response
match leaves: 3.6 % response gave 7-8.5 % drive on the dev machine; CI, stopping at a 5 % tolerance,
saw 10.6 %), so the iteration runs to 4 % to check the 10 % drive claim with a margin; the 5 % claim
is checked on the same run. Each update at gain 1 also adds the inverse of that run's sensor noise to the
drive in full: in two runs at gain 1 the damper errors levelled off at 3.0-3.3 % whatever the iteration
and the drive error came out 5.1-6.4 % in one, 7.3-8.9 % in the other (CI: 8.8-10.7 %). At gain 0.7 the
same rig reached 2.4 % damper error at iteration 4 with a drive error of 4.7-5.5 %, so the test runs at
gain 0.7.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rig.can import Codec, load_database
from rig.core.rigspec import load_rig_file
from rig.iterate import IterateOptions, SessionRunner, run_iterate
from rig.iterate.report import band_limit
from rig.iterate.runner import check_plan, fractional_shift
from rig.iterate.twr import broadband_drive

pytestmark = pytest.mark.realtime

CAR = "configs/cars/fsae.yaml"
RIG = "configs/tests/iterate_rig.yaml"
CHANNELS = tuple(f"{kind}_{c}" for kind in ("damper", "acc_sprung") for c in ("fl", "fr", "rl", "rr"))
DRIVE_BAND_HZ = (1.0, 20.0)


def drive_recovery_error(
    recovered: np.ndarray, recovered_t0_s: float, known: np.ndarray, known_t0_s: float, fs_hz: float
) -> np.ndarray:
    """Per wheelpan RMS(known - recovered) / RMS(known), both band-limited to DRIVE_BAND_HZ, with the known
    drive put on the recovered drive's grid from the two runs' measured start times on the target's clock."""
    shift = (recovered_t0_s - known_t0_s) * fs_hz  # known-drive samples at recovered sample 0
    n, pad = recovered.shape[-1], 400
    big = np.zeros((4, known.shape[-1] + 2 * n + 2 * pad))
    big[:, n + pad : n + pad + known.shape[-1]] = known
    k0 = int(np.floor(shift))
    seg = big[:, n + k0 : n + k0 + n + 2 * pad]
    ref = fractional_shift(seg, shift - k0)[:, pad : pad + n]
    a, b = band_limit(ref, fs_hz, DRIVE_BAND_HZ), band_limit(recovered, fs_hz, DRIVE_BAND_HZ)
    return np.sqrt(np.mean((a - b) ** 2, axis=-1) / np.mean(a**2, axis=-1))


@pytest.fixture(scope="module")
def twr(tmp_path_factory):
    base = tmp_path_factory.mktemp("iterate_session")
    runner = SessionRunner(car=CAR, rig=RIG, channels=CHANNELS)
    known = broadband_drive(
        round(6.0 * runner.fs_hz),
        runner.fs_hz,
        band_hz=DRIVE_BAND_HZ,
        v_rms_m_per_s=0.05,
        ramp_s=0.7,
        seed=42,
    )
    target_run = runner.run(known, base / "target", label="target")
    result = run_iterate(
        base / "target" / "session.mcap",
        car=CAR,
        rig=RIG,
        outdir=base / "out",
        channels=CHANNELS,
        runner="session",
        options=IterateOptions(mode="time", max_iter=8, tol=0.04, gain=0.7),
    )
    return known, target_run, result


def test_time_mode_converges_within_8_iterations_to_5_percent(twr):
    _, _, result = twr
    print((result.outdir / "convergence.md").read_text())
    assert result.converged, result.reason
    assert result.exit_code == 0
    best = result.best_record()
    assert 1 <= best.iteration <= 8
    assert best.max_rms_error <= 0.05
    assert set(best.rms_error) == set(CHANNELS)


def test_plain_replay_of_the_target_is_not_good_enough(twr):
    _, _, result = twr
    replay = next(r for r in result.records if r.label == "replay")
    best = result.best_record()
    assert replay.max_rms_error > 0.05
    assert replay.max_rms_error > 1.5 * best.max_rms_error


def test_the_known_drive_is_recovered_within_10_percent(twr):
    known, target_run, result = twr
    rows = np.loadtxt(result.files["drive"], delimiter=",", skiprows=1)
    recovered = rows[:, 1:].T
    err = drive_recovery_error(
        recovered, result.drive_t0_in_target_s, known.position_m, target_run.offset_s, known.fs_hz
    )
    print("drive recovery error per wheelpan (1-20 Hz):", np.round(err, 4))
    assert np.all(err <= 0.10)


def test_outputs_are_written_and_the_drive_plays_in_rig_controller(twr):
    _, _, result = twr
    out = result.outdir
    for name in ("drive.csv", "drive_plan.yaml", "convergence.md", "convergence.json", "summary.json"):
        assert (out / name).is_file(), name
    for name in ("overlay_time.png", "overlay_psd.png"):
        assert (out / name).stat().st_size > 10_000
    table = json.loads((out / "convergence.json").read_text())
    assert [r["label"] for r in table["rows"]][:2] == ["replay", "iter_01"]
    assert set(table["rows"][0]["rms_error"]) == set(CHANNELS)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["frf"]["condition_median"] < 100
    # the controller's own loader and limit check accept the plan and its drive file
    check_plan(
        Path(summary["files"]["plan"]), car_path=CAR, rig=load_rig_file(RIG).rig, codec=Codec(load_database())
    )
