"""Benchmark a full session: bridge, car daemon, logger and controller as separate processes.

Runs a heave sweep (0.5-20 Hz, 100 mm/s) of ``--duration`` seconds (default 60) through all the
processes, as ``rig session`` starts them, then a latency probe; prints one JSON object:

* car step lateness p50/p99/max and overruns (the daemon's own absolute-deadline statistics), and
  their ratio to a baseline: the same pacer with no work, run in this process first;
* frames/s and frames lost/corrupt as the logger recorded them (its rig.stats record);
* command-to-sensor latency p50/p99 through the bus: this script, as a second controller after the
  plan, steps the FL wheelpan command by 1 mm and times the first CarWheelpanF frame that shows the
  move (includes the wait for the next 200 Hz sensor sample, up to 5 ms, and the servo's first 5 um);
* CPU % of each process over the streaming phase (from /proc/PID/stat), and the machine's steal
  time (CPU time the hypervisor gave to other guests) and load over the same phase: on a shared
  2-core VM these, not the code, often decide the tail latencies;
* with ``--live``: the logger also serves the live view (``rig logger --live``), with ``--live-client``
  to a WebSocket client in this process that subscribes to every channel (the worst case): how many
  messages it received.

* the total CPU of the four against the target (100 % of one core), and with ``--baseline`` the same
  session run first on python-can-remote's own ``RemoteServer`` as the bridge (what ``rig bus serve``
  was before its hub), back to back on the same machine: each process's CPU and the total as a ratio
  (hub run / baseline run).

Usage: ``python scripts/bench_session.py [--duration 60] [--probes 50] [--baseline]
[--live [--live-client]]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rig.can import Codec
from rig.can.bus import free_port, open_bus, port_accepts
from rig.can.options import remote_channel
from rig.controller.streamer import send_control
from rig.core.pacing import Pacer
from rig.core.protocol import SENSOR_MESSAGES, Command, new_session_key
from rig.daq.logger import read_stats

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "champcar_street.yaml"
RIG = [sys.executable, "-m", "rig"]
SENSORS = set(SENSOR_MESSAGES)
CPU_TARGET_PERCENT = 100.0
# python-can-remote's own server over a virtual bus: one server-side bus and two threads per client
BASELINE_BRIDGE = (
    "import sys; from can_remote.server import RemoteServer; "
    "RemoteServer('127.0.0.1', int(sys.argv[1]), interface='virtual', channel='rig-bridge').serve_forever()"
)


def cpu_ticks() -> tuple[int, int]:
    """(all, stolen) CPU ticks of the machine (/proc/stat): steal = time the hypervisor ran others."""
    fields = [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    return sum(fields[:8]), fields[7]


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def baseline_pacing(seconds: float) -> dict[str, float]:
    pacer = Pacer(1e-3)
    pacer.start()
    for _ in range(int(seconds * 1000)):
        pacer.wait()
    stats = pacer.stats()
    import gc

    gc.enable()
    return {"lateness_p50_s": stats.p50_s, "lateness_p99_s": stats.p99_s, "lateness_max_s": stats.max_s}


def sweep_plan(path: Path, duration_s: float) -> None:
    path.write_text(
        yaml.safe_dump(
            {
                "name": "bench_heave_sweep",
                "ramp_in_s": 2.0,
                "ramp_out_s": 1.0,
                "wheelpan": [
                    {
                        "type": "swept_sine",
                        "mode": "heave",
                        "f_start_hz": 0.5,
                        "f_stop_hz": 20.0,
                        "v_peak_m_per_s": 0.1,
                        "sweep": "log",
                        "sweep_s": max(duration_s - 4.0, 1.0),
                        "lead_s": 3.0,
                        "tail_s": 1.0,
                    }
                ],
                "aero": [{"type": "static_downforce", "total_n": 5000.0, "front_fraction": 0.45}],
            }
        )
    )


def probe_latency(channel: str, probes: int) -> list[float]:
    """Step the FL command between 0 and 1 mm; time from send to the first feedback frame that moved."""
    codec = Codec(key=new_session_key())
    bus = open_bus({"interface": "remote", "channel": channel})
    latencies: list[float] = []
    try:
        # a new command master: once the plan's controller has been silent for the heartbeat timeout
        # the car lets it go; then the interlock sequence (default rig pressurisation times) and start
        time.sleep(0.7)
        for command, wait_s in ((Command.HYDRAULICS_LOW, 0.35), (Command.HYDRAULICS_HIGH, 0.45)):
            send_control(bus, codec, command)
            time.sleep(wait_s)
        send_control(bus, codec, Command.START, mode=5, test_id=99)
        level, target, t_sent = 0.0, 0.0, None
        next_cmd = time.monotonic()
        next_beat = next_cmd
        next_step = next_cmd + 0.3
        end = next_cmd + 0.3 + probes * 0.12 + 1.0
        while time.monotonic() < end and len(latencies) < probes:
            now = time.monotonic()
            if t_sent is not None and now - t_sent > 0.1:  # no feedback seen: give this probe up
                level, t_sent = target, None
            if now >= next_step and t_sent is None:
                target = 1e-3 if target == 0.0 else 0.0
                next_step = now + 0.12
                next_cmd = now
            if now >= next_cmd:
                for c in ("FL", "FR", "RL", "RR"):
                    bus.send(
                        codec.encode(
                            f"RigWheelpanCmd{c}", {"Position": target if c == "FL" else 0.0, "Velocity": 0.0}
                        )
                    )
                bus.send(
                    codec.encode(
                        "RigAeroCmd", {"ForceFront": 0.0, "ForceRearLeft": 0.0, "ForceRearRight": 0.0}
                    )
                )
                if t_sent is None and target != level:
                    t_sent = time.monotonic()
                next_cmd += 0.005
            if now >= next_beat:
                bus.send(codec.encode("RigHeartbeat", {"State": 2}))
                next_beat += 0.1
            msg = bus.recv(timeout=0.0005)
            while msg is not None:
                got = codec.decode(msg)
                moved = (
                    got.valid and got.name == "CarWheelpanF" and abs(got.values["WheelpanFL"] - level) > 5e-6
                )
                if moved and t_sent is not None:
                    latencies.append(time.monotonic() - t_sent)
                    level, t_sent = target, None
                msg = bus.recv(timeout=0)
        send_control(bus, codec, Command.STOP)
    finally:
        bus.shutdown()
    return latencies


def live_client(port: int, counts: dict[str, int]) -> None:
    """Subscribe to every channel of the live view at ``port``; count the message data frames received
    until the server closes (Foxglove WebSocket protocol; needs the ``websockets`` package)."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    deadline = time.monotonic() + 60
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], proxy=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    with ws:
        channels: list[int] = []
        while not channels:
            frame = ws.recv(timeout=30)
            if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                channels = [c["id"] for c in json.loads(frame)["channels"]]
        subscriptions = [{"id": c, "channelId": c} for c in channels]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        counts["channels"] = len(channels)
        try:
            while True:
                if isinstance(ws.recv(), bytes):
                    counts["messages"] = counts.get("messages", 0) + 1
        except ConnectionClosed:
            pass


