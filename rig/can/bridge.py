"""The loopback CAN bridge: a hub that speaks python-can-remote's wire protocol.

python-can-remote's own ``RemoteServer`` gives each websocket client a server-side python-can
``virtual`` bus and two threads: every frame is unmasked byte by byte in Python, turned into a
``can.Message``, copied into each other client's bus queue and serialised again per client (47-78 %
of a core at a session's default rates in ``scripts/bench_session.py`` here; this hub 6-11 %).
:class:`Hub` keeps python-can-remote's HTTP upgrade, its ``bus_request``/``bus_response`` handshake
and its messages (binary ``[1][>dIBB timestamp, id, dlc, flags][data]`` for ``can.binary+json.v1``,
JSON text for ``can.json.v1``, ``periodic_start`` / ``periodic_stop``), so every ``-i remote`` client
is unchanged, but runs all connected clients on one thread (``selectors``): it reads whatever a socket
holds, unmasks each websocket frame with one integer XOR, stamps the relay time (as the virtual bus
did) and serialises the frame once; the same bytes go to every other client, all frames of one read
in one ``send``. As before, a frame reaches every client but its sender, and its timestamp is the
bridge's relay time.

Who may connect (:class:`_Handler`): a websocket upgrade with a foreign ``Origin`` (a web page of
another site, anything but none or a loopback origin) is refused 403, so no browser tab can reach the
bus; with a token (:func:`make_server` ``token``) only upgrades carrying ``Authorization: Bearer
<token>`` are accepted (401 without, 403 wrong, compared in constant time) and python-can-remote's
web page is not served (403). Each refusal is one line on stderr. The server binds 127.0.0.1 unless
another host is asked for.
"""

from __future__ import annotations

import contextlib
import errno
import hmac
import ipaddress
import json
import selectors
import signal
import socket
import struct
import sys
import threading
import time
from types import FrameType
from urllib.parse import urlparse

from can_remote.protocol import (
    BINARY_MESSAGE_TYPE,
    BINARY_MSG_STRUCT,
    IS_BRS,
    IS_ERROR_FRAME,
    IS_ESI,
    IS_EXTENDED_ID,
    IS_FD,
    IS_REMOTE_FRAME,
)
from can_remote.server import ClientRequestHandler, RemoteServer
from can_remote.websocket import BINARY, CLOSE, PING, PONG, TEXT, get_accept_key

from rig.can.options import DEFAULT_HOST, DEFAULT_PORT
from rig.core.batch import xor_mask
from rig.errors import BusError

BRIDGE_CHANNEL = "rig-bridge"
CHANNEL_INFO = f"rig bridge hub, channel {BRIDGE_CHANNEL}"
MAX_MESSAGE_BYTES = 1 << 20
"""A websocket message longer than this (a CAN FD frame is 79 bytes) ends its client's connection."""
MAX_BACKLOG_BYTES = 64 << 20
"""A client this far behind (bytes queued for it) is dropped with a line on stderr; at a session's
default rates (3.6 k frames/s, 35 bytes each) that is about 9 minutes of frames."""

_HEADER = BINARY_MSG_STRUCT.size + 1  # type byte + timestamp, id, dlc, flags
_CAN_MESSAGE = bytes((BINARY_MESSAGE_TYPE,))
_STAMP = struct.Struct(">d")
_FLAGS = (
    ("is_extended_id", IS_EXTENDED_ID),
    ("is_remote_frame", IS_REMOTE_FRAME),
    ("is_error_frame", IS_ERROR_FRAME),
    ("is_fd", IS_FD),
    ("bitrate_switch", IS_BRS),
    ("error_state_indicator", IS_ESI),
)


