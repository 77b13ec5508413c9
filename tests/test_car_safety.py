"""Command integrity, limits, interlocks and flood on the car daemon (issue 17): every injection comes from
a second python-can client on the bus the in-process daemon reads (a virtual bus), the daemon stepped by
hand."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np
import pytest

from rig.can import Codec, load_database
from rig.can.checksum import frame_checksum
from rig.can.codec import Status
from rig.can.control import CONTROL_ID, control_payload
from rig.car.actuators import ServoBank
from rig.car.daemon import CarDaemon, DaemonSummary
from rig.cli.procs import command_path_report
from rig.controller.plans import load_plan
from rig.controller.streamer import Streamer, send_control
from rig.core.procs import stop_process
from rig.core.protocol import ACK_CODE, AERO_SIGNALS, WHEELPAN_COMMANDS, Command, Fault, Hydraulics, State
from rig.core.rigspec import RigSpec
from rig.model import load_car
from tests.test_procs_daemon import CHAMPCAR, SMOKE

ROOT = Path(__file__).resolve().parents[1]
DB = load_database()
KEY = 0x2B1D
OTHER = 0x7E11
DT = 1e-3
_channels = itertools.count()


class Client:
    """A python-can client of the bus: a codec under its own key; ``preserve`` keeps the timestamps it
    gives its frames (a replay of old captured frames)."""

    def __init__(self, channel: str, key: int = 0, *, preserve: bool = False) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=preserve)
        self.codec = Codec(DB, key=key)

    def control(self, command: Command) -> None:
        send_control(self.bus, self.codec, command)

    def commands(self, position_m: float = 0.0, velocity: float = 0.0, force_n: float = 0.0) -> None:
        for name in WHEELPAN_COMMANDS:
            self.bus.send(self.codec.encode(name, {"Position": position_m, "Velocity": velocity}))
        self.bus.send(self.codec.encode("RigAeroCmd", dict.fromkeys(AERO_SIGNALS, force_n)))
        self.bus.send(self.codec.encode("RigHeartbeat", {"State": int(State.RUNNING)}))

    def forged(self, name: str, values: dict, *, counter: int, key: int, timestamp: float | None = None):
        """A frame of ``name`` with the given counter, valid under ``key`` (a captured or crafted frame)."""
        msg = self.codec.encode(name, values)
        data = bytearray(msg.data)
        data[1] = (data[1] & 0xF0) | counter
        data[0] = frame_checksum(msg.arbitration_id, data, 0, key=key)
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, data=bytes(data),
                           timestamp=msg.timestamp if timestamp is None else timestamp)

    def close(self) -> None:
        self.bus.shutdown()


class Bench:
    """The car daemon on its own bus, the master (``rig session``'s key) and a second client."""

    def __init__(self, *, key: int | None = KEY, rig: RigSpec | None = None) -> None:
        self.channel = f"test_car_safety_{next(_channels)}"
        self.rig = rig or RigSpec(hydraulics_low_s=0.01, hydraulics_high_s=0.01)
        self.car_bus = can.Bus(interface="virtual", channel=self.channel)
        self.daemon = CarDaemon(load_car(CHAMPCAR), self.car_bus, Codec(DB), rig=self.rig, session_key=key)
        self.master = Client(self.channel, KEY)
        self.intruder = Client(self.channel, OTHER, preserve=True)
        self.k = 0

    @property
    def sup(self):
        return self.daemon.supervisor

    def run(self, steps: int, *, publish: bool = False, each=None) -> None:
        for _ in range(steps):
            if each is not None:
                each(self.k)
            self.daemon._receive(self.k * DT)
            self.daemon.step(self.k, publish=publish)
            self.k += 1

    def start(self, client: Client | None = None) -> None:
        """The controller's interlock sequence and start, as :meth:`Streamer.pressurise` drives it."""
        client = client or self.master
        client.control(Command.HYDRAULICS_LOW)
        self.run(20)
        client.control(Command.HYDRAULICS_HIGH)
        self.run(20)
        client.control(Command.START)
        self.run(1)

    def close(self) -> None:
        self.daemon.tx.close()
        self.master.close()
        self.intruder.close()
        self.car_bus.shutdown()


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


def test_master_starts_only_after_the_interlock_sequence(bench):
    bench.master.control(Command.START)  # hydraulics off: refused
    bench.run(5)
    assert bench.sup.state == State.IDLE and bench.daemon.guard.counts.refused_control == 1
    bench.master.control(Command.HYDRAULICS_HIGH)  # out of sequence: refused
    bench.run(5)
    assert bench.daemon.interlocks.stage == Hydraulics.OFF and bench.daemon.guard.counts.refused_control == 2
    bench.start()
    assert bench.sup.state == State.RUNNING and bench.daemon.interlocks.stage == Hydraulics.HIGH
    bench.master.commands(0.01, 0.0)
    bench.run(5)
    assert bench.sup.pos[0] == pytest.approx(0.01, abs=5e-6)


def test_guard_open_refuses_start_and_trips_a_running_rig_to_hold(bench):
    codec = Codec(DB)
    bench.intruder.bus.send(codec.encode("RigGuard", {"Closed": 0}))
    bench.start()
    assert bench.sup.state == State.IDLE and bench.daemon.interlocks.stage == Hydraulics.OFF
    bench.intruder.bus.send(codec.encode("RigGuard", {"Closed": 1}))
    bench.run(1)
    bench.start()
    assert bench.sup.state == State.RUNNING
    bench.intruder.bus.send(codec.encode("RigGuard", {"Closed": 0}))
    bench.run(2)
    assert bench.sup.state == State.FAULT and bench.sup.fault is Fault.GUARD and bench.sup.holding
    assert bench.daemon.interlocks.stage == Hydraulics.OFF


def test_stale_repeated_and_out_of_order_commands_are_rejected_and_counted(bench):
    """Replayed master frames (valid CRC under the master's key) that would move FL to 30 mm."""
    bench.start()
    sent = []
    for _ in range(3):
        bench.master.commands(0.001)
        sent.append(bench.master.codec._tx_counter["RigWheelpanCmdFL"])
        bench.run(5)
    last = (sent[-1] - 1) % 16  # counter of the last FL frame the master sent
    name, values = "RigWheelpanCmdFL", {"Position": 0.03, "Velocity": 0.0}
    counts = bench.daemon.guard.counts
    bench.intruder.bus.send(bench.intruder.forged(name, values, counter=last, key=KEY))  # repeated
    bench.run(1)
    assert counts.repeated == 1 and bench.sup.pos[0] == pytest.approx(0.001, abs=5e-6)
    bench.intruder.bus.send(bench.intruder.forged(name, values, counter=(last - 2) % 16, key=KEY))  # older
    bench.run(1)
    assert counts.out_of_order == 1 and bench.sup.pos[0] == pytest.approx(0.001, abs=5e-6)
    # the next counter, but captured long ago (its bus timestamp kept: preserve_timestamps)
    old = bench.intruder.forged(name, values, counter=(last + 1) % 16, key=KEY, timestamp=1.0)
    bench.intruder.bus.send(old)
    bench.run(1)
    assert counts.stale == 1 and bench.sup.pos[0] == pytest.approx(0.001, abs=5e-6)
    bench.master.commands(0.002)  # the master's stream goes on: its next frame is obeyed
    bench.run(5)
    assert bench.sup.pos[0] == pytest.approx(0.002, abs=5e-6)
    assert (counts.repeated, counts.out_of_order, counts.stale, counts.bad_crc) == (1, 1, 1, 0)
    assert bench.sup.state == State.RUNNING and not bench.sup.faults


def test_one_lost_frame_costs_one_frame_not_the_stream(bench):
    bench.start()
    bench.master.commands(0.001)
    bench.run(5)
    bench.master.codec.encode("RigWheelpanCmdFL", {"Position": 0.0, "Velocity": 0.0})  # lost on the way
    bench.master.commands(0.002)
    bench.run(5)
    assert bench.daemon.guard.counts.out_of_order == 1 and bench.sup.pos[0] == pytest.approx(0.001, abs=5e-6)
    bench.master.commands(0.003)
    bench.run(5)
    assert bench.sup.pos[0] == pytest.approx(0.003, abs=5e-6)


def test_commands_under_a_foreign_key_are_rejected(bench):
    """Without the key the intruder's frames fail the CRC; once its key is announced by an acknowledged
    request (a second controller's interlock sequence), its valid frames are a second master: fault,
    hold. A key in a RigControl none frame (what a random frame passing its CRC-8 looks like) is not an
    announcement."""
    bench.start()
    bench.master.commands(0.001)
    bench.run(5)
    for _ in range(10):
        bench.intruder.commands(0.03)
        bench.run(5)
    counts = bench.daemon.guard.counts
    assert counts.bad_crc == 60 and counts.foreign == 0
    assert bench.sup.state == State.RUNNING and bench.sup.pos[0] == pytest.approx(0.001, abs=5e-6)
    bench.intruder.control(Command.NONE)
    bench.intruder.commands(0.03)
    bench.run(2)
    assert counts.bad_crc == 66 and counts.foreign == 0 and bench.sup.state == State.RUNNING
    bench.intruder.control(Command.HYDRAULICS_LOW)  # refused while running, and announces its key
    bench.intruder.commands(0.03)
    bench.run(2)
    assert counts.foreign == 6 and counts.refused_control == 1
    assert bench.sup.state == State.FAULT and bench.sup.fault is Fault.SECOND_MASTER and bench.sup.holding
    assert "valid under key 0x7E11" in bench.sup.faults[0].detail
    assert max(abs(x) for x in bench.daemon.physics.wheelpans.value) < 0.002


def test_second_master_start_while_running_brings_the_car_to_hold(bench):
    """A second controller's START (its own key, acknowledged) while the master streams a sine: fault,
    each pan decelerates within the rig's acceleration limit to standstill, its STOP is refused."""
    bench.start()
    w = 2 * np.pi * 2.0
    bench.run(400, each=lambda k: k % 5 or bench.master.commands(0.01 * np.sin(w * k * DT),
                                                                   0.01 * w * np.cos(w * k * DT)))
    bench.intruder.control(Command.START)
    bench.run(1)
    sup = bench.sup
    assert sup.state == State.FAULT and sup.fault is Fault.SECOND_MASTER and sup.holding
    assert sup.faults[0].detail == "START from key 0x7E11 while running"
    pos = []
    for _ in range(300):
        bench.run(1)
        pos.append(sup.pos_cmd[0])
    vel = np.diff(pos) / DT
    acc = np.diff(vel) / DT
    assert np.abs(acc).max() <= bench.rig.wheelpan.acceleration_m_per_s2 * 1.001
    assert abs(vel[-1]) < 1e-9 and abs(pos[-1]) > 1e-3  # held where it stopped, not sent to neutral
    bench.intruder.control(Command.STOP)
    bench.run(5)
    assert sup.holding and bench.daemon.guard.counts.refused_control >= 2
    bench.master.control(Command.STOP)  # the master's stop ramps the held pans to neutral
    bench.run(700)
    assert not sup.holding and abs(sup.pos_cmd[0]) < 1e-9


def test_anyone_may_estop_only_the_master_resets_with_an_acknowledgement(bench):
    bench.start()
    anyone = can.Message(arbitration_id=CONTROL_ID, is_extended_id=False, data=control_payload(Command.ESTOP))
    bench.intruder.bus.send(anyone)  # `rig estop` without a key
    bench.run(2)
    sup, counts = bench.sup, bench.daemon.guard.counts
    assert sup.state == State.ESTOP and sup.estop_latched
    assert bench.daemon.interlocks.stage == Hydraulics.OFF  # the e-stop chain drops the hydraulics
    for key, ack in ((0, 0), (0, ACK_CODE), (OTHER, ACK_CODE), (KEY, 0)):
        frame = control_payload(Command.RESET, key=key, ack=ack)
        bench.intruder.bus.send(can.Message(arbitration_id=CONTROL_ID, is_extended_id=False, data=frame))
        bench.run(2)
        assert sup.estop_latched
    assert counts.refused_control == 4
    bench.intruder.control(Command.START)  # a foreign start after the refused resets: nothing moves
    bench.run(2)
    assert sup.state == State.ESTOP and counts.refused_control == 5
    frame = control_payload(Command.RESET, key=KEY, ack=ACK_CODE)
    bench.intruder.bus.send(can.Message(arbitration_id=CONTROL_ID, is_extended_id=False, data=frame))
    bench.run(2)
    assert not sup.estop_latched and sup.state == State.STOPPED
    bench.master.control(Command.START)  # the hydraulics must be brought up again first
    bench.run(2)
    assert sup.state == State.STOPPED
    bench.start()
    assert sup.state == State.RUNNING


def test_an_absurd_command_is_a_fault_and_hold_not_a_clamp(bench):
    """0.164 m against the 0.05 m stroke from the master itself: rejected, command_limit, hold at the
    pans' position; the controller's listener names the fault from CarSafety."""
    controller_bus = can.Bus(interface="virtual", channel=bench.channel)
    try:
        bench.start()
        bench.run(5, publish=True)
        bench.master.commands(0.164, 0.0)
        bench.run(300, publish=True)
        sup = bench.sup
        assert sup.state == State.FAULT and sup.fault is Fault.COMMAND_LIMIT and sup.holding
        assert sup.faults[0].detail == "fl position 0.1638 m beyond the stroke +-0.05 m"
        assert max(abs(x) for x in bench.daemon.physics.wheelpans.value) < 1e-6  # never left neutral
        bench.daemon.tx.flush()
        traj = load_plan(SMOKE).render(200.0)
        streamer = Streamer(controller_bus, Codec(DB, key=KEY), load_plan(SMOKE), traj)
        streamer.t_start = 0.0  # a stream started long before these frames
        assert streamer._listen() == "car fault: command_limit"
    finally:
        controller_bus.shutdown()


def test_velocity_and_following_error_limits_trip_to_hold(bench):
    bench.start()
    bench.master.commands(0.0, 1.2)  # beyond the 1 m/s velocity limit
    bench.run(2)
    assert bench.sup.fault is Fault.COMMAND_LIMIT and "velocity 1.200 m/s" in bench.sup.faults[0].detail
    other = Bench()
    try:
        other.start()
        other.master.commands(0.012, 0.0)  # within the stroke, but a 12 mm step in one frame
        other.run(20)
        assert other.sup.fault is Fault.FOLLOWING_ERROR and other.sup.holding
        assert "from its command (limit 10 mm)" in other.sup.faults[0].detail
    finally:
        other.close()


def test_end_stop_cushion_decelerates_boundedly():
    """A pan driven at full speed into its end stops inside the cushion with a deceleration of at most
    about 2 v^2 / (2 c), not in one step."""
    bank = ServoBank(count=1, dt_s=1e-4, order=2, bandwidth_hz=40, damping=0.7, lo=-0.055, hi=0.055,
                     rate_limit=1.0, feed_forward=True, cushion=0.005)
    x, v = [], []
    for _ in range(3000):
        bank.step([1.0], [1.0])
        x.append(bank.value[0])
        v.append(bank.rate[0])
    assert max(x) <= 0.055 + 1e-12 and x[-1] == pytest.approx(0.055, abs=1e-6)
    assert max(v) == pytest.approx(1.0)
    decel = -np.diff(v) / 1e-4
    assert decel.max() <= 2 * 1.0**2 / (2 * 0.005) * 1.01


def test_flood_of_random_ids_leaves_the_command_path_alive(bench):
    """20 random frames per 1 ms step (20k frames/s) from the second client, random ids, lengths and
    data, while the master streams a sine: every master frame obeyed, no fault, the flood counted."""
    rng = np.random.default_rng(17)
    known = {m.frame_id for m in DB.messages}
    flood = {"unknown": 0}

    def each(k):
        for _ in range(20):
            fid = int(rng.integers(0, 0x800))
            flood["unknown"] += fid not in known
            data = rng.integers(0, 256, int(rng.integers(0, 9)), dtype=np.uint8).tobytes()
            bench.intruder.bus.send(can.Message(arbitration_id=fid, is_extended_id=False, data=data))
        if k % 5 == 0:
            w = 2 * np.pi
            bench.master.commands(0.01 * np.sin(w * k * DT), 0.01 * w * np.cos(w * k * DT))

    bench.start()
    flood["unknown"] = 0
    bench.run(2000, publish=True, each=each)
    sup = bench.sup
    assert sup.state == State.RUNNING and not sup.faults
    t_last = (bench.k - 1) // 5 * 5 * DT
    assert sup.pos[0] == pytest.approx(0.01 * np.sin(2 * np.pi * t_last), abs=5e-6)
    counts = bench.daemon.guard.counts
    assert counts.unknown_frames == flood["unknown"] > 35000
    summary = bench.daemon.summary()
    assert 18000 < summary.unknown_per_s_max < 21000
    assert summary.rejections.foreign == summary.rejections.repeated == 0
    back = DaemonSummary.from_json(json.loads(json.dumps(summary.to_json())))  # car_summary.json
    assert back.rejections == summary.rejections and back.unknown_per_s_max == summary.unknown_per_s_max
    line = command_path_report(summary)  # what rig car and rig session print
    assert f"unknown ids {counts.unknown_frames} frames, peak {summary.unknown_per_s_max}/s" in line


def test_keyed_frames_decode_under_the_own_or_an_announced_key_only():
    tx, rx = Codec(DB, key=KEY), Codec(DB)
    frame = tx.encode("RigWheelpanCmdFL", {"Position": 0.01, "Velocity": 0.0})
    assert rx.decode(frame).status is Status.BAD_CHECKSUM  # the key is not sent
    rx.decode(tx.encode("RigControl", {"Command": "none", "Mode": 0, "TestId": 0}))  # announces KEY
    got = rx.decode(tx.encode("RigWheelpanCmdFL", {"Position": 0.01, "Velocity": 0.0}))
    assert got.status is Status.OK and got.key == KEY
    data = bytearray(frame.data)
    data[0] = frame_checksum(frame.arbitration_id, data, 0)  # the unkeyed CRC of the same frame
    plain = can.Message(arbitration_id=frame.arbitration_id, is_extended_id=False, data=bytes(data))
    assert rx.decode(plain).status is Status.BAD_CHECKSUM


def _rig(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "rig", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)


@pytest.mark.realtime
def test_second_controller_process_is_a_fault_and_a_foreign_reset_is_refused(bridge, tmp_path):
    """Real processes over the bridge: ``rig car`` keyed to the first controller; a second ``rig
    controller`` (its own random key) started while the first streams: the car faults, both controllers
    end with ``car fault: second_master``; ``rig estop`` from anyone latches, ``rig estop --reset`` with
    another key is refused (the car's exit summary counts it)."""
    bus = ["-i", "remote", "-c", bridge]
    summary = tmp_path / "car.json"
    plan = tmp_path / "dwell.yaml"  # long enough for the second controller to start while it runs
    plan.write_text("name: dwell\nramp_in_s: 0.5\nramp_out_s: 0.5\nwheelpan:\n  - {type: sine_dwell, "
                    "mode: heave, frequency_hz: 2.0, amplitude_m: 0.002, duration_s: 60.0}\n")
    car = _rig("car", str(CHAMPCAR), "--session-key", str(KEY), "--summary", str(summary), *bus)
    first = second = None
    try:
        first = _rig("controller", str(plan), "--car", str(CHAMPCAR), "--session-key", str(KEY),
                     "--wait-for", "car", "--progress", *bus)
        assert first.stdout is not None
        assert first.stdout.readline().startswith('{"progress"')  # streaming
        second = _rig("controller", str(plan), "--car", str(CHAMPCAR), "--wait-for", "car", *bus)
        err2 = second.communicate(timeout=120)[1]
        err1 = first.communicate(timeout=120)[1]
        assert second.returncode == 3 and "stopped early: car fault: second_master" in err2, err2
        assert first.returncode == 3 and "stopped early: car fault: second_master" in err1, err1
        for args in ([], ["--reset", "--ack", "--key", str(OTHER)]):
            estop = subprocess.run([sys.executable, "-m", "rig", "estop", *args, *bus], capture_output=True,
                                   text=True, timeout=60, cwd=ROOT)
            assert estop.returncode == 0, estop.stderr
        time.sleep(0.5)
    finally:
        for proc in (second, first):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
        stop_process(car)
    data = json.loads(summary.read_text())
    faults = [f["fault"] for f in data["faults"]]
    assert faults[0] == "second_master" and "estop" in faults
    assert data["state"] == "estop"  # the foreign reset did not clear it
    assert data["rejections"]["refused_control"] >= 2  # the second START and the foreign reset


def test_acceleration_and_force_beyond_the_limits_are_rejected(bench):
    bench.start()
    bench.master.commands(0.0, 0.0)
    bench.run(5)
    bench.master.commands(0.0, 0.99)  # 0 -> 0.99 m/s in one 5 ms cycle: 198 m/s^2 against 150 (+25 %)
    bench.run(2)
    assert bench.sup.fault is Fault.COMMAND_LIMIT and "acceleration 198.0 m/s^2" in bench.sup.faults[0].detail
    other = Bench()
    try:
        other.start()
        other.master.commands(0.0, 0.0, force_n=12000.0)  # the aero range is +-10 kN
        other.run(2)
        assert other.sup.fault is Fault.COMMAND_LIMIT
        assert other.sup.faults[0].detail == "aero_front force 12000 N outside -10000..10000 N"
        assert max(abs(f) for f in other.daemon.physics.aero.value) < 1.0  # never applied
    finally:
        other.close()


def test_overshoot_beyond_the_stroke_trips_to_hold_inside_the_cushion(bench):
    """Commands within the stroke (0.3 m/s up to exactly 50 mm, then stop): the servo overshoots into
    the end-stop cushion; displacement fault, hold, the pan stays short of the end stop."""
    bench.start()
    x, v, cycle = 0.0, 0.3, 0.005
    while x < 0.05:
        x = min(x + v * cycle, 0.05)
        bench.master.commands(x, v if x < 0.05 else 0.0)
        bench.run(5)
    for _ in range(40):
        bench.master.commands(0.05, 0.0)
        bench.run(5)
    sup, pans = bench.sup, bench.daemon.physics.wheelpans
    assert sup.fault is Fault.DISPLACEMENT and sup.holding
    assert "beyond the stroke +-0.05 m" in sup.faults[0].detail
    assert 0.05 < max(pans.value) < 0.05 + bench.rig.wheelpan.cushion_m


def test_an_undefined_command_value_from_the_master_is_refused(bench):
    bench.start()
    frame = bytearray(control_payload(Command.NONE, key=KEY, ack=ACK_CODE))
    frame[1] |= 0xF0  # Command 15: the 4-bit field holds values no Command defines
    frame[0] = frame_checksum(CONTROL_ID, frame, 0)
    bench.intruder.bus.send(can.Message(arbitration_id=CONTROL_ID, is_extended_id=False, data=bytes(frame)))
    bench.run(2)
    assert bench.sup.state == State.RUNNING and bench.daemon.guard.counts.refused_control == 1


@pytest.mark.realtime
def test_a_flood_through_the_bridge_leaves_a_test_running(bridge, tmp_path):
    """Real processes: ``rig car`` and ``rig controller`` (the smoke plan) under one key, and this process
    flooding the bridge with frames of ids no database has, at 20k frames/s: the plan completes, the car
    has no fault, and its summary counts the flood."""
    bus = ["-i", "remote", "-c", bridge]
    summary = tmp_path / "car.json"
    car = _rig("car", str(CHAMPCAR), "--session-key", str(KEY), "--summary", str(summary), *bus)
    flooder = can.Bus(interface="remote", channel=bridge)
    try:
        controller = _rig("controller", str(SMOKE), "--car", str(CHAMPCAR), "--session-key", str(KEY),
                          "--wait-for", "car", "--json", *bus)
        rng = np.random.default_rng(3)
        sent, start = 0, time.monotonic()
        while controller.poll() is None and time.monotonic() - start < 120:
            due = int((time.monotonic() - start) * 20000)
            for fid in rng.integers(0x300, 0x700, max(due - sent, 0)):
                flooder.send(can.Message(arbitration_id=int(fid), is_extended_id=False, data=bytes(8)))
            sent = max(due, sent)
            time.sleep(0.001)
        out, err = controller.communicate(timeout=30)
    finally:
        flooder.shutdown()
        stop_process(car)
    assert controller.returncode == 0, err
    assert json.loads(out.strip().splitlines()[-1])["completed"]
    data = json.loads(summary.read_text())
    assert data["faults"] == []
    assert data["rejections"]["unknown_frames"] > 50000 and data["unknown_per_s_max"] > 10000
