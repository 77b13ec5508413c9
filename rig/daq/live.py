"""The live view: the bus served over the Foxglove WebSocket protocol by foxglove-sdk (the optional extra
``rig[live]``), on 127.0.0.1 only. ``rig session --live`` serves it from the logger (``rig logger
--live``), ``rig monitor --foxglove`` from the monitor: processes that already read and decode every
frame, so the live view adds no bus client. Unwatched it costs about 0.8 us a message (``Channel.log``
with no subscriber); each message sent to a client costs tens of us of CPU in foxglove-sdk's sender
threads (measured: README, "Live view in Foxglove").

Channels (schema encoding ``jsonschema``, message encoding ``json``, log time = receive time in ns since
the Unix epoch):

* the session file's channels, with the same topics, schema names, schemas, channel metadata and payloads
  (:mod:`rig.daq.format`, :class:`rig.daq.writer.DecodedChannel`): ``/can/raw`` and one ``/can/<Message>``
  per DBC message;
* :data:`TOPIC_STATE`: :class:`RigState`, the nodes' heartbeat states, the car's hydraulics, guard,
  master and latest fault (``CarSafety``) and the fault flags of ``CarStatus``; published on each of
  those frames;
* :data:`TOPIC_PROGRESS`: the controller's progress (plan fraction, plan time and duration) as ``rig
  session`` reads it from the controller (it is not on the bus): fed to the logger's standard input as the
  controller's ``--progress`` JSON lines (:func:`follow_progress`). A standalone monitor has none.

foxglove-sdk speaks the protocol under the subprotocol name ``foxglove.sdk.v1`` (the Foxglove WebSocket
protocol ``foxglove.websocket.v1`` renamed, the messages unchanged); Foxglove connects with either.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import IO, TYPE_CHECKING, Any

from rig.core.protocol import CAR_SAFETY, HEARTBEAT, Fault, Hydraulics, State, label
from rig.daq import format as fmt
from rig.errors import BusError, ConfigError

if TYPE_CHECKING:
    from rig.can.codec import Decoded
    from rig.daq.writer import DecodedChannel

DEFAULT_LIVE_PORT = 8765
"""Foxglove's own default WebSocket port (``--live-port``; 0 = any free port, printed)."""
LIVE_HOST = "127.0.0.1"
TOPIC_STATE = "/rig/state"
TOPIC_PROGRESS = "/rig/progress"
EXTRA = "rig[live]"
CAR_HEARTBEAT = "CarHeartbeat"
LOGGER_HEARTBEAT = "LoggerHeartbeat"
CAR_STATUS = "CarStatus"
_HEARTBEATS = {CAR_HEARTBEAT: "car", HEARTBEAT: "controller", LOGGER_HEARTBEAT: "logger"}
_FAULT_PREFIX = "Fault"

STATE_SCHEMA: dict[str, Any] = {
    "title": "rig.State",
    "type": "object",
    "properties": {
        "car": {"type": "string", "description": "CarHeartbeat state (init, idle, running, ...); '' unheard"},
        "controller": {"type": "string", "description": "RigHeartbeat state; '' unheard"},
        "logger": {"type": "string", "description": "LoggerHeartbeat state; '' unheard"},
        "hydraulics": {"type": "string", "description": "CarSafety.Hydraulics: off, low, high; '' unheard"},
        "guard_closed": {"type": "boolean", "description": "CarSafety.GuardClosed"},
        "mastered": {"type": "boolean", "description": "CarSafety.Mastered: the car has a command master"},
        "fault": {
            "type": "string",
            "description": "CarSafety.Fault: the latest fault, none until one; '' unheard",
        },
        "faults": {
            "type": "array",
            "items": {"type": "string"},
            "description": "CarStatus fault flags set (watchdog, estop, actuator_limit, sensor_sat)",
        },
    },
}
PROGRESS_SCHEMA: dict[str, Any] = {
    "title": "rig.Progress",
    "type": "object",
    "properties": {
        "progress": {"type": "number", "description": "fraction of the plan's samples sent, 0..1"},
        "t_s": {"type": "number", "unit": "s", "description": "s, plan time of the last sample sent"},
        "duration_s": {"type": "number", "unit": "s", "description": "s, the plan's duration"},
    },
    "required": ["progress", "t_s", "duration_s"],
}


@dataclass
class RigState:
    """What :data:`TOPIC_STATE` carries (:data:`STATE_SCHEMA`), updated from the frames that hold it."""

    car: str = ""
    controller: str = ""
    logger: str = ""
    hydraulics: str = ""
    guard_closed: bool = False
    mastered: bool = False
    fault: str = ""
    faults: list[str] = field(default_factory=list)

    def update(self, message: str, values: dict[str, float]) -> bool:
        """Take one decoded frame; True when ``message`` is one this state is made of."""
        if message in _HEARTBEATS:
            setattr(self, _HEARTBEATS[message], label(State, values["State"]))
        elif message == CAR_SAFETY:
            self.hydraulics = label(Hydraulics, values["Hydraulics"])
            self.guard_closed = bool(values["GuardClosed"])
            self.mastered = bool(values["Mastered"])
            self.fault = label(Fault, values["Fault"])
        elif message == CAR_STATUS:
            self.faults = [_snake(k[len(_FAULT_PREFIX) :]) for k, v in values.items()
                           if k.startswith(_FAULT_PREFIX) and v]
        else:
            return False
        return True

    def to_json(self) -> dict[str, Any]:
        """The :data:`TOPIC_STATE` message (the fields by name)."""
        return asdict(self)


