"""Reading CAN frame logs: candump ``.log`` (line-checked), python-can's other formats, rig MCAP sessions.

:func:`iter_frames` yields ``(where, can.Message)`` in file order, ``where`` naming file and line (candump)
or frame number, so every complaint points at its place. Problems are sorted into:

* fatal (raise :class:`~rig.errors.SessionReadError`, exit 2): no such file, unknown suffix, time going
  backwards in a log file (a log's clock must not run back; the schedule and the time base would be
  wrong). MCAP sessions are put in ``log_time`` order first (MCAP allows any order);
* recoverable (a line in ``warnings``, counted by kind, the frame skipped and the rest of the file kept):
  a line that does not parse or has bad hex, a truncated last line (no newline at the end of the file),
  a timestamp that is not a finite time (nan, 1e300: :func:`frame_problem`), a classic (non-FD) frame
  over 8 data bytes or an FD frame whose length is not a CAN FD length (such a frame cannot be sent).

Vector ASC is read line by line (:func:`_asc`: python-can's ``ASCReader`` parses each frame line, and a
line it cannot parse, or whose data is shorter than its DLC, is skipped with its line number). Other
formats go through ``can.LogReader`` (.blf .csv .trc .db .mf4): its readers stop on the first bad
record, so a malformed record there ends the log with a warning.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
from can.io.asc import ASC_MESSAGE_REGEX, ASC_TRIGGER_REGEX

from rig.daq.format import TOPIC_RAW
from rig.errors import SessionReadError

CAN_ERR_FLAG = 0x20000000
MAX_WARNINGS = 5
SKIPPED_KINDS = ("bad line", "bad record", "bad timestamp", "bad frame", "truncated")
"""The warning kinds of :func:`iter_frames` that each stand for one frame skipped."""
LAST_LINE = " (last line, no newline)"
"""Appended to ``where`` of a frame from a last line without newline: if it does not fit, it was cut."""
_CANDUMP = re.compile(
    r"^\((?P<ts>[0-9]+(?:\.[0-9]*)?)\)\s+(?P<chan>\S+)\s+(?P<id>[0-9A-Fa-f]{1,8})#(?P<data>\S*)(?:\s+[RrTt])?$"
)
_HEX = re.compile(r"^(?:[0-9A-Fa-f]{2})*$")
MAX_TIMESTAMP_S = 1e10
"""Timestamps (s; since the Unix epoch or the log's start) at or past this (year 2286) are not times."""
CLASSIC_MAX_BYTES = 8
FD_LENGTHS = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
_ASC_START = re.compile(r"^\d+\.\d+\s+Start of measurement")
_ASC_DIGITS = re.compile(r"^\d+\.\d+$")
_ASC_TIME = re.compile(r"^[-+]?(?:[0-9.]+(?:[eE][-+]?[0-9]+)?|nan|inf|infinity)$", re.IGNORECASE)


class Warnings(list[str]):
    """Warning lines collected while reading; repeated kinds are counted, not repeated past a limit."""

    def __init__(self) -> None:
        super().__init__()
        self.counts: dict[str, int] = {}

    def add(self, kind: str, text: str) -> None:
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        if n <= MAX_WARNINGS:
            self.append(text)

    def summary(self) -> list[str]:
        """The warnings, with one line per kind that was cut short."""
        extra = [
            f"... and {n - MAX_WARNINGS} more {kind} warnings"
            for kind, n in self.counts.items()
            if n > MAX_WARNINGS
        ]
        return [*self, *extra]


def parse_candump_line(text: str) -> can.Message:
    """One candump ``-L`` line -> ``can.Message`` (ValueError with the reason if it does not parse)."""
    m = _CANDUMP.match(text)
    if m is None:
        raise ValueError("not a candump line '(TIME) CHANNEL ID#DATA'")
    can_id_text, data = m["id"], m["data"]
    can_id = int(can_id_text, 16)
    is_fd = brs = esi = False
    if data.startswith("#"):
        if len(data) < 2 or data[1] not in "0123456789ABCDEFabcdef":
            raise ValueError(f"CAN FD flags missing after '##' in {data!r}")
        flags = int(data[1], 16)
        is_fd, brs, esi = True, bool(flags & 1), bool(flags & 2)
        data = data[2:]
    if data[:1] in ("R", "r"):
        dlc = int(data[1:]) if data[1:].isdigit() else 0
        return can.Message(
            timestamp=float(m["ts"]),
            arbitration_id=can_id & 0x1FFFFFFF,
            is_extended_id=len(can_id_text) > 3,
            is_remote_frame=True,
            dlc=dlc,
            channel=m["chan"],
        )
    if not _HEX.match(data):
        raise ValueError(f"bad hex data {data!r}")
    if not is_fd and len(data) > 2 * CLASSIC_MAX_BYTES:
        raise ValueError(f"classic CAN frame with {len(data) // 2} data bytes (at most 8; FD is 'ID##F...')")
    if can_id & CAN_ERR_FLAG:
        return can.Message(timestamp=float(m["ts"]), is_error_frame=True, channel=m["chan"])
    return can.Message(
        timestamp=float(m["ts"]),
        arbitration_id=can_id & 0x1FFFFFFF,
        is_extended_id=len(can_id_text) > 3,
        is_fd=is_fd,
        bitrate_switch=brs,
        error_state_indicator=esi,
        data=binascii.unhexlify(data),
        channel=m["chan"],
    )


def _candump(path: Path, warnings: Warnings) -> Iterator[tuple[str, can.Message]]:
    with path.open("r", encoding="ascii", errors="replace", newline="") as fh:
        lines = fh.read().split("\n")
    last = len(lines)
    if lines and lines[-1] == "":
        lines.pop()
        last = 0  # the file ends with a newline: no line can be truncated
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        try:
            msg = parse_candump_line(text)
        except ValueError as err:
            if number == last:
                warnings.add("truncated", f"{path}:{number}: truncated last line (no newline) ignored: {err}")
            else:
                warnings.add("bad line", f"{path}:{number}: {err}; frame skipped")
            continue
        yield (f"{path}:{number}", msg) if number != last else (f"{path}:{number}{LAST_LINE}", msg)


def frame_problem(msg: can.Message) -> tuple[str, str] | None:
    """Why a frame read from a log cannot be used, as ``(kind, reason)``, or None: a timestamp that is
    not a finite time in [0, :data:`MAX_TIMESTAMP_S`), a classic frame over 8 data bytes, an FD frame
    whose length is not a CAN FD length."""
    t = msg.timestamp
    if not (math.isfinite(t) and 0 <= t < MAX_TIMESTAMP_S):
        return "bad timestamp", f"timestamp {t!r} is not a time (finite, 0 to {MAX_TIMESTAMP_S:g} s)"
    if msg.is_error_frame or msg.is_remote_frame:
        return None
    n = len(msg.data)
    if not msg.is_fd and n > CLASSIC_MAX_BYTES:
        return "bad frame", f"classic CAN frame with {n} data bytes (at most {CLASSIC_MAX_BYTES})"
    if msg.is_fd and n not in FD_LENGTHS:
        return "bad frame", f"CAN FD frame with {n} data bytes (not a CAN FD length)"
    return None


class _NumberedLines:
    """The lines of a text, iterated with the 1-based number of the last line handed out."""

    def __init__(self, lines: list[str]) -> None:
        self.lines, self.number = lines, 0

    def __iter__(self) -> _NumberedLines:
        return self

    def __next__(self) -> str:
        if self.number >= len(self.lines):
            raise StopIteration
        self.number += 1
        return self.lines[self.number - 1]


def _asc(path: Path, warnings: Warnings) -> Iterator[tuple[str, can.Message]]:
    """Vector ASC, one line at a time: python-can's ``ASCReader`` reads the header and parses each frame
    line (its own loop ends the file at the first line it cannot split, and drops lines whose time is
    not digits without a word). A frame line (a time, then a channel number or ``CANFD``) that does not
    parse, whose time is not ``digits.digits`` (nan, 1e300), or that has fewer data bytes than its DLC
    says is skipped with its line number; event lines (``Statistic:``, ``Start of measurement``) are
    not frames. It calls the ASCReader's private per-line methods, so ``pyproject.toml`` pins python-can
    below 5 (tests/test_io_bad_lines.py holds the behaviour)."""
    with path.open("r", encoding="ascii", errors="replace", newline="") as fh:
        lines = _NumberedLines(fh.read().split("\n"))
    reader = can.ASCReader(io.StringIO(""))
    reader.file = lines  # type: ignore[assignment]
    try:
        reader._extract_header()
    except ValueError as err:
        raise SessionReadError(f"{path}:{lines.number}: ASC header: {err}") from err
    for raw in lines:
        line = raw.strip()
        where = f"{path}:{lines.number}"
        if ASC_TRIGGER_REGEX.match(line):  # timestamps stay relative, as can.LogReader reads them
            continue
        words = line.split()
        frame_like = (
            len(words) >= 2
            and _ASC_TIME.match(words[0]) is not None
            and (words[1].isdigit() or words[1].upper() == "CANFD")
            and not (len(words) > 2 and words[2].endswith(":"))  # "Statistic:" and other events
        )
        if not frame_like or _ASC_START.match(line):
            continue
        if not _ASC_DIGITS.match(words[0]):
            warnings.add("bad timestamp", f"{where}: timestamp {words[0]!r} is not a time; frame skipped")
            continue
        if not ASC_MESSAGE_REGEX.match(line):
            warnings.add("bad line", f"{where}: not an ASC frame line (no Rx/Tx); frame skipped")
            continue
        kwargs: dict = {"timestamp": float(words[0])}
        try:
            _stamp, channel, rest = line.split(None, 2)
            if channel.upper() == "CANFD":
                kwargs["is_fd"] = True
                msg = reader._process_fd_can_frame(rest, kwargs)
                wanted = msg.dlc
            else:
                kwargs["channel"] = int(channel) - 1
                msg = reader._process_classic_can_frame(rest, kwargs)
                wanted = min(CLASSIC_MAX_BYTES, msg.dlc)
        except (ValueError, IndexError, TypeError) as err:
            warnings.add("bad line", f"{where}: not an ASC frame line ({err}); frame skipped")
            continue
        if not (msg.is_error_frame or msg.is_remote_frame):
            if not msg.is_fd and msg.dlc > CLASSIC_MAX_BYTES:
                warnings.add("bad frame", f"{where}: classic CAN frame of DLC {msg.dlc} (at most 8); skipped")
                continue
            if len(msg.data) != wanted:
                warnings.add(
                    "bad line", f"{where}: {len(msg.data)} data bytes, the DLC says {wanted}; frame skipped"
                )
                continue
        yield where, msg


def _mcap(path: Path, warnings: Warnings) -> Iterator[tuple[str, can.Message]]:
    """``/can/raw`` of a session in ``log_time`` order (a stable sort: MCAP does not require messages in
    time order), read by :func:`rig.daq.recover.read_records`: a file cut short is read up to its last
    complete record, a chunk that fails its CRC is left out, each with a warning."""
    from rig.daq.recover import read_records

    records = read_records(path)
    raw = {cid for cid, ch in records.channels.items() if ch.topic == TOPIC_RAW}
    frames = [
        _raw_frame(path, msg, count)
        for count, msg in enumerate(m for m in records.messages if m.channel_id in raw)
    ]
    for line in records.damaged:
        warnings.add("damaged", f"{path}: damaged {line}; its frames left out")
    if not records.complete:
        warnings.add(
            "truncated",
            f"{path}: session ends early after {len(frames)} frames ({records.stopped}); using what was read",
        )
    frames.sort(key=lambda item: item[1].timestamp)
    yield from frames


def _raw_frame(path: Path, message: Any, count: int) -> tuple[str, can.Message]:
    """One ``/can/raw`` record (an mcap ``Message``) as a frame."""
    try:
        raw = json.loads(message.data)
        data = base64.b64decode(raw["data"], validate=True)
        msg = can.Message(
            timestamp=message.log_time / 1e9,
            arbitration_id=int(raw["id"]),
            is_extended_id=bool(raw["extended"]),
            is_fd=bool(raw["fd"]),
            data=data,
        )
    except (ValueError, KeyError, TypeError, binascii.Error) as err:
        raise SessionReadError(f"{path}: {TOPIC_RAW} message {count}: malformed raw frame ({err})") from err
    return f"{path}: {TOPIC_RAW} frame {count}", msg


def _python_can(path: Path, warnings: Warnings) -> Iterator[tuple[str, can.Message]]:
    count = 0
    try:
        with can.LogReader(path) as reader:
            for msg in reader:
                count += 1
                yield f"{path}: frame {count}", msg
    except (ValueError, IndexError, KeyError, OSError, can.CanError) as err:
        if count == 0 and isinstance(err, ValueError) and "No read support" in str(err):
            raise SessionReadError(
                f"{path}: unknown log format {path.suffix!r}; readable: {', '.join(frame_suffixes())}"
            ) from err
        warnings.add(
            "bad record",
            f"{path}: frame {count + 1}: cannot be read ({type(err).__name__}: "
            f"{str(err).splitlines()[0] if str(err) else ''}); log ends here",
        )


def frame_suffixes() -> tuple[str, ...]:
    """Suffixes :func:`iter_frames` reads."""
    return tuple(sorted({".log", ".mcap", *can.io.MESSAGE_READERS}))


def iter_frames(path: str | Path, warnings: Warnings) -> Iterator[tuple[str, can.Message]]:
    """Frames of a log in file order with where they came from; a frame :func:`frame_problem` refuses
    is skipped with a warning; time going backwards is fatal."""
    path = Path(path)
    if not path.is_file():
        raise SessionReadError(f"{path}: log file not found")
    suffix = path.suffix.lower()
    if suffix == ".log":
        source = _candump(path, warnings)
    elif suffix == ".asc":
        source = _asc(path, warnings)
    elif suffix == ".mcap":
        source = _mcap(path, warnings)
    elif suffix in can.io.MESSAGE_READERS:
        source = _python_can(path, warnings)
    else:
        raise SessionReadError(
            f"{path}: unknown log format {path.suffix!r}; readable: {', '.join(frame_suffixes())}"
        )
    last_t, last_where = None, ""
    for where, msg in source:
        problem = frame_problem(msg)
        if problem is not None:
            kind, reason = problem
            warnings.add(kind, f"{where.removesuffix(LAST_LINE)}: {reason}; frame skipped")
            continue
        if last_t is not None and msg.timestamp < last_t:
            raise SessionReadError(
                f"{where}: time goes backwards: {msg.timestamp:.6f} s after {last_t:.6f} s at {last_where}"
            )
        last_t, last_where = msg.timestamp, where
        yield where, msg
