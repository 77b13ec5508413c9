"""``rig recover``: rewrite a session file that was cut short (a killed logger: no summary, no footer,
maybe a partial last record) or damaged into a complete MCAP, through the one session writer
(:class:`rig.daq.writer.SessionWriter`), so every MCAP reader opens it with its summary and indexes.

The source is read record by record (mcap's ``StreamReader``, chunks decompressed and checked by
:func:`rig.daq.format.chunk_data`): everything up to the first record that cannot be read is kept, a
chunk that fails its CRC or does not decompress is left out and named. The channels are rebuilt from
their schema and metadata (:mod:`rig.daq.format`), the frames are written in file order with their log
and publish times, a raw frame and its decoded record under one sequence number as the logger wrote
them.
"""

from __future__ import annotations

import dataclasses
import io
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from zstandard import ZstdError

from rig.core.results import JsonFields
from rig.daq import format as fmt
from rig.daq.writer import DecodedChannel, SessionWriter
from rig.errors import ConfigError, SessionReadError

_READ_ERRORS = (McapError, CRCValidationError, ZstdError, EOFError, struct.error, ValueError, UnicodeError)


@dataclass(frozen=True, kw_only=True)
class RecoverResult(JsonFields):
    """What :func:`recover` kept: ``frames`` written (one sequence number each) holding ``messages``
    records; ``complete``: the source had its footer; ``stopped``: why reading ended early (empty when
    it did not); ``damaged``: chunks left out, with why; ``skipped_topics``: channels that are not
    session channels (left out)."""

    source: str
    output: str
    file_bytes: int
    frames: int
    messages: int
    complete: bool
    stopped: str
    damaged: tuple[str, ...]
    skipped_topics: tuple[str, ...]

    def summary(self) -> str:
        """One line for a reader."""
        state = "complete" if self.complete else f"cut short ({self.stopped})"
        damaged = f"; {len(self.damaged)} damaged chunks left out" if self.damaged else ""
        return (
            f"recovered {self.frames} frames ({self.messages} records) of {self.source} [{state}{damaged}] "
            f"into {self.output}"
        )


