"""The loopback CAN bridge: python-can-remote's ``RemoteServer`` over a python-can ``virtual`` bus.

Each websocket client gets its own server-side virtual bus on one shared channel, so the server
process is the hub: a frame one client sends reaches every other client (not the sender). The
server is given ``interface=`` (not python-can-remote's CLI default ``bustype=``, deprecated in
python-can 4 and removed in 5) and binds 127.0.0.1 unless another host is asked for.

Who may connect (:class:`_Handler`): a websocket upgrade with a foreign ``Origin`` (a web page of
another site, anything but none or a loopback origin) is refused 403, so no browser tab can reach the
bus; with a token (:func:`make_server` ``token``) only upgrades carrying ``Authorization: Bearer
<token>`` are accepted (401 without, 403 wrong, compared in constant time) and python-can-remote's
web page is not served (403). Each refusal is one line on stderr.
"""

from __future__ import annotations

import contextlib
import errno
import hmac
import ipaddress
import signal
import sys
import threading
import time
from types import FrameType
from urllib.parse import urlparse

from can_remote.server import ClientRequestHandler, RemoteServer

from rig.can.options import DEFAULT_HOST, DEFAULT_PORT
from rig.errors import BusError

BRIDGE_CHANNEL = "rig-bridge"


def is_loopback(host: str) -> bool:
    """``host`` (a name or an address) is this machine only: ``localhost``, 127.0.0.0/8 or ::1."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class _Handler(ClientRequestHandler):
    """python-can-remote's request handler behind the Origin and token checks (module docstring)."""

    server: BridgeServer

    def do_GET(self) -> None:
        refusal = self._refusal()
        if refusal is None:
            super().do_GET()
            return
        status, reason = refusal
        print(f"rig bus: refused {self.address_string()}: {status} {reason}", file=sys.stderr, flush=True)
        self.send_error(status, reason)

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
    """``RemoteServer`` whose requests go through :class:`_Handler`; ``token`` None accepts any local
    client (still not a foreign Origin)."""

    def __init__(self, host: str, port: int, *, token: str | None = None, **config: object) -> None:
        super().__init__(host, port, **config)
        self.RequestHandlerClass = _Handler
        self.token = token


def make_server(
    host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, token: str | None = None
) -> BridgeServer:
    """Bind the bridge server (not yet serving); with ``token``, only clients presenting it may connect.
    BusError if the port is in use or cannot be bound."""
    try:
        return BridgeServer(host, port, token=token, interface="virtual", channel=BRIDGE_CHANNEL)
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise BusError(
                f"port {port} on {host} is already in use (another `rig bus serve`?); "
                "stop it or choose another with --port"
            ) from err
        raise BusError(f"cannot bind the CAN bridge to {host}:{port}: {err.strerror or err}") from err


def serve(server: RemoteServer, *, stop: threading.Event | None = None, linger_s: float = 2.0) -> None:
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
        while server.clients and time.monotonic() < deadline:
            time.sleep(0.05)
        for client in list(server.clients):
            client.running = False
            with contextlib.suppress(OSError):
                client.close()
        server.server_close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
