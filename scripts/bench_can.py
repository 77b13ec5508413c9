"""Benchmark the CAN layer; prints one JSON object.

* codec: our encode/decode per frame against bare cantools ``encode``/``decode_simple`` on the same
  message (the ratio is our overhead: counter, checksum, range rule, status);
* checksum: the table CRC against ``crccheck.crc.Crc8SaeJ1850`` on the same bytes;
* virtual: encode + send + receive + decode frames/s through python-can's ``virtual`` bus (one process);
* bridge ceiling: one process floods encoded frames into ``rig bus serve``, a second process receives and
  decodes them: delivered frames/s, loss, and the bridge's CPU (from /proc/<pid>/stat);
* bridge at the default DBC's schedule: the frame rate dbc/rig.dbc needs (sum of 1/cycle time),
  sent on that schedule to two receivers (the car/controller and the logger) for a few seconds: the
  bridge's CPU share of one core and frames lost.

Usage: ``python scripts/bench_can.py [--frames 20000] [--seconds 3] [--codec-calls 20000]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import timeit

from crccheck.crc import Crc8SaeJ1850

from rig.can import Codec
from rig.can.bus import free_port, open_bus, start_bridge
from rig.can.checksum import frame_checksum
from rig.can.options import remote_channel
from rig.core.procs import stop_process

RECEIVER = r"""
import json, os, sys, time
from rig.can import Codec, FrameStats
from rig.can.bus import open_bus
channel, expected, idle_s = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
codec, stats = Codec(), FrameStats()
first = last = None
with open_bus({"interface": "remote", "channel": channel}) as bus:
    print("ready", flush=True)
    while stats.total_frames + stats.total_corrupt < expected:
        frame = bus.recv(idle_s)
        if frame is None:
            break
        last = time.perf_counter()
        first = last if first is None else first
        stats.add(codec.decode(frame))
cpu = os.times()
print(json.dumps({"frames": stats.total_frames, "corrupt": stats.total_corrupt, "lost": stats.total_lost,
                  "seconds": (last - first) if first else 0.0, "cpu_s": cpu.user + cpu.system}), flush=True)