def run_session(
    duration_s: float, probes: int, *, baseline_bridge: bool, live: bool = False, live_client_on: bool = False
) -> dict[str, Any]:
    """One session through every process (the bridge ``rig bus serve``, or python-can-remote's
    ``RemoteServer`` with ``baseline_bridge``); its car summary, logger statistics, probe latencies,
    CPU % per process and machine load (and with ``live`` the live view's client counts)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        plan = out / "plan.yaml"
        sweep_plan(plan, duration_s)
        port = free_port()
        channel = remote_channel(port)
        bus = ["-i", "remote", "-c", channel]
        procs: dict[str, subprocess.Popen] = {}
        try:
            bridge = (
                [sys.executable, "-c", BASELINE_BRIDGE, str(port)]
                if baseline_bridge
                else [*RIG, "bus", "serve", "--host", "127.0.0.1", "--port", str(port)]
            )
            procs["bridge"] = subprocess.Popen(
                bridge, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
            )
            from rig.session import _raise_priority

            bridge_sched = _raise_priority(procs["bridge"].pid)
            while not port_accepts(port):
                time.sleep(0.05)
            procs["car"] = subprocess.Popen(
                [*RIG, "car", str(CAR), "--summary", str(out / "car.json"), *bus],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            live_port = free_port()
            live_args = ["--live", "--live-port", str(live_port)] if live else []
            live_counts: dict[str, int] = {}
            if live and live_client_on:
                threading.Thread(target=live_client, args=(live_port, live_counts), daemon=True).start()
            procs["logger"] = subprocess.Popen(
                [*RIG, "logger", "-o", str(out / "s.mcap"), *live_args, *bus],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            procs["controller"] = subprocess.Popen(
                [
                    *RIG,
                    "controller",
                    str(plan),
                    "--car",
                    str(CAR),
                    "--wait-for",
                    "car,logger",
                    "--progress",
                    "--json",
                    *bus,
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
                start_new_session=True,
            )
            _raise_priority(procs["logger"].pid, priority=5)
            assert procs["controller"].stdout is not None
            first = procs["controller"].stdout.readline()  # the first progress line: streaming started
            if not first:
                raise SystemExit("controller exited before streaming")
            t0 = time.monotonic()
            ticks0 = cpu_ticks()
            cpu0 = {name: cpu_seconds(p.pid) for name, p in procs.items()}
            cpu1 = dict(cpu0)
            last = first
            for line in procs["controller"].stdout:
                last = line
                cpu1 = {name: cpu_seconds(p.pid) for name, p in procs.items()}
            controller = json.loads(last)
            wall = time.monotonic() - t0
            ticks1 = cpu_ticks()
            steal_percent = 100.0 * (ticks1[1] - ticks0[1]) / max(ticks1[0] - ticks0[0], 1)
            procs["controller"].wait()
            cpu = {name: 100.0 * (cpu1[name] - cpu0[name]) / wall for name in procs}
            latencies = probe_latency(channel, probes)
        finally:
            for name in ("controller", "car", "logger", "bridge"):
                if name in procs and procs[name].poll() is None:
                    procs[name].send_signal(2)
                    try:
                        procs[name].wait(20)
                    except subprocess.TimeoutExpired:
                        procs[name].kill()
                        procs[name].wait()
        car = json.loads((out / "car.json").read_text())
        stats = read_stats(out / "s.mcap")
        from mcap.reader import make_reader

        with (out / "s.mcap").open("rb") as f:
            st = make_reader(f).get_summary().statistics
            span_s = (st.message_end_time - st.message_start_time) / 1e9
    return {
        "car": car,
        "stats": stats,
        "span_s": span_s,
        "controller": controller,
        "latencies": latencies,
        "cpu": cpu,
        "steal_percent": steal_percent,
        "load_average_1min": os.getloadavg()[0],
        "bridge_scheduling": bridge_sched,
        "live": live_counts if live else None,
    }


def summary(run: dict[str, Any]) -> dict[str, Any]:
    """The baseline run in brief: CPU per process and in total, car lateness, load."""
    pacing = run["car"]["pacing"]
    return {
        "cpu_percent": run["cpu"],
        "cpu_total_percent": sum(run["cpu"].values()),
        "car_lateness_max_s": pacing["lateness_max_s"],
        "car_lateness_p99_s": pacing["lateness_p99_s"],
        "car_skipped_steps": pacing["skipped_steps"],
        "plan_completed": run["controller"].get("completed"),
        "load_average_1min": run["load_average_1min"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="plan duration in seconds (default 60)")
    parser.add_argument("--probes", type=int, default=50, help="latency probes after the plan")
    parser.add_argument(
        "--baseline-s", type=float, default=5.0, help="seconds of the no-work pacing baseline"
    )
    parser.add_argument(
        "--baseline", action="store_true",
        help="first run the same session on python-can-remote's RemoteServer as the bridge; print ratios",
    )
    parser.add_argument("--live", action="store_true", help="the logger serves the live view")
    parser.add_argument("--live-client", action="store_true", help="with --live: subscribe to every channel")
    args = parser.parse_args()

    from rig.cli.procs import set_scheduling

    bench_sched = set_scheduling("auto")  # baseline and probe get what the car gets
    baseline = baseline_pacing(args.baseline_s)
    before = run_session(args.duration, args.probes, baseline_bridge=True) if args.baseline else None
    run = run_session(
        args.duration, args.probes, baseline_bridge=False, live=args.live, live_client_on=args.live_client
    )
    car, stats, span_s, controller, latencies, cpu = (
        run[k] for k in ("car", "stats", "span_s", "controller", "latencies", "cpu")
    )
    cpu_total = sum(cpu.values())
    pacing = car["pacing"]
    sensor_lost = sum(m["lost"] for n, m in stats["messages"].items() if n in SENSORS)
    lat = np.array(latencies) if latencies else np.array([np.nan])
    result = {
        "duration_s": args.duration,
        "plan_completed": controller.get("completed"),
        "car": {
            **pacing,
            "sim_minus_wall_min_s": car["sim_minus_wall_min_s"],
            "scheduling": car["scheduling"],
            "faults": car["faults"],
        },
        "baseline_no_work_pacer": baseline,
        "ratio_to_baseline": {
            k: pacing[k] / baseline[k] if baseline[k] else None
            for k in ("lateness_p50_s", "lateness_p99_s", "lateness_max_s")
        },
        "bridge_scheduling": run["bridge_scheduling"],
        "baseline_scheduling": bench_sched,
        "frames": {
            **stats["totals"],
            "per_s": stats["totals"]["frames"] / span_s if span_s else None,
            "recorded_span_s": span_s,
            # the probe is a second sender: its counters start afresh, which the logger counts as a gap
            "lost_by_message": {n: m["lost"] for n, m in stats["messages"].items() if m["lost"]},
            "sensor_frames_lost": sensor_lost,
        },
        "command_to_sensor_latency_s": {
            "p50": float(np.percentile(lat, 50)),
            "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max()),
            "probes": len(latencies),
        },
        "cpu_percent": cpu,
        "cpu_total_percent": cpu_total,
        "cpu_total_over_target": cpu_total / CPU_TARGET_PERCENT,
        "live": run["live"],
        "machine": {
            "steal_percent": run["steal_percent"],
            "load_average_1min": run["load_average_1min"],
            "cpus": os.cpu_count(),
        },
        "targets": {
            "car_p99_le_1ms": pacing["lateness_p99_s"] <= 1e-3,
            "no_step_late_beyond_5ms": pacing["lateness_max_s"] <= 5e-3,
            "zero_sensor_frames_lost": sensor_lost == 0,
            "command_to_sensor_p99_le_5ms": float(np.percentile(lat, 99)) <= 5e-3,
            "cpu_total_le_one_core": cpu_total <= CPU_TARGET_PERCENT,
        },
    }
    if before is not None:
        base = summary(before)
        result["baseline_python_can_remote_bridge"] = base
        result["cpu_ratio_to_baseline"] = {
            **{name: cpu[name] / base["cpu_percent"][name] if base["cpu_percent"][name] else None
               for name in cpu},
            "total": cpu_total / base["cpu_total_percent"] if base["cpu_total_percent"] else None,
        }
        result["car_lateness_max_ratio_to_baseline"] = (
            pacing["lateness_max_s"] / base["car_lateness_max_s"] if base["car_lateness_max_s"] else None
        )
    print(json.dumps(result, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
