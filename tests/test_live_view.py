"""The live view against real processes: ``rig session --live`` and ``rig monitor --foxglove`` on a
bridge with a standalone car, read by a plain WebSocket client (the ``websockets`` package) speaking the
Foxglove WebSocket protocol by hand (serverInfo, advertise, subscribe, binary message data: opcode 0x01,
u32 subscription id, u64 log time, payload). The session's own MCAP file, read with the mcap package, is
what the live topics, schemas and payloads are checked against.

foxglove-sdk 0.30 accepts the protocol under its new name ``foxglove.sdk.v1`` only (it answers HTTP 400 to
a client offering ``foxglove.websocket.v1`` alone); the client offers both, as Foxglove does.
"""

from __future__ import annotations

import itertools
import json
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rig.can.bus import free_port, port_accepts

ROOT = Path(__file__).resolve().parents[1]
CHAMPCAR = str(ROOT / "configs" / "cars" / "champcar_street.yaml")
SMOKE = str(ROOT / "configs" / "tests" / "smoke.yaml")
RIG = [sys.executable, "-m", "rig"]
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
LIVE_ONLY = {"/rig/state", "/rig/progress"}


@dataclass
class Capture:
    """What the client saw: the negotiated subprotocol, serverInfo, the advertised channels by id, and
    per topic the (log time ns, payload bytes) of each binary message data frame."""

    subprotocol: str | None = None
    server_info: dict | None = None
    channels: dict[int, dict] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    bad_frames: list[bytes] = field(default_factory=list)
    error: BaseException | None = None

    def decoded(self, topic: str) -> list[dict]:
        return [json.loads(payload) for _, payload in self.messages.get(topic, [])]


def _connect(port: int, timeout_s: float):
    from websockets.sync import client as websockets_client

    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return websockets_client.connect(
                f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, proxy=None, open_timeout=5,
                max_size=None,
            )
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def _capture(port: int, out: Capture, *, connect_timeout_s: float, duration_s: float | None = None) -> None:
    """Connect, read serverInfo and the advertisements, subscribe to every channel, then record message
    data until the server closes the connection (or ``duration_s`` has passed)."""
    from websockets.exceptions import ConnectionClosed

    try:
        with _connect(port, connect_timeout_s) as ws:
            out.subprotocol = ws.subprotocol
            out.server_info = json.loads(ws.recv(timeout=10))
            while not out.channels:
                frame = ws.recv(timeout=10)
                if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
                    out.channels = {c["id"]: c for c in json.loads(frame)["channels"]}
            subs = {100 + k: cid for k, cid in enumerate(sorted(out.channels))}
            ws.send(json.dumps({
                "op": "subscribe",
                "subscriptions": [{"id": sid, "channelId": cid} for sid, cid in subs.items()],
            }))
            end = None if duration_s is None else time.monotonic() + duration_s
            try:
                while end is None or time.monotonic() < end:
                    frame = ws.recv(timeout=30)
                    if isinstance(frame, str):
                        continue
                    if frame[0] != 0x01 or len(frame) < 13:
                        out.bad_frames.append(frame)
                        continue
                    sid, log_time = struct.unpack_from("<IQ", frame, 1)
                    topic = out.channels[subs[sid]]["topic"]
                    out.messages.setdefault(topic, []).append((log_time, bytes(frame[13:])))
            except ConnectionClosed:
                pass
    except BaseException as err:  # reported by the test
        out.error = err


def _listen_addresses(port: int) -> set[str]:
    """Local IPv4/IPv6 addresses of the LISTEN sockets on ``port`` (/proc/net/tcp{,6})."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            addr, hexport = cols[1].split(":")
            if cols[3] == "0A" and int(hexport, 16) == port:
                if len(addr) == 8:
                    found.add(".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0)))
                else:
                    found.add(addr)
    return found


def _other_address() -> str | None:
    """A non-loopback IPv4 address of this machine, if it has one."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("10.255.255.255", 1))  # no packet is sent: only picks the outgoing interface
            addr = s.getsockname()[0]
    except OSError:
        return None
    return None if addr.startswith("127.") else addr


