"""SI values <-> CAN frames through cantools, with counters, checksums and receive checks.

Frame conventions of the rig databases (``dbc/rig.dbc``; documented in its comments):

* ``Checksum`` (byte 0): CRC-8 SAE J1850 over the frame id and the other data bytes
  (:mod:`rig.can.checksum`).
* ``Counter`` (4 bits): +1 per frame of a message, wrapping; ``SampleIdx`` (16 bits, sensor frames):
  +1 per frame. Receivers measure frame loss with SampleIdx where a message has one, else Counter.
* Session key (:data:`rig.core.protocol.KEYED_MESSAGES`): the checksum of the controller's frames mixes
  in a 16-bit key that is not sent (E2E Data ID). A codec sends with :attr:`Codec.key` (also the default
  of ``RigControl.Key``) and accepts a keyed frame valid under its own key or under a key it has read in
  a valid ``RigControl`` frame (the last :data:`KNOWN_KEYS`; with :attr:`Codec.learn_keys` off only the
  keys given to :meth:`Codec.learn_key`); :attr:`Decoded.key` says which.
  ``RigControl.Ack`` defaults to 0.
  A step backwards by less than the reorder window (:func:`rig.core.protocol.reorder_window`: 32 for
  SampleIdx, 4 for the 4-bit Counter) is a late (reordered) or repeated (duplicate) frame, never a wrap:
  one such frame must not count 65,535 frames lost.

Out-of-range rule (the only one): a value outside its signal's range (the DBC [min|max], narrowed
to what the raw field can hold) is SATURATED to the nearest limit and FLAGGED: the names are in
:attr:`Codec.last_saturated` after the call and counted per message in :attr:`Codec.saturations`.
A value that is not a finite number, a missing or unknown signal, or an unknown message name is a
caller bug and raises :class:`~rig.errors.CodecError`.

Receiving never raises for a bad frame: :meth:`Codec.decode` returns a :class:`Decoded` whose
``status`` says what was wrong, so a receive loop can count (:class:`FrameStats`) and drop.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, NamedTuple

import can
import cantools
from cantools.database.can import Database
from cantools.database.can import Message as DbcMessage

from rig.can.checksum import frame_checksum
from rig.core.protocol import (
    CONTROL,
    DEFAULT_COMMAND_CYCLE_MS,
    KEYED_MESSAGES,
    WHEELPAN_COMMANDS,
    reorder_window,
)
from rig.errors import CodecError, ConfigError

DBC_DIR = Path(__file__).resolve().parents[2] / "dbc"
DEFAULT_DBC = DBC_DIR / "rig.dbc"
FD_DBC = DBC_DIR / "rig_fd.dbc"

CHECKSUM = "Checksum"
COUNTER = "Counter"
SAMPLE_IDX = "SampleIdx"
KEY = "Key"
ACK = "Ack"
_AUTO = (CHECKSUM, COUNTER)
KNOWN_KEYS = 4
"""How many announced session keys a codec remembers besides its own."""


class Status(StrEnum):
    """Outcome of decoding one received frame."""

    OK = "ok"
    UNKNOWN_ID = "unknown_id"
    BAD_DLC = "bad_dlc"
    BAD_CHECKSUM = "bad_checksum"
    COUNTER_GAP = "counter_gap"
    DUPLICATE = "duplicate"
    REORDERED = "reordered"


class Decoded(NamedTuple):
    """One received frame: ``status``, the message ``name`` (None for an unknown id), the decoded SI
    ``values`` (header signals included; empty unless the frame is valid) and ``gap``, the number of
    frames lost just before this one (status ``counter_gap``; -1 for a ``reordered`` frame that fills a
    gap counted before); for status ``bad_dlc`` ``length`` is the frame's data length and ``expected``
    the DBC's; ``key`` is the session key a keyed frame was valid under (None for other frames). A
    NamedTuple: cheap to build per frame."""

    status: Status
    frame_id: int
    name: str | None
    values: dict[str, float]
    timestamp: float
    gap: int = 0
    length: int = 0
    expected: int = 0
    key: int | None = None

    @property
    def valid(self) -> bool:
        """True when ``values`` can be used (the frame is intact: status ok, counter_gap, duplicate or
        reordered; whether a late or repeated frame is acted on is the receiver's choice)."""
        return self.status in _INTACT


_INTACT = frozenset({Status.OK, Status.COUNTER_GAP, Status.DUPLICATE, Status.REORDERED})


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


_VENDOR_BS = re.compile(r"^BS_\s*:[^\n]*$", re.MULTILINE)
"""The bit-timing line in the vendor form ``BS_: 1000000 : 0,0`` (obsolete, ignored by every tool): read
as the empty ``BS_:`` cantools parses."""


def load_database(
    paths: str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | None = None, *, strict: bool = True
) -> Database:
    """Load one or more DBC files (default ``dbc/rig.dbc``) into one cantools database.

    ``strict=False`` is cantools' lenient mode (overlapping signals, signals that do not fit their
    message). The vendor bit-timing line ``BS_: 1000000 : 0,0`` is accepted in both modes. Raises
    ConfigError (one line, suggesting ``--no-strict`` where that would help) for a missing or malformed
    file or a frame id defined twice.
    """
    if paths is None:
        paths = [DEFAULT_DBC]
    elif isinstance(paths, str | os.PathLike):
        paths = [paths]
    if not paths:
        raise ConfigError("no DBC file given")
    parts: list[tuple[Database, str]] = []
    seen: dict[int, str] = {}
    hint = "; try --no-strict" if strict else ""
    for path in paths:
        try:
            with open(path, encoding="cp1252") as stream:
                text = _VENDOR_BS.sub("BS_:", stream.read())
            part = cantools.database.load_string(text, database_format="dbc", strict=strict)
        except FileNotFoundError:
            raise ConfigError(f"{path}: DBC file not found") from None
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"{path}: cannot read DBC file: {_first_line(err)}") from err
        except (cantools.database.Error, ValueError, KeyError, IndexError, TypeError) as err:
            raise ConfigError(f"{path}: not a valid DBC file: {_first_line(err)}{hint}") from err
        if not part.messages:
            raise ConfigError(f"{path}: DBC file defines no messages")
        for message in part.messages:
            if message.frame_id in seen:
                raise ConfigError(
                    f"{path}: frame id 0x{message.frame_id:X} ({message.name}) already defined by "
                    f"{seen[message.frame_id]}"
                )
            seen[message.frame_id] = f"{message.name} in {path}"
        parts.append((part, text))
    if len(parts) == 1:
        return parts[0][0]
    db = Database(strict=strict)
    for _, text in parts:
        db.add_dbc_string(text)
    return db


