"""Read an MCAP session (rig/daq/format.py) into uniformly sampled, role-keyed SI signals.

One streaming pass (records in file order, no seeking, no summary needed; see :class:`_Scanner`)
collects the decoded ``/can/<Message>`` channels, the session metadata and the attachments;
``/can/raw`` is skipped (the decoded channels carry the same frames). A file cut
short (no footer, e.g. the logger was killed) is read up to the last complete record.

Memory: flat in session length. Payloads are decoded in batches as the file streams into temporary
files per message (:class:`_Table`); each message's time base is then worked out from its indices
alone and its channels written block by block into one temporary file of values
(rig.analysis.streams.FloatFile): ``Channel1D.values`` map it read-only, ``Channel1D.signal()``
reads it block by block (what rig.analysis.pipeline does), so a long session sits in the page cache.

Time base: sample ``i`` of a sensor message with cycle time ``T`` was taken at ``t = i T`` after
the car daemon started (format.py). ``SampleIdx`` is 16-bit: each message's indices are unwrapped
(``np.unwrap`` with period 65536); the number of wraps before the first logged frame is fixed
from receive times, which are only needed to within half a wrap period (>= 0.65 s at 10 us
cycles; 327 s at the default 5 ms), so the jitter of receive times never enters the time axis.
The reference is the message with the longest wrap period (assumed unwrapped: the daemon started
less than one of its wrap periods before the first frame, or all times shift together, which no
analysis sees). Messages without ``SampleIdx`` (commands) are numbered by their 4-bit ``Counter``
(:func:`counter_sequence`) and the whole sequence is placed on the cycle grid at one offset: the
earliest receive time relative to the frame number (the least-delayed frame; commands arrive in
bursts up to tens of ms late, so rounding each receive time to a cycle would invent both losses and
duplicates). That offset is the only use of receive times for values; a message with neither
``SampleIdx`` nor ``Counter`` falls back to rounding receive times.

Missing data: per message, frames lost = gaps in the unwrapped index or in the counter sequence,
duplicates dropped; lost samples are filled by linear interpolation and counted. Roles follow
rig/can/roles.py.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import operator
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata
from mcap.stream_reader import CRCValidationError, read_magic
from zstandard import ZstdError

from rig.analysis.results import ReadSummary
from rig.analysis.streams import ArraySignal, FloatFile, Shifted, Signal, Stored
from rig.core.protocol import ROLES, reorder_window
from rig.daq.format import META_SESSION, META_STATS, TOPIC_PREFIX, TOPIC_RAW, ChunkDamage, chunk_data
from rig.errors import ConfigError, SessionReadError

WRAP = 65536
_HEAD = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQ")
_IDX = struct.Struct("<HI")
SAMPLE_IDX = "SampleIdx"
COUNTER = "Counter"
COUNTER_PERIOD = 16


_READ_ERRORS = (
    McapError,
    CRCValidationError,
    struct.error,
    ZstdError,
    EOFError,
    UnicodeDecodeError,
    RuntimeError,
    ValueError,
)


@dataclass(frozen=True)
class MessageReport:
    """What was read of one decoded message channel."""

    name: str
    cycle_time_s: float
    frames: int
    lost: int
    duplicates: int
    corrupt: int
    t0_s: float
    duration_s: float
    timed_by: str
    reordered: int = 0


@dataclass(frozen=True)
class Damage:
    """A damaged part of a session file (its data dropped): ``where`` (``chunk 3`` or ``data section``),
    the byte ``offset`` of its record, the ``reason`` (CRC mismatch, bad compression) and the
    ``messages`` it held by its message indexes (None when unknown)."""

    where: str
    offset: int
    reason: str
    messages: int | None

    def describe(self) -> str:
        lost = "" if self.messages is None else f", {self.messages} messages lost"
        return f"{self.where} at byte {self.offset} ({self.reason}{lost})"


@dataclass(frozen=True)
class Channel1D:
    """One role's samples on a uniform grid: ``t = t0_s + k * dt_s``; ``filled``: interpolated samples.
    ``values`` of a session read from a file are a read-only memory map of its file of values
    (``stored``, a temporary file): :meth:`signal` reads them block by block without mapping them in."""

    role: str
    message: str
    t0_s: float
    dt_s: float
    values: np.ndarray
    filled: np.ndarray
    stored: Stored | None = field(default=None, repr=False, compare=False)

    @property
    def n(self) -> int:
        return int(self.values.shape[-1])

    def signal(self) -> Signal:
        """The values as a :class:`rig.analysis.streams.Signal`: read from the session's file of values
        block by block when ``values`` is its memory map (``stored``), else the array itself."""
        if self.stored is not None and self.stored.view is self.values:
            return self.stored
        return ArraySignal(self.values)


@dataclass
class Session:
    """A session read from MCAP: role signals, per-message reports, metadata and attachments."""

    path: str
    channels: dict[str, Channel1D]
    messages: dict[str, MessageReport]
    metadata: dict[str, str]
    logger_stats: dict[str, Any]
    attachments: dict[str, bytes]
    file_bytes: int
    bytes_read: int
    truncated: bool
    read_error: str = ""
    unused_topics: list[str] = field(default_factory=list)
    damage: list[Damage] = field(default_factory=list)

    def summary(self) -> ReadSummary:
        """What was read and what is missing (rig.analysis.results.ReadSummary)."""
        return ReadSummary(
            path=self.path,
            file_bytes=self.file_bytes,
            bytes_read=self.bytes_read,
            truncated=self.truncated,
            read_error=self.read_error,
            roles=tuple(sorted(self.channels)),
            messages=dict(sorted(self.messages.items())),
            frames=sum(m.frames for m in self.messages.values()),
            lost=sum(m.lost for m in self.messages.values()),
            logger_lost=self.logger_lost(),
            duration_s=max((m.t0_s + m.duration_s for m in self.messages.values()), default=0.0)
            - min((m.t0_s for m in self.messages.values()), default=0.0),
            metadata=dict(self.metadata),
            attachments=tuple(sorted(self.attachments)),
            damage=tuple(d.describe() for d in self.damage),
        )

    def logger_lost(self) -> int | None:
        """Frames the logger counted lost (META_STATS) over the messages read; None without stats."""
        per_message = self.logger_stats.get("messages") if isinstance(self.logger_stats, Mapping) else None
        if not isinstance(per_message, Mapping):
            return None
        counts = [per_message.get(n, {}) for n in self.messages]
        return sum(int(c.get("lost", 0)) for c in counts if isinstance(c, Mapping))

    def describe(self) -> str:
        """One line: how much was read and what is missing (used in error messages)."""
        s = self.summary()
        return (
            f"read {s.bytes_read} of {s.file_bytes} bytes, {s.frames} frames of "
            f"{len(self.messages)} messages ({s.duration_s:.2f} s), {s.lost} frames lost"
        )

    def aligned(self, roles: Sequence[str], *, fs_hz: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Put roles on one time grid over their common span: ``(t (n,), values (roles, n))``
        (:meth:`on_grid`, stacked)."""
        t, values = self.on_grid(roles, fs_hz=fs_hz)
        return t, np.stack(values)

    def on_grid(
        self, roles: Sequence[str], *, fs_hz: float | None = None
    ) -> tuple[np.ndarray, list[np.ndarray]]:
        """Roles on one time grid over their common span: ``(t (n,), [values (n,) per role])``
        (:meth:`grid`, whole: views of the channels where exact, no copy)."""
        grid = self.grid(roles, fs_hz=fs_hz)
        out = []
        for c, j in zip(grid.channels, grid.offsets, strict=True):
            if j is not None:
                out.append(c.values[j : j + grid.n])
            else:
                out.append(np.interp(grid.t(0, grid.n), c.t0_s + np.arange(c.n) * c.dt_s, c.values))
        return grid.t(0, grid.n), out

    def grid(self, roles: Sequence[str], *, fs_hz: float | None = None) -> Grid:
        """One time grid for ``roles`` over their common span (:class:`Grid`): that of the first role
        (or ``fs_hz`` if given). Roles on the same cycle time and phase are cut to their common index
        range (exact); others are linearly interpolated onto the grid."""
        missing = [r for r in roles if r not in self.channels]
        if missing:
            raise ConfigError(f"{self.path}: roles {missing} not in session; have {sorted(self.channels)}")
        chans = [self.channels[r] for r in roles]
        dt = 1.0 / fs_hz if fs_hz else chans[0].dt_s
        t_start = max(c.t0_s for c in chans)
        t_end = min(c.t0_s + (c.n - 1) * c.dt_s for c in chans)
        if t_end <= t_start:
            raise SessionReadError(f"{self.path}: roles {list(roles)} do not overlap in time")
        ref_t0 = chans[0].t0_s
        k0 = int(np.ceil((t_start - ref_t0) / dt - 1e-6))
        n = int(np.floor((t_end - ref_t0) / dt + 1e-6)) - k0 + 1
        t_first = ref_t0 + k0 * dt
        offsets: list[int | None] = []
        for c in chans:
            offset = (t_first - c.t0_s) / c.dt_s
            exact = abs(c.dt_s - dt) < 1e-12 * dt and abs(offset - round(offset)) < 1e-6
            offsets.append(round(offset) if exact else None)
        return Grid(ref_t0, dt, k0, n, chans, offsets)


