"""scripts/bench_model.py and scripts/bench_sweep.py at a tiny size, so that neither can rot: each runs and
prints one JSON object with its baselines, ratios and differences."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args: str) -> dict:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), *args],
        capture_output=True, text=True, timeout=240, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_bench_model_tiny() -> None:
    out = _run("bench_model.py", "--repeat", "1", "--duration-s", "0.5")
    lin = out["linear_1khz"]
    for key in ("expm_step_loop_s", "lsim_s", "rig_s", "ratio_vs_expm_step_loop", "ratio_vs_lsim"):
        assert lin[key] > 0
    assert lin["method"] == "modal" and lin["duration_s"] == 0.5
    assert lin["max_rel_diff_vs_expm_step_loop"] < 1e-9 and lin["max_rel_diff_vs_lsim"] < 1e-8
    assert out["nonlinear_1khz"]["real_time_factor"] > 0


def test_bench_sweep_tiny() -> None:
    out = _run(
        "bench_sweep.py", "--side", "4", "--repeat", "1", "--baseline-setups", "3",
        "--time-setups-side", "2", "--duration-s", "0.1", "--workers", "1",
    )  # fmt: skip
    frf = out["frf"]
    assert frf["setups"] == 16 and frf["n_freq"] == 500 and frf["rig_methods"] == ["affine"]
    for key in ("baseline_eig_matmul_s", "rig_modal_s", "rig_s", "ratio_vs_eig_matmul"):
        assert frf[key] > 0
    assert frf["max_rel_diff_vs_eig_matmul"] < 1e-9 and frf["max_rel_diff_modal_vs_eig_matmul"] < 1e-9
    assert out["linear"]["setups"] == 16 and out["linear"]["max_rel_diff_vs_baseline"] < 1e-8
    assert out["time_domain"]["setups"] == 8 and out["time_domain"]["identical_to_serial"]
