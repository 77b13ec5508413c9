"""Every scripts/bench_*.py runs at a tiny size and prints one JSON object holding the keys its readers quote
(issue 18: no bench may rot). Each runs as its own process from the repository root; what the numbers are is
the bench's to report, never a test's to assert; only where a fast path has a baseline, that the two agree
(AGREES). scripts/bench_import.py has its own test
(tests/test_bench_import.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OWN_TEST = {"bench_import.py"}

# script: (tiny arguments, {top-level key: keys inside it, or () for any value})
BENCHES: dict[str, tuple[list[str], dict[str, tuple[str, ...]]]] = {
    "bench_analysis.py": (
        ["--minutes", "0.1", "--session", "{tmp}/session.mcap", "--baseline-records", "2000"],
        {"total_s": (), "peak_rss_mb": (), "frames_decoded": (), "read_speedup_vs_baseline": ()},
    ),
    "bench_can.py": (
        ["--frames", "500", "--seconds", "0.3", "--codec-calls", "200"],
        {
            "codec": ("encode_overhead_ratio", "decode_overhead_ratio"),
            "virtual": ("frames_per_s",),
            "bridge_ceiling": ("delivered_frames_per_s", "bridge_cpu_percent_of_core"),
            "bridge_default_schedule": ("bridge_cpu_percent_of_core", "lost"),
            "headroom": ("bridge_ceiling_over_need",),
        },
    ),
    "bench_cli.py": (
        ["--repeat", "1"],
        {
            "median_wall_s": ("rig_help", "numpy_import"),
            "ratio_vs_numpy_import": ("rig_help",),
            "estop_first_frame_s": ("median", "max"),
        },
    ),
    "bench_diagnose.py": (
        ["--session-s", "8", "--cases", "linear"],
        {"linear": ("timing_s", "verdict", "ratio_diagnose_to_residual", "profile_s")},
    ),
    "bench_flood.py": (["--frames", "3000"], {"random_pass": ()}),
    "bench_iterate.py": (["--seconds", "1"], {"realtime_factor": (), "ratio_to_stepper": ()}),
    "bench_model.py": (
        ["--repeat", "1", "--duration-s", "0.5"],
        {
            "linear_1khz": (
                "expm_step_loop_s",
                "lsim_s",
                "rig_s",
                "ratio_vs_expm_step_loop",
                "ratio_vs_lsim",
                "max_rel_diff_vs_expm_step_loop",
                "max_rel_diff_vs_lsim",
            ),
            "nonlinear_1khz": ("real_time_factor",),
        },
    ),
    "bench_session.py": (
        ["--duration", "3", "--probes", "3", "--baseline-s", "0.5"],
        {
            "car": ("lateness_p99_s",),
            "cpu_percent": ("bridge", "car", "logger", "controller"),
            "frames": ("per_s",),
            "command_to_sensor_latency_s": ("p99",),
            "ratio_to_baseline": (),
        },
    ),
    "bench_sweep.py": (
        [
            "--linear-side",
            "4",
            "--repeat",
            "1",
            "--baseline-setups",
            "3",
            "--time-setups-side",
            "2",
            "--duration-s",
            "0.1",
            "--workers",
            "1",
        ],
        {
            "frf": (
                "baseline_eig_matmul_s",
                "rig_modal_s",
                "rig_s",
                "ratio_vs_eig_matmul",
                "max_rel_diff_vs_eig_matmul",
                "max_rel_diff_modal_vs_eig_matmul",
            ),
            "linear": ("sweep_s", "speedup_vs_solve_loop", "max_rel_diff_vs_baseline"),
            "time_domain": (
                "serial_s",
                "serial_blas_threads",
                "serial_cpu_s",
                "dask_worker_cpu_s",
                "dask_s",
                "speedup_on_dask",
                "speedup_on_dask_with_cluster_start",
                "identical_to_serial",
            ),
        },
    ),
    "bench_sweep_cli.py": (
        ["--sides", "3,5", "--repeat", "1"],
        {"sizes": ("3x3", "5x5"), "ratio_large_to_small": (), "meets_target": ()},
    ),
    "bench_track.py": (
        ["--repeat", "1", "--manoeuvre", "configs/manoeuvres/constant_radius.yaml"],
        {
            "realtime_factor": (),
            "baseline_stepper_only": ("realtime_factor",),
            "coupled_over_stepper_cost": (),
        },
    ),
}


# script: what its fast path must agree with its baseline on (correctness, never speed)
AGREES: dict[str, tuple[tuple[str, str, float], ...]] = {
    "bench_model.py": (
        ("linear_1khz", "max_rel_diff_vs_expm_step_loop", 1e-9),
        ("linear_1khz", "max_rel_diff_vs_lsim", 1e-8),
    ),
    "bench_sweep.py": (
        ("frf", "max_rel_diff_vs_eig_matmul", 1e-9),
        ("frf", "max_rel_diff_modal_vs_eig_matmul", 1e-9),
        ("linear", "max_rel_diff_vs_baseline", 1e-8),
    ),
}


def test_every_bench_script_is_run_by_a_test() -> None:
    scripts = {p.name for p in (ROOT / "scripts").glob("bench_*.py")}
    assert scripts == set(BENCHES) | OWN_TEST


@pytest.mark.parametrize("script", sorted(BENCHES))
def test_bench_runs_tiny_and_prints_its_json(script: str, tmp_path: Path) -> None:
    args, keys = BENCHES[script]
    argv = [sys.executable, str(ROOT / "scripts" / script), *(a.format(tmp=tmp_path) for a in args)]
    out = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads(out.stdout)
    for key, inner in keys.items():
        assert key in doc, (key, sorted(doc))
        for k in inner:
            assert k in doc[key], (key, k, sorted(doc[key]))
    for key, k, bound in AGREES.get(script, ()):
        assert doc[key][k] < bound, (key, k, doc[key][k])