@dataclass(frozen=True)
class Grid:
    """A time grid ``t_k = ref_t0_s + (k0 + k) dt_s``, ``k = 0 .. n - 1``, and the channels on it: each
    at an exact index ``offset`` of its own samples, or (None) linearly interpolated."""

    ref_t0_s: float
    dt_s: float
    k0: int
    n: int
    channels: list[Channel1D]
    offsets: list[int | None]

    def t(self, start: int, stop: int) -> np.ndarray:
        """Times of grid samples ``start`` to ``stop`` (s)."""
        return self.ref_t0_s + (self.k0 + np.arange(start, stop)) * self.dt_s

    def signals(self) -> list[Signal]:
        """Each channel on the grid as a :class:`rig.analysis.streams.Signal` (read block by block)."""
        return [
            Shifted(c.signal(), j, self.n) if j is not None else _OnGrid(c, self)
            for c, j in zip(self.channels, self.offsets, strict=True)
        ]


class _OnGrid(Signal):
    """A channel linearly interpolated onto a :class:`Grid`, block by block (np.interp over the
    channel's samples around each block: the same values as over all of them)."""

    def __init__(self, channel: Channel1D, grid: Grid):
        super().__init__(grid.n)
        self.channel, self.grid, self.source = channel, grid, channel.signal()

    def block(self, start: int, stop: int) -> np.ndarray:
        c, t = self.channel, self.grid.t(start, stop)
        if t.size == 0:
            return t
        lo = min(c.n - 1, max(0, int(np.floor((t[0] - c.t0_s) / c.dt_s)) - 2))
        hi = min(c.n, max(lo + 1, int(np.ceil((t[-1] - c.t0_s) / c.dt_s)) + 3))
        return np.interp(t, c.t0_s + np.arange(lo, hi) * c.dt_s, self.source.block(lo, hi))


