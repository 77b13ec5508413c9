"""Send the frames of one step with one socket write on the python-can-remote bridge.

``RemoteBus.send`` frames and writes every CAN frame separately (a websocket frame masked byte by
byte in Python, then one ``sendall``): about 80 us per frame here, a quarter of the car daemon's
budget at 2.6 k frames/s. :class:`FrameBatcher` builds the same websocket frames (binary message
``[type=1][>dIBB timestamp, id, dlc, flags][data]``, client-masked as RFC 6455 requires) and
writes a step's frames in one ``sendall`` under the websocket's send lock. The bytes on the wire
are what ``RemoteBus.send`` would send, so the bridge and other clients see no difference. Any
other bus gets plain ``bus.send`` per frame.

With ``threaded=True`` the writes happen on a sender thread (``sendall`` releases the GIL), so a
slow bridge (TCP back-pressure) delays frames instead of stalling the caller's paced loop.

A write that fails (the bridge went away) raises in the caller, at that ``flush`` or, threaded, at the
next one: the bus's own error for it when the bus has a ``lost(err)`` method
(:class:`rig.can.remote.RigRemoteBus`), else the ``OSError``.
"""

from __future__ import annotations

import os
import queue
import struct
import threading

import can
from can_remote.protocol import (
    BINARY_MESSAGE_TYPE,
    BINARY_MSG_STRUCT,
    IS_BRS,
    IS_ESI,
    IS_EXTENDED_ID,
    IS_FD,
)

_WS_BINARY_FIN = 0x82


def xor_mask(data: bytes | bytearray, mask: bytes) -> bytes:
    """``data`` XOR the 4-byte websocket ``mask`` repeated (RFC 6455 5.3): masks and unmasks, in one
    integer operation instead of a Python loop over the bytes."""
    n = len(data)
    if not n:
        return b""
    key = int.from_bytes((mask * (n // 4 + 1))[:n], "big")
    return (int.from_bytes(data, "big") ^ key).to_bytes(n, "big")


class FrameBatcher:
    """``send(msg)`` queues, ``flush()`` writes the queue (one syscall on the remote bridge)."""

    def __init__(self, bus: can.BusABC, *, threaded: bool = False) -> None:
        self.bus = bus
        protocol = getattr(bus, "remote_protocol", None)
        ws = getattr(protocol, "_ws", None)
        usable = (
            ws is not None
            and getattr(protocol, "_use_binary", False)
            and getattr(ws, "mask", False)
            and hasattr(ws, "socket")
            and hasattr(ws, "_send_lock")
        )
        self._ws = ws if usable else None
        self._buffer = bytearray()
        self.frames = 0
        self._error: BaseException | None = None
        self._queue: queue.SimpleQueue[bytes | None] | None = None
        self._thread: threading.Thread | None = None
        if threaded and self._ws is not None:
            self._queue = queue.SimpleQueue()
            self._thread = threading.Thread(target=self._sender, name="rig-frame-sender", daemon=True)
            self._thread.start()

    def _sender(self) -> None:
        assert self._queue is not None
        while (data := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self._write(data)
                except OSError as err:
                    self._error = err

    def _write(self, data: bytes | bytearray) -> None:
        ws = self._ws
        with ws._send_lock:
            if not ws.closed:
                ws.socket.sendall(data)

    def _raise(self, err: BaseException) -> None:
        lost = getattr(self.bus, "lost", None)
        raise (lost(err) if callable(lost) else err) from err

    def close(self) -> None:
        """Flush and stop the sender thread (if any)."""
        self.flush()
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout=2.0)
            self._thread = None

    @property
    def batching(self) -> bool:
        return self._ws is not None

    def send(self, msg: can.Message) -> None:
        self.frames += 1
        if self._ws is None:
            self.bus.send(msg)
            return
        flags = (
            (IS_EXTENDED_ID if msg.is_extended_id else 0)
            | (IS_FD if msg.is_fd else 0)
            | (IS_BRS if msg.bitrate_switch else 0)
            | (IS_ESI if msg.error_state_indicator else 0)
        )
        payload = (
            bytes((BINARY_MESSAGE_TYPE,))
            + BINARY_MSG_STRUCT.pack(msg.timestamp, msg.arbitration_id, msg.dlc, flags)
            + bytes(msg.data)
        )
        n = len(payload)
        header = (
            bytes((_WS_BINARY_FIN, 0x80 | n))
            if n <= 125
            else struct.pack(">BBH", _WS_BINARY_FIN, 0x80 | 126, n)
        )
        mask = os.urandom(4)
        self._buffer += header + mask + xor_mask(payload, mask)

    def flush(self) -> None:
        if self._error is not None:
            self._raise(self._error)
        if not self._buffer:
            return
        if self._queue is not None:
            self._queue.put(bytes(self._buffer))
        else:
            try:
                self._write(self._buffer)
            except OSError as err:
                self._buffer.clear()
                self._raise(err)
        self._buffer.clear()
