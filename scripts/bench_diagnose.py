"""Benchmark: ``rig diagnose`` (rig.diagnose.diagnose_sessions: read MCAP, FRFs, loop, outputs with plots) on
60 s sessions at 200 Hz against issue 7's target (a 60 s session diagnosed in <= 60 s on this 2-core machine).

Cases: ``linear`` (heave, pitch, roll sessions; hidden front anti-roll-bar error), ``friction`` (heave at two
amplitudes + pitch; hidden rear friction: the non-linear path with per-session linearisation and the
time-domain re-simulation check) and ``road`` (one 60 s ISO 8608 class B random road, configs/tests/
random_road.yaml's road with the rear replaying the front; hidden rear anti-roll bar: the reduced-rank
multi-input path). Prints one JSON object: per case the stages of the run (``timing_s``: read, frf,
diagnose, outputs, total), per 60 s session, and where the diagnosis and output time goes (``profile_s``:
cumulative seconds of the main functions in a second, cProfiled run, profiler overhead included).
Baseline in the same process: one nominal-model residual evaluation over the sessions
(``ratio`` = diagnosis / residual time).

Usage: ``python scripts/bench_diagnose.py [--session-s 60] [--cases linear,friction,road]`` (run from the
repository root).
"""

import argparse
import cProfile
import json
import pstats
import tempfile
import time
from pathlib import Path

from rig.analysis.reader import read_session
from rig.diagnose import diagnose_sessions
from rig.diagnose.effects import with_truth
from rig.diagnose.fit import State, residuals
from rig.diagnose.measure import frfs_from_session
from rig.diagnose.synthetic import road_inputs, write_truth_session
from rig.model import load_car

SESSION_S = 60.0
TARGET_S_PER_SESSION = 60.0
CASES = {
    "linear": ([("arb_front", [70000.0])], (("heave", 0.03), ("pitch", 0.03), ("roll", 0.06))),
    "friction": ([("friction_rear", [30.0])], (("heave", 0.015), ("heave", 0.045), ("pitch", 0.03))),
    "road": ([("arb_rear", [45000.0])], (("road", 0.0),)),
}
PROFILED = {
    ("rig/analysis/reader.py", "read_session"): "read",
    ("rig/diagnose/measure.py", "frfs_from_signals"): "frf",
    ("rig/diagnose/fit.py", "step"): "diagnose: hypothesise/fit/rank steps",
    ("rig/diagnose/fit.py", "revisit"): "diagnose: revisit",
    ("rig/diagnose/fit.py", "localise"): "diagnose: localise",
    ("rig/diagnose/fit.py", "modal_comparison"): "diagnose: modal comparison",
    ("rig/diagnose/fit.py", "resimulated_gaps"): "diagnose: time-domain re-simulation",
    ("rig/diagnose/report.py", "plot_overlays"): "outputs: overlay plots",
}


def road_session(path: Path, truth, car, session_s: float) -> Path:
    """A random-road session (rig.controller.plans road rendered at the 1 kHz physics step)."""
    inputs = road_inputs(car, duration_s=session_s, seed=8608)
    return write_truth_session(path, truth, "road", inputs=inputs, seed=1)


def profile(paths: list[Path], car, outdir: Path) -> dict[str, float]:
    """Cumulative seconds per stage (PROFILED) of a cProfiled run; outermost calls only (the FRFs of the
    time-domain re-simulation count there)."""
    prof = cProfile.Profile()
    prof.enable()
    diagnose_sessions(paths, car, outdir, plots=True)
    prof.disable()
    stats = pstats.Stats(prof).stats
    out = dict.fromkeys(PROFILED.values(), 0.0)
    for (path, _, name), (_, _, _, _, callers) in stats.items():
        key = next((k for k in PROFILED if path.endswith(k[0]) and name == k[1]), None)
        if key:
            out[PROFILED[key]] += sum(
                edge[3] for c, edge in callers.items() if c[2] not in (name, "resimulate", "resimulated_gaps")
            )
    return {k: round(v, 2) for k, v in out.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--session-s", type=float, default=SESSION_S, help="session length, s (default 60)")
    parser.add_argument("--cases", default=",".join(CASES), help=f"comma-separated of {', '.join(CASES)}")
    args = parser.parse_args()
    cases = args.cases.split(",")
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        parser.error(f"--cases: unknown {', '.join(unknown)} (known: {', '.join(CASES)})")
    car = load_car("configs/cars/fsae.yaml")
    out = {"session_s": args.session_s, "fs_hz": 200.0, "target_s_per_session": TARGET_S_PER_SESSION}
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            hidden, sessions = CASES[case]
            truth = with_truth(car, hidden)
            t0 = time.perf_counter()
            paths = [
                road_session(Path(tmp) / f"{case}_{i}.mcap", truth, car, args.session_s)
                if kind == "road"
                else write_truth_session(
                    Path(tmp) / f"{case}_{i}.mcap",
                    truth,
                    kind,
                    duration_s=args.session_s,
                    seed=i,
                    velocity_rms_m_per_s=v,
                )
                for i, (kind, v) in enumerate(sessions)
            ]
            t_write = time.perf_counter() - t0
            result = diagnose_sessions(paths, car, Path(tmp) / case, plots=True)
            meas = [frfs_from_session(read_session(p), car) for p in paths]
            t1 = time.perf_counter()
            residuals(State(car), meas)
            t_res = time.perf_counter() - t1
            total = result.timing_s["total"]
            out[case] = {
                "sessions": len(paths),
                "route": result.route,
                "multi_input": [list(m.inputs) for m in meas],
                "verdict": result.verdict,
                "fitted": result.to_json()["final_effects"],
                "write_sessions_s": round(t_write, 2),
                "timing_s": {k: round(v, 2) for k, v in result.timing_s.items()},
                "total_s_per_session": round(total / len(paths), 2),
                "within_target": total / len(paths) <= TARGET_S_PER_SESSION,
                "profile_s": profile(paths, car, Path(tmp) / f"{case}_profiled"),
                "residual_eval_s": round(t_res, 4),
                "ratio_diagnose_to_residual": round(result.timing_s["diagnose"] / t_res, 1),
            }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
