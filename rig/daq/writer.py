"""The one writer of MCAP session files (layout: :mod:`rig.daq.format`), used by the logger, ``rig import``
and the synthetic sessions.

:class:`SessionWriter` owns the mcap ``Writer`` (zstd chunks of ``chunk_size`` bytes), the ``/can/raw``
channel, one decoded ``/can/<Message>`` channel per message with its JSON schema and channel metadata
(``frame_id``, ``cycle_time_ms``), the :data:`~rig.daq.format.META_SESSION` record and the attachments
(written when the file is opened, so a file cut short still has them), the
:data:`~rig.daq.format.META_STATS` record (written at :meth:`SessionWriter.close`) and the crash safety:
with ``flush_interval_s`` it closes the chunk and flushes the stream at least that often (field notes,
"MCAP"), so a SIGKILL loses at most that interval and the file reads with
``mcap.reader.NonSeekingReader`` up to its last chunk.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import yaml
from mcap.writer import CompressionType, Writer

from rig import __version__
from rig.daq import format as fmt
from rig.errors import ConfigError, SessionReadError

if TYPE_CHECKING:
    from rig.model import CarConfig

_MEDIA_TYPES = {".yaml": "application/yaml", ".yml": "application/yaml"}


@dataclass(frozen=True)
class DecodedChannel:
    """The decoded channel of one message: ``units`` (signal -> unit, in the order of the JSON objects),
    the bus ``frame_id`` (None for a channel that was never a frame, e.g. an imported log's), the
    ``cycle_time_ms`` and, when given, the ``source`` that made it (channel metadata)."""

    message: str
    units: Mapping[str, str]
    frame_id: int | None = None
    cycle_time_ms: float = 0.0
    source: str = ""

    def metadata(self) -> dict[str, str]:
        """The channel metadata record (:mod:`rig.daq.format`)."""
        out = {
            "frame_id": "" if self.frame_id is None else f"0x{self.frame_id:X}",
            "cycle_time_ms": repr(float(self.cycle_time_ms)),
        }
        if self.source:
            out["source"] = self.source
        return out


class _Signal(Protocol):
    name: str
    unit: str | None


class _DbcMessage(Protocol):
    name: str
    frame_id: int
    cycle_time: int | None

    @property
    def signals(self) -> Iterable[_Signal]: ...


def dbc_channels(messages: Iterable[_DbcMessage]) -> list[DecodedChannel]:
    """The decoded channels of DBC messages (cantools ``Message``: units, frame id, cycle time), named
    as the codec records them (:func:`rig.can.codec.record_names`)."""
    from rig.can.codec import record_names

    messages = list(messages)
    return [
        DecodedChannel(
            name,
            {s.name: s.unit or "" for s in m.signals},
            frame_id=m.frame_id,
            cycle_time_ms=float(m.cycle_time or 0),
        )
        for m, name in zip(messages, record_names(messages), strict=True)
    ]


_RAW_TEMPLATE = b'{"id": %d, "extended": %s, "fd": %s, "dlc": %d, "data": "%s"}'


def raw_frame_json(frame_id: int, data: bytes, *, extended: bool = False, fd: bool = False) -> bytes:
    """One ``/can/raw`` record (:data:`~rig.daq.format.RAW_FRAME_SCHEMA`), as ``json.dumps`` writes it."""
    return _RAW_TEMPLATE % (
        frame_id,
        b"true" if extended else b"false",
        b"true" if fd else b"false",
        len(data),
        base64.b64encode(data),
    )


class SessionWriter:
    """Write one session file; use as a context manager (module docstring).

    ``channels``: the decoded channels (topics ``/can/<message>``); ``raw``: also the ``/can/raw``
    channel. ``metadata`` is the :data:`~rig.daq.format.META_SESSION` record and ``attachments`` (name ->
    bytes) are stamped ``attach_time_ns`` (default: now, ns since the Unix epoch). :meth:`write` adds one
    frame's records under one sequence number; :meth:`close` adds the stats record and the footer.
    A file that cannot be created is a one-line :class:`~rig.errors.SessionReadError`.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        channels: Iterable[DecodedChannel],
        metadata: Mapping[str, str],
        attachments: Mapping[str, bytes] = {},
        raw: bool = True,
        attach_time_ns: int | None = None,
        chunk_size: int = 256 * 1024,
        flush_interval_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        channels = list(channels)
        self.path = Path(path)
        self.flush_interval_s = flush_interval_s
        self._clock = clock
        try:
            self._stream = self.path.open("wb")
        except OSError as err:
            raise SessionReadError(f"{self.path}: cannot create session file: {err.strerror}") from err
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"rig {__version__}")
        self._raw: int | None = None
        if raw:
            schema = self._writer.register_schema(
                "rig.CanFrame", "jsonschema", json.dumps(fmt.RAW_FRAME_SCHEMA).encode()
            )
            self._raw = self._writer.register_channel(fmt.TOPIC_RAW, "json", schema)
        self._channels: dict[str, int] = {}
        for ch in channels:
            schema = self._writer.register_schema(
                f"rig.{ch.message}", "jsonschema", fmt.decoded_schema(ch.message, dict(ch.units))
            )
            self._channels[ch.message] = self._writer.register_channel(
                fmt.decoded_topic(ch.message), "json", schema, metadata=ch.metadata()
            )
        self._writer.add_metadata(fmt.META_SESSION, dict(metadata))
        stamp = time.time_ns() if attach_time_ns is None else attach_time_ns
        for name, data in attachments.items():
            media = _MEDIA_TYPES.get(Path(name).suffix.lower(), "text/plain")
            self._writer.add_attachment(stamp, stamp, name, media, data)
        self._writer.flush()
        self._last_flush = clock()
        self._sequence = 0
        self.closed = False

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def write(
        self,
        log_time_ns: int,
        *,
        raw: bytes | None = None,
        message: str | None = None,
        values: bytes | None = None,
        publish_time_ns: int | None = None,
    ) -> None:
        """One frame at ``log_time_ns``: its ``/can/raw`` record (``raw``, :func:`raw_frame_json`) and/or
        its decoded record (``values``, a JSON object) on ``message``'s channel, under one sequence number;
        ``publish_time_ns`` defaults to the log time. Flushes when ``flush_interval_s`` has passed."""
        self._sequence += 1
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if raw is not None:
            if self._raw is None:
                raise ValueError(f"{self.path}: no {fmt.TOPIC_RAW} channel (opened with raw=False)")
            self._writer.add_message(self._raw, log_time_ns, raw, publish, self._sequence)
        if message is not None and values is not None:
            self._writer.add_message(self._channels[message], log_time_ns, values, publish, self._sequence)
        if self.flush_interval_s is not None:
            self.maybe_flush()

    def write_records(self, records: Iterable[tuple[int, str | None, bytes]]) -> int:
        """Many records at once (``rig import``): ``(log_time_ns, message, payload)`` with ``message``
        None for a ``/can/raw`` record (:func:`raw_frame_json`), each its own sequence number, published
        at its log time; one flush check at the end. Returns how many were written."""
        ids: dict[str | None, int] = dict(self._channels)
        if self._raw is not None:
            ids[None] = self._raw
        add = self._writer.add_message
        sequence = self._sequence
        try:
            for log_time_ns, message, payload in records:
                sequence += 1
                add(ids[message], log_time_ns, payload, log_time_ns, sequence)
        except KeyError as err:
            raise ValueError(f"{self.path}: no channel for {err.args[0]!r}") from None
        finally:
            count = sequence - self._sequence
            self._sequence = sequence
        if self.flush_interval_s is not None:
            self.maybe_flush()
        return count

    def maybe_flush(self) -> None:
        """Close the chunk and flush the stream if ``flush_interval_s`` has passed since the last flush."""
        now = self._clock()
        if self.flush_interval_s is not None and now - self._last_flush >= self.flush_interval_s:
            self._writer.flush()
            self._last_flush = now

    def close(self, stats: Mapping[str, Any] | None = None) -> None:
        """Write ``stats`` (when given) as :data:`~rig.daq.format.META_STATS`, the summary and the footer;
        close the file. A second call does nothing."""
        if self.closed:
            return
        self.closed = True
        if stats is not None:
            self._writer.add_metadata(fmt.META_STATS, {"stats": json.dumps(stats)})
        self._writer.finish()
        self._stream.close()


