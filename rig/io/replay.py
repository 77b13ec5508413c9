"""``rig replay``: play a recorded CAN log onto a bus at its recorded pace.

Sources (:func:`rig.io.frames.iter_frames`): candump ``.log``, Vector ASC/BLF, python-can CSV, PEAK TRC
(``can.LogReader``) and rig MCAP sessions (their ``/can/raw`` channel). The frames are read, filtered
(ids, time window) and checked before the bus is opened; pacing is python-can's ``MessageSync``, which
sleeps towards an absolute schedule (``t_send = t_start + (t_rec - t_rec0) / speed``), so a late frame
does not delay the rest. Timing is measured against the recording: for frame ``k`` the lateness is
``(t_k - t_0) - (r_k - r_0) / speed`` (``t`` send time after ``bus.send``, ``r`` recorded time) and the
spacing error is the change of lateness between consecutive frames.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np
from cantools.database.can import Database

from rig.can.bus import BUS_LOST
from rig.core.results import JsonFields, jsonable
from rig.errors import BusError, ConfigError, SessionReadError
from rig.io.frames import Warnings, iter_frames

PROGRESS_PERIOD_S = 0.5


def parse_ids(text: str, db: Database | None = None) -> frozenset[tuple[int, bool | None]]:
    """``"0x123,0x18FF0001,ImuRates"`` -> {(id, extended or None = either)}; names need a DBC."""
    out: set[tuple[int, bool | None]] = set()
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        try:
            out.add((int(item, 0), None))
            continue
        except ValueError:
            pass
        if db is None:
            raise ConfigError(
                f"--filter: {item!r} is not a frame id (0x123 or 291); message names need --dbc"
            )
        try:
            m = db.get_message_by_name(item)
        except KeyError:
            raise ConfigError(
                f"--filter: no message {item!r} in the DBC; messages: "
                f"{', '.join(sorted(x.name for x in db.messages))}"
            ) from None
        out.add((m.frame_id, m.is_extended_frame))
    if not out:
        raise ConfigError("--filter: no frame ids given")
    return frozenset(out)


def _wanted(msg: can.Message, ids: frozenset[tuple[int, bool | None]]) -> bool:
    return (msg.arbitration_id, None) in ids or (msg.arbitration_id, msg.is_extended_id) in ids


def load_frames(
    path: str | Path,
    *,
    ids: frozenset[tuple[int, bool | None]] | None = None,
    start_s: float | None = None,
    stop_s: float | None = None,
    warnings: Warnings | None = None,
) -> list[can.Message]:
    """The frames to play, in order: error frames dropped, filtered by id, cut to ``start_s``..``stop_s``
    (s from the log's first frame). SessionReadError if nothing is left."""
    if start_s is not None and stop_s is not None and stop_s <= start_s:
        raise ConfigError(f"--start {start_s:g} s must be before --stop {stop_s:g} s")
    warnings = Warnings() if warnings is None else warnings
    out: list[can.Message] = []
    t_first = None
    for _where, msg in iter_frames(path, warnings):
        if t_first is None:
            t_first = msg.timestamp
        rel = msg.timestamp - t_first
        if stop_s is not None and rel > stop_s:
            break
        if msg.is_error_frame or (start_s is not None and rel < start_s) or (ids and not _wanted(msg, ids)):
            continue
        out.append(msg)
    if not out:
        raise SessionReadError(f"{path}: no frames to replay (after --filter/--start/--stop)")
    return out


@dataclass(frozen=True)
class Spread(JsonFields):
    """Median, 99th percentile and largest magnitude of a timing error (s; 0 without samples)."""

    p50: float
    p99: float
    max: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread:
        a = np.abs(np.asarray(values, dtype=float))
        if a.size == 0:
            return cls(0.0, 0.0, 0.0)
        return cls(float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max()))


