"""Opening a python-can bus from CLI flags or a mapping, and starting/stopping the loopback bridge.

Transports (``-i/--interface``):

* ``remote`` (default): the python-can-remote bridge, channel ``ws://127.0.0.1:54701/``
  (start it with ``rig bus serve``); TCP, so reliable and ordered between processes.
* ``socketcan``: Linux SocketCAN, default channel ``vcan0`` (``scripts/setup-vcan.sh``).
* ``virtual``: python-can's in-process bus, default channel ``rig``.
* any other python-can interface, with its own channel.

A bridge started with a token (``rig bus serve --token-file FILE``, and every session's private bridge)
takes only clients presenting it: ``--bus-token-file FILE`` (key ``token_file``), read by
:class:`rig.can.remote.RigRemoteBus`, the client of every ``remote`` bus opened here.

``--bus-config FILE`` reads a python-can configuration file (``can.util.load_config``; section
``[default]`` or ``--bus-context NAME``); flags given on the command line override it. Without
``--bus-config`` python-can's environment variables and default files are not consulted, so an
unrelated ``~/.canrc`` cannot redirect the rig. The flags and their defaults are in
:mod:`rig.can.options` (light to import).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from typing import Any

import can
from can_remote.websocket import WebsocketClosed

from rig.can.options import DEFAULT_HOST, DEFAULT_PORT, bus_config
from rig.core.procs import die_with_parent, stop_process
from rig.errors import BusError

BUS_LOST: tuple[type[BaseException], ...] = (can.CanError, OSError, WebsocketClosed)
"""What ``send``/``recv`` raise when the transport goes away (bridge stopped, interface down): catch
these in a loop and turn them into a :class:`~rig.errors.BusError` or a clean stop."""


def open_bus(args_or_mapping: argparse.Namespace | Mapping[str, Any] | None = None) -> can.BusABC:
    """Open a python-can bus from parsed :func:`add_bus_arguments` flags or a mapping with the same
    keys (``interface``, ``channel``, ``bitrate``, ``fd``, ``data_bitrate``, ``bus_kwargs``,
    ``bus_config``, ``bus_context``). Raises BusError with a one-line, actionable message."""
    config = bus_config(args_or_mapping or {})
    interface = config["interface"]
    channel = config.get("channel")
    if interface not in can.VALID_INTERFACES:
        known = ", ".join(sorted(can.VALID_INTERFACES))
        raise BusError(f"unknown CAN interface {interface!r}; python-can knows: {known}")
    if interface == "socketcan":
        missing = socketcan_missing(channel)
        if missing:
            raise BusError(f"socketcan channel {channel}: {missing}")
    if interface != "remote" and "token_file" in config:
        raise BusError(f"a bus token file ({config['token_file']}) is for -i remote only, not -i {interface}")
    try:
        if interface == "remote":
            from rig.can.remote import RigRemoteBus

            kwargs = {k: v for k, v in config.items() if k != "interface"}
            bus = RigRemoteBus(**kwargs)
        else:
            bus = can.Bus(**config)
    except BusError:
        raise
    except OSError as err:
        if interface == "remote":
            raise BusError(_bridge_hint(channel, err)) from err
        hint = " (create it with scripts/setup-vcan.sh)" if interface == "socketcan" else ""
        raise BusError(f"cannot open {interface} channel {channel}: {err.strerror or err}{hint}") from err
    except can.CanError as err:
        if interface == "remote":
            raise BusError(_bridge_hint(channel, err)) from err
        raise BusError(f"cannot open {interface} channel {channel}: {err}") from err
    except (TypeError, ValueError) as err:
        raise BusError(f"cannot open {interface} channel {channel}: {err}") from err
    if interface == "remote":
        _no_delay(bus)
    return bus


def _no_delay(bus: can.BusABC) -> None:
    """Switch Nagle's algorithm off on the bridge client's TCP socket (python-can-remote exposes
    ``bus.socket``; its server already does the same on its side): small frames must leave when sent,
    not when the previous one is acknowledged (measured here: receive spacing error max 3.9 ms with
    Nagle, 0.9 ms without, 1200 frames at 400 frames/s)."""
    sock = getattr(bus, "socket", None)
    if isinstance(sock, socket.socket) and sock.family in (socket.AF_INET, socket.AF_INET6):
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


def close_bus(bus: can.BusABC) -> None:
    """Shut a bus down, ignoring :data:`BUS_LOST` (a remote client whose bridge stopped first raises
    ``OSError`` from ``shutdown()``)."""
    try:
        bus.shutdown()
    except BUS_LOST:
        can.BusABC.shutdown(bus)  # mark it shut down, so BusABC.__del__ does not try again


def socketcan_missing(channel: str | None = "vcan0") -> str | None:
    """Why SocketCAN ``channel`` cannot be used here (None when it can): no AF_CAN, or no such interface."""
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no AF_CAN (SocketCAN is Linux-only); use -i remote with `rig bus serve`"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as err:
        return (f"this system has no SocketCAN (AF_CAN: {err.strerror}); use -i remote with `rig bus serve`, "
                "or -i virtual")
    if channel and not os.path.exists(f"/sys/class/net/{channel}"):
        return f"no network interface {channel}; create it with scripts/setup-vcan.sh"
    return None


def _bridge_hint(channel: str | None, err: BaseException) -> str:
    port = DEFAULT_PORT
    if channel and channel.rstrip("/").rsplit(":", 1)[-1].isdigit():
        port = int(channel.rstrip("/").rsplit(":", 1)[-1])
    reason = getattr(err, "strerror", None) or str(err) or type(err).__name__
    return (f"no CAN bridge at {channel} ({reason}); start one with `rig bus serve --port {port}` "
            "or choose another bus with -i/-c")


def port_accepts(port: int, host: str = DEFAULT_HOST, timeout_s: float = 0.2) -> bool:
    """True when something accepts TCP connections on host:port."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def free_port(host: str = DEFAULT_HOST) -> int:
    """A TCP port that is free on ``host`` right now (for tests and sessions)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def start_bridge(
    port: int = DEFAULT_PORT,
    *,
    host: str = DEFAULT_HOST,
    timeout_s: float = 15.0,
    token_file: str | None = None,
) -> subprocess.Popen:
    """Start ``python -m rig bus serve --host HOST --port PORT [--token-file FILE]`` and wait until it
    accepts connections.

    Returns the process (stop it with :func:`stop_process`, after its clients). Raises BusError if
    it exits early (its stderr line is quoted, e.g. port in use) or is not up within ``timeout_s``.
    """
    # stderr goes to a file, not a pipe: nobody drains a pipe during a long session
    with tempfile.TemporaryFile(mode="w+") as log:
        token = ["--token-file", token_file] if token_file else []
        proc = subprocess.Popen(
            [sys.executable, "-m", "rig", "bus", "serve", "--host", host, "--port", str(port), *token],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=log,
            preexec_fn=die_with_parent(),
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                log.seek(0)
                err = log.read().strip().splitlines()
                raise BusError(f"CAN bridge on port {port} exited with code {proc.returncode}: "
                               f"{err[-1] if err else 'no message'}")
            if port_accepts(port, host):
                return proc
            time.sleep(0.05)
    stop_process(proc)
    raise BusError(f"CAN bridge on {host}:{port} did not accept connections within {timeout_s:g} s")


