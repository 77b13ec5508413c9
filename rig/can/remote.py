"""The bridge's token and its client: :class:`RigRemoteBus` is python-can-remote's ``RemoteBus`` that
presents a token, says why a bridge refused it, and names a bridge that went away.

A session's private bridge accepts only clients that send ``Authorization: Bearer <token>`` in the
websocket upgrade (:mod:`rig.can.bridge` checks it). The token is ``secrets.token_urlsafe(32)`` in a
file only the user can read (mode 0600); processes get the file's path, never the token on their
command line (which every local user can read in ``ps``).
"""

from __future__ import annotations

import base64
import os
import secrets
import select
import stat
import struct
import sys
from http.client import HTTPConnection, HTTPSConnection
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import can
from can_remote.client import DEFAULT_SSL_CONTEXT, RemoteBus, RemoteClientProtocol
from can_remote.websocket import WebSocket, WebsocketClosed, get_accept_key

from rig.core.batch import xor_mask
from rig.errors import BusError, BusLostError

PROTOCOLS = ["can.binary+json.v1", "can.json.v1"]
RECV_BYTES = 65536
"""The most a client reads from its socket at once."""


def write_token(path: Path) -> str:
    """Write a new token to ``path`` (created, mode 0600; an existing file is refused); the token."""
    token = secrets.token_urlsafe(32)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as err:
        raise BusError(f"{path}: cannot create the bridge token file: {err.strerror or err}") from err
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token


def read_token(path: str | Path, *, private: bool = False) -> str:
    """The token in ``path``. ``private``: refuse a file that other users can read (as ssh does)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        token = path.read_text().strip()
    except OSError as err:
        raise BusError(f"{path}: cannot read the bridge token: {err.strerror or err}") from err
    if private and mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise BusError(
            f"{path}: others may read or change the bridge token (mode {mode & 0o777:o}); chmod 600 {path}"
        )
    if not token or not token.isascii() or any(c.isspace() for c in token):
        raise BusError(f"{path}: not a bridge token (one line of printable ASCII expected)")
    return token


def bridge_address(channel: str) -> str:
    """``host:port`` of a ``ws://host:port/`` channel."""
    return urlparse(channel if "://" in channel else "ws://" + channel).netloc or channel


class _WebSocket(WebSocket):
    """python-can-remote's client websocket whose upgrade sends our headers and turns a refusal into a
    :class:`BusError` with the bridge's status and reason (the original asserts), which reads the socket
    into a buffer (one ``recv`` for all the frames that have arrived, where the original makes two or
    three per frame) and masks what it sends with one integer XOR (the original loops over the bytes)."""

    def connect(
        self, protocols: list[str], headers: dict[str, str] | None = None, ssl_context: Any = None
    ) -> None:
        self._received = bytearray()
        url = urlparse(self.url, scheme="ws")
        self._ssl = url.scheme == "wss"
        conn = HTTPSConnection(url.netloc, context=ssl_context) if self._ssl else HTTPConnection(url.netloc)
        key = base64.b64encode(os.urandom(16)).decode()
        conn.request(
            "GET",
            url.path or "/",
            headers={
                **(headers or {}),
                "User-Agent": f"python-can/{can.__version__} ({sys.platform})",
                "Upgrade": "websocket",
                "Connection": "Upgrade",
                "Sec-WebSocket-Key": key,
                "Sec-WebSocket-Version": "13",
                "Sec-WebSocket-Protocol": ",".join(protocols),
            },
        )
        res = conn.getresponse()
        if res.status != 101:
            conn.close()
            hint = "; give its token file with --bus-token-file" if res.status == 401 else ""
            raise BusError(
                f"the bus bridge at {url.netloc} refused the connection: {res.status} {res.reason}{hint}"
            )
        self.protocol = res.getheader("Sec-WebSocket-Protocol")
        if res.getheader("Sec-WebSocket-Accept") != get_accept_key(key) or self.protocol not in protocols:
            conn.close()
            raise BusError(f"{url.netloc} is not a python-can-remote bridge (bad websocket upgrade)")
        self.socket = conn.sock

    def _pull(self) -> None:
        data = self.socket.recv(RECV_BYTES)
        if not data:
            raise WebsocketClosed(1006, "Socket closed unexpectedly")
        self._received += data

    def _read_exactly(self, n: int) -> bytearray:
        while len(self._received) < n:
            self._pull()
        out = self._received[:n]
        del self._received[:n]
        return out

    def wait(self, timeout: float | None = None) -> bool:
        """Data to read: already buffered, or on the socket within ``timeout``."""
        if self._received:
            return True
        if select.select([self.socket], [], [], timeout)[0]:
            self._pull()
            return True
        return False

    def send_frame(self, opcode: int, data: bytes | bytearray = b"") -> None:
        n = len(data)
        if n <= 125:
            header = bytes((0x80 | opcode, 0x80 | n))
        elif n <= 0xFFFF:
            header = struct.pack(">BBH", 0x80 | opcode, 0x80 | 126, n)
        else:
            header = struct.pack(">BBQ", 0x80 | opcode, 0x80 | 127, n)
        mask = os.urandom(4)
        frame = header + mask + xor_mask(data, mask)
        with self._send_lock:
            if not self.closed:
                self.socket.sendall(frame)


class RigRemoteBus(RemoteBus):
    """``RemoteBus`` with a token (``token`` or ``token_file``). ``recv``/``send`` raise
    :class:`~rig.errors.BusLostError` ("bus bridge at HOST:PORT went away") when the bridge is gone,
    and ``shutdown`` of such a bus does not raise."""

    def __init__(
        self,
        channel: str,
        *,
        token: str | None = None,
        token_file: str | None = None,
        ssl_context: Any = None,
        **config: Any,
    ) -> None:
        if token_file is not None:
            token = read_token(token_file)
        url = channel if "://" in channel else "ws://" + channel
        headers = {"Authorization": f"Bearer {token}"} if token else None
        websocket = _WebSocket(
            url, PROTOCOLS, headers=headers, ssl_context=ssl_context or DEFAULT_SSL_CONTEXT
        )
        self.remote_protocol = RemoteClientProtocol(config, websocket)
        self.socket = websocket.socket
        self.channel_info = self.remote_protocol.channel_info
        self.channel = channel
        self._lost: BusLostError | None = None
        can.BusABC.__init__(self, channel)

    def lost(self, err: BaseException) -> BusLostError:
        """The error for a transport failure ``err``: the bridge went away (kept for later calls)."""
        if self._lost is None:
            self._lost = BusLostError(f"bus bridge at {bridge_address(self.channel)} went away")
            self._lost.__cause__ = err
        return self._lost

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._lost is not None:
            raise self._lost
        try:
            return super().recv(timeout)
        except (WebsocketClosed, OSError) as err:
            raise self.lost(err) from err

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._lost is not None:
            raise self._lost
        try:
            super().send(msg, timeout)
        except (WebsocketClosed, OSError) as err:
            raise self.lost(err) from err

    def shutdown(self) -> None:
        try:
            super().shutdown()
        except (WebsocketClosed, OSError, ValueError):
            can.BusABC.shutdown(self)
