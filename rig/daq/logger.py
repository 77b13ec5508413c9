"""The DAQ logger: every frame on the bus into an MCAP session file (format: :mod:`rig.daq.format`,
written by :class:`rig.daq.writer.SessionWriter`).

Crash safety (field notes, "MCAP"): messages sit in the writer's chunk until it is closed, so the
recorder closes the chunk and flushes the stream every ``flush_interval_s`` (default 0.5 s) and
whenever ``chunk_size`` is reached: a SIGKILL loses at most that interval, and the file reads with
``mcap.reader.NonSeekingReader`` up to its last chunk. SIGINT/SIGTERM end the loop and
:meth:`SessionRecorder.close` writes the statistics (:data:`~rig.daq.format.META_STATS`), the
summary and the footer.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can

from rig.can import Codec, FrameStats
from rig.core.protocol import State, label
from rig.daq import format as fmt
from rig.daq.writer import SessionWriter, dbc_channels, raw_frame_json, values_json

if TYPE_CHECKING:
    from rig.can.codec import Decoded
    from rig.daq.live import LiveServer

_MAX_DRAIN = 2000
HEARTBEAT = "LoggerHeartbeat"


class SessionRecorder:
    """Record received frames into a session file (:class:`~rig.daq.writer.SessionWriter`: the raw
    channel and one decoded channel per message of the codec's database), counting them.

    Use as a context manager; :meth:`record` takes one received frame and its receive time, and passes
    it on to ``live`` (:class:`~rig.daq.live.LiveServer`) when given.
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
        live: LiveServer | None = None,
    ) -> None:
        self.codec = codec
        self.live = live
        self.stats = FrameStats()
        self._writer = SessionWriter(
            path,
            channels=dbc_channels(codec.db.messages),
            metadata=metadata,
            attachments=attachments,
            chunk_size=chunk_size,
            flush_interval_s=flush_interval_s,
            clock=clock,
        )

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def record(self, msg: can.Message, rx_time_ns: int) -> None:
        """Write one frame (raw always; decoded when valid) and count it."""
        raw = raw_frame_json(msg.arbitration_id, bytes(msg.data), extended=msg.is_extended_id, fd=msg.is_fd)
        result = self.codec.decode(msg)
        self.stats.add(result)
        values = values_json(result.values) if result.valid else None
        self._writer.write(
            rx_time_ns,
            raw=raw,
            message=result.name if result.valid else None,
            values=values,
            publish_time_ns=int(msg.timestamp * 1e9) if msg.timestamp else None,
        )
        if self.live is not None:
            self.live.publish(rx_time_ns, raw=raw, result=result, values=values)

    def maybe_flush(self) -> None:
        """Close the chunk and flush the stream if ``flush_interval_s`` has passed."""
        self._writer.maybe_flush()

    def close(self) -> None:
        """Write :data:`~rig.daq.format.META_STATS` and the footer; close the file."""
        self._writer.close(self.stats.to_json())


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
    """Receive until ``should_stop()`` (or ``duration_s``), recording every frame; send LoggerHeartbeat
    when the database defines it (with only a car's own DBC the logger records and stays silent).

    The logger's own heartbeats are recorded as sent (a bus does not echo a client's own frames).
    After the stop, frames still queued in the transport (a logger that fell behind) are drained
    until one stamped after the stop arrives or the bus has been quiet for ``drain_quiet_s`` (at
    most ``drain_max_s``): nothing sent before the stop is lost.
    """
    codec = Codec(recorder.codec.db)
    heartbeat = HEARTBEAT in codec.names
    start = time.monotonic()
    next_heartbeat = start
    while not should_stop():
        now = time.monotonic()
        if duration_s is not None and now - start >= duration_s:
            break
        if heartbeat and now >= next_heartbeat:
            beat = codec.encode(HEARTBEAT, {"State": int(State.RUNNING)})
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

    def add(self, msg: can.Message, now: float) -> Decoded:
        """Count one frame; returns it decoded. Rates use the frame's own timestamp (the bridge's relay
        time) when it has one, so a monitor that falls behind still reports the rate on the bus, not its
        own."""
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
        return result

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
                out[beat] = label(State, self.latest[beat]["State"])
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
