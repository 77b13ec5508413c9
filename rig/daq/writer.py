"""The one writer of MCAP session files (layout: :mod:`rig.daq.format`), used by the logger, ``rig import``
and the synthetic sessions.

:class:`SessionWriter` owns the mcap ``Writer`` (zstd chunks of ``chunk_size`` bytes), the ``/can/raw``
channel, one decoded ``/can/<Message>`` channel per message with its JSON schema and channel metadata
(``frame_id``, ``cycle_time_ms``), the :data:`~rig.daq.format.META_SESSION` record and the attachments
(written when the file is opened, so a file cut short still has them), the CRCs (each chunk's and the
data section's, checked by :func:`rig.analysis.reader.read_session`), the
:data:`~rig.daq.format.META_STATS` record (written at :meth:`SessionWriter.close`) and the crash safety:
with ``flush_interval_s`` it closes the chunk and flushes the stream at least that often (field notes,
"MCAP"), so a SIGKILL loses at most that interval and the file reads with
``mcap.reader.NonSeekingReader`` up to its last chunk.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import yaml
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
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
    ``cycle_time_ms`` and, when given, the ``source`` that made it (channel metadata); ``roles`` (signal
    -> rig role) and, for an imported log, ``sources`` (signal -> the log's own channel name) go into
    the schema (:func:`~rig.daq.format.decoded_schema`)."""

    message: str
    units: Mapping[str, str]
    frame_id: int | None = None
    cycle_time_ms: float = 0.0
    source: str = ""
    roles: Mapping[str, str] = field(default_factory=dict)
    sources: Mapping[str, str] = field(default_factory=dict)

    @property
    def topic(self) -> str:
        """``/can/<message>`` (:func:`~rig.daq.format.decoded_topic`)."""
        return fmt.decoded_topic(self.message)

    def schema(self) -> bytes:
        """The channel's JSON schema (:func:`~rig.daq.format.decoded_schema`)."""
        return fmt.decoded_schema(self.message, self.units, roles=self.roles, sources=self.sources)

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
    as the codec records them (:func:`rig.can.codec.record_names`), with the rig role of each signal the
    rig's protocol gives one (:data:`rig.core.protocol.ROLES`)."""
    from rig.can.codec import record_names
    from rig.core.protocol import ROLES

    messages = list(messages)
    return [
        DecodedChannel(
            name,
            {s.name: s.unit or "" for s in m.signals},
            frame_id=m.frame_id,
            cycle_time_ms=float(m.cycle_time or 0),
            roles={s.name: ROLES[name, s.name] for s in m.signals if (name, s.name) in ROLES},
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


_VALUES_TEMPLATES: dict[tuple[str, ...], str] = {}


def values_json(values: Mapping[str, float]) -> bytes:
    """A decoded record: the JSON object of a frame's SI values as ``json.dumps(values).encode()`` writes
    it: for finite int and float values (both print as ``repr``) from a template made once per set of
    signal names; a NaN or infinity (an IEEE float signal of a car's DBC) through ``json.dumps`` itself,
    whose ``NaN``/``Infinity`` the readers take (``repr`` would write ``nan``, which no JSON reader does)."""
    vals = tuple(values.values())
    if not math.isfinite(sum(vals)):  # a NaN or inf among them (or a sum past the float range)
        return json.dumps(values).encode()
    names = tuple(values)
    template = _VALUES_TEMPLATES.get(names)
    if template is None:
        fields = ", ".join(json.dumps(name).replace("%", "%%") + ": %r" for name in names)
        template = _VALUES_TEMPLATES[names] = "{" + fields + "}"
    return (template % vals).encode()


_MESSAGE_HEADER = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel", "<u2"),
        ("sequence", "<u4"),
        ("log", "<u8"),
        ("publish", "<u8"),
    ]
)
_MESSAGE_OPCODE = 0x05
PENDING_RECORDS = 512
"""Records :meth:`SessionWriter.write` collects before adding them to the chunk in one batch."""


class _PackedIndex(MessageIndex):
    """One channel's message index in a chunk, its entries packed by numpy in one call (mcap's own
    ``MessageIndex.write`` packs 8 bytes a call); the same bytes."""

    def write(self, stream: RecordBuilder) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(np.asarray(self.records, dtype="<u8").reshape(-1).tobytes())
        stream.finish_record()