@dataclass
class SessionRecords:
    """Every record of a session file that could be read (:func:`read_records`), in file order:
    ``messages`` with their ``channels`` and ``schemas``, the session ``metadata`` and ``stats``, the
    ``attachments``; ``damaged``: one line per chunk left out; ``complete``: the footer was reached,
    else ``stopped`` says why reading ended."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    stats: dict[str, Any] | None = None
    attachments: dict[str, bytes] = field(default_factory=dict)
    attach_time_ns: int | None = None
    messages: list[Message] = field(default_factory=list)
    damaged: list[str] = field(default_factory=list)
    chunks: int = 0
    complete: bool = False
    stopped: str = ""

    def add(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            self.messages.append(record)
        elif isinstance(record, Metadata):
            if record.name == fmt.META_SESSION:
                self.metadata.update(record.metadata)
            elif record.name == fmt.META_STATS:
                try:
                    self.stats = json.loads(record.metadata.get("stats", ""))
                except json.JSONDecodeError:
                    self.stats = None
        elif isinstance(record, Attachment):
            self.attachments[record.name] = bytes(record.data)
            self.attach_time_ns = record.log_time if self.attach_time_ns is None else self.attach_time_ns
        elif isinstance(record, Chunk):
            self.chunks += 1
            try:
                data = fmt.chunk_data(record)
                records = breakup_chunk(dataclasses.replace(record, compression="", data=data))
            except (fmt.ChunkDamage, *_READ_ERRORS) as err:
                self.damaged.append(f"chunk {self.chunks}: {err}")
                return
            for inner in records:
                self.add(inner)


def read_records(path: str | Path) -> SessionRecords:
    """Every record of a session file that can be read, in file order, damaged chunks left out and named
    (:class:`SessionRecords`). The file is read into memory first, so a damaged length inside a record
    reads short instead of allocating what it claims. A file with nothing readable is a one-line
    :class:`~rig.errors.SessionReadError`."""
    path = Path(path)
    src = SessionRecords()
    try:
        data = path.read_bytes()
    except OSError as err:
        raise SessionReadError(f"{path}: cannot read session file: {err.strerror}") from err
    with io.BytesIO(data) as fh:
        reader = StreamReader(fh, emit_chunks=True, record_size_limit=max(len(data), 1))
        try:
            for record in reader.records:
                src.add(record)
            src.complete = True
        except _READ_ERRORS as err:
            if not src.channels and not src.metadata and not src.messages:
                raise SessionReadError(f"{path}: not a readable MCAP session ({type(err).__name__})") from err
            src.stopped = f"{type(err).__name__} after {len(src.messages)} records"
    return src


def _decoded_channel(channel: Channel, schema: Schema | None) -> DecodedChannel:
    """A ``/can/<Message>`` channel back from its record: units, roles and source names from its JSON
    schema's properties (:func:`rig.daq.format.decoded_schema`; a file written before units were a
    field has them as descriptions), frame id, cycle time and source from its metadata."""
    units: dict[str, str] = {}
    roles: dict[str, str] = {}
    sources: dict[str, str] = {}
    try:
        props = json.loads(schema.data)["properties"] if schema is not None else {}
        units = {str(k): str(v.get("unit", v.get("description", ""))) for k, v in props.items()}
        roles = {str(k): str(v["role"]) for k, v in props.items() if "role" in v}
        sources = {str(k): str(v["source_name"]) for k, v in props.items() if "source_name" in v}
    except (ValueError, KeyError, TypeError, AttributeError):
        units = {}
    meta = channel.metadata
    try:
        frame_id = int(meta["frame_id"], 16) if meta.get("frame_id") else None
        cycle = float(meta.get("cycle_time_ms", "0") or 0)
    except ValueError:
        frame_id, cycle = None, 0.0
    return DecodedChannel(
        channel.topic[len(fmt.TOPIC_PREFIX) :], units, frame_id, cycle, meta.get("source", ""), roles, sources
    )


def recover(source: str | Path, output: str | Path) -> RecoverResult:
    """Rewrite ``source`` (a session file cut short or damaged) into a complete session file
    ``output`` (module docstring)."""
    source, output = Path(source), Path(output)
    if not source.is_file():
        raise SessionReadError(f"{source}: session file not found")
    if output.exists() and output.resolve() == source.resolve():
        raise ConfigError(f"{output}: the output must not be the file being recovered")
    src = read_records(source)
    raw_id: int | None = None
    decoded: dict[int, DecodedChannel] = {}
    skipped: list[str] = []
    for cid, ch in src.channels.items():
        if ch.topic == fmt.TOPIC_RAW:
            raw_id = cid
        elif ch.topic.startswith(fmt.TOPIC_PREFIX):
            decoded[cid] = _decoded_channel(ch, src.schemas.get(ch.schema_id))
        else:
            skipped.append(ch.topic)
    frames = records = 0
    with SessionWriter(
        output,
        channels=decoded.values(),
        metadata=src.metadata,
        attachments=src.attachments,
        raw=raw_id is not None,
        attach_time_ns=src.attach_time_ns,
    ) as writer:
        frame: dict[str, Any] | None = None

        def flush() -> None:
            nonlocal frames
            if frame is not None:
                writer.write(
                    frame["log"],
                    raw=frame.get("raw"),
                    message=frame.get("message"),
                    values=frame.get("values"),
                    publish_time_ns=frame["publish"],
                )
                frames += 1

        for msg in src.messages:
            is_raw = msg.channel_id == raw_id
            channel = decoded.get(msg.channel_id)
            if not is_raw and channel is None:
                continue
            slot = "raw" if is_raw else "values"
            if frame is None or frame["seq"] != msg.sequence or slot in frame:
                flush()
                frame = {"log": msg.log_time, "seq": msg.sequence, "publish": msg.publish_time}
            frame[slot] = bytes(msg.data)
            if channel is not None:
                frame["message"] = channel.message
            records += 1
        flush()
        writer.close(src.stats)
    return RecoverResult(
        source=str(source),
        output=str(output),
        file_bytes=source.stat().st_size,
        frames=frames,
        messages=records,
        complete=src.complete,
        stopped=src.stopped,
        damaged=tuple(src.damaged),
        skipped_topics=tuple(sorted(skipped)),
    )
