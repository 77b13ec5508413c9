"""Between OS processes: the loopback bridge, python-can's logger + cantools decode, vcan0, CLI errors.

Every process is started for real (``python -m rig ...``, ``python -m can.logger``, ``cantools``) on
free ports bound to 127.0.0.1, and stopped clients-first, bridge-last (field notes).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import can
import pytest

from rig.can import DEFAULT_DBC, Codec, Status
from rig.can.bus import free_port, open_bus, socketcan_missing, start_bridge
from rig.can.options import remote_channel
from rig.core.procs import stop_process

pytestmark = pytest.mark.realtime

# A peer process: receives N frames, checks and decodes them, answers each with a wheelpan command
# whose Position echoes the received LoadFL/1e5, then prints its receive statistics as JSON.
PEER = r"""
import json, sys
from rig.can import Codec, FrameStats
from rig.can.bus import open_bus
interface, channel, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
codec, stats = Codec(), FrameStats()
with open_bus({"interface": interface, "channel": channel}) as bus:
    print("ready", flush=True)
    while stats.total_frames + stats.total_corrupt + stats.total_unknown < count:
        frame = bus.recv(10.0)
        if frame is None:
            break
        result = codec.decode(frame)
        stats.add(result)
        if result.valid:
            bus.send(codec.encode("RigWheelpanCmdFL",
                                  {"Position": result.values["LoadFL"] / 1e5, "Velocity": 0.0}))
    print(json.dumps(stats.to_json()), flush=True)