@dataclass(frozen=True)
class ReplayStats:
    """Result of a replay (times in s): frames sent, complete loops, wall and recorded (at the speed)
    durations, how it stopped (completed | interrupted), and per frame the lateness and the spacing
    error (module docstring).

    JSON (``rig replay`` stdout): ``frames_sent``, ``loops``, ``duration_s``, ``recorded_s``,
    ``stopped``, and ``lateness_s``/``spacing_error_s`` as :class:`Spread`."""

    frames_sent: int
    loops: int
    duration_s: float
    recorded_s: float
    lateness_s: np.ndarray
    spacing_error_s: np.ndarray
    stopped: str = "completed"

    @property
    def lateness(self) -> Spread:
        return Spread.of(self.lateness_s)

    @property
    def spacing_error(self) -> Spread:
        return Spread.of(self.spacing_error_s)

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {
                "frames_sent": self.frames_sent,
                "loops": self.loops,
                "duration_s": self.duration_s,
                "recorded_s": self.recorded_s,
                "stopped": self.stopped,
                "lateness_s": self.lateness,
                "spacing_error_s": self.spacing_error,
            }
        )


def _scaled(frames: Iterable[can.Message], speed: float) -> Iterable[can.Message]:
    t0 = None
    for msg in frames:
        if t0 is None:
            t0 = msg.timestamp
        yield can.Message(
            timestamp=t0 + (msg.timestamp - t0) / speed,
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            is_remote_frame=msg.is_remote_frame,
            is_fd=msg.is_fd,
            bitrate_switch=msg.bitrate_switch,
            error_state_indicator=msg.error_state_indicator,
            dlc=msg.dlc,
            data=msg.data,
            channel=msg.channel,
        )


def replay(
    bus: can.BusABC,
    frames: Sequence[can.Message],
    *,
    speed: float = 1.0,
    loop: bool = False,
    max_loops: int | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    progress: Callable[[int, float, float], None] | None = None,
) -> ReplayStats:
    """Send ``frames`` onto ``bus`` at their recorded pace / ``speed`` (module docstring); with ``loop``
    start again after the last frame (until ``should_stop()`` or ``max_loops``). ``progress(sent, t_rec,
    recorded_s)`` is called about every 0.5 s. BusError if the bus goes away."""
    if not speed > 0:
        raise ConfigError(f"--speed must be > 0, got {speed!r}")
    recorded_s = (frames[-1].timestamp - frames[0].timestamp) / speed
    lateness: list[float] = []
    spacing: list[float] = []
    sent, loops, stopped = 0, 0, "completed"
    r0 = frames[0].timestamp
    wall0 = time.perf_counter()
    next_progress = wall0 + PROGRESS_PERIOD_S
    while True:
        t_first: float | None = None
        previous = 0.0
        for msg in can.MessageSync(_scaled(frames, speed), timestamps=True):
            if should_stop():
                stopped = "interrupted"
                break
            try:
                bus.send(msg)
            except BUS_LOST as err:
                raise BusError(f"bus lost after {sent} frames: {type(err).__name__}: {err}") from err
            now = time.perf_counter()
            first = t_first is None
            if first:
                t_first = now
            late = (now - t_first) - (msg.timestamp - r0)
            lateness.append(late)
            if not first:
                spacing.append(late - previous)
            previous = late
            sent += 1
            if progress is not None and now >= next_progress:
                progress(sent, msg.timestamp - r0, recorded_s)
                next_progress = now + PROGRESS_PERIOD_S
        else:
            loops += 1
            if loop and (max_loops is None or loops < max_loops) and not should_stop():
                continue
        break
    duration_s = time.perf_counter() - wall0
    if progress is not None:
        progress(sent, recorded_s, recorded_s)
    return ReplayStats(
        frames_sent=sent,
        loops=loops,
        duration_s=duration_s,
        recorded_s=recorded_s,
        lateness_s=np.asarray(lateness),
        spacing_error_s=np.asarray(spacing),
        stopped=stopped,
    )


def write_log(frames: Iterable[can.Message], path: str | Path) -> int:
    """Write frames to a python-can log file chosen by suffix (``can.Logger``: .log .asc .blf .csv .trc)."""
    path = Path(path)
    try:
        writer = can.Logger(path)
    except ValueError as err:
        raise ConfigError(f"{path}: cannot write this log format ({err})") from err
    n = 0
    with writer:
        for msg in frames:
            writer.on_message_received(msg)
            n += 1
    return n
