"""Benchmark ``rig sweep`` end to end (issue 18): the whole process, a fresh interpreter each run, for a
small and a large front x rear damping grid of the Champcar (heave input, peak heave and peak pitch, plots,
results.csv and summary.json written); prints one JSON object.

For each grid side N (N x N setups): the median wall time of ``--repeat`` runs of
``rig sweep configs/cars/champcar_street.yaml --vary front_damping=10:150:N --vary rear_damping=10:150:N
--units imperial --input heave --metrics peak_heave,peak_pitch -o DIR --json``, the sweep's own time
(``wall_s`` of its summary) and the rest (start-up, outputs, plots). The ratio is large / small; issue 18
bounds it at 3 for 100 x 100 against 10 x 10. The runs of the two sizes are interleaved, so machine load
hits them alike.

    .venv/bin/python scripts/bench_sweep_cli.py [--sides 10,100] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "champcar_street.yaml"
TARGET_RATIO = 3.0


def sweep_argv(side: int, outdir: Path) -> list[str]:
    return [
        sys.executable, "-m", "rig", "sweep", str(CAR),
        "--vary", f"front_damping=10:150:{side}", "--vary", f"rear_damping=10:150:{side}",
        "--units", "imperial", "--input", "heave", "--metrics", "peak_heave,peak_pitch",
        "-o", str(outdir), "--json",
    ]  # fmt: skip


def run_once(side: int, outdir: Path) -> tuple[float, dict]:
    """Wall time (s) of one ``rig sweep`` process and its summary."""
    t0 = time.perf_counter()
    out = subprocess.run(sweep_argv(side, outdir), capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    return wall, json.loads(out.stdout)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sides", default="10,100", help="small,large grid side (default 10,100)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per size (median kept; default 3)")
    args = parser.parse_args()
    small, large = (int(v) for v in args.sides.split(","))
    walls: dict[int, list[float]] = {small: [], large: []}
    sweeps: dict[int, list[float]] = {small: [], large: []}
    summaries: dict[int, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        run_once(small, Path(tmp) / "warm")  # byte-code and file caches
        for r in range(args.repeat):
            for side in (small, large):
                wall, summ = run_once(side, Path(tmp) / f"{side}_{r}")
                walls[side].append(wall)
                sweeps[side].append(summ["wall_s"])
                summaries[side] = summ
    sizes = {}
    for side in (small, large):
        wall, sweep = statistics.median(walls[side]), statistics.median(sweeps[side])
        sizes[f"{side}x{side}"] = {
            "setups": summaries[side]["n_setups"],
            "process_wall_s": round(wall, 3),
            "process_wall_s_runs": [round(v, 3) for v in walls[side]],
            "sweep_s": round(sweep, 3),
            "rest_s": round(wall - sweep, 3),
            "pareto_count": summaries[side]["pareto_count"],
            "files": summaries[side]["files"],
        }
    ratio = statistics.median(walls[large]) / statistics.median(walls[small])
    print(
        json.dumps(
            {
                "bench": "sweep_cli",
                "cpu_count": os.cpu_count(),
                "load_avg_1min": os.getloadavg()[0],
                "repeat": args.repeat,
                "sizes": sizes,
                "ratio_large_to_small": round(ratio, 3),
                "target_ratio": TARGET_RATIO,
                "meets_target": ratio <= TARGET_RATIO,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