def nominal_car_yaml(car: str | Path | CarConfig) -> bytes:
    """The car (a car file, or a loaded car) without its ``truth`` section: what a session may record."""
    if not isinstance(car, str | Path):
        from rig.model import car_to_dict
        from rig.model.config import _plain

        plain = _plain(car_to_dict(dataclasses.replace(car, truth=None)))
        return yaml.safe_dump(plain, sort_keys=False).encode()
    try:
        raw = yaml.safe_load(Path(car).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f"{car}: cannot read car file: {err}") from err
    if isinstance(raw, dict):
        raw.pop("truth", None)
    return yaml.safe_dump(raw, sort_keys=False).encode()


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


def session_metadata(
    *,
    car_name: str = "",
    plan_name: str = "",
    dbc_name: str = "",
    physics_dt_s: float = 0.0,
    source: str = "rig logger",
    start_ns: int | None = None,
) -> dict[str, str]:
    """The :data:`~rig.daq.format.META_SESSION` record (all values strings, the keys of
    :data:`~rig.daq.format.SESSION_KEYS`); ``start_time_utc`` is ``start_ns`` (ns since the Unix epoch,
    default now) in ISO 8601 with ms."""
    start = time.time_ns() if start_ns is None else start_ns
    return {
        "software_version": __version__,
        "start_time_utc": datetime.fromtimestamp(start / 1e9, UTC).isoformat(timespec="milliseconds"),
        "car_name": car_name,
        "plan_name": plan_name,
        "dbc_name": dbc_name,
        "physics_dt_s": repr(float(physics_dt_s)),
        "source": source,
    }