DECODE_BATCH = 4096


class _Table:
    """A message's decoded frames, each file (:class:`FloatFile`: the page cache holds them, not the
    process) appended to batch by batch: ``values``, the ``width`` signal values frame by frame;
    ``tag``, its ``SampleIdx`` or ``Counter`` (when ``tagged``); ``times``, the log times (ns, int64
    bits; when ``timed``). :func:`_build` reads the tag and times whole, one message at a time, and the
    values block by block."""

    def __init__(self, width: int, *, tagged: bool, timed: bool):
        self.width = width
        self.values = FloatFile() if width else None
        self.tag = FloatFile() if tagged else None
        self.times = FloatFile() if timed else None
        self.n = 0

    def append(self, rows: np.ndarray, times: np.ndarray) -> None:
        """Append ``(width + tagged, m)`` decoded rows received at ``times`` (ns)."""
        if self.values is not None:
            self.values.write(self.n * self.width, rows[: self.width].T)
        if self.tag is not None:
            self.tag.write(self.n, rows[self.width])
        if self.times is not None:
            self.times.write(self.n, np.ascontiguousarray(times, dtype=np.int64).view(np.float64))
        self.n += rows.shape[1]

    def tags(self) -> np.ndarray:
        """The tag of every frame (empty when not tagged)."""
        return self.tag.read(0, self.n) if self.tag is not None else np.empty(0)

    def log_times(self) -> np.ndarray:
        """The log time of every frame (ns; empty when not timed)."""
        return self.times.read(0, self.n).view(np.int64) if self.times is not None else np.empty(0, np.int64)

    def frames(self, start: int, stop: int) -> np.ndarray:
        """Signal values of frames ``start`` to ``stop``: ``(stop - start, width)``."""
        if self.values is None:
            return np.empty((stop - start, 0))
        return self.values.read(start * self.width, (stop - start) * self.width).reshape(-1, self.width)


