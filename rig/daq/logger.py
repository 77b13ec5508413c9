"""The DAQ logger: every frame on the bus into an MCAP session file (format: :mod:`rig.daq.format`).

Crash safety (field notes, "MCAP"): messages sit in the writer's chunk until it is closed, so the
recorder closes the chunk and flushes the stream every ``flush_interval_s`` (default 0.5 s) and
whenever ``chunk_size`` is reached: a SIGKILL loses at most that interval, and the file reads with
``mcap.reader.NonSeekingReader`` up to its last chunk. SIGINT/SIGTERM end the loop and
:meth:`SessionRecorder.close` writes the statistics (:data:`~rig.daq.format.META_STATS`), the
summary and the footer.
"""

from __future__ import annotations

import base64
import json
import time
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import can
import yaml
from mcap.writer import CompressionType, Writer

from rig import __version__
from rig.can import Codec, FrameStats
from rig.core.protocol import State
from rig.daq import format as fmt
from rig.errors import ConfigError, SessionReadError

_MAX_DRAIN = 2000


def nominal_car_yaml(path: str | Path) -> bytes:
    """The car file without its ``truth`` section (what a session may record)."""
    try:
        raw = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f"{path}: cannot read car file: {err}") from err
    if isinstance(raw, dict):
        raw.pop("truth", None)
    return yaml.safe_dump(raw, sort_keys=False).encode()


def session_metadata(
    *,
    car_name: str = "",
    plan_name: str = "",
    dbc_name: str = "",
    physics_dt_s: float = 0.0,
    source: str = "rig logger",
) -> dict[str, str]:
    """The :data:`~rig.daq.format.META_SESSION` record (all values strings)."""
    return {
        "software_version": __version__,
        "start_time_utc": datetime.now(UTC).isoformat(timespec="milliseconds"),
        "car_name": car_name,
        "plan_name": plan_name,
        "dbc_name": dbc_name,
        "physics_dt_s": repr(float(physics_dt_s)),
        "source": source,
    }