def is_loopback(host: str) -> bool:
    """``host`` (a name or an address) is this machine only: ``localhost``, 127.0.0.0/8 or ::1."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def ws_frame(opcode: int, payload: bytes) -> bytes:
    """One unmasked (server-to-client) websocket frame, FIN set (RFC 6455 5.2)."""
    n = len(payload)
    if n <= 125:
        return bytes((0x80 | opcode, n)) + payload
    if n <= 0xFFFF:
        return struct.pack(">BBH", 0x80 | opcode, 126, n) + payload
    return struct.pack(">BBQ", 0x80 | opcode, 127, n) + payload


def _text_event(kind: str, payload: object) -> bytes:
    return ws_frame(TEXT, json.dumps({"type": kind, "payload": payload}).encode())


def frame_from_json(message: dict) -> bytes:
    """The binary message (without its timestamp's meaning) of a ``can.json.v1`` ``message`` payload."""
    data = bytes(message.get("data", ()))
    flags = 0
    for key, bit in _FLAGS:
        if message.get(key):
            flags |= bit
    dlc = int(message.get("dlc", len(data)))
    return bytes((BINARY_MESSAGE_TYPE,)) + BINARY_MSG_STRUCT.pack(0.0, int(message["arbitration_id"]), dlc,
                                                                 flags) + data


def json_from_frame(frame: bytes | bytearray) -> bytes:
    """The ``can.json.v1`` text message of a binary message (python-can-remote's ``send_msg``)."""
    timestamp, arb_id, dlc, flags = BINARY_MSG_STRUCT.unpack_from(frame, 1)
    payload: dict[str, object] = {
        "timestamp": timestamp,
        "arbitration_id": arb_id,
        "is_extended_id": bool(flags & IS_EXTENDED_ID),
        "is_remote_frame": bool(flags & IS_REMOTE_FRAME),
        "is_error_frame": bool(flags & IS_ERROR_FRAME),
        "dlc": dlc,
        "data": list(frame[_HEADER:]),
    }
    if flags & IS_FD:
        payload.update(is_fd=True, bitrate_switch=bool(flags & IS_BRS),
                       error_state_indicator=bool(flags & IS_ESI))
    return _text_event("message", payload)


class _Client:
    """One websocket client of the hub: its socket, what it has sent that is not yet a whole
    websocket frame, what is queued for it, and its periodic tasks."""

    def __init__(self, sock: socket.socket, name: str, binary: bool) -> None:
        self.sock = sock
        self.name = name
        self.binary = binary
        self.inbuf = bytearray()
        self.out = bytearray()
        self.joined = False  # it has sent its bus_request
        self.writing = False  # waiting for its socket to take more
        self.closing = False
        self.done = threading.Event()
        self.tasks: dict[int, threading.Event] = {}

    def stop_tasks(self) -> None:
        for stop in self.tasks.values():
            stop.set()
        self.tasks.clear()


class Hub:
    """Every connected client on one thread: each frame a client sends is forwarded, serialised once,
    to every other client (module docstring). :meth:`add` is called from the HTTP handler's thread
    once the upgrade is answered; it returns when the client has gone."""

    def __init__(self) -> None:
        self._selector = selectors.DefaultSelector()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._selector.register(self._wake_r, selectors.EVENT_READ, None)
        self._lock = threading.Lock()
        self._new: list[_Client] = []
        self._injected: list[tuple[_Client, bytes]] = []
        self.clients: list[_Client] = []
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="rig-bridge-hub", daemon=True)
        self._thread.start()

    def add(self, sock: socket.socket, name: str, binary: bool) -> None:
        """Serve ``sock`` (upgraded, no frame read yet) until the client leaves or the hub closes."""
        client = _Client(sock, name, binary)
        sock.setblocking(False)
        with self._lock:
            if not self._running:  # the bridge is stopping: the handler closes the socket
                return
            self._new.append(client)
        self._wake()
        client.done.wait()

    def close(self) -> None:
        """Close every client (a websocket close frame, then the socket) and stop the hub thread."""
        with self._lock:
            self._running = False
        self._wake()
        self._thread.join(5.0)
        with self._lock:
            pending = self._new + self.clients
            self._new, self.clients = [], []
        for client in pending:
            self._drop(client, close=(1001, "bridge stopping"))
        self._selector.close()
        self._wake_r.close()
        self._wake_w.close()

    def _wake(self) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            self._wake_w.send(b"\0")

    def _inject(self, client: _Client, frame: bytes) -> None:
        """A frame from ``client``'s periodic task (another thread)."""
        with self._lock:
            self._injected.append((client, frame))
        self._wake()

    def _loop(self) -> None:
        selector = self._selector
        while self._running:
            for key, events in selector.select(0.5):
                client = key.data
                if client is None:
                    with contextlib.suppress(BlockingIOError):
                        self._wake_r.recv(4096)
                    self._take_new()
                elif events & selectors.EVENT_READ and not client.closing:
                    try:
                        self._read(client)
                    except Exception as err:  # one client's fault must not stop the hub for all
                        print(f"rig bus: dropped {client.name}: {type(err).__name__}: {err}",
                              file=sys.stderr, flush=True)
                        self._drop(client, close=(1011, "internal error"))
            self._flush()

    def _take_new(self) -> None:
        with self._lock:
            new, self._new = self._new, []
            injected, self._injected = self._injected, []
        for client in new:
            self.clients.append(client)
            self._selector.register(client.sock, selectors.EVENT_READ, client)
        for client, frame in injected:
            if client in self.clients:
                self._fan_out(client, [frame])

    def _read(self, client: _Client) -> None:
        try:
            data = client.sock.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            self._drop(client)
            return
        buf = client.inbuf
        buf += data
        frames: list[bytes] = []
        pos, end = 0, len(buf)
        while end - pos >= 2:
            b1, b2 = buf[pos], buf[pos + 1]
            length, head = b2 & 0x7F, pos + 2
            if length == 126:
                if end - head < 2:
                    break
                length, head = int.from_bytes(buf[head:head + 2], "big"), head + 2
            elif length == 127:
                if end - head < 8:
                    break
                length, head = int.from_bytes(buf[head:head + 8], "big"), head + 8
            if length > MAX_MESSAGE_BYTES:
                self._drop(client, close=(1009, f"messages over {MAX_MESSAGE_BYTES} bytes are refused"))
                break
            masked = b2 & 0x80
            start = head + 4 if masked else head
            if end - start < length:
                break
            payload = bytes(buf[start:start + length])
            if masked:
                payload = xor_mask(payload, bytes(buf[head:head + 4]))
            pos = start + length
            if not b1 & 0x80:
                self._drop(client, close=(1003, "fragmented messages are not supported"))
                break
            if not self._message(client, b1 & 0x0F, payload, frames):
                break
        del buf[:pos]
        if frames:  # also those a client sent just before its close frame
            self._fan_out(client, frames)

    def _message(self, client: _Client, opcode: int, payload: bytes, frames: list[bytes]) -> bool:
        """Handle one websocket message; append CAN frames (binary messages) to ``frames``. False
        when the client has been dropped."""
        if opcode == BINARY:
            if not client.joined:
                self._drop(client, close=(1011, "Client did not send a bus request"))
                return False
            if payload[:1] == _CAN_MESSAGE and len(payload) >= _HEADER:
                frames.append(payload)
            return True
        if opcode == TEXT:
            return self._event(client, payload, frames)
        if opcode == PING:
            self._queue(client, ws_frame(PONG, payload))
        elif opcode == CLOSE:
            status = int.from_bytes(payload[:2], "big") if len(payload) >= 2 else 1000
            self._drop(client, close=(status, ""))
            return False
        return True

    def _event(self, client: _Client, payload: bytes, frames: list[bytes]) -> bool:
        try:
            event = json.loads(payload)
            kind, body = event["type"], event.get("payload")
        except (ValueError, TypeError, KeyError, AttributeError) as err:
            if not client.joined:
                self._drop(client, close=(1011, "Client did not send a bus request"))
                return False
            self._queue(client, _text_event("error", f"not a python-can-remote event: {err}"))
            return True
        if not client.joined:
            if kind != "bus_request":
                self._drop(client, close=(1011, "Client did not send a bus request"))
                return False
            client.joined = True
            self._queue(client, _text_event("bus_response", {"channel_info": CHANNEL_INFO}))
            return True
        try:
            if kind == "message":
                frames.append(frame_from_json(body))
            elif kind == "periodic_start":
                self._periodic(client, frame_from_json(body["msg"]), float(body["period"]),
                               body.get("duration"))
            elif kind == "periodic_stop":
                client.tasks.pop(int(body), threading.Event()).set()
        except (ValueError, TypeError, KeyError) as err:
            self._queue(client, _text_event("error", f"bad {kind} event: {err}"))
        return True

    def _periodic(self, client: _Client, frame: bytes, period_s: float, duration_s: float | None) -> None:
        """Send ``frame`` as from ``client`` every ``period_s`` (for ``duration_s``, or until stopped)."""
        arb_id = BINARY_MSG_STRUCT.unpack_from(frame, 1)[1]
        client.tasks.pop(arb_id, threading.Event()).set()
        stop = client.tasks[arb_id] = threading.Event()
        end = None if duration_s is None else time.monotonic() + float(duration_s)

        def run() -> None:
            while not stop.wait(period_s) and (end is None or time.monotonic() < end):
                self._inject(client, frame)

        threading.Thread(target=run, name="rig-bridge-periodic", daemon=True).start()

    def _fan_out(self, sender: _Client, frames: list[bytes]) -> None:
        """Stamp each frame with the relay time and queue it, serialised once, for every other client."""
        stamped = [f[:1] + _STAMP.pack(time.time()) + f[9:] for f in frames]
        binary = b"".join(ws_frame(BINARY, f) for f in stamped)
        text = None
        for client in self.clients:
            if client is sender or not client.joined or client.closing:
                continue
            if client.binary:
                client.out += binary
            else:
                if text is None:
                    text = b"".join(json_from_frame(f) for f in stamped)
                client.out += text

    def _queue(self, client: _Client, data: bytes) -> None:
        client.out += data

    def _flush(self) -> None:
        for client in list(self.clients):
            if not client.out:
                continue
            try:
                sent = client.sock.send(client.out)
            except BlockingIOError:
                sent = 0
            except OSError:
                self._drop(client)
                continue
            del client.out[:sent]
            if len(client.out) > MAX_BACKLOG_BYTES:
                print(f"rig bus: dropped {client.name}: {len(client.out) >> 20} MiB of frames not taken",
                      file=sys.stderr, flush=True)
                client.out.clear()
                self._drop(client)
                continue
            if client.writing != bool(client.out):
                client.writing = bool(client.out)
                events = selectors.EVENT_READ | (selectors.EVENT_WRITE if client.writing else 0)
                with contextlib.suppress(KeyError, ValueError):
                    self._selector.modify(client.sock, events, client)

    def _drop(self, client: _Client, close: tuple[int, str] | None = None) -> None:
        """Forget ``client``: stop its tasks, try once, without blocking, to send what is queued and a
        close frame (the hub thread never waits on one client: what the socket does not take is dropped
        with it), shut the socket's write side and release its handler thread (which closes the socket)."""
        client.closing = True
        client.stop_tasks()
        with contextlib.suppress(ValueError):
            self.clients.remove(client)
        with contextlib.suppress(KeyError, ValueError):
            self._selector.unregister(client.sock)
        with contextlib.suppress(OSError):
            if close is not None:
                client.out += ws_frame(CLOSE, struct.pack(">H", close[0]) + close[1].encode())
            if client.out:
                client.sock.send(client.out)
        with contextlib.suppress(OSError):
            client.sock.shutdown(socket.SHUT_WR)
        client.out.clear()
        client.done.set()


