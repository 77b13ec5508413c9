"""The bridge's hub against python-can-remote's own client code: its JSON protocol, its periodic sends,
clients that misbehave, and a client that stops reading. Each test talks to a real ``rig bus serve``
process (the ``bridge`` fixture)."""

from __future__ import annotations

import base64
import os
import socket
import struct
import time
from urllib.parse import urlparse

import can
import pytest
from can_remote.client import RemoteBus, RemoteClientProtocol
from can_remote.websocket import WebSocket

from rig.can.bus import open_bus

pytestmark = pytest.mark.realtime


def _json_client(channel: str) -> RemoteClientProtocol:
    """python-can-remote's client protocol offering only ``can.json.v1`` (what its web page speaks)."""
    return RemoteClientProtocol({}, WebSocket(channel, ["can.json.v1"]))


def _recv(bus: can.BusABC, n: int, timeout_s: float = 10.0) -> list[can.Message]:
    got: list[can.Message] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        msg = bus.recv(0.2)
        if msg is not None:
            got.append(msg)
    return got


def test_json_and_binary_clients_exchange_frames(bridge):
    frames = [
        can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False),
        can.Message(arbitration_id=0x1ABCDE, data=bytes(range(8)), is_extended_id=True),
        can.Message(arbitration_id=0x321, data=bytes(range(48)), is_fd=True, bitrate_switch=True,
                    is_extended_id=False),
        can.Message(arbitration_id=0x7FF, is_remote_frame=True, dlc=4, is_extended_id=False),
    ]
    text = _json_client(bridge)
    with open_bus({"channel": bridge}) as binary:
        assert text._ws.protocol == "can.json.v1"
        time.sleep(0.2)
        for msg in frames:
            text.send_msg(msg)
        from_text = _recv(binary, len(frames))
        for msg in frames:
            binary.send(msg)
        from_binary = []
        deadline = time.monotonic() + 10
        while len(from_binary) < len(frames) and time.monotonic() < deadline:
            event = text.recv(0.2)
            if isinstance(event, can.Message):
                from_binary.append(event)
    text.close()
    for received in (from_text, from_binary):
        assert len(received) == len(frames)
        for got, sent in zip(received, frames, strict=True):
            assert got.equals(sent, timestamp_delta=None), (got, sent)
            assert abs(got.timestamp - time.time()) < 60  # stamped with the bridge's relay time


def test_the_sender_does_not_get_its_own_frames_and_a_third_client_gets_all(bridge):
    with open_bus({"channel": bridge}) as a, open_bus({"channel": bridge}) as b, \
            open_bus({"channel": bridge}) as c:
        time.sleep(0.2)
        for i in range(500):
            a.send(can.Message(arbitration_id=0x100, data=struct.pack(">I", i), is_extended_id=False))
        b.send(can.Message(arbitration_id=0x200, data=b"b", is_extended_id=False))
        at_c = _recv(c, 501)
        at_b = _recv(b, 500)
        at_a = _recv(a, 2, timeout_s=1.0)
    assert [struct.unpack(">I", m.data)[0] for m in at_c if m.arbitration_id == 0x100] == list(range(500))
    assert [m.arbitration_id for m in at_c].count(0x200) == 1
    assert [struct.unpack(">I", m.data)[0] for m in at_b] == list(range(500))
    assert [m.arbitration_id for m in at_a] == [0x200]


def test_periodic_sends_of_python_can_remote_run_on_the_bridge(bridge):
    sender = RemoteBus(bridge)
    with open_bus({"channel": bridge}) as rx:
        time.sleep(0.2)
        beat = can.Message(arbitration_id=0x55, data=b"\xAA", is_extended_id=False)
        task = sender.send_periodic(beat, 0.02)
        got = _recv(rx, 10)
        task.stop()
        time.sleep(0.3)
        while rx.recv(0.1) is not None:
            pass
        after_stop = _recv(rx, 1, timeout_s=0.5)
    sender.shutdown()
    assert len(got) == 10 and all(m.arbitration_id == 0x55 and m.data == b"\xAA" for m in got)
    assert after_stop == []


def _raw_upgrade(channel: str) -> socket.socket:
    """A websocket upgrade on a bare socket; returns the socket after the 101 response."""
    url = urlparse(channel)
    sock = socket.create_connection((url.hostname, url.port), timeout=5)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        f"GET / HTTP/1.1\r\nHost: {url.netloc}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
        "Sec-WebSocket-Protocol: can.binary+json.v1\r\n\r\n".encode()
    )
    response = b""
    while b"\r\n\r\n" not in response:
        response += sock.recv(4096)
    assert response.startswith(b"HTTP/1.1 101")
    return sock


def _closed_by_bridge(sock: socket.socket) -> bool:
    """The bridge ends the connection (a close frame, then end of stream) within 5 s."""
    data = b""
    try:
        while chunk := sock.recv(4096):
            data += chunk
    except TimeoutError:
        return False
    finally:
        sock.close()
    return data[:1] == b"\x88"


@pytest.mark.parametrize("hostile", [
    b"\x82\x85" + b"\0" * 4 + b"\x01\0\0\0\0",  # a CAN frame before the bus_request
    b"\x81\x84" + b"\0" * 4 + b"[1]\n",  # JSON that is no bus_request
    b"\x02\x82" + b"\0" * 4 + b"ab",  # a fragment
    b"\x82\xff" + (1 << 40).to_bytes(8, "big") + b"\0" * 4,  # announces a terabyte
])
def test_a_misbehaving_client_is_dropped_and_others_carry_on(bridge, hostile):
    with open_bus({"channel": bridge}) as a, open_bus({"channel": bridge}) as b:
        sock = _raw_upgrade(bridge)
        sock.sendall(hostile)
        assert _closed_by_bridge(sock)
        a.send(can.Message(arbitration_id=0x42, data=b"ok", is_extended_id=False))
        got = _recv(b, 1)
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(0x42, b"ok")]


def test_a_client_that_stops_reading_does_not_hold_up_the_others(bridge):
    """20 000 frames (several socket buffers) reach a reading client while another never reads."""
    stalled = _raw_upgrade(bridge)
    request = b'{"type": "bus_request", "payload": {"config": {}}}'
    stalled.sendall(struct.pack(">BB", 0x81, 0x80 | len(request)) + b"\0" * 4 + request)
    stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    n = 20000
    try:
        with open_bus({"channel": bridge}) as tx, open_bus({"channel": bridge}) as rx:
            time.sleep(0.2)
            for i in range(n):
                tx.send(can.Message(arbitration_id=0x300, data=struct.pack(">I", i), is_extended_id=False))
            got = _recv(rx, n, timeout_s=60)
    finally:
        stalled.close()
    assert [struct.unpack(">I", m.data)[0] for m in got] == list(range(n))