def record_names(messages: Sequence[DbcMessage]) -> list[str]:
    """The name each message is recorded under, in order: its DBC name, or ``0x123`` (its frame id)
    when the DBC defines that name more than once (cantools then keeps only the last by name)."""
    count = Counter(m.name for m in messages)
    return [m.name if count[m.name] == 1 else f"0x{m.frame_id:03X}" for m in messages]


class _Packer:
    """A message's signals packed and unpacked with integer shifts on the frame's bytes read as one
    little-endian integer: the same bytes and values as cantools' ``encode(..., scaling=True,
    padding=False, strict=False)`` and ``decode_simple(..., decode_choices=False, scaling=True)``
    (its conversions, called the same way), without its per-frame dict merges and two bitstruct
    passes. Only for a message whose signals are all Intel byte order, integer and not multiplexed
    (every message of the rig's DBCs; :func:`packer` says None for any other, which stays on cantools).
    """

    __slots__ = ("_fields", "_length")

    def __init__(self, message: DbcMessage) -> None:
        self._length = message.length
        self._fields = []
        for signal in message._codecs["signals"]:
            conversion = signal.conversion
            base = getattr(conversion, "_conversion", conversion)
            self._fields.append((
                signal.name,
                signal.start,
                (1 << signal.length) - 1,
                1 << signal.length if signal.is_signed else 0,
                1 << (signal.length - 1),
                conversion.numeric_scaled_to_raw,
                base.scale,
                base.offset,
            ))

    def pack(self, values: Mapping[str, float]) -> bytearray:
        """The frame's data for ``values`` (every signal, SI)."""
        word = 0
        for name, start, mask, _span, _sign, to_raw, _scale, _offset in self._fields:
            word |= (to_raw(values[name]) & mask) << start
        return bytearray(word.to_bytes(self._length, "little"))

    def unpack(self, data: bytes | bytearray) -> dict[str, float]:
        """The SI values of a frame's data (its length already checked)."""
        word = int.from_bytes(data, "little")
        values = {}
        for name, start, mask, span, sign, _to_raw, scale, offset in self._fields:
            raw = (word >> start) & mask
            if span and raw & sign:
                raw -= span
            values[name] = raw * scale + offset
        return values