@dataclass
class _Raw:
    """One decoded message channel as read so far: ``payloads`` and ``log_times`` not yet decoded
    (at most about :data:`DECODE_BATCH`), the rest decoded into the float ``table`` (rows ``names``: the
    role signals present in the first payload, then its ``SampleIdx`` or else ``Counter``; frames with
    a value missing or not finite dropped, ``corrupt`` counts them; :class:`_Table`: the values in a
    temporary file), so a long session is held as numbers on disk, never as per-frame bytes.
    Log times are kept per frame only for messages without ``SampleIdx``: an indexed message needs
    only its first frame's (``first_good_time``)."""

    name: str
    cycle_time_s: float
    signals: dict[str, str]
    payloads: list[bytes] = field(default_factory=list)
    log_times: list[int] = field(default_factory=list)
    first: dict[str, Any] | None = None
    first_log_time: int = 0
    names: list[str] = field(default_factory=list)
    table: _Table = field(default_factory=lambda: _Table(0, tagged=False, timed=False))
    first_good_time: int | None = None
    corrupt: int = 0

    def decode(self, *, force: bool = False) -> None:
        """Decode the pending payloads (:func:`_decode_rows`) when there are a batch of them (or any,
        with ``force``). The first payload that parses as an object fixes ``names``; payloads before it
        are counted corrupt."""
        if not self.payloads or (len(self.payloads) < DECODE_BATCH and not force):
            return
        payloads, log_times = self.payloads, self.log_times
        self.payloads, self.log_times = [], []
        if self.first is None:
            for k, payload in enumerate(payloads):
                with contextlib.suppress(ValueError, UnicodeDecodeError):
                    row = json.loads(payload)
                    if isinstance(row, dict):
                        self.first, self.first_log_time = row, log_times[k]
                        break
            else:
                self.corrupt += len(payloads)
                return
            self.corrupt += k
            payloads, log_times = payloads[k:], log_times[k:]
            sigs = [sig for sig in self.signals if sig in row]
            tag = [SAMPLE_IDX] if SAMPLE_IDX in row else [COUNTER] if COUNTER in row else []
            self.names = [*sigs, *tag]
            self.table = _Table(len(sigs), tagged=bool(tag), timed=tag != [SAMPLE_IDX])
        table, bad = _decode_rows(payloads, self.names)
        times = np.asarray(log_times, dtype=np.int64)
        good = np.all(np.isfinite(table), axis=0)
        if not good.all():
            table, times = table[:, good], times[good]
        self.corrupt += bad
        if not times.size:
            return
        self.table.append(table, times)
        if self.first_good_time is None:
            self.first_good_time = int(times[0])


def _signals_of(name: str, roles: Mapping[tuple[str, str], str]) -> dict[str, str]:
    return {sig: role for (msg, sig), role in roles.items() if msg == name}


def read_session(
    path: str | Path,
    *,
    allow_truncated: bool = False,
    allow_damaged: bool = False,
    roles: Mapping[tuple[str, str], str] | None = None,
) -> Session:
    """Read a session file in one pass.

    Raises :class:`SessionReadError` (one line, with what could be read) for a missing, empty or
    non-MCAP file, a file with no decoded sensor data, a truncated file (cut short: no summary or footer)
    unless ``allow_truncated`` and a damaged one (a chunk or the data section failing its CRC,
    :class:`Damage`) unless ``allow_damaged``; then ``Session.truncated`` / ``Session.damage`` say so and
    the data read is returned.
    The partial :class:`Session` is attached to the error as ``err.session`` when there is one.
    """
    path = Path(path)
    role_map = dict(roles) if roles is not None else ROLES
    try:
        size = path.stat().st_size
    except OSError as err:
        raise SessionReadError(f"{path}: cannot open session: {err.strerror}") from err
    if size == 0:
        raise SessionReadError(f"{path}: empty file (0 bytes), not an MCAP session")
    with path.open("rb") as fh:
        scan = _Scanner(fh, size, role_map)
        try:
            scan.run()
            scan.flush()
        except _READ_ERRORS as err:
            scan.error = f"{type(err).__name__}: {err}".rstrip(": ")
            if isinstance(err, InvalidMagic) and scan.records == 0:
                raise SessionReadError(f"{path}: not an MCAP file ({err})") from err
            with contextlib.suppress(*_READ_ERRORS):  # the error above is the one reported
                scan.flush(by_index=False)  # the last complete chunk; its indexes may be cut
        bytes_read = min(scan.stream.count, size)
    raws, topics, metadata, stats = scan.raws, scan.topics, scan.metadata, scan.stats
    attachments, unused, complete, error = scan.attachments, scan.unused, scan.complete, scan.error
    channels: dict[str, Channel1D] = {}
    reports: dict[str, MessageReport] = {}
    for raw in raws.values():
        raw.decode(force=True)
    ref_start_ns = _reference_start(raws.values())
    store = FloatFile()
    for cid in list(raws):
        raw = raws.pop(cid)  # its table (and its file) freed as its channels are built
        chans, report = _build(raw, ref_start_ns, stats, store)
        channels.update(chans)
        reports[raw.name] = report
    session = Session(
        path=str(path),
        channels=channels,
        messages=reports,
        metadata=metadata,
        logger_stats=stats,
        attachments=attachments,
        file_bytes=size,
        bytes_read=bytes_read,
        truncated=not complete,
        read_error=error,
        unused_topics=sorted(unused),
        damage=list(scan.damage),
    )
    if not complete and not topics and not metadata and not attachments:
        err = SessionReadError(
            f"{path}: not a readable MCAP session ({error or 'no records'}); {session.describe()}"
        )
        err.session = session  # type: ignore[attr-defined]
        raise err
    if not channels:
        err = SessionReadError(
            f"{path}: no decoded sensor messages with known roles"
            f"{' (file truncated)' if not complete else ''}; {session.describe()}"
        )
        err.session = session  # type: ignore[attr-defined]
        raise err
    if scan.damage and not allow_damaged:
        err = SessionReadError(
            f"{path}: damaged: {'; '.join(d.describe() for d in scan.damage)}; {session.describe()}; "
            f"use --allow-damaged to analyse the rest"
        )
        err.session = session  # type: ignore[attr-defined]
        raise err
    if not complete and not allow_truncated:
        err = SessionReadError(
            f"{path}: truncated (cut short: no MCAP summary or footer; {error or 'ended early'}; data up "
            f"to the last complete chunk); {session.describe()}; `rig process` analyses what was read "
            f"(with a warning), `rig recover` rewrites it whole"
        )
        err.session = session  # type: ignore[attr-defined]
        raise err
    return session


