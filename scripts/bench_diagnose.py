"""Benchmark: ``rig diagnose`` on 60 s sessions (heave, pitch, roll) of a car with a hidden front anti-roll-bar
error; prints one JSON object with where the time goes. Baseline in the same process: one nominal-model
residual evaluation (3 sessions), so ``ratio`` = diagnosis time / residual time."""

import json
import tempfile
import time
from pathlib import Path

from rig.analysis.reader import read_session
from rig.diagnose.effects import with_truth
from rig.diagnose.fit import State, residuals
from rig.diagnose.measure import frfs_from_session
from rig.diagnose.report import run
from rig.diagnose.synthetic import write_truth_session
from rig.model import load_car


def main() -> None:
    car = load_car("configs/cars/fsae.yaml")
    truth = with_truth(car, [("arb_front", [70000.0])])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        paths = [
            write_truth_session(Path(tmp) / f"{k}.mcap", truth, k, duration_s=60.0, seed=i)
            for i, k in enumerate(("heave", "pitch", "roll"))
        ]
        t_write = time.perf_counter() - t0
        one = time.perf_counter()
        res = run(paths[:1], car, Path(tmp) / "out1", plots=True)
        t_one = time.perf_counter() - one
        result = run(paths, car, Path(tmp) / "out", plots=True)
        meas = [frfs_from_session(read_session(p), car) for p in paths]
        t1 = time.perf_counter()
        residuals(State(car), meas)
        t_res = time.perf_counter() - t1
    print(
        json.dumps(
            {
                "sessions": 3,
                "session_s": 60.0,
                "write_sessions_s": round(t_write, 2),
                "one_session_total_s": round(t_one, 2),
                "one_session_verdict": res["verdict"],
                "three_sessions_timing_s": {k: round(v, 2) for k, v in result["timing_s"].items()},
                "verdict": result["verdict"],
                "residual_eval_s": round(t_res, 4),
                "ratio_diagnose_to_residual": round(result["timing_s"]["diagnose"] / t_res, 1),
            }
        )
    )


if __name__ == "__main__":
    main()