def packer(message: DbcMessage) -> _Packer | None:
    """The fast packer of ``message``, or None when cantools must do it (Motorola, float or multiplexed
    signals, containers)."""
    if message.is_container or message.is_multiplexed() or message._codecs is None:
        return None
    signals = message._codecs["signals"]
    if message._codecs["multiplexers"] or len(signals) != len(message.signals):
        return None
    if any(s.byte_order != "little_endian" or s.conversion.is_float for s in signals):
        return None
    return _Packer(message)


@dataclass(slots=True)
class _Spec:
    """Everything about one message the hot paths need, looked up once."""

    name: str
    message: DbcMessage
    frame_id: int
    extended: bool
    fd: bool
    brs: bool
    length: int
    checksum_byte: int | None
    counter_mod: int | None
    sample_mod: int | None
    required: frozenset[str]
    optional: frozenset[str]
    allowed: frozenset[str]
    keyed: bool
    limits: dict[str, tuple[float, float]]
    choices: dict[str, dict[str, int]]
    packer: _Packer | None


def _signal_limits(signal: Any) -> tuple[float, float]:
    raw_lo = -(1 << (signal.length - 1)) if signal.is_signed else 0
    raw_hi = (1 << (signal.length - 1)) - 1 if signal.is_signed else (1 << signal.length) - 1
    a = raw_lo * signal.scale + signal.offset
    b = raw_hi * signal.scale + signal.offset
    lo, hi = min(a, b), max(a, b)
    if signal.minimum is not None:
        lo = max(lo, float(signal.minimum))
    if signal.maximum is not None:
        hi = min(hi, float(signal.maximum))
    return lo, hi


def fd_bitrate_switch(message: DbcMessage) -> bool:
    """CAN FD bit-rate switch of a message: its ``CANFD_BRS`` attribute, default on."""
    attributes = message.dbc.attributes if message.dbc is not None else {}
    brs = attributes.get("CANFD_BRS")
    return True if brs is None else str(brs.value) == "1"


def _spec(message: DbcMessage, name: str) -> _Spec:
    names = {s.name for s in message.signals}
    checksum_byte = None
    if CHECKSUM in names:
        sig = message.get_signal_by_name(CHECKSUM)
        if sig.length != 8 or sig.start % 8 or sig.byte_order != "little_endian":
            raise ConfigError(
                f"{message.name}.{CHECKSUM}: expected an 8-bit byte-aligned Intel signal, got start "
                f"{sig.start} length {sig.length} {sig.byte_order}"
            )
        checksum_byte = sig.start // 8
    counter_mod = 1 << message.get_signal_by_name(COUNTER).length if COUNTER in names else None
    sample_mod = 1 << message.get_signal_by_name(SAMPLE_IDX).length if SAMPLE_IDX in names else None
    return _Spec(
        name=name,
        message=message,
        frame_id=message.frame_id,
        extended=message.is_extended_frame,
        fd=message.is_fd,
        brs=message.is_fd and fd_bitrate_switch(message),
        length=message.length,
        checksum_byte=checksum_byte,
        counter_mod=counter_mod,
        sample_mod=sample_mod,
        required=frozenset(names - set(_AUTO) - {SAMPLE_IDX, KEY, ACK}),
        optional=frozenset(names & {SAMPLE_IDX, KEY, ACK}),
        allowed=frozenset(names - set(_AUTO)),
        keyed=message.name in KEYED_MESSAGES,
        limits={s.name: _signal_limits(s) for s in message.signals},
        choices={
            s.name: {str(label): int(value) for value, label in s.choices.items()}
            for s in message.signals
            if s.choices
        },
        packer=packer(message),
    )