class SessionRecorder:
    """Write frames to an MCAP session file: raw channel, decoded channels, metadata, attachments.

    Use as a context manager; :meth:`record` takes one received frame and its receive time.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        codec: Codec,
        metadata: Mapping[str, str],
        attachments: Mapping[str, bytes] = {},
        chunk_size: int = 256 * 1024,
        flush_interval_s: float = 0.5,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.codec = codec
        self.stats = FrameStats()
        self.flush_interval_s = flush_interval_s
        self._clock = clock
        try:
            self._stream = self.path.open("wb")
        except OSError as err:
            raise SessionReadError(f"{self.path}: cannot create session file: {err.strerror}") from err
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"rig {__version__}")
        raw_schema = self._writer.register_schema(
            "rig.CanFrame", "jsonschema", json.dumps(fmt.RAW_FRAME_SCHEMA).encode()
        )
        self._raw_channel = self._writer.register_channel(fmt.TOPIC_RAW, "json", raw_schema)
        self._channels: dict[str, int] = {}
        self._sequence = 0
        for message in codec.db.messages:
            units = {s.name: s.unit or "" for s in message.signals}
            schema = self._writer.register_schema(
                f"rig.{message.name}", "jsonschema", fmt.decoded_schema(message.name, units)
            )
            self._channels[message.name] = self._writer.register_channel(
                fmt.decoded_topic(message.name),
                "json",
                schema,
                metadata={
                    "frame_id": f"0x{message.frame_id:X}",
                    "cycle_time_ms": str(message.cycle_time or 0),
                },
            )
        self._writer.add_metadata(fmt.META_SESSION, dict(metadata))
        for name, data in attachments.items():
            now = time.time_ns()
            self._writer.add_attachment(now, now, name, "text/plain", data)
        self._writer.flush()
        self._last_flush = clock()
        self.closed = False

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def record(self, msg: can.Message, rx_time_ns: int) -> None:
        """Write one frame (raw always; decoded when valid) and count it."""
        data = bytes(msg.data)
        raw = {
            "id": msg.arbitration_id,
            "extended": msg.is_extended_id,
            "fd": msg.is_fd,
            "dlc": len(data),
            "data": base64.b64encode(data).decode(),
        }
        publish_ns = int(msg.timestamp * 1e9) if msg.timestamp else rx_time_ns
        self._sequence += 1
        self._writer.add_message(
            self._raw_channel, rx_time_ns, json.dumps(raw).encode(), publish_ns, self._sequence
        )
        result = self.codec.decode(msg)
        self.stats.add(result)
        if result.valid:
            self._writer.add_message(
                self._channels[result.name],
                rx_time_ns,
                json.dumps(result.values).encode(),
                publish_ns,
                self._sequence,
            )
        self.maybe_flush()

    def maybe_flush(self) -> None:
        """Close the chunk and flush the stream if ``flush_interval_s`` has passed."""
        now = self._clock()
        if now - self._last_flush >= self.flush_interval_s:
            self._writer.flush()
            self._last_flush = now

    def close(self) -> None:
        """Write :data:`~rig.daq.format.META_STATS` and the footer; close the file."""
        if self.closed:
            return
        self.closed = True
        self._writer.add_metadata(fmt.META_STATS, {"stats": json.dumps(self.stats.to_json())})
        self._writer.finish()
        self._stream.close()


def run_logger(
    bus: can.BusABC,
    recorder: SessionRecorder,
    *,
    should_stop: Callable[[], bool],
    heartbeat_period_s: float = 0.1,
    duration_s: float | None = None,
    drain_quiet_s: float = 0.3,
    drain_max_s: float = 10.0,
) -> FrameStats:
    """Receive until ``should_stop()`` (or ``duration_s``), recording every frame; send LoggerHeartbeat.

    The logger's own heartbeats are recorded as sent (a bus does not echo a client's own frames).
    After the stop, frames still queued in the transport (a logger that fell behind) are drained
    until one stamped after the stop arrives or the bus has been quiet for ``drain_quiet_s`` (at
    most ``drain_max_s``): nothing sent before the stop is lost.
    """
    codec = Codec(recorder.codec.db)
    start = time.monotonic()
    next_heartbeat = start
    while not should_stop():
        now = time.monotonic()
        if duration_s is not None and now - start >= duration_s:
            break
        if now >= next_heartbeat:
            beat = codec.encode("LoggerHeartbeat", {"State": int(State.RUNNING)})
            bus.send(beat)
            recorder.record(beat, time.time_ns())
            next_heartbeat += heartbeat_period_s
            if next_heartbeat < now:
                next_heartbeat = now + heartbeat_period_s
        for i in range(_MAX_DRAIN):
            msg = bus.recv(timeout=0 if i else 0.05)
            if msg is None:
                break
            recorder.record(msg, time.time_ns())
        recorder.maybe_flush()
    stopped_at = time.time()
    end = time.monotonic() + drain_max_s
    while time.monotonic() < end:
        msg = bus.recv(timeout=drain_quiet_s)
        if msg is None:
            break
        recorder.record(msg, time.time_ns())  # record() flushes when due
        if msg.timestamp >= stopped_at:  # relayed after the stop: the backlog is recorded
            break
    return recorder.stats


def session_attachments(
    *, car: str | Path | None, plan: str | Path | None, dbc: list[Path]
) -> dict[str, bytes]:
    """Attachments of a session: ``car.yaml`` (nominal only), ``plan.yaml`` and each DBC file by name."""
    out: dict[str, bytes] = {}
    if car is not None:
        out[fmt.ATTACH_CAR] = nominal_car_yaml(car)
    if plan is not None:
        try:
            out[fmt.ATTACH_PLAN] = Path(plan).read_bytes()
        except OSError as err:
            raise ConfigError(f"{plan}: cannot read plan: {err.strerror}") from err
    for path in dbc:
        out[Path(path).name] = Path(path).read_bytes()
    return out


def read_stats(path: str | Path) -> dict[str, Any] | None:
    """The :data:`~rig.daq.format.META_STATS` record of a finished session, or None."""
    from mcap.reader import make_reader

    with Path(path).open("rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == fmt.META_STATS:
                return json.loads(record.metadata["stats"])
    return None


class BusMonitor:
    """Live statistics of a bus for ``rig monitor``: frames/s per message, latest values, faults."""

    def __init__(self, codec: Codec, *, window_s: float = 2.0) -> None:
        self.codec = codec
        self.window_s = window_s
        self.stats = FrameStats()
        self.latest: dict[str, dict[str, float]] = {}
        self.times: dict[str, list[float]] = {}
        self.start: float | None = None
        self.last = 0.0

    def add(self, msg: can.Message, now: float) -> None:
        """Count one frame. Rates use the frame's own timestamp (the bridge's relay time) when it has
        one, so a monitor that falls behind still reports the rate on the bus, not its own."""
        stamp = msg.timestamp or now
        if self.start is None:
            self.start = stamp
        self.last = stamp
        result = self.codec.decode(msg)
        self.stats.add(result)
        if result.valid:
            self.latest[result.name] = result.values
            times = self.times.setdefault(result.name, [])
            times.append(stamp)
            if len(times) > 4096 or times[0] < stamp - self.window_s:
                cut = next((i for i, t in enumerate(times) if t >= stamp - self.window_s), len(times))
                del times[:cut]

    def rates_hz(self) -> dict[str, float]:
        """Frames per second of each message over the last ``window_s`` of bus time."""
        if self.start is None:
            return {}
        span = min(self.window_s, self.last - self.start)
        if span <= 0:
            return {}
        return {
            name: sum(1 for t in times if t > self.last - span) / span for name, times in self.times.items()
        }

    def faults(self) -> dict[str, Any]:
        """Fault flags of the latest CarStatus and the states in the heartbeats."""
        status = self.latest.get("CarStatus", {})
        out: dict[str, Any] = {k: int(v) for k, v in status.items() if k.startswith("Fault") and v}
        for beat in ("RigHeartbeat", "CarHeartbeat", "LoggerHeartbeat"):
            if beat in self.latest:
                value = int(self.latest[beat]["State"])
                out[beat] = State(value).name.lower() if value in State._value2member_map_ else "?"
        return out

    def snapshot(self) -> dict[str, Any]:
        """JSON-ready: rates, latest values, faults, frame statistics."""
        return {
            "rates_hz": self.rates_hz(),
            "latest": self.latest,
            "faults": self.faults(),
            "stats": self.stats.to_json(),
        }

    def table(self) -> str:
        """A text table: one line per message seen."""
        rates = self.rates_hz()
        lines = [f"{'message':<18} {'Hz':>7} {'lost':>6} {'bad':>5}  latest"]
        for name in sorted(self.latest):
            st = self.stats.messages.get(name)
            values = ", ".join(
                f"{k}={v:.4g}" for k, v in self.latest[name].items() if k not in ("Checksum", "Counter")
            )
            lines.append(
                f"{name:<18} {rates.get(name, 0.0):7.1f} {st.lost if st else 0:6d} "
                f"{st.corrupt if st else 0:5d}  {values}"
            )
        faults = self.faults()
        lines.append("faults/states: " + (", ".join(f"{k}={v}" for k, v in faults.items()) or "none"))
        return "\n".join(lines)