class _Scanner:
    """One pass over the file's records (mcap's ReadDataStream and record classes).

    Chunks are decompressed by mcap (``get_chunk_data_stream``); the message indexes that follow
    each chunk give the offsets of the wanted channels' messages (parsed with numpy), so ``/can/raw``
    is never touched. A chunk without indexes (the last one of a killed logger) or with a channel
    not yet known is scanned record by record with ``struct.unpack_from``. mcap's own StreamReader
    builds a Python object per record and per index entry, about 9 us per record, which is most of
    the run time for a 10-minute session (4 million records at the default rates).

    Integrity (MCAP spec: Chunk ``uncompressed_crc``, DataEnd ``data_section_crc``, both CRC-32): each
    chunk's CRC is checked after decompression and a chunk that fails (or does not decompress) is
    dropped and recorded as :class:`Damage` with the message count of its indexes; the data section's
    CRC is checked at DataEnd. Index entries are checked against the records they point to (opcode,
    channel, log time, length); a chunk whose index disagrees is scanned record by record instead.
    """

    def __init__(self, fh: Any, size: int, role_map: Mapping[tuple[str, str], str]):
        self.stream = ReadDataStream(fh, calculate_crc=True)
        self.size = size
        self.role_map = role_map
        self.topics: dict[int, str] = {}
        self.raws: dict[int, _Raw] = {}
        self.metadata: dict[str, str] = {}
        self.stats: dict[str, Any] = {}
        self.attachments: dict[str, bytes] = {}
        self.unused: set[str] = set()
        self.complete = False
        self.error = ""
        self.records = 0
        self.chunks = 0
        self.damage: list[Damage] = []
        self.pending: tuple[bytes | Damage, dict[int, np.ndarray]] | None = None

    def channel(self, rec: Channel) -> None:
        if rec.id in self.topics:
            return
        self.topics[rec.id] = rec.topic
        if rec.topic.startswith(TOPIC_PREFIX) and rec.topic != TOPIC_RAW:
            name = rec.topic[len(TOPIC_PREFIX) :]
            try:
                cycle_ms = float(rec.metadata.get("cycle_time_ms", "0") or 0)
            except ValueError:
                cycle_ms = 0.0
            signals = _signals_of(name, self.role_map)
            if signals and cycle_ms > 0:
                self.raws[rec.id] = _Raw(name, cycle_ms / 1000.0, signals)
                return
        if rec.topic != TOPIC_RAW:
            self.unused.add(rec.topic)

    def chunk(self, chunk: Chunk, offset: int) -> None:
        """Hold a decompressed chunk until its message indexes (which follow it) have been read; a
        chunk that does not decompress or fails its CRC (:func:`rig.daq.format.chunk_data`) is held
        as its :class:`Damage`."""
        self.flush()
        self.chunks += 1
        try:
            self.pending = (chunk_data(chunk), {})
        except ChunkDamage as err:
            self.pending = (Damage(f"chunk {self.chunks}", offset, str(err), None), {})

    def message_index(self, stream: ReadDataStream, rec_len: int) -> None:
        """Message index of the pending chunk: (log_time, offset) pairs, parsed with numpy."""
        body = stream.read(rec_len)
        if len(body) < rec_len:
            raise EndOfFile()
        if self.pending is None:
            return
        cid, n_bytes = _IDX.unpack_from(body, 0)
        pairs = np.frombuffer(body, dtype="<u8", count=n_bytes // 8, offset=6).reshape(-1, 2)
        self.pending[1][cid] = pairs

    def flush(self, *, by_index: bool = True) -> None:
        """Extract the wanted messages of the pending chunk: by its indexes when they cover every
        channel id seen in it and all are known (and ``by_index``), else by scanning its records."""
        for raw in self.raws.values():
            raw.decode()
        if self.pending is None:
            return
        buf, indexes = self.pending
        self.pending = None
        if isinstance(buf, Damage):
            counted = sum(len(p) for p in indexes.values()) if indexes else None
            self.damage.append(dataclasses.replace(buf, messages=counted))
            return
        if by_index and indexes and all(cid in self.topics for cid in indexes):
            checked = {cid: _indexed(buf, cid, pairs) for cid, pairs in indexes.items() if cid in self.raws}
            if all(c is not None for c in checked.values()):
                for cid, (offsets, ends, log_times) in checked.items():  # type: ignore[misc]
                    raw = self.raws[cid]
                    raw.payloads.extend([buf[o + 31 : e] for o, e in zip(offsets, ends, strict=True)])
                    raw.log_times.extend(log_times)
                return
        self.scan(buf)

    def scan(self, buf: bytes) -> None:
        pos, end = 0, len(buf)
        raws = self.raws
        unpack_head, unpack_msg = _HEAD.unpack_from, _MSG.unpack_from
        while pos + 9 <= end:
            op, rec_len = unpack_head(buf, pos)
            body = pos + 9
            pos = body + rec_len
            if pos > end:
                raise EndOfFile()
            if op == Opcode.MESSAGE:
                cid, _seq, log_time = unpack_msg(buf, body)
                raw = raws.get(cid)
                if raw is not None:
                    raw.payloads.append(buf[body + 22 : pos])
                    raw.log_times.append(log_time)
            elif op == Opcode.CHANNEL:
                self.channel(Channel.read(ReadDataStream(BytesIO(buf[body:pos]))))

    def run(self) -> None:
        stream = self.stream
        read_magic(stream)
        while True:
            crc = stream.checksum()
            offset = stream.count
            op = stream.read1()
            rec_len = stream.read8()
            if rec_len > self.size:
                raise RecordLengthLimitExceeded(op, rec_len, self.size)
            start = stream.count
            if start + rec_len > self.size:
                raise EndOfFile(f"file ends inside a record of {rec_len} bytes at byte {offset}")
            if op == Opcode.MESSAGE_INDEX:
                self.message_index(stream, rec_len)
                continue
            if op == Opcode.MESSAGE:
                rec = Message.read(stream, rec_len)
                raw = self.raws.get(rec.channel_id)
                if raw is not None:
                    raw.payloads.append(rec.data)
                    raw.log_times.append(rec.log_time)
                    raw.decode()
                self.records += 1
                continue
            # the record whole, then its fields: a damaged inner length reads short, never allocates
            body = ReadDataStream(BytesIO(stream.read(rec_len)))
            if op == Opcode.CHUNK:
                self.chunk(Chunk.read(body), offset)
            elif op == Opcode.DATA_END:
                self.flush()
                expected = DataEnd.read(body).data_section_crc
                if expected not in (0, crc) and not self.damage:  # else the damaged chunk explains it
                    reason = f"CRC 0x{crc:08X}, expected 0x{expected:08X}: a record outside the chunks"
                    self.damage.append(Damage("data section", offset, reason, None))
            elif op == Opcode.CHANNEL:
                self.channel(Channel.read(body))
            elif op == Opcode.METADATA:
                rec = Metadata.read(body)
                if rec.name == META_SESSION:
                    self.metadata.update(rec.metadata)
                elif rec.name == META_STATS and "stats" in rec.metadata:
                    try:
                        self.stats = json.loads(rec.metadata["stats"])
                    except json.JSONDecodeError:
                        self.stats = {}
            elif op == Opcode.ATTACHMENT:
                rec = Attachment.read(body)
                self.attachments[rec.name] = bytes(rec.data)
            elif op == Opcode.FOOTER:
                self.flush()
                Footer.read(body)
                read_magic(stream)
                self.complete = True
                return
            else:
                self.flush()
            self.records += 1


def _indexed(
    buf: bytes, channel_id: int, pairs: np.ndarray
) -> tuple[list[int], list[int], list[int]] | None:
    """Offsets, payload ends and log times of the records one message index points to in ``buf`` (a
    chunk's records), checked against the records themselves (Message record: opcode 0x05, length u64,
    channel u16, sequence u32, log time u64, publish time u64, data); None if any entry disagrees."""
    if pairs.size == 0:
        return [], [], []
    offsets = pairs[:, 1].astype(np.int64)
    if offsets.min() < 0 or offsets.max() + 31 > len(buf):
        return None
    rows = np.lib.stride_tricks.sliding_window_view(np.frombuffer(buf, dtype=np.uint8), 31)
    heads = rows[offsets]  # the 31-byte record head at each offset, no index array per byte
    lengths = heads[:, 1:9].copy().view("<u8").ravel()
    channels = heads[:, 9:11].copy().view("<u2").ravel()
    log_times = heads[:, 15:23].copy().view("<u8").ravel()
    ends = offsets + 9 + lengths.astype(np.int64)
    if (
        np.any(heads[:, 0] != Opcode.MESSAGE)
        or np.any(channels != channel_id)
        or np.any(log_times != pairs[:, 0])
        or np.any(lengths < 22)
        or np.any(ends > len(buf))
    ):
        return None
    return offsets.tolist(), ends.tolist(), log_times.tolist()


def _first_index(raw: _Raw) -> int | None:
    value = raw.first.get(SAMPLE_IDX) if raw.first is not None else None
    return None if value is None else int(value)


def _reference_start(raws: Sequence[_Raw] | Any) -> int | None:
    """Daemon start estimate (ns, receive clock) from the indexed message with the longest wrap period."""
    best = None
    for raw in raws:
        i0 = _first_index(raw)
        if i0 is None:
            continue
        if best is None or raw.cycle_time_s > best[0]:
            best = (raw.cycle_time_s, raw.first_log_time - round(i0 * raw.cycle_time_s * 1e9))
    return None if best is None else best[1]


def _decode_rows(payloads: Sequence[bytes], names: Sequence[str]) -> tuple[np.ndarray, int]:
    """Decode JSON payloads; returns (values (len(names), n), corrupt count).

    All payloads are parsed as one JSON array of objects (orjson) and each signal is gathered by
    ``np.fromiter``; on any malformed payload, one payload at a time, counting the bad ones.
    (Measured: rewriting the objects as arrays before parsing is slower.)
    """
    n = len(payloads)
    try:
        rows = orjson.loads(b"[" + b",".join(payloads) + b"]")
        table = np.empty((len(names), n))
        for i, key in enumerate(names):
            table[i] = np.fromiter(map(operator.itemgetter(key), rows), dtype=float, count=n)
        return table, 0
    except (ValueError, KeyError, TypeError):
        good, bad = [], 0
        for payload in payloads:
            try:
                row = json.loads(payload)
                good.append([float(row[k]) for k in names])
            except (ValueError, KeyError, TypeError):
                good.append([np.nan] * len(names))
                bad += 1
        return np.array(good, dtype=float).reshape(len(good), len(names)).T, bad


def counter_sequence(counter: np.ndarray) -> np.ndarray:
    """Frame numbers (first = 0) of frames in receive order from their 4-bit ``Counter``.

    A step of ``g = (c[i] - c[i-1]) mod 16`` means ``g - 1`` frames lost; ``g = 0`` is a repeat of
    the previous frame (a duplicate); a step back by less than the codec's reorder window
    (:func:`rig.core.protocol.reorder_window`, 3 or fewer) is a late frame, numbered before the one it
    follows. Runs of 16 or more lost frames in a row are not visible in the counter (they alias to
    fewer); receive times are too jittery to resolve them (commands arrive in bursts tens of ms late).
    """
    steps = np.diff(np.asarray(counter, dtype=np.int64))
    steps %= COUNTER_PERIOD
    steps[steps > COUNTER_PERIOD - reorder_window(COUNTER_PERIOD)] -= COUNTER_PERIOD
    seq = np.zeros(steps.size + 1, dtype=np.int64)
    np.cumsum(steps, out=seq[1:])
    return seq


BUILD_BLOCK = 1 << 16
"""Grid samples per block when a message's channels are written out (:func:`_build`)."""


def _unwrap_index(tag: np.ndarray) -> np.ndarray:
    """``np.round(np.unwrap(tag, period=WRAP)).astype(np.int64)`` of 16-bit sample indices (exact
    integers), with a step held once: each step of more than half a wrap in size is a wrap."""
    steps = np.diff(tag)
    wrapped = np.abs(steps) > WRAP // 2
    steps[wrapped] -= WRAP * np.sign(steps[wrapped])
    idx = np.empty(tag.size, dtype=np.int64)
    idx[0] = round(float(tag[0]))
    np.cumsum(steps, out=idx[1:], dtype=np.int64)  # exact: integer steps
    idx[1:] += idx[0]
    return idx


def _build(
    raw: _Raw, ref_start_ns: int | None, stats: Mapping[str, Any], store: FloatFile
) -> tuple[dict[str, Channel1D], MessageReport]:
    """A message's channels on its cycle grid, written to ``store`` (their ``values`` map it).

    The time base (indices, order, duplicates, losses) is worked out from the tag row and log times
    whole; the values are then gathered from the message's table and written :data:`BUILD_BLOCK`
    grid samples at a time, lost samples linearly interpolated between their known neighbours
    (``np.interp`` over the known samples around each block: the same values as over all)."""
    dt = raw.cycle_time_s
    first = raw.first or {}
    sig_roles = raw.signals
    indexed = SAMPLE_IDX in first and ref_start_ns is not None
    names = raw.names
    counted = not indexed and names[-1:] == [COUNTER]
    sigs = [s for s in sig_roles if s in first]
    table = raw.table
    tag = table.tags()
    log_t = table.log_times()
    n_frames = table.n
    if names[-1:] == [SAMPLE_IDX] and not indexed:  # a null SampleIdx: no times kept, no timing
        n_frames = 0
    corrupt = raw.corrupt
    rows = None  # table row of each frame, when not in table order
    if not indexed and np.any(log_t[1:] < log_t[:-1]):
        rows = np.argsort(log_t, kind="stable")
        log_t = log_t[rows]
        tag = tag[rows] if tag.size else tag
    per_message = stats.get("messages", {}) if isinstance(stats, Mapping) else {}
    logged = per_message.get(raw.name, {}) if isinstance(per_message, Mapping) else {}
    corrupt += int(logged.get("corrupt", 0)) if isinstance(logged, Mapping) else 0
    if n_frames == 0:
        empty = np.empty(0)
        report = MessageReport(raw.name, dt, 0, 0, 0, corrupt, 0.0, 0.0, "none")
        return {
            sig_roles[s]: Channel1D(sig_roles[s], raw.name, 0.0, dt, empty, empty.astype(bool)) for s in sigs
        }, report
    if indexed:
        idx = _unwrap_index(tag)
        idx += WRAP * round(((raw.first_good_time - ref_start_ns) / 1e9 / dt - idx[0]) / WRAP)
        timed_by = "SampleIdx"
    else:
        ref = ref_start_ns if ref_start_ns is not None else int(log_t[0])
        cycles = (log_t - ref) / 1e9 / dt
        if counted:
            idx = counter_sequence(tag)
            cycles -= idx
            idx += round(float(np.min(cycles)))
            timed_by = "Counter"
        else:
            idx = np.round(cycles).astype(np.int64)
            timed_by = "receive time"
    del tag, log_t
    behind = idx[1:] < np.maximum.accumulate(idx)[:-1]  # arrived after a later frame
    if behind.any() or np.any(idx[1:] == idx[:-1]):
        late = np.zeros(idx.size, dtype=bool)
        late[1:] = behind
        order = np.argsort(idx, kind="stable")
        idx, late = idx[order], late[order]
        rows = order if rows is None else rows[order]
        uniq, first_pos = np.unique(idx, return_index=True)
        fresh = np.zeros(late.size, dtype=bool)
        fresh[first_pos] = True
        reordered = int(np.count_nonzero(late & fresh))  # late, and not a repeat of a count seen earlier
        duplicates = int(late.size - uniq.size)
        source = first_pos if rows is None else rows[first_pos]  # table row of each known sample
        del idx, late, fresh, first_pos
    else:  # in order, no repeats (the common case): every frame a known sample, no sort
        uniq, source, reordered, duplicates = idx, rows, 0, 0
    del behind, rows
    n_grid = int(uniq[-1] - uniq[0] + 1)
    lost = int(n_grid - uniq.size)
    filled = np.ones(n_grid, dtype=bool)
    filled[uniq - uniq[0]] = False
    pos = {s: store.size + i * n_grid for i, s in enumerate(sigs)}
    for start in range(0, n_grid, BUILD_BLOCK):
        stop = min(start + BUILD_BLOCK, n_grid)
        first, last = uniq[0] + start, uniq[0] + stop - 1
        j0 = int(np.searchsorted(uniq, first, "right")) - 1  # the known samples around the block
        j1 = int(np.searchsorted(uniq, last, "left")) + 1
        src = np.arange(j0, j1) if source is None else source[j0:j1]
        lo = int(src.min())
        values = table.frames(lo, int(src.max()) + 1)[src - lo].T  # (signals, known samples)
        if lost:
            grid = np.arange(first, last + 1)
            values = np.vstack([np.interp(grid, uniq[j0:j1], v) for v in values]) if values.size else values
        for s in sigs:
            store.write(pos[s] + start, values[sigs.index(s)])
    t0 = float(uniq[0] * dt)
    chans = {}
    for s in sigs:
        stored = Stored(store, pos[s], n_grid)
        chans[sig_roles[s]] = Channel1D(sig_roles[s], raw.name, t0, dt, stored.view, filled, stored)
    report = MessageReport(
        raw.name,
        dt,
        int(uniq.size),
        lost,
        duplicates,
        corrupt,
        t0,
        float((n_grid - 1) * dt),
        timed_by,
        reordered,
    )
    return chans, report