class Codec:
    """Encode SI dicts to ``can.Message`` and decode received frames, for one database.

    One instance per process side: it owns the transmit counters (per message), the receive
    continuity state (per frame id), its session ``key`` and the keys it has read (module docstring).
    """

    def __init__(self, db: Database | None = None, *, key: int = 0) -> None:
        self.db = load_database() if db is None else db
        messages = self.db.messages
        self._by_name = {n: _spec(m, n) for m, n in zip(messages, record_names(messages), strict=True)}
        self._by_id = {(s.frame_id, s.extended): s for s in self._by_name.values()}
        self._tx_counter = dict.fromkeys(self._by_name, 0)
        self._tx_sample = dict.fromkeys(self._by_name, 0)
        self._rx_last: dict[int, list[int]] = {}
        self.last_saturated: tuple[str, ...] = ()
        self.saturations: dict[str, int] = dict.fromkeys(self._by_name, 0)
        self.key = key
        self.known_keys: list[int] = []
        self.learn_keys = True

    @property
    def names(self) -> tuple[str, ...]:
        """Message names, in database order (:func:`record_names`: a name defined twice is the frame
        id)."""
        return tuple(self._by_name)

    def message(self, name: str) -> DbcMessage:
        """The cantools message called ``name`` (CodecError if unknown)."""
        return self._lookup(name).message

    def cycle_s(self, name: str, *, default_ms: float) -> float:
        """The DBC cycle time (``GenMsgCycleTime``) of message ``name`` in s; ``default_ms`` without one."""
        return (self.message(name).cycle_time or default_ms) / 1000.0

    @property
    def command_cycle_s(self) -> float:
        """The wheelpan command cycle: the controller's default streaming period."""
        return self.cycle_s(WHEELPAN_COMMANDS[0], default_ms=DEFAULT_COMMAND_CYCLE_MS)

    def _lookup(self, name: str) -> _Spec:
        try:
            return self._by_name[name]
        except KeyError:
            raise CodecError(
                f"unknown message {name!r}; the database defines: {', '.join(self._by_name)}"
            ) from None

    def reset(self) -> None:
        """Forget transmit counters and receive continuity (e.g. after a peer restarts)."""
        self._tx_counter = dict.fromkeys(self._by_name, 0)
        self._tx_sample = dict.fromkeys(self._by_name, 0)
        self._rx_last.clear()

    def encode(
        self, name: str, values: Mapping[str, float | str], *, timestamp: float | None = None
    ) -> can.Message:
        """Build the frame of message ``name`` from SI ``values`` (every data signal, by name).

        Counter and Checksum are added; SampleIdx is taken from ``values`` when given, else it counts
        frames of this message. Enumerated signals also accept their label (``"estop"``).
        Out-of-range values are saturated and flagged (module docstring).
        """
        spec = self._lookup(name)
        keys = values.keys()
        if keys != spec.required and not spec.required <= keys <= spec.allowed:
            self._check_keys(spec, values)
        data: dict[str, float] = {}
        saturated: list[str] = []
        for signal, value in values.items():
            if isinstance(value, str):
                value = self._choice(spec, signal, value)
            elif not math.isfinite(value):
                raise CodecError(f"{name}.{signal}: value {value!r} is not a finite number")
            lo, hi = spec.limits[signal]
            if value < lo:
                value = lo
                saturated.append(signal)
            elif value > hi:
                value = hi
                saturated.append(signal)
            data[signal] = value
        if spec.counter_mod is not None:
            data[COUNTER] = self._tx_counter[name]
            self._tx_counter[name] = (data[COUNTER] + 1) % spec.counter_mod
        if KEY in spec.optional:
            data.setdefault(KEY, self.key)
            data.setdefault(ACK, 0)
        if spec.sample_mod is not None:
            if SAMPLE_IDX in values:
                data[SAMPLE_IDX] = int(values[SAMPLE_IDX]) % spec.sample_mod
            else:
                data[SAMPLE_IDX] = self._tx_sample[name]
            self._tx_sample[name] = (int(data[SAMPLE_IDX]) + 1) % spec.sample_mod
        if spec.checksum_byte is not None:
            data[CHECKSUM] = 0
        if spec.packer is not None:
            payload = spec.packer.pack(data)
        else:
            payload = bytearray(spec.message.encode(data, scaling=True, padding=False, strict=False))
        if spec.checksum_byte is not None:
            key = self.key if spec.keyed else None
            payload[spec.checksum_byte] = frame_checksum(spec.frame_id, payload, spec.checksum_byte, key=key)
        self.last_saturated = tuple(saturated)
        if saturated:
            self.saturations[name] += 1
        return can.Message(
            timestamp=time.time() if timestamp is None else timestamp,
            arbitration_id=spec.frame_id,
            is_extended_id=spec.extended,
            is_fd=spec.fd,
            bitrate_switch=spec.brs,
            data=payload,
        )

    def _check_keys(self, spec: _Spec, values: Mapping[str, Any]) -> None:
        given = set(values)
        missing = sorted(spec.required - given)
        extra = sorted(given - spec.required - spec.optional)
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"missing signals {missing}")
            if extra:
                auto = [s for s in extra if s in _AUTO]
                note = f" ({', '.join(auto)} are set by the codec)" if auto else ""
                parts.append(f"unknown signals {extra}{note}")
            raise CodecError(f"{spec.message.name}: {'; '.join(parts)}; expected {sorted(spec.required)}")

    def _choice(self, spec: _Spec, signal: str, label: str) -> int:
        table = spec.choices.get(signal, {})
        if label not in table:
            raise CodecError(
                f"{spec.message.name}.{signal}: unknown value {label!r}; expected one of {sorted(table)}"
            )
        return table[label]

    def decode(self, msg: can.Message) -> Decoded:
        """Decode a received frame; never raises for a bad frame (see :class:`Status`)."""
        frame_id = msg.arbitration_id
        spec = self._by_id.get((frame_id, msg.is_extended_id))
        if spec is None or msg.is_error_frame or msg.is_remote_frame:
            return Decoded(Status.UNKNOWN_ID, frame_id, None if spec is None else spec.name, {},
                           msg.timestamp)
        data = msg.data
        name = spec.name
        if len(data) != spec.length:
            return Decoded(Status.BAD_DLC, frame_id, name, {}, msg.timestamp, 0, len(data), spec.length)
        key = None
        if spec.keyed and spec.checksum_byte is not None:
            key = self._valid_key(frame_id, data, spec.checksum_byte)
            if key is None:
                return Decoded(Status.BAD_CHECKSUM, frame_id, name, {}, msg.timestamp)
        elif spec.checksum_byte is not None and data[spec.checksum_byte] != frame_checksum(
            frame_id, data, spec.checksum_byte
        ):
            return Decoded(Status.BAD_CHECKSUM, frame_id, name, {}, msg.timestamp)
        if spec.packer is not None:
            values = spec.packer.unpack(data)
        else:
            values = spec.message.decode_simple(data, decode_choices=False, scaling=True)
        if name == CONTROL and KEY in values and self.learn_keys:
            self.learn_key(int(values[KEY]))
        status, gap = Status.OK, 0
        if spec.sample_mod is not None:
            status, gap = self._continuity(frame_id, int(values[SAMPLE_IDX]), spec.sample_mod)
        elif spec.counter_mod is not None:
            status, gap = self._continuity(frame_id, int(values[COUNTER]), spec.counter_mod)
        return Decoded(status, frame_id, name, values, msg.timestamp, gap, key=key)

    def _valid_key(self, frame_id: int, data: bytes | bytearray, checksum_byte: int) -> int | None:
        """The key (own first, then the announced ones) under which a keyed frame's checksum is right."""
        got = data[checksum_byte]
        for key in (self.key, *self.known_keys):
            if got == frame_checksum(frame_id, data, checksum_byte, key=key):
                return key
        return None

    def learn_key(self, key: int) -> None:
        """Remember an announced session key (most recent first, at most :data:`KNOWN_KEYS`)."""
        if key == 0 or key == self.key or (self.known_keys and self.known_keys[0] == key):
            return
        if key in self.known_keys:
            self.known_keys.remove(key)
        self.known_keys.insert(0, key)
        del self.known_keys[KNOWN_KEYS:]

    def _continuity(self, frame_id: int, count: int, modulo: int) -> tuple[Status, int]:
        """Classify one count against the highest seen: a step forward by ``g`` loses ``g - 1`` frames;
        a step back by less than :func:`reorder_window` is a duplicate (that count was seen: a bit mask
        of the window's counts) or a late frame (gap -1: it was counted lost), never a wrap."""
        state = self._rx_last.get(frame_id)
        if state is None:
            self._rx_last[frame_id] = [count, 1, 1]  # highest count, seen mask, counts in the mask
            return Status.OK, 0
        highest, seen, span = state
        step = (count - highest) % modulo
        window = reorder_window(modulo)
        if step == 0:
            return Status.DUPLICATE, 0
        back = modulo - step
        if back < window:
            if back >= span:  # before the first frame received: nothing was counted lost for it
                return Status.REORDERED, 0
            if seen >> back & 1:
                return Status.DUPLICATE, 0
            state[1] = seen | 1 << back
            return Status.REORDERED, -1
        state[0] = count
        state[1] = ((seen << step) | 1) & ((1 << window) - 1)
        state[2] = min(span + step, window)
        return (Status.COUNTER_GAP, step - 1) if step > 1 else (Status.OK, 0)


