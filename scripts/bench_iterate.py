"""Benchmark the in-process runner of ``rig iterate``: wall time per simulated second (one JSON object).

Baseline in the same process: the bare model stepper (:class:`rig.model.simulate.Stepper`) over the same
number of 1 kHz steps, so ``ratio_to_stepper`` is the cost of the daemon's supervisor, servo bank, sensor
bank and DBC quantisation on top of the physics. ``realtime_factor`` < 1 means faster than a real session.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from rig.iterate import InProcessRunner
from rig.iterate.twr import broadband_drive
from rig.model import build_model, load_car
from rig.model.simulate import Stepper

CAR = "configs/cars/fsae.yaml"
RIG = "configs/tests/iterate_rig.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="drive length, s (default 8)")
    seconds = parser.parse_args().seconds
    runner = InProcessRunner(car=CAR, rig=RIG, channels=("damper_fl", "damper_fr", "damper_rl", "damper_rr"))
    drive = broadband_drive(
        round(seconds * runner.fs_hz),
        runner.fs_hz,
        band_hz=(0.5, 25.0),
        v_rms_m_per_s=0.05,
        ramp_s=1.0,
        seed=0,
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        response = runner.run(drive, Path(tmp), label="bench")
        run_s = time.perf_counter() - t0
    simulated_s = seconds + runner.LEAD_S + runner.SETTLE_S
    steps = round(simulated_s * 1000)
    stepper = Stepper(build_model(load_car(CAR), "full7"), 1e-3)
    u = np.zeros(len(stepper.input_names))
    t0 = time.perf_counter()
    for _ in range(steps):
        stepper.step(u)
    stepper_s = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "bench": "iterate_inprocess_runner",
                "simulated_s": simulated_s,
                "run_wall_s": round(run_s, 3),
                "realtime_factor": round(run_s / simulated_s, 3),
                "stepper_wall_s": round(stepper_s, 3),
                "ratio_to_stepper": round(run_s / stepper_s, 2),
                "playback_error": round(response.info["playback_error"], 5),
            }
        )
    )


if __name__ == "__main__":
    main()
