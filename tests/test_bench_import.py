"""scripts/bench_import.py at a tiny size (one copy of the hammer log): it runs, both readers see every
frame, and the JSON holds each format's rates and ratio. The rates themselves are the bench's to report,
never a test's to assert."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_import_prints_rates_for_candump_and_blf() -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_import.py"), "--repeat", "1", "--runs", "1"],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    doc = json.loads(out.stdout)
    for fmt in ("log", "blf"):
        row = doc[fmt]
        assert row["frames"] == row["rig_frames"] == 18100
        assert row["rig_frames_per_s"] > 0 and row["reference_frames_per_s"] > 0
        assert abs(row["ratio"] - row["rig_frames_per_s"] / row["reference_frames_per_s"]) < 2e-3