@dataclass(slots=True)
class MessageStats:
    """Receive counts of one message: valid ``frames`` (each count once), ``lost`` (sum of counter gaps
    less the frames that arrived late; a corrupt frame also leaves a gap, so it is counted in both),
    ``corrupt`` (bad DLC or checksum), ``duplicates`` (a count received again) and ``reordered`` (a
    frame that arrived after a later one)."""

    frames: int = 0
    lost: int = 0
    corrupt: int = 0
    duplicates: int = 0
    reordered: int = 0

    def to_json(self) -> dict[str, int]:
        """``{"frames", "lost", "corrupt", "duplicates", "reordered"}``."""
        return {
            "frames": self.frames,
            "lost": self.lost,
            "corrupt": self.corrupt,
            "duplicates": self.duplicates,
            "reordered": self.reordered,
        }


@dataclass(frozen=True)
class FrameTotals:
    """Frame counts summed over every message (:class:`FrameStats`): valid ``frames``, ``lost``,
    ``corrupt`` and frames of ``unknown`` ids. JSON: the fields by name."""

    frames: int
    lost: int
    corrupt: int
    unknown: int

    def to_json(self) -> dict[str, int]:
        """The fields by name."""
        return {"frames": self.frames, "lost": self.lost, "corrupt": self.corrupt, "unknown": self.unknown}

    @classmethod
    def from_json(cls, data: Mapping[str, int]) -> FrameTotals:
        """Back from :meth:`to_json` (e.g. the ``totals`` of a session's statistics record)."""
        return cls(
            frames=int(data["frames"]),
            lost=int(data["lost"]),
            corrupt=int(data["corrupt"]),
            unknown=int(data["unknown"]),
        )


