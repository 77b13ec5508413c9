"""The loopback CAN bridge: python-can-remote's ``RemoteServer`` over a python-can ``virtual`` bus.

Each websocket client gets its own server-side virtual bus on one shared channel, so the server
process is the hub: a frame one client sends reaches every other client (not the sender). The
server is given ``interface=`` (not python-can-remote's CLI default ``bustype=``, deprecated in
python-can 4 and removed in 5) and binds 127.0.0.1 unless another host is asked for.
"""

from __future__ import annotations

import contextlib
import errno
import signal
import threading
from types import FrameType

from can_remote.server import RemoteServer

from rig.can.options import DEFAULT_HOST, DEFAULT_PORT
from rig.errors import BusError

BRIDGE_CHANNEL = "rig-bridge"


def make_server(host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> RemoteServer:
    """Bind the bridge server (not yet serving). BusError if the port is in use or cannot be bound."""
    try:
        return RemoteServer(host, port, interface="virtual", channel=BRIDGE_CHANNEL)
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise BusError(
                f"port {port} on {host} is already in use (another `rig bus serve`?); "
                "stop it or choose another with --port"
            ) from err
        raise BusError(f"cannot bind the CAN bridge to {host}:{port}: {err.strerror or err}") from err


def serve(server: RemoteServer, *, stop: threading.Event | None = None) -> None:
    """Serve until SIGINT/SIGTERM (or ``stop`` is set), then close every client and the socket.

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
        for client in list(server.clients):
            client.running = False
            with contextlib.suppress(OSError):
                client.close()
        server.server_close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
