"""Who may use a bridge: real ``rig bus serve --token-file`` processes on free 127.0.0.1 ports, probed with
raw HTTP/websocket requests (``http.client``, not rig's client), python-can-remote's own client, rig's
CLI and two rig clients exchanging a frame."""

from __future__ import annotations

import base64
import http.client
import os
import select
import stat
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest
from can_remote.client import RemoteBus

from rig.can import Codec
from rig.can.bus import free_port, open_bus, start_bridge
from rig.can.options import remote_channel
from rig.core.procs import stop_process
from rig.errors import BusError

KEY = base64.b64encode(b"0123456789abcdef").decode()


@pytest.fixture
def token_bridge(tmp_path):
    """A bridge that requires the token in ``tmp_path/token`` (created by ``rig bus serve``)."""
    port, token_file = free_port(), tmp_path / "token"
    proc = start_bridge(port, token_file=str(token_file))
    yield port, token_file
    assert stop_process(proc) == 0


def _get(port: int, headers: dict[str, str], *, upgrade: bool = True) -> tuple[int, bytes]:
    """Status and body of one GET / (a websocket upgrade when ``upgrade``)."""
    ws = {"Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Key": KEY,
          "Sec-WebSocket-Version": "13", "Sec-WebSocket-Protocol": "can.binary+json.v1"}
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request("GET", "/", headers={**(ws if upgrade else {}), **headers})
        res = conn.getresponse()
        return res.status, res.read() if res.status != 101 else b""
    finally:
        conn.close()


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rig", *args], capture_output=True, text=True, timeout=60)


def test_token_file_is_created_private_and_unguessable(token_bridge, tmp_path):
    _, token_file = token_bridge
    assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
    token = token_file.read_text().strip()
    assert len(base64.urlsafe_b64decode(token + "=" * (-len(token) % 4))) >= 32  # 256 bits


def test_clients_without_the_token_or_with_a_foreign_origin_are_refused(token_bridge):
    port, token_file = token_bridge
    good = {"Authorization": f"Bearer {token_file.read_text().strip()}"}
    assert _get(port, {})[0] == 401
    assert _get(port, {"Authorization": "Bearer " + "A" * 43})[0] == 403
    assert _get(port, {"Authorization": good["Authorization"][:-1]})[0] == 403
    assert _get(port, {**good, "Origin": "http://evil.example"})[0] == 403
    assert _get(port, {**good, "Origin": "null"})[0] == 403
    assert _get(port, {**good, "Origin": "http://127.0.0.1.evil.example:80"})[0] == 403
    status, body = _get(port, good, upgrade=False)  # python-can-remote's web page
    assert status == 403 and b"python-can remote interface" not in body
    assert _get(port, {**good, "Origin": f"http://127.0.0.1:{port}"})[0] == 101
    assert _get(port, good)[0] == 101


def test_python_can_remote_client_without_token_cannot_connect(token_bridge):
    port, _ = token_bridge
    with pytest.raises(AssertionError, match="Unexpected response status"):
        RemoteBus(remote_channel(port))


def test_the_right_token_works_and_the_cli_without_it_is_one_line(token_bridge):
    port, token_file = token_bridge
    channel = remote_channel(port)
    with pytest.raises(BusError, match="refused the connection: 401"):
        open_bus({"channel": channel})
    (token_file.parent / "wrong").write_text("x" * 43 + "\n")
    with pytest.raises(BusError, match="refused the connection: 403 wrong token"):
        open_bus({"channel": channel, "token_file": str(token_file.parent / "wrong")})
    with open_bus({"channel": channel, "token_file": str(token_file)}) as rx, \
            open_bus({"channel": channel, "token_file": str(token_file)}) as tx:
        tx.send(can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False))
        msg = rx.recv(10.0)
    assert msg is not None and msg.arbitration_id == 0x123 and bytes(msg.data) == b"\x01\x02"
    result = _run("bus", "send", "LoggerHeartbeat", "State=idle", "-c", channel)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, lines
    assert "refused the connection: 401 token required; give its token file with --bus-token-file" in lines[0]
    result = _run("bus", "send", "LoggerHeartbeat", "State=idle", "-c", channel,
                  "--bus-token-file", str(token_file))
    assert result.returncode == 0, result.stderr


def test_a_bridge_without_token_still_refuses_a_foreign_origin():
    port = free_port()
    proc = start_bridge(port)
    try:
        assert _get(port, {"Origin": "https://attacker.example"})[0] == 403
        assert _get(port, {"Origin": "https://attacker.example"}, upgrade=False)[0] == 403
        assert _get(port, {"Origin": "http://localhost:8000"})[0] == 101
        assert _get(port, {})[0] == 101
        status, body = _get(port, {}, upgrade=False)  # without a token the page is still served locally
        assert status == 200 and b"python-can remote interface" in body
    finally:
        stop_process(proc)


def test_serve_refuses_a_token_file_others_can_read_and_warns_off_loopback(tmp_path):
    shared = tmp_path / "shared"
    shared.write_text("sometoken\n")
    os.chmod(shared, 0o644)
    result = _run("bus", "serve", "--port", str(free_port()), "--token-file", str(shared))
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1 and "chmod 600" in lines[0], lines
    # 192.0.2.1 (TEST-NET-1) is no address of this machine: the bind fails after the warning
    result = _run("bus", "serve", "--host", "192.0.2.1", "--port", str(free_port()))
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 2, lines
    assert lines[0].startswith("rig bus: warning: --host 192.0.2.1 lets other machines reach the bus")
    assert lines[1].startswith("rig: error: cannot bind the CAN bridge to 192.0.2.1")


def test_a_standalone_client_names_the_bridge_that_went_away(tmp_path):
    port, token_file = free_port(), tmp_path / "token"
    bridge = start_bridge(port, token_file=str(token_file))
    channel = remote_channel(port)
    dump = subprocess.Popen(
        [sys.executable, "-m", "rig", "bus", "dump", "-c", channel, "--bus-token-file", str(token_file)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        with open_bus({"channel": channel, "token_file": str(token_file)}) as bus:
            deadline = time.monotonic() + 30
            while not select.select([dump.stdout], [], [], 0.1)[0]:  # connected once it prints a frame
                assert dump.poll() is None and time.monotonic() < deadline, dump.stderr.read()
                bus.send(Codec().encode("LoggerHeartbeat", {"State": "idle"}))
            assert "LoggerHeartbeat" in dump.stdout.readline()
        assert stop_process(bridge) == 0
        _, err = dump.communicate(timeout=30)
    finally:
        for proc in (dump, bridge):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert dump.returncode == 1
    assert err.strip().splitlines() == [f"rig: error: bus bridge at 127.0.0.1:{port} went away"]


def test_a_session_on_a_token_bridge_without_its_token_file_is_refused(token_bridge, tmp_path):
    port, _ = token_bridge
    root = Path(__file__).resolve().parents[1]
    result = _run("session", str(root / "configs" / "tests" / "smoke.yaml"), "--car",
                  str(root / "configs" / "cars" / "champcar_street.yaml"), "-o", str(tmp_path / "out"),
                  "--no-analysis", "-c", remote_channel(port))
    assert result.returncode == 1
    assert f"the bus bridge at 127.0.0.1:{port} refused the connection: 401 token required" in result.stderr
    assert "Traceback" not in result.stderr