class _Handler(ClientRequestHandler):
    """python-can-remote's request handler behind the Origin and token checks (module docstring),
    whose websocket clients join the server's :class:`Hub`."""

    server: BridgeServer

    def do_GET(self) -> None:
        refusal = self._refusal()
        if refusal is None:
            super().do_GET()
            return
        status, reason = refusal
        print(f"rig bus: refused {self.address_string()}: {status} {reason}", file=sys.stderr, flush=True)
        self.send_error(status, reason)

    def start_websocket(self) -> None:
        """Answer the upgrade as python-can-remote does (binary protocol when offered), then hand the
        socket to the hub until the client leaves."""
        offered = [p.strip() for p in self.headers.get("Sec-WebSocket-Protocol", "can.json.v1").split(",")]
        binary = "can.binary+json.v1" in offered
        self.send_response(101)
        self.send_header("Upgrade", "WebSocket")
        self.send_header("Connection", "Upgrade")
        self.send_header("Sec-WebSocket-Accept", get_accept_key(self.headers["Sec-WebSocket-Key"]))
        self.send_header("Sec-WebSocket-Protocol", "can.binary+json.v1" if binary else "can.json.v1")
        self.end_headers()
        self.wfile.flush()
        self.server.hub.add(self.request, self.address_string(), binary)
        self.close_connection = True

    def _refusal(self) -> tuple[int, str] | None:
        origin = self.headers.get("Origin")
        if origin is not None and not is_loopback(urlparse(origin).hostname or ""):
            return 403, "foreign Origin"
        token = self.server.token
        if token is None:
            return None
        if self.headers.get("Upgrade", "").lower() != "websocket":
            return 403, "no web page on a bridge that requires a token"
        scheme, _, given = self.headers.get("Authorization", "").partition(" ")
        if scheme.lower() != "bearer" or not given:
            return 401, "token required"
        if not hmac.compare_digest(given.strip().encode(), token.encode()):
            return 403, "wrong token"
        return None


