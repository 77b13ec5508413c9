"""The MCAP session format: the contract between the logger, the importers and the analysis (one writer:
:class:`rig.daq.writer.SessionWriter`).

A session file holds:

* ``/can/raw``: every frame as received, schema :data:`RAW_FRAME_SCHEMA` (JSON), ``log_time`` = the
  logger's receive time in integer ns since the Unix epoch.
* ``/can/<MessageName>``: one channel per DBC message, JSON objects of the decoded physical values
  (SI units, as scaled by the DBC) with schema :func:`decoded_schema` (each property's ``unit``, its
  rig ``role`` and, imported, the log's own ``source_name``); channel metadata holds
  ``frame_id`` (hex) and ``cycle_time_ms``. Sensor messages carry a ``SampleIdx`` signal that
  increments once per frame; sample ``i`` of a message with cycle time ``T`` was taken at
  ``t = i * T`` after the car daemon's start (16-bit, unwrapped by the reader).
* metadata record :data:`META_SESSION` (string map): see :data:`SESSION_KEYS`.
* metadata record :data:`META_STATS`, written when the logger finishes: frame, lost and corrupt
  counts per message as JSON under key ``stats``.
* attachments ``car.yaml`` (nominal car only, never the ``truth`` section), ``plan.yaml`` and the DBC.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mcap.records import Chunk

TOPIC_RAW = "/can/raw"
TOPIC_PREFIX = "/can/"
META_SESSION = "rig.session"
META_STATS = "rig.stats"
SESSION_KEYS = (
    "software_version",
    "start_time_utc",
    "car_name",
    "plan_name",
    "dbc_name",
    "physics_dt_s",
    "source",
)
ATTACH_CAR = "car.yaml"
ATTACH_PLAN = "plan.yaml"

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
RAW_SCHEMA_NAME = "rig.CanFrame"
RAW_FRAME_SCHEMA = {
    "title": RAW_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "id": {"type": "integer", "description": "arbitration id"},
        "extended": {"type": "boolean"},
        "fd": {"type": "boolean"},
        "dlc": {"type": "integer", "description": "data length in bytes"},
        "data": {"type": "string", "contentEncoding": "base64"},
    },
    "required": ["id", "extended", "fd", "dlc", "data"],
}


def decoded_topic(message_name: str) -> str:
    """Topic of the decoded channel of one DBC message."""
    return f"{TOPIC_PREFIX}{message_name}"


def raw_schema() -> bytes:
    """The JSON schema of ``/can/raw`` as written (:data:`RAW_FRAME_SCHEMA`)."""
    return json.dumps(RAW_FRAME_SCHEMA).encode()


def decoded_schema_name(message_name: str) -> str:
    """Schema name of a decoded message's channel."""
    return f"rig.{message_name}"


def decoded_schema(
    message_name: str,
    signals: Mapping[str, str],
    *,
    roles: Mapping[str, str] | None = None,
    sources: Mapping[str, str] | None = None,
) -> bytes:
    """JSON schema of a decoded message; ``signals`` maps signal name to unit. Each property holds its
    unit as the field ``unit`` (and, for readers that show descriptions only, as ``description``), the
    rig role it carries (``role``, from ``roles``) and, for an imported log, the name of the log's own
    channel (``source_name``, from ``sources``: a DBC ``Message.Signal``, a CSV column, an LVM channel)."""
    roles, sources = roles or {}, sources or {}

    def prop(name: str, unit: str) -> dict[str, str]:
        out = {"type": "number", "unit": unit, "description": unit}
        if name in roles:
            out["role"] = roles[name]
        if name in sources:
            out["source_name"] = sources[name]
            out["description"] = f"{unit}; {roles.get(name, name)} from {sources[name]}".lstrip("; ")
        return out

    schema = {
        "title": decoded_schema_name(message_name),
        "type": "object",
        "properties": {name: prop(name, unit) for name, unit in signals.items()},
    }
    return json.dumps(schema).encode()


MAX_CHUNK_BYTES = 1 << 30
"""Largest uncompressed chunk a reader accepts (the writers close chunks at 256 KiB)."""


class ChunkDamage(ValueError):
    """A chunk whose data cannot be trusted: bad compression, implausible size or CRC mismatch."""


def chunk_data(chunk: Chunk) -> bytes:
    """The records of a chunk, decompressed and checked (MCAP spec, "Chunk": ``uncompressed_size``,
    ``uncompressed_crc`` CRC-32 when non-zero; zstd or no compression). Raises :class:`ChunkDamage` with
    the reason; the size is checked against the zstd frame header before anything is allocated."""
    import zstandard

    size = chunk.uncompressed_size
    if size > MAX_CHUNK_BYTES:
        raise ChunkDamage(f"uncompressed size {size} bytes is implausible")
    if chunk.compression == "zstd":
        try:
            framed = zstandard.frame_content_size(chunk.data)
            if framed != size:
                raise ChunkDamage(f"zstd frame holds {framed} bytes, the chunk says {size}")
            data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=size)
        except zstandard.ZstdError as err:
            raise ChunkDamage(f"zstd data: {err}") from err
    elif chunk.compression == "":
        data = bytes(chunk.data)
    else:
        raise ChunkDamage(f"unknown compression {chunk.compression!r}")
    if len(data) != size:
        raise ChunkDamage(f"{len(data)} bytes of records, the chunk says {size}")
    crc = zlib.crc32(data)
    if chunk.uncompressed_crc not in (0, crc):
        raise ChunkDamage(f"CRC 0x{crc:08X}, expected 0x{chunk.uncompressed_crc:08X}")
    return data