class _BatchWriter(Writer):
    """mcap's ``Writer`` with :meth:`add_messages`, the batch form of ``add_message``.

    mcap's Python writer has no batch API and spends about 3.2 us a message in ``add_message`` (this
    path 0.6 us, both on 200k small JSON messages); a log import writes hundreds of thousands.
    :meth:`add_messages` fills the writer's chunk builder, its message indices and its statistics as
    ``add_message`` does, one chunk at a time with the record headers packed by numpy (MCAP spec,
    "Message" record: opcode 0x05, length, channel id u16, sequence u32, log and publish time u64), and
    closes each chunk where ``add_message`` would: the file is byte for byte the one ``add_message``
    writes (``tests/test_daq_writer.py``). It reads mcap's private writer state, so ``pyproject.toml``
    pins mcap below 2.
    """

    def add_messages(
        self,
        channel_ids: np.ndarray,
        log_times_ns: np.ndarray,
        payloads: list[bytes],
        sequences: np.ndarray,
        publish_times_ns: np.ndarray | None = None,
    ) -> None:
        """``add_message(channel_ids[i], log_times_ns[i], payloads[i], publish_times_ns[i], sequences[i])``
        for every i, in order (publish time default: the log time)."""
        n = len(payloads)
        if n == 0:
            return
        sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=n) + _MESSAGE_HEADER.itemsize
        head = np.empty(n, dtype=_MESSAGE_HEADER)
        head["opcode"] = _MESSAGE_OPCODE
        head["length"] = sizes - 9
        head["channel"] = channel_ids
        head["sequence"] = sequences
        head["log"] = log_times_ns
        head["publish"] = log_times_ns if publish_times_ns is None else publish_times_ns
        stats = self._Writer__statistics  # type: ignore[attr-defined]
        builder = self._Writer__chunk_builder  # type: ignore[attr-defined]
        limit = self._Writer__chunk_size  # type: ignore[attr-defined]
        start = 0
        while start < n:
            ends = builder.count + np.cumsum(sizes[start:])
            over = np.flatnonzero(ends > limit)
            stop = start + int(over[0]) + 1 if over.size else n
            self._fill(
                builder,
                stats,
                head[start:stop],
                payloads[start:stop],
                ends[: stop - start] - sizes[start:stop],
            )
            if builder.count > limit:
                self._Writer__finalize_chunk()  # type: ignore[attr-defined]
            start = stop

    @staticmethod
    def _fill(builder: Any, stats: Any, head: np.ndarray, payloads: list[bytes], offsets: np.ndarray) -> None:
        """One chunk's share of a batch: its records, message index entries, times and counts."""
        packed = head.tobytes()
        width = _MESSAGE_HEADER.itemsize
        parts: list[bytes] = [b""] * (2 * len(payloads))
        parts[0::2] = [packed[i : i + width] for i in range(0, len(packed), width)]
        parts[1::2] = payloads
        builder.record_writer.write(b"".join(parts))
        times = head["log"]
        channels = head["channel"]
        first_seen, first = np.unique(channels, return_index=True)
        for channel in first_seen[np.argsort(first)].tolist():
            sel = channels == channel
            index = builder.message_indices.setdefault(channel, _PackedIndex(channel_id=channel, records=[]))
            index.records.extend(zip(times[sel].tolist(), offsets[sel].tolist(), strict=True))
            stats.channel_message_counts[channel] += int(np.count_nonzero(sel))
        lo, hi = int(times.min()), int(times.max())
        builder.message_start_time = lo if builder.num_messages == 0 else min(builder.message_start_time, lo)
        builder.message_end_time = max(builder.message_end_time, hi)
        builder.num_messages += len(payloads)
        stats.message_start_time = lo if stats.message_count == 0 else min(stats.message_start_time, lo)
        stats.message_end_time = max(stats.message_end_time, hi)
        stats.message_count += len(payloads)