class BridgeServer(RemoteServer):
    """python-can-remote's HTTP server whose requests go through :class:`_Handler` and whose websocket
    clients share one :class:`Hub`; ``token`` None accepts any local client (still not a foreign
    Origin)."""

    def __init__(self, host: str, port: int, *, token: str | None = None) -> None:
        self.hub = Hub()  # first: a failed bind calls server_close
        super().__init__(host, port)
        self.RequestHandlerClass = _Handler
        self.token = token

    def server_close(self) -> None:
        super().server_close()
        self.hub.close()


def make_server(
    host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, token: str | None = None
) -> BridgeServer:
    """Bind the bridge server (not yet serving); with ``token``, only clients presenting it may connect.
    BusError if the port is in use or cannot be bound."""
    try:
        return BridgeServer(host, port, token=token)
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise BusError(
                f"port {port} on {host} is already in use (another `rig bus serve`?); "
                "stop it or choose another with --port"
            ) from err
        raise BusError(f"cannot bind the CAN bridge to {host}:{port}: {err.strerror or err}") from err


def serve(server: BridgeServer, *, stop: threading.Event | None = None, linger_s: float = 2.0) -> None:
    """Serve until SIGINT/SIGTERM (or ``stop`` is set), then take no new client, give the connected ones
    up to ``linger_s`` to leave, and close those left and the socket. The linger matters when every
    process of a session is told to stop at once (the session died: :func:`rig.core.procs.die_with_parent`):
    the logger still drains the bus and closes its file before the bridge goes.

    Must run in the main thread when it installs the signal handlers (``stop`` is None).
    """
    stop = threading.Event() if stop is None else stop
    previous = {}
    if threading.current_thread() is threading.main_thread():

        def _on_signal(signum: int, frame: FrameType | None) -> None:
            stop.set()

        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _on_signal)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1},
                              name="rig-bridge", daemon=True)
    thread.start()
    try:
        while not stop.wait(0.2):
            pass
    finally:
        server.shutdown()
        thread.join(5.0)
        deadline = time.monotonic() + linger_s
        while server.hub.clients and time.monotonic() < deadline:
            time.sleep(0.05)
        server.server_close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)