def _check_loopback_only(port: int) -> None:
    assert _listen_addresses(port) == {"127.0.0.1"}
    other = _other_address()
    if other is not None:
        assert not port_accepts(port, host=other), f"live view reachable on {other}:{port}"


def _mcap_channels(path: Path) -> dict[str, tuple[str, str, bytes, dict]]:
    """topic -> (schema name, schema encoding, schema data, channel metadata) of a session file."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    return {
        ch.topic: (summary.schemas[ch.schema_id].name, summary.schemas[ch.schema_id].encoding,
                   summary.schemas[ch.schema_id].data, dict(ch.metadata))
        for ch in summary.channels.values()
    }


def _mcap_records(path: Path) -> set[tuple[str, int, bytes]]:
    with path.open("rb") as f:
        return {(ch.topic, m.log_time, bytes(m.data)) for _, ch, m in make_reader(f).iter_messages()}


def _check_advertised_like_the_file(capture: Capture, mcap: Path) -> None:
    assert capture.subprotocol == "foxglove.sdk.v1"
    assert capture.server_info["op"] == "serverInfo"
    file_channels = _mcap_channels(mcap)
    advertised = {c["topic"]: c for c in capture.channels.values()}
    assert set(advertised) - LIVE_ONLY == set(file_channels)
    assert set(advertised) >= LIVE_ONLY
    for topic, c in advertised.items():
        assert c["encoding"] == "json"
        assert c["schemaEncoding"] == "jsonschema"
        schema = json.loads(c["schema"])
        assert schema["type"] == "object" and isinstance(schema["properties"], dict)
        if topic in file_channels:
            name, encoding, data, metadata = file_channels[topic]
            assert (c["schemaName"], c["schemaEncoding"], c["schema"].encode()) == (name, encoding, data)
            assert c.get("metadata", {}) == metadata


def _increasing(values: list[float]) -> bool:
    return all(b > a for a, b in itertools.pairwise(values))


def _steps(values: list[float]) -> str:
    """For a failure message: how many values, and the steps that do not go up."""
    back = [(a, b) for a, b in itertools.pairwise(values) if b <= a]
    return f"{len(values)} values, {len(back)} not increasing: {back[:5]}"


@pytest.mark.realtime
def test_session_live_view_serves_the_files_channels_state_and_progress(tmp_path):
    pytest.importorskip("foxglove")
    pytest.importorskip("websockets")
    port = free_port()
    out = tmp_path / "run"
    session = subprocess.Popen(
        [*RIG, "session", SMOKE, "--car", CHAMPCAR, "-o", str(out), "--live", "--live-port", str(port),
         "--no-analysis"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )
    capture = Capture()
    client = threading.Thread(target=_capture, args=(port, capture), kwargs={"connect_timeout_s": 120})
    client.start()
    try:
        deadline = time.monotonic() + 120
        while not capture.channels and client.is_alive() and time.monotonic() < deadline:
            time.sleep(0.1)
        bound = _listen_addresses(port)
        other = _other_address()
        reachable_elsewhere = other is not None and port_accepts(port, host=other)
        _, stderr = session.communicate(timeout=240)
    finally:
        if session.poll() is None:
            session.kill()
            session.wait()
        client.join(timeout=30)
    assert capture.error is None, repr(capture.error)
    assert session.returncode == 0, stderr
    assert f"live view on ws://127.0.0.1:{port}" in stderr
    assert bound == {"127.0.0.1"} and not reachable_elsewhere
    assert capture.bad_frames == []

    mcap = out / "session.mcap"
    _check_advertised_like_the_file(capture, mcap)

    # every live record of the file's topics is a record of the file: same topic, log time, payload
    records = _mcap_records(mcap)
    live = {(t, ts, p) for t, msgs in capture.messages.items() if t not in LIVE_ONLY for ts, p in msgs}
    assert len(live) > 1000
    assert live <= records

    # physically plausible and advancing
    for name in ("CarDamperF", "CarLoadF", "CarAccSprungC"):
        idx = [m["SampleIdx"] for m in capture.decoded(f"/can/{name}")]
        assert len(idx) > 100 and _increasing(idx), (name, _steps(idx))
    loads = [m["LoadFL"] for m in capture.decoded("/can/CarLoadF")]
    assert 1000.0 < sorted(loads)[len(loads) // 2] < 10000.0  # a corner's static load, N
    positions = [m["Position"] for m in capture.decoded("/can/RigWheelpanCmdFL")]
    assert 0.002 < max(abs(p) for p in positions) < 0.05  # 50 mm/s from 1 Hz: about 8 mm, m
    times = [ts for ts, _ in capture.messages["/can/CarDamperF"]]
    assert times == sorted(times) and times[-1] - times[0] > 3e9  # the whole 3.5 s plan, ns

    progress = capture.decoded("/rig/progress")
    fractions = [p["progress"] for p in progress]
    assert len(progress) >= 5 and fractions == sorted(fractions) and fractions[-1] == 1.0
    assert {p["duration_s"] for p in progress} == {3.5}

    states = capture.decoded("/rig/state")
    assert "running" in {s["car"] for s in states}
    assert "high" in {s["hydraulics"] for s in states}
    faults = {s["fault"] for s in states}  # '' until the first CarSafety, if a state came before it
    assert "none" in faults and faults <= {"", "none"}
    assert all(s["faults"] == [] for s in states)


@pytest.mark.realtime
def test_monitor_foxglove_on_a_bridge_with_a_standalone_car(bridge):
    pytest.importorskip("foxglove")
    pytest.importorskip("websockets")
    bus = ["-i", "remote", "-c", bridge]
    car = subprocess.Popen([*RIG, "car", CHAMPCAR, "--duration", "40", *bus], cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    monitor = subprocess.Popen(
        [*RIG, "monitor", "--foxglove", "--live-port", "0", "--duration", "30", *bus],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )
    try:
        port = None
        for line in monitor.stderr:
            found = re.search(r"live view on ws://127\.0\.0\.1:(\d+)", line)
            if found:
                port = int(found.group(1))
                break
        assert port is not None, "monitor printed no live view address"
        _check_loopback_only(port)
        capture = Capture()
        _capture(port, capture, connect_timeout_s=30, duration_s=4.0)
    finally:
        for proc in (monitor, car):
            proc.terminate()
            proc.wait(timeout=20)
    assert capture.error is None, repr(capture.error)
    assert capture.subprotocol == "foxglove.sdk.v1"
    topics = {c["topic"] for c in capture.channels.values()}
    assert {"/can/raw", "/can/CarLoadF", "/can/CarHeartbeat", "/can/CarSafety"} | LIVE_ONLY <= topics
    idx = [m["SampleIdx"] for m in capture.decoded("/can/CarLoadF")]
    assert len(idx) > 100 and _increasing(idx), _steps(idx)
    loads = [m["LoadFL"] for m in capture.decoded("/can/CarLoadF")]
    assert min(loads) > 1000.0 and max(loads) < 10000.0  # the car at rest on its tyres, N
    states = capture.decoded("/rig/state")
    assert states and {s["car"] for s in states} == {"idle"} and {s["controller"] for s in states} == {""}
    assert {s["hydraulics"] for s in states} == {"", "off"}  # '' until the first CarSafety
    assert states[-1]["fault"] == "none" and not states[-1]["mastered"]
    assert capture.messages.get("/rig/progress", []) == []  # no controller, no session: no progress


@pytest.mark.parametrize("argv", [
    ["monitor", "--foxglove", "--duration", "0.1"],
    ["session", SMOKE, "--car", CHAMPCAR, "-o", "{tmp}", "--live"],
])
def test_live_view_without_foxglove_sdk_is_one_line_naming_the_extra(argv, tmp_path):
    probe = (
        "import sys; sys.modules['foxglove'] = None; from rig.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe, *(a.replace("{tmp}", str(tmp_path / "out")) for a in argv)],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "rig[live]" in lines[0] and "foxglove-sdk" in lines[0], result.stderr
    assert not (tmp_path / "out" / "session.mcap").exists()


def test_live_port_in_use_is_one_line_naming_it():
    pytest.importorskip("foxglove")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = subprocess.run(
            [*RIG, "monitor", "--foxglove", "--live-port", str(port), "--duration", "0.1"],
            capture_output=True, text=True, timeout=120, cwd=ROOT,
        )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"127.0.0.1:{port}" in lines[0] and "Traceback" not in result.stderr