class SessionWriter:
    """Write one session file; use as a context manager (module docstring).

    ``channels``: the decoded channels (topics ``/can/<message>``); ``raw``: also the ``/can/raw``
    channel. ``metadata`` is the :data:`~rig.daq.format.META_SESSION` record and ``attachments`` (name ->
    bytes) are stamped ``attach_time_ns`` (default: now, ns since the Unix epoch). :meth:`write` adds one
    frame's records under one sequence number; :meth:`close` adds the stats record and the footer.
    A file that cannot be created is a one-line :class:`~rig.errors.SessionReadError`.

    :meth:`write` collects up to :data:`PENDING_RECORDS` records and adds them in one
    :meth:`_BatchWriter.add_messages` call (the same file as one ``add_message`` each); they go in before
    every flush, so a crash still loses at most ``flush_interval_s``.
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
        self._writer = _BatchWriter(
            self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True
        )
        self._writer.start(profile="", library=f"rig {__version__}")
        self._raw: int | None = None
        if raw:
            schema = self._writer.register_schema(fmt.RAW_SCHEMA_NAME, fmt.SCHEMA_ENCODING, fmt.raw_schema())
            self._raw = self._writer.register_channel(fmt.TOPIC_RAW, fmt.MESSAGE_ENCODING, schema)
        self._channels: dict[str, int] = {}
        for ch in channels:
            schema = self._writer.register_schema(
                fmt.decoded_schema_name(ch.message), fmt.SCHEMA_ENCODING, ch.schema()
            )
            self._channels[ch.message] = self._writer.register_channel(
                ch.topic, fmt.MESSAGE_ENCODING, schema, metadata=ch.metadata()
            )
        self._writer.add_metadata(fmt.META_SESSION, dict(metadata))
        stamp = time.time_ns() if attach_time_ns is None else attach_time_ns
        for name, data in attachments.items():
            media = _MEDIA_TYPES.get(Path(name).suffix.lower(), "text/plain")
            self._writer.add_attachment(stamp, stamp, name, media, data)
        self._writer.flush()
        self._last_flush = clock()
        self._sequence = 0
        self._pending: tuple[list[int], list[int], list[bytes], list[int], list[int]] = ([], [], [], [], [])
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
        channels, times, payloads, publishes, sequences = self._pending
        if raw is not None:
            if self._raw is None:
                raise ValueError(f"{self.path}: no {fmt.TOPIC_RAW} channel (opened with raw=False)")
            channels.append(self._raw)
            payloads.append(raw)
        if message is not None and values is not None:
            channels.append(self._channels[message])
            payloads.append(values)
        grown = len(channels) - len(times)
        times.extend((log_time_ns,) * grown)
        publishes.extend((publish,) * grown)
        sequences.extend((self._sequence,) * grown)
        if len(channels) >= PENDING_RECORDS:
            self._add_pending()
        if self.flush_interval_s is not None:
            self.maybe_flush()

    def _add_pending(self) -> None:
        """Add the records :meth:`write` has collected to the file's chunk."""
        channels, times, payloads, publishes, sequences = self._pending
        if not channels:
            return
        self._writer.add_messages(
            np.array(channels, dtype=np.uint16),
            np.array(times, dtype=np.uint64),
            payloads,
            np.array(sequences, dtype=np.uint32),
            np.array(publishes, dtype=np.uint64),
        )
        for part in self._pending:
            part.clear()

    def write_records(
        self,
        log_times_ns: Sequence[int] | np.ndarray,
        messages: Sequence[str | None],
        payloads: Sequence[bytes],
    ) -> int:
        """Many records at once (``rig import``), record i at ``log_times_ns[i]`` on ``messages[i]``'s
        channel (None: ``/can/raw``, :func:`raw_frame_json`) holding ``payloads[i]``, each its own sequence
        number, published at its log time (:meth:`_BatchWriter.add_messages`); one flush check at the end.
        Returns how many were written."""
        ids: dict[str | None, int] = dict(self._channels)
        if self._raw is not None:
            ids[None] = self._raw
        n = len(payloads)
        if not len(log_times_ns) == len(messages) == n:
            raise ValueError(
                f"{self.path}: {len(log_times_ns)} times, {len(messages)} messages, {n} payloads"
            )
        try:
            channels = np.fromiter((ids[m] for m in messages), dtype=np.uint16, count=n)
        except KeyError as err:
            raise ValueError(f"{self.path}: no channel for {err.args[0]!r}") from None
        self._add_pending()
        sequences = np.arange(self._sequence + 1, self._sequence + 1 + n, dtype=np.uint32)
        self._writer.add_messages(
            channels, np.asarray(log_times_ns, dtype=np.uint64), list(payloads), sequences
        )
        self._sequence += n
        if self.flush_interval_s is not None:
            self.maybe_flush()
        return n

    def maybe_flush(self) -> None:
        """Close the chunk and flush the stream if ``flush_interval_s`` has passed since the last flush."""
        now = self._clock()
        if self.flush_interval_s is not None and now - self._last_flush >= self.flush_interval_s:
            self._add_pending()
            self._writer.flush()
            self._last_flush = now

    def close(self, stats: Mapping[str, Any] | None = None) -> None:
        """Write ``stats`` (when given) as :data:`~rig.daq.format.META_STATS`, the summary and the footer;
        close the file. A second call does nothing."""
        if self.closed:
            return
        self.closed = True
        self._add_pending()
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
