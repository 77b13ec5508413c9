"""Benchmark the car's command path against random frames and a flood (issue 17, part 5); prints JSON.

* ``random_pass``: random frames on the ids of the car's command path (the four wheelpan commands, the aero
  command, RigHeartbeat, RigControl, RigGuard), random length 0..8 and random data, fed to an in-process
  car daemon whose master streams between them (one frame of each of its messages per ``--ratio`` random
  frames). ``old_check_passed``: random frames that pass the check before issue 17 (DBC length + frame
  CRC-8; the issue's 1 in 2,300). ``effects``: what the car did with the rest, per message and action
  (``wheelpan``/``aero``: a command obeyed, ``heartbeat``, ``control``: a RigControl request acted on,
  e-stops included, since anyone may e-stop; ``guard``: a RigGuard state taken; ``trip``: a fault, e.g. a
  random command that passed the keyed CRC and the counter but lies beyond the limits); ``acted_on``
  counts every effect but trips. After a fault the car is reset and restarted through the bus.
* ``flood`` (``--flood-s`` > 0): the real processes over the loopback bridge: ``rig car`` with a session
  key, ``rig controller`` streaming the smoke plan under that key, and a second python-can client
  sending random 11-bit ids at ``--rate`` frames/s; reports the controller's result, the car's faults,
  rejections and peak unknown frames per second, and the rate the flooder achieved.

Usage: ``python scripts/bench_flood.py [--frames 200000] [--flood-s 0|6] [--rate 20000]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np

from rig.can import Codec, load_database
from rig.can.checksum import frame_checksum
from rig.car.daemon import CarDaemon
from rig.controller.streamer import send_control
from rig.core.protocol import (
    AERO_COMMAND,
    AERO_SIGNALS,
    CONTROL,
    GUARD,
    HEARTBEAT,
    WHEELPAN_COMMANDS,
    Command,
    State,
)
from rig.core.rigspec import RigSpec
from rig.model import load_car

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "champcar_street.yaml"
SMOKE = ROOT / "configs" / "tests" / "smoke.yaml"
RIG = [sys.executable, "-m", "rig"]
KEY = 0x5A17


def random_pass(frames: int, ratio: int, seed: int) -> dict[str, object]:
    db = load_database()
    channel = "bench_flood"
    car_bus = can.Bus(interface="virtual", channel=channel)
    tx = can.Bus(interface="virtual", channel=channel)
    rig = RigSpec(hydraulics_low_s=0, hydraulics_high_s=0)
    daemon = CarDaemon(load_car(CAR), car_bus, Codec(db), rig=rig, session_key=KEY)
    master = Codec(db, key=KEY)
    sup = daemon.supervisor
    acted: Counter[str] = Counter()
    for name in ("wheelpan", "aero", "heartbeat", "control", "trip"):
        setattr(sup, name, _counting(getattr(sup, name), name, acted))
    daemon._guard = _counting(daemon._guard, "guard", acted)

    guard = Codec(db)

    def start() -> None:
        for _ in range(2):  # twice: re-synchronises the guard's counter after a random guard frame
            tx.send(guard.encode(GUARD, {"Closed": 1}))
        for command in (Command.RESET, Command.HYDRAULICS_LOW, Command.HYDRAULICS_HIGH, Command.START):
            send_control(tx, master, command)
            daemon._receive(0.0)
            daemon.step(0, publish=False)
        assert sup.state == State.RUNNING, (sup.state, sup.faults[-1:])

    start()
    names = (*WHEELPAN_COMMANDS, AERO_COMMAND, HEARTBEAT, CONTROL, GUARD)
    specs = [db.get_message_by_name(n) for n in names]
    rng = np.random.default_rng(seed)
    old_pass = 0
    effects: Counter[str] = Counter()
    for i in range(frames):
        if i % ratio == 0:
            for name in WHEELPAN_COMMANDS:
                tx.send(master.encode(name, {"Position": 0.0, "Velocity": 0.0}))
            tx.send(master.encode(AERO_COMMAND, dict.fromkeys(AERO_SIGNALS, 0.0)))
            tx.send(master.encode(HEARTBEAT, {"State": 2}))
            daemon._receive(0.0)
        spec = specs[int(rng.integers(len(specs)))]
        data = rng.integers(0, 256, int(rng.integers(0, 9)), dtype=np.uint8).tobytes()
        if len(data) == spec.length and data[0] == frame_checksum(spec.frame_id, data, 0):
            old_pass += 1
        acted.clear()
        tx.send(can.Message(arbitration_id=spec.frame_id, is_extended_id=False, data=data))
        daemon._receive(0.0)
        for what, n in acted.items():
            effects[f"{spec.name}:{what}"] += n
        if sup.state != State.RUNNING:
            start()
    daemon.tx.close()
    tx.shutdown()
    car_bus.shutdown()
    obeyed = sum(n for key, n in effects.items() if not key.endswith(":trip"))
    return {
        "frames": frames,
        "old_check_passed": old_pass,
        "old_one_in": round(frames / old_pass) if old_pass else None,
        "acted_on": obeyed,
        "acted_on_one_in": round(frames / obeyed) if obeyed else None,
        "effects": dict(sorted(effects.items())),
        "rejected": daemon.guard.counts.to_json(),
    }


def _counting(method: Callable[..., object], name: str, tally: Counter[str]) -> Callable[..., object]:
    def wrapper(*args: object, **kwargs: object) -> object:
        tally[name] += 1
        return method(*args, **kwargs)

    return wrapper


def flood(seconds: float, rate: float) -> dict[str, object]:
    from rig.can.bus import free_port, open_bus, port_accepts, start_bridge
    from rig.can.options import remote_channel
    from rig.core.procs import stop_process

    port = free_port()
    bridge = start_bridge(port)
    channel = remote_channel(port)
    out: dict[str, object] = {"rate_asked": rate}
    with tempfile.TemporaryDirectory() as tmp:
        summary = Path(tmp) / "car.json"
        bus_args = ["-i", "remote", "-c", channel]
        car = subprocess.Popen([*RIG, "car", str(CAR), "--session-key", str(KEY), "--summary", str(summary),
                                *bus_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            while not port_accepts(port):
                time.sleep(0.05)
            flooder = open_bus({"interface": "remote", "channel": channel})
            controller = subprocess.Popen(
                [*RIG, "controller", str(SMOKE), "--car", str(CAR), "--session-key", str(KEY),
                 "--wait-for", "car", "--json", *bus_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True)
            rng = np.random.default_rng(5)
            sent, start = 0, time.monotonic()
            while controller.poll() is None and time.monotonic() - start < seconds + 60:
                due = int((time.monotonic() - start) * rate)
                while sent < due:
                    fid = int(rng.integers(0x300, 0x700))  # ids no rig database defines
                    flooder.send(can.Message(arbitration_id=fid, is_extended_id=False, data=bytes(8)))
                    sent += 1
                time.sleep(0.001)
            out["rate_sent"] = sent / (time.monotonic() - start)
            stdout, stderr = controller.communicate(timeout=30)
            flooder.shutdown()
            out["controller_exit"] = controller.returncode
            last = stdout.strip().splitlines()[-1] if stdout.strip() else ""
            out["controller"] = json.loads(last) if last else stderr[-300:]
        finally:
            stop_process(car)
            stop_process(bridge)
        data = json.loads(summary.read_text()) if summary.exists() else {}
        out["car_faults"] = data.get("faults")
        out["car_rejections"] = data.get("rejections")
        out["car_unknown_per_s_max"] = data.get("unknown_per_s_max")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200000, help="random frames for random_pass")
    parser.add_argument("--ratio", type=int, default=5, help="random frames per master cycle")
    parser.add_argument("--flood-s", type=float, default=0.0, help="also run the live flood (needs ~1 min)")
    parser.add_argument("--rate", type=float, default=20000.0, help="flood frames/s")
    parser.add_argument("--seed", type=int, default=17)
    args = parser.parse_args()
    result: dict[str, object] = {"random_pass": random_pass(args.frames, args.ratio, args.seed)}
    if args.flood_s > 0:
        result["flood"] = flood(args.flood_s, args.rate)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