"""


def _run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rig", *args], capture_output=True, text=True,
                          timeout=timeout)


def _wait_line(proc: subprocess.Popen, text: str, timeout_s: float = 20.0) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if text in line:
            return line
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"process never printed {text!r}")


@pytest.fixture(scope="module")
def bridge():
    port = free_port()
    proc = start_bridge(port)
    yield port
    assert stop_process(proc) == 0


def _exchange(interface: str, channel: str, n: int = 40) -> None:
    peer = subprocess.Popen([sys.executable, "-c", PEER, interface, channel, str(n)],
                            stdout=subprocess.PIPE, text=True)
    try:
        _wait_line(peer, "ready")
        tx, rx = Codec(), Codec()
        echoes = []
        with open_bus({"interface": interface, "channel": channel}) as bus:
            time.sleep(0.2)
            for i in range(n):
                bus.send(tx.encode("CarLoadF", {"LoadFL": 1000.0 + 10 * i, "LoadFR": 2000.0}))
                reply = bus.recv(10.0)
                assert reply is not None, f"no echo for frame {i}"
                echoes.append(rx.decode(reply))
        stats = json.loads(peer.stdout.readline())
        peer.stdout.close()
        assert peer.wait(20) == 0
    finally:
        if peer.poll() is None:
            stop_process(peer)
    assert stats["messages"]["CarLoadF"] == {
        "frames": n, "lost": 0, "corrupt": 0, "duplicates": 0, "reordered": 0
    }
    assert [r.status for r in echoes] == [Status.OK] * n
    assert [round(r.values["Position"] * 1e5) for r in echoes] == [1000 + 10 * i for i in range(n)]


def test_two_processes_exchange_frames_over_the_bridge(bridge):
    _exchange("remote", remote_channel(bridge))


def test_two_processes_exchange_frames_over_vcan0():
    reason = socketcan_missing("vcan0")
    if reason:
        pytest.skip(f"vcan0 unavailable: {reason}")
    _exchange("socketcan", "vcan0")


def test_can_logger_records_and_cantools_decodes(bridge, tmp_path):
    channel = remote_channel(bridge)
    loggers = {}
    try:
        for suffix in ("log", "asc"):
            proc = subprocess.Popen([sys.executable, "-m", "can.logger", "-i", "remote", "-c", channel,
                                     "-f", str(tmp_path / f"out.{suffix}")],
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            loggers[suffix] = proc
            _wait_line(proc, "Connected to")
        tx = Codec()
        sent = []
        with open_bus({"channel": channel}) as bus:
            for i in range(20):
                frame = tx.encode("CarAccSprungC", {"AccSprungFront": 0.5 + i / 100, "AccSprungRear": -1.25})
                bus.send(frame)
                sent.append(bytes(frame.data))
            bus.send(tx.encode("RigControl", {"Command": "estop", "Mode": "heave", "TestId": 42}))
            time.sleep(0.5)
    finally:
        for proc in loggers.values():  # clients before the bridge, SIGINT from Python
            stop_process(proc)
    with open(tmp_path / "out.log") as log:
        decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DEFAULT_DBC)],
                                 stdin=log, capture_output=True, text=True, timeout=60)
    assert decoded.returncode == 0, decoded.stderr
    assert decoded.stdout.count("CarAccSprungC(") == 20
    assert "AccSprungFront: 0.5 m/s^2" in decoded.stdout and "AccSprungRear: -1.25 m/s^2" in decoded.stdout
    assert "Command: estop" in decoded.stdout and "TestId: 42" in decoded.stdout
    rx = Codec()
    frames = [m for m in can.LogReader(tmp_path / "out.asc") if m.arbitration_id == 0x202]
    assert [bytes(m.data) for m in frames] == sent
    assert all(rx.decode(m).status is Status.OK for m in frames)


def test_cli_send_and_dump_between_processes(bridge):
    channel = remote_channel(bridge)
    dump = subprocess.Popen([sys.executable, "-m", "rig", "bus", "dump", "-c", channel, "--count", "1",
                             "--timeout", "20", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        time.sleep(1.5)  # the dump connects; the bridge does not buffer for late clients
        sent = _run("bus", "send", "CarHeartbeat", "State=running", "-c", channel)
        assert sent.returncode == 0, sent.stderr
        out, _ = dump.communicate(timeout=30)
    finally:
        if dump.poll() is None:
            stop_process(dump)
    line = json.loads(out.splitlines()[0])
    assert (line["name"], line["status"], line["values"]["State"]) == ("CarHeartbeat", "ok", 2)


def test_bad_input_is_one_line_and_exit_2(bridge, tmp_path):
    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ 1 X: 8 Car\n SG_ A : 0|8@1+ (1,0 [0|1] \"\" Car\n")
    free = free_port()
    cases = {
        "malformed DBC": (("busload", str(bad)), "not a valid DBC file"),
        "unknown message": (("bus", "send", "NoSuchMessage", "-i", "virtual"),
                            "unknown message 'NoSuchMessage'"),
        "bridge not running": (("bus", "send", "CarHeartbeat", "State=1", "-c", remote_channel(free)),
                               f"rig bus serve --port {free}"),
        "port in use": (("bus", "serve", "--port", str(bridge)),
                        f"port {bridge} on 127.0.0.1 is already in use"),
    }
    for what, (argv, text) in cases.items():
        result = _run(*argv)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2, what
        assert len(lines) == 1 and lines[0].startswith("rig: error: ") and text in lines[0], (what, lines)


def test_bridge_stops_cleanly_on_sigterm_and_sigint():
    import signal

    for sig in (signal.SIGTERM, signal.SIGINT):
        port = free_port()
        proc = start_bridge(port)
        with open_bus({"channel": remote_channel(port)}) as bus:
            bus.send(Codec().encode("LoggerHeartbeat", {"State": "idle"}))
        proc.send_signal(sig)
        assert proc.wait(10) == 0


def test_cantools_monitor_shows_our_frames(bridge):
    """`cantools monitor dbc/rig.dbc -i remote -c ws://...` (a curses UI) runs in a pseudo-terminal."""
    import os
    import pty
    import select

    channel = remote_channel(bridge)
    master, slave = pty.openpty()
    env = dict(os.environ, TERM="xterm", LINES="40", COLUMNS="160")
    monitor = subprocess.Popen([sys.executable, "-m", "cantools", "monitor", str(DEFAULT_DBC), "-i", "remote",
                                "-c", channel], stdin=slave, stdout=slave, stderr=slave, env=env)
    os.close(slave)
    screen = b""
    try:
        codec = Codec()
        deadline = time.monotonic() + 30
        with open_bus({"channel": channel}) as bus:
            while b"TestId: 9" not in screen and time.monotonic() < deadline:
                bus.send(codec.encode("RigControl", {"Command": "start", "Mode": "heave", "TestId": 9}))
                while select.select([master], [], [], 0.1)[0]:
                    screen += os.read(master, 65536)
        os.write(master, b"q")
        assert monitor.wait(15) == 0
    finally:
        if monitor.poll() is None:
            stop_process(monitor)
        os.close(master)
    assert b"RigControl" in screen and b"Command: start" in screen and b"TestId: 9" in screen


def test_a_client_sees_the_bridge_go_away_as_bus_lost():
    from rig.can.bus import BUS_LOST, close_bus

    port = free_port()
    proc = start_bridge(port)
    bus = open_bus({"channel": remote_channel(port)})
    try:
        assert stop_process(proc) == 0
        with pytest.raises(BUS_LOST):
            for _ in range(50):
                bus.send(Codec().encode("LoggerHeartbeat", {"State": "idle"}))
                bus.recv(0.1)
    finally:
        close_bus(bus)


def test_can_fd_frames_cross_the_bridge(bridge):
    from rig.can import FD_DBC, load_database

    db = load_database(FD_DBC)
    tx, rx = Codec(db), Codec(db)
    values = {s.name: 0.001 * i for i, s in enumerate(db.get_message_by_name("CarCornersFd").signals)
              if s.name not in ("Checksum", "Counter", "SampleIdx")}
    with open_bus({"channel": remote_channel(bridge), "fd": True}) as a, \
            open_bus({"channel": remote_channel(bridge), "fd": True}) as b:
        time.sleep(0.2)
        a.send(tx.encode("CarCornersFd", values))
        frame = b.recv(5.0)
    assert frame is not None and frame.is_fd and frame.bitrate_switch and len(frame.data) == 48
    result = rx.decode(frame)
    assert result.status is Status.OK
    assert all(abs(result.values[k] - v) <= 0.5 * db.get_message_by_name("CarCornersFd")
               .get_signal_by_name(k).scale + 1e-9 for k, v in values.items())