@dataclass
class WrongLengths:
    """Frames whose data length is not their DBC message's, counted per frame id and length, so the
    cause can be told: ``0x001: 820 frames of 5 bytes; the DBC says 8`` (:meth:`lines`)."""

    counts: dict[tuple[int, int], int] = field(default_factory=dict)
    expected: dict[int, tuple[str, int]] = field(default_factory=dict)

    def add(self, frame_id: int, name: str, length: int, expected: int) -> None:
        """Count one frame of ``length`` data bytes whose message ``name`` has ``expected``."""
        key = (frame_id, length)
        self.counts[key] = self.counts.get(key, 0) + 1
        self.expected[frame_id] = (name, expected)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def lines(self) -> list[str]:
        """One line per frame id and length, in id order."""
        return [
            f"0x{fid:03X} ({self.expected[fid][0]}): {n} frame{'s' if n != 1 else ''} of {length} "
            f"byte{'s' if length != 1 else ''}; the DBC says {self.expected[fid][1]}"
            for (fid, length), n in sorted(self.counts.items())
        ]

    def to_json(self) -> dict[str, dict[str, Any]]:
        """``{"0x001": {"message", "expected", "frames": {"5": 820}}}``."""
        out: dict[str, dict[str, Any]] = {}
        for (fid, length), n in sorted(self.counts.items()):
            name, expected = self.expected[fid]
            entry = out.setdefault(f"0x{fid:03X}", {"message": name, "expected": expected, "frames": {}})
            entry["frames"][str(length)] = n
        return out


