"""Benchmark the command line's start-up; prints one JSON object.

* help: wall time of ``rig --help`` and ``rig estop --help`` against ``python -c "import numpy"`` (the
  baseline), each a fresh interpreter, interleaved, median of ``--repeat`` runs; the ratios are what the
  brief bounds (within 1.5x);
* estop: from starting ``rig estop`` (a fresh process, ``-i remote`` on a private bridge) to its first
  ``RigControl`` frame arriving at a listener on the same bridge: median and worst of ``--repeat`` runs;
* whether asammdf is installed (the extra ``rig[mdf]``: python-can then imports it and pandas in every
  ``import can``) and the 1-minute load average, which both move the estop figure.

Usage: ``python scripts/bench_cli.py [--repeat 7]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import time

from rig.can.bus import close_bus, free_port, open_bus, start_bridge
from rig.can.control import CONTROL_ID
from rig.can.options import remote_channel
from rig.core.procs import stop_process

CASES = {
    "numpy_import": [sys.executable, "-c", "import numpy"],
    "rig_help": [sys.executable, "-m", "rig", "--help"],
    "rig_estop_help": [sys.executable, "-m", "rig", "estop", "--help"],
}


def _wall_s(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def help_times(repeat: int) -> dict[str, float]:
    """Median wall time (s) of each case, the cases interleaved so machine load hits them alike."""
    for argv in CASES.values():  # warm the file cache and the byte-code caches
        _wall_s(argv)
    runs: dict[str, list[float]] = {name: [] for name in CASES}
    for _ in range(repeat):
        for name, argv in CASES.items():
            runs[name].append(_wall_s(argv))
    return {name: statistics.median(v) for name, v in runs.items()}


def estop_latency(repeat: int) -> list[float]:
    """Seconds from starting ``rig estop`` to its first frame at a listener on the bridge."""
    port = free_port()
    bridge = start_bridge(port)
    channel = remote_channel(port)
    out = []
    try:
        listener = open_bus({"interface": "remote", "channel": channel})
        try:
            for _ in range(repeat):
                t0 = time.perf_counter()
                proc = subprocess.Popen(
                    [sys.executable, "-m", "rig", "estop", "-i", "remote", "-c", channel],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                first = None
                while first is None and time.perf_counter() - t0 < 10.0:
                    frame = listener.recv(0.5)
                    if frame is not None and frame.arbitration_id == CONTROL_ID:
                        first = time.perf_counter() - t0
                if proc.wait(10) != 0 or first is None:
                    seen = "a frame" if first is not None else "no frame"
                    raise SystemExit(f"rig estop failed: exit {proc.returncode}, {seen} seen")
                out.append(first)
                while listener.recv(0.1) is not None:  # the other two frames
                    pass
        finally:
            close_bus(listener)
    finally:
        stop_process(bridge)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="runs per case (default 7)")
    args = parser.parse_args()
    times = help_times(args.repeat)
    base = times["numpy_import"]
    latency = estop_latency(args.repeat)
    print(
        json.dumps(
            {
                "repeat": args.repeat,
                "median_wall_s": times,
                "ratio_vs_numpy_import": {
                    "rig_help": times["rig_help"] / base,
                    "rig_estop_help": times["rig_estop_help"] / base,
                },
                "estop_first_frame_s": {"median": statistics.median(latency), "max": max(latency)},
                "asammdf_installed": importlib.util.find_spec("asammdf") is not None,
                "load_average_1min": os.getloadavg()[0],
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