def _snake(name: str) -> str:
    """``ActuatorLimit`` -> ``actuator_limit``."""
    return "".join(f"_{c.lower()}" if c.isupper() and i else c.lower() for i, c in enumerate(name))


def require_sdk() -> Any:
    """The ``foxglove`` module; without foxglove-sdk installed a one-line :class:`~rig.errors.ConfigError`
    naming the extra."""
    try:
        import foxglove
    except ImportError:
        raise ConfigError(
            f"the live view needs foxglove-sdk: pip install '{EXTRA}' (or pip install foxglove-sdk)"
        ) from None
    return foxglove


class LiveServer:
    """A Foxglove WebSocket server on :data:`LIVE_HOST` with the session file's channels (module
    docstring). ``port`` 0 takes any free port (:attr:`port` says which). Without foxglove-sdk installed
    it raises a one-line :class:`~rig.errors.ConfigError` naming the extra; a port in use is a
    :class:`~rig.errors.BusError`."""

    def __init__(self, channels: Iterable[DecodedChannel], *, port: int = DEFAULT_LIVE_PORT,
                 raw: bool = True, name: str = "rig") -> None:
        foxglove = require_sdk()
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=name, host=LIVE_HOST, port=port, context=self._context)
        except RuntimeError as err:
            raise BusError(f"live view: cannot serve on {LIVE_HOST}:{port}: {err}") from None

        def channel(topic: str, schema_name: str, schema: bytes,
                    metadata: dict[str, str] | None = None) -> Any:
            return foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=schema_name, encoding=fmt.SCHEMA_ENCODING, data=schema),
                message_encoding=fmt.MESSAGE_ENCODING,
                context=self._context,
                metadata=metadata,
            )

        self._raw = channel(fmt.TOPIC_RAW, fmt.RAW_SCHEMA_NAME, fmt.raw_schema()) if raw else None
        self._channels = {
            ch.message: channel(ch.topic, fmt.decoded_schema_name(ch.message), ch.schema(), ch.metadata())
            for ch in channels
        }
        self._state_channel = channel(TOPIC_STATE, STATE_SCHEMA["title"], json.dumps(STATE_SCHEMA).encode())
        self._progress = channel(
            TOPIC_PROGRESS, PROGRESS_SCHEMA["title"], json.dumps(PROGRESS_SCHEMA).encode()
        )
        self.state = RigState()

    @property
    def port(self) -> int:
        """The TCP port it listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://127.0.0.1:PORT``: what Foxglove's "Open connection" takes."""
        return f"ws://{LIVE_HOST}:{self.port}"

    def publish(self, log_time_ns: int, *, raw: bytes | None, result: Decoded,
                values: bytes | None = None) -> None:
        """One received frame: its ``/can/raw`` record (``raw``, :func:`rig.daq.writer.raw_frame_json`) and,
        when valid, its decoded record (``values``, default the JSON of ``result.values``), and the
        :data:`TOPIC_STATE` message when the frame changes it."""
        if raw is not None and self._raw is not None:
            self._raw.log(raw, log_time=log_time_ns)
        if not result.valid or result.name not in self._channels:
            return
        payload = json.dumps(result.values).encode() if values is None else values
        self._channels[result.name].log(payload, log_time=log_time_ns)
        if self.state.update(result.name, result.values):
            self._state_channel.log(json.dumps(self.state.to_json()).encode(), log_time=log_time_ns)

    def progress(self, log_time_ns: int, fraction: float, t_s: float, duration_s: float) -> None:
        """One :data:`TOPIC_PROGRESS` message."""
        msg = {"progress": fraction, "t_s": t_s, "duration_s": duration_s}
        self._progress.log(json.dumps(msg).encode(), log_time=log_time_ns)

    def close(self) -> None:
        """Stop the server (clients are disconnected)."""
        self._server.stop()


def follow_progress(stream: IO[str], live: LiveServer) -> threading.Thread:
    """A daemon thread publishing the controller's ``--progress`` JSON lines read from ``stream`` (other
    lines are skipped) on :data:`TOPIC_PROGRESS` until the stream ends."""
    import time

    def run() -> None:
        for line in stream:
            try:
                obj = json.loads(line)
                live.progress(time.time_ns(), float(obj["progress"]), float(obj["t_s"]),
                              float(obj["duration_s"]))
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                continue

    thread = threading.Thread(target=run, name="live-progress", daemon=True)
    thread.start()
    return thread