@dataclass
class FrameStats:
    """Per-message frame statistics from :class:`Decoded` results (logger, daemon, controller); frames
    of the wrong length are also counted per id and length in ``wrong_length``."""

    messages: dict[str, MessageStats] = field(default_factory=dict)
    unknown: dict[int, int] = field(default_factory=dict)
    wrong_length: WrongLengths = field(default_factory=WrongLengths)

    def add(self, result: Decoded) -> None:
        """Count one decode result."""
        if result.status is Status.UNKNOWN_ID:
            self.unknown[result.frame_id] = self.unknown.get(result.frame_id, 0) + 1
            return
        if result.status is Status.BAD_DLC:
            self.wrong_length.add(result.frame_id, str(result.name), result.length, result.expected)
        stats = self.messages.get(result.name)  # type: ignore[arg-type]
        if stats is None:
            stats = self.messages[result.name] = MessageStats()  # type: ignore[index]
        if result.status is Status.OK:
            stats.frames += 1
        elif result.status is Status.COUNTER_GAP:
            stats.frames += 1
            stats.lost += result.gap
        elif result.status is Status.DUPLICATE:
            stats.duplicates += 1
        elif result.status is Status.REORDERED:
            stats.frames += 1
            stats.reordered += 1
            stats.lost += result.gap
        else:
            stats.corrupt += 1

    @property
    def total_frames(self) -> int:
        return sum(s.frames for s in self.messages.values())

    @property
    def total_lost(self) -> int:
        return sum(s.lost for s in self.messages.values())

    @property
    def total_corrupt(self) -> int:
        return sum(s.corrupt for s in self.messages.values())

    @property
    def total_unknown(self) -> int:
        return sum(self.unknown.values())

    @property
    def totals(self) -> FrameTotals:
        """The counts summed over every message."""
        return FrameTotals(
            frames=self.total_frames,
            lost=self.total_lost,
            corrupt=self.total_corrupt,
            unknown=self.total_unknown,
        )

    def to_json(self) -> dict[str, Any]:
        """``{"messages": {name: {frames, lost, corrupt}}, "unknown": {"0x123": n}, "wrong_length":
        {...} (:meth:`WrongLengths.to_json`), "totals": {...}}``."""
        return {
            "messages": {name: s.to_json() for name, s in sorted(self.messages.items())},
            "unknown": {f"0x{fid:X}": n for fid, n in sorted(self.unknown.items())},
            "wrong_length": self.wrong_length.to_json(),
            "totals": self.totals.to_json(),
        }
