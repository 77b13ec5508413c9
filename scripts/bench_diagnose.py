"""Benchmark: ``rig diagnose`` (read MCAP, FRFs, loop, outputs with plots) on 60 s sessions at 200 Hz.

Cases: ``linear`` (heave, pitch, roll sessions; hidden front anti-roll-bar error) and ``friction`` (heave at
two amplitudes + pitch; hidden rear friction: the non-linear path with per-session linearisation and the
time-domain re-simulation check). Prints one JSON object with where the time goes. Baseline in the same
process: one nominal-model residual evaluation over the sessions (``ratio`` = diagnosis / residual time).
"""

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

CASES = {
    "linear": ([("arb_front", [70000.0])], (("heave", 0.03), ("pitch", 0.03), ("roll", 0.06))),
    "friction": ([("friction_rear", [30.0])], (("heave", 0.015), ("heave", 0.045), ("pitch", 0.03))),
}


def main() -> None:
    car = load_car("configs/cars/fsae.yaml")
    out = {"session_s": 60.0, "fs_hz": 200.0}
    with tempfile.TemporaryDirectory() as tmp:
        for case, (hidden, sessions) in CASES.items():
            truth = with_truth(car, hidden)
            t0 = time.perf_counter()
            paths = [
                write_truth_session(
                    Path(tmp) / f"{case}_{i}.mcap", truth, k, duration_s=60.0, seed=i, velocity_rms_m_per_s=v
                )
                for i, (k, v) in enumerate(sessions)
            ]
            t_write = time.perf_counter() - t0
            result = run(paths, car, Path(tmp) / case, plots=True)
            meas = [frfs_from_session(read_session(p), car) for p in paths]
            t1 = time.perf_counter()
            residuals(State(car), meas)
            t_res = time.perf_counter() - t1
            out[case] = {
                "sessions": len(paths),
                "verdict": result["verdict"],
                "fitted": result["final_effects"],
                "write_sessions_s": round(t_write, 2),
                "timing_s": {k: round(v, 2) for k, v in result["timing_s"].items()},
                "residual_eval_s": round(t_res, 4),
                "ratio_diagnose_to_residual": round(result["timing_s"]["diagnose"] / t_res, 1),
            }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