"""

SENSOR_VALUES = {"AccSprungFL": 1.5, "AccSprungFR": -2.25}


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process, from /proc/<pid>/stat (fields 14 and 15)."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _per_call_us(fn, number: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=3)) / number * 1e6


def bench_codec(number: int) -> dict:
    codec = Codec()
    message = codec.message("CarAccSprungF")
    frame = codec.encode("CarAccSprungF", SENSOR_VALUES)
    raw = bytes(frame.data)
    full = {**SENSOR_VALUES, "Counter": 0, "Checksum": 0, "SampleIdx": 0}
    ours_enc = _per_call_us(lambda: codec.encode("CarAccSprungF", SENSOR_VALUES), number)
    ours_dec = _per_call_us(lambda: codec.decode(frame), number)
    base_enc = _per_call_us(lambda: message.encode(full, strict=False), number)
    base_dec = _per_call_us(lambda: message.decode_simple(raw, decode_choices=False), number)
    table = _per_call_us(lambda: frame_checksum(0x200, raw), number)
    library = _per_call_us(lambda: Crc8SaeJ1850.calc(b"\x00\x02" + raw[1:]), number)
    return {
        "encode_us": round(ours_enc, 2), "decode_us": round(ours_dec, 2),
        "cantools_encode_us": round(base_enc, 2), "cantools_decode_us": round(base_dec, 2),
        "encode_overhead_ratio": round(ours_enc / base_enc, 2),
        "decode_overhead_ratio": round(ours_dec / base_dec, 2),
        "checksum_table_us": round(table, 2), "checksum_crccheck_us": round(library, 2),
        "checksum_speedup": round(library / table, 1),
    }


def bench_virtual(frames: int) -> dict:
    tx, rx = Codec(), Codec()
    received = 0
    with open_bus({"interface": "virtual", "channel": "bench_can"}) as a, \
            open_bus({"interface": "virtual", "channel": "bench_can"}) as b:
        start = time.perf_counter()
        for _ in range(frames // 100):
            for _ in range(100):
                a.send(tx.encode("CarAccSprungF", SENSOR_VALUES))
            for _ in range(100):
                received += rx.decode(b.recv(1.0)).valid
        seconds = time.perf_counter() - start
    return {"frames": received, "frames_per_s": round(received / seconds)}


def _receivers(channel: str, count: int, expected: int, idle_s: float) -> list[subprocess.Popen]:
    procs = [subprocess.Popen([sys.executable, "-c", RECEIVER, channel, str(expected), str(idle_s)],
                              stdout=subprocess.PIPE, text=True) for _ in range(count)]
    for proc in procs:
        assert proc.stdout.readline().strip() == "ready"
    time.sleep(0.3)
    return procs


def _results(procs: list[subprocess.Popen]) -> list[dict]:
    out = []
    for proc in procs:
        out.append(json.loads(proc.stdout.readline()))
        proc.stdout.close()
        proc.wait(30)
    return out


def bench_bridge_ceiling(bridge_pid: int, channel: str, frames: int) -> dict:
    codec = Codec()
    (receiver,) = _receivers(channel, 1, frames, 3.0)
    cpu0, t0 = _cpu_s(bridge_pid), time.perf_counter()
    with open_bus({"interface": "remote", "channel": channel}) as bus:
        for _ in range(frames):
            bus.send(codec.encode("CarAccSprungF", SENSOR_VALUES))
        send_s = time.perf_counter() - t0
        (result,) = _results([receiver])
    wall = time.perf_counter() - t0
    bridge_cpu = _cpu_s(bridge_pid) - cpu0
    return {
        "frames_sent": frames, "send_frames_per_s": round(frames / send_s),
        "delivered_frames": result["frames"],
        "delivered_frames_per_s": round(result["frames"] / result["seconds"]),
        "lost": frames - result["frames"], "bridge_cpu_percent_of_core": round(100 * bridge_cpu / wall, 1),
        "bridge_cpu_us_per_frame": round(1e6 * bridge_cpu / max(result["frames"], 1), 1),
    }


def bench_bridge_schedule(bridge_pid: int, channel: str, seconds: float) -> dict:
    """Send dbc/rig.dbc's schedule (each message every cycle time, in 5 ms ticks) to two receivers."""
    codec = Codec()
    schedule = []
    for name in codec.names:
        message = codec.message(name)
        values = {s.name: (s.minimum + s.maximum) / 2 for s in message.signals
                  if s.name not in ("Counter", "Checksum", "SampleIdx")}
        schedule.append((name, values, int(message.cycle_time)))
    tick_ms = min(cycle for _, _, cycle in schedule)
    ticks = int(seconds * 1000 / tick_ms)
    per_s = sum(1000 / cycle for _, _, cycle in schedule)
    expected = sum(1 for k in range(ticks) for _, _, cycle in schedule if (k * tick_ms) % cycle == 0)
    procs = _receivers(channel, 2, expected, 3.0)
    cpu0, t0 = _cpu_s(bridge_pid), time.perf_counter()
    late = 0.0
    with open_bus({"interface": "remote", "channel": channel}) as bus:
        deadline = t0
        for k in range(ticks):
            for name, values, cycle in schedule:
                if (k * tick_ms) % cycle == 0:
                    bus.send(codec.encode(name, values))
            deadline += tick_ms / 1000
            pause = deadline - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
            else:
                late = max(late, -pause)
        wall = time.perf_counter() - t0
        bridge_cpu = _cpu_s(bridge_pid) - cpu0
        results = _results(procs)
    return {
        "default_dbc_frames_per_s": round(per_s, 1), "seconds": round(wall, 2), "frames_sent": expected,
        "receivers": 2, "received": [r["frames"] for r in results],
        "lost": [expected - r["frames"] for r in results],
        "bridge_cpu_percent_of_core": round(100 * bridge_cpu / wall, 1),
        "receiver_cpu_percent_of_core": [round(100 * r["cpu_s"] / wall, 1) for r in results],
        "sender_max_tick_late_ms": round(1000 * late, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--codec-calls", type=int, default=20000, help="calls per codec timing (20000)")
    args = parser.parse_args()
    out = {"codec": bench_codec(args.codec_calls), "virtual": bench_virtual(args.frames)}
    port = free_port()
    bridge = start_bridge(port)
    try:
        channel = remote_channel(port)
        out["bridge_ceiling"] = bench_bridge_ceiling(bridge.pid, channel, args.frames)
        out["bridge_default_schedule"] = bench_bridge_schedule(bridge.pid, channel, args.seconds)
    finally:
        stop_process(bridge)
    need = out["bridge_default_schedule"]["default_dbc_frames_per_s"]
    out["headroom"] = {
        "default_dbc_frames_per_s": need,
        "virtual_over_need": round(out["virtual"]["frames_per_s"] / need, 1),
        "bridge_ceiling_over_need": round(out["bridge_ceiling"]["delivered_frames_per_s"] / need, 1),
        "bridge_ceiling_over_need_x2_receivers": round(
            out["bridge_ceiling"]["delivered_frames_per_s"] / (2 * need), 1),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
