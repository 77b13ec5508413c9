"""The car's safety layer between the bus and the :class:`rig.car.daemon.Supervisor` (issue 17; the DBC
comments of ``RigControl``, the command messages, ``RigGuard`` and ``CarSafety`` are the specification).

* :class:`CommandGuard`: one command master. Every keyed frame (:data:`rig.core.protocol.KEYED_MESSAGES`)
  must be valid under the master's session key (AUTOSAR E2E Data ID in the CRC), its counter exactly one
  more than the last good frame's (:class:`StreamCheck`) and fresh; ``RigControl`` requests need the
  master's key, START and RESET also ``Ack`` = :data:`rig.core.protocol.ACK_CODE`; anyone may e-stop.
  Each rejection is counted by cause (:class:`Rejections`).
* :class:`Interlocks`: hydraulics off -> low -> high in sequence, the guard, the e-stop chain; START
  is allowed only when the sequence is complete.
* :func:`command_violation`: a command beyond the rig's stroke, velocity, acceleration or force limits
  is rejected (the caller trips the supervisor to hold), never clamped.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

from rig.can.codec import Codec, Decoded, Status
from rig.core.protocol import ACK_CODE, FRESHNESS_S, GUARD, KEYED_MESSAGES, Command, Hydraulics, Reject
from rig.core.rigspec import RigSpec

COUNTER_MOD = 16


@dataclass
class Rejections:
    """Command-path frames the car refused, by cause (:class:`rig.core.protocol.Reject`), and the frames
    of ids no database message has (a flood). JSON: the fields by name."""

    bad_crc: int = 0
    foreign: int = 0
    repeated: int = 0
    out_of_order: int = 0
    stale: int = 0
    refused_control: int = 0
    unknown_frames: int = 0

    def add(self, cause: Reject) -> None:
        """Count one rejection."""
        name = cause.name.lower()
        setattr(self, name, getattr(self, name) + 1)

    @property
    def total(self) -> int:
        """Every rejected command-path frame (unknown frames not included)."""
        return sum(getattr(self, f.name) for f in fields(self) if f.name != "unknown_frames")

    def to_json(self) -> dict[str, int]:
        """The fields by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json(cls, data: Mapping[str, int]) -> Rejections:
        """Back from :meth:`to_json`."""
        return cls(**{f.name: int(data.get(f.name, 0)) for f in fields(cls)})


class StreamCheck:
    """The E2E receive check of one keyed message: counter +1 exactly, freshness against the last good
    frame's bus timestamp. After a rejected out-of-order frame, a frame one past it re-synchronises
    (one lost frame costs the frame after it, never the stream)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the stream (a new master or a new start): the next frame is taken as the first."""
        self.last: int | None = None
        self.pending: int | None = None
        self.last_ts = float("-inf")

    def check(self, counter: int, timestamp: float) -> Reject | None:
        """None when the frame is good (and becomes the last good one), else why it is rejected."""
        if timestamp < self.last_ts - FRESHNESS_S:
            return Reject.STALE
        if self.last is not None:
            delta = (counter - self.last) % COUNTER_MOD
            if delta == 0:
                return Reject.REPEATED
            resync = self.pending is not None and (counter - self.pending) % COUNTER_MOD == 1
            if delta != 1 and not resync:
                self.pending = counter
                return Reject.OUT_OF_ORDER
        self.last, self.pending = counter, None
        self.last_ts = max(self.last_ts, timestamp)
        return None


@dataclass(frozen=True)
class ControlDecision:
    """What to do with one ``RigControl`` frame: ``command`` to act on (None: refused or nothing to do),
    and ``second_master`` (the detail of a second-master fault) when another key tried to take over."""

    command: Command | None
    second_master: str = ""


class CommandGuard:
    """The master's session key and the per-frame checks (module docstring).

    ``key`` pins the master (``rig session``); None lets the first acknowledged START or HYDRAULICS_LOW
    choose it, until :meth:`release`. The codec sends and checks with the master's key and knows another
    key only once an acknowledged START or HYDRAULICS_LOW has announced it (so that the keys of random
    RigControl frames that happen to pass their CRC do not make random commands "foreign").
    ``RigGuard`` frames get the counter check too (:attr:`sequences`)."""

    def __init__(self, codec: Codec, *, key: int | None) -> None:
        self.codec = codec
        self.pinned = key is not None
        self.master = key
        codec.key = key or 0
        codec.learn_keys = False
        self.streams = {codec.message(name).frame_id: StreamCheck() for name in KEYED_MESSAGES}
        self.sequences = {codec.message(GUARD).frame_id: StreamCheck()}
        self.counts = Rejections()
        self.window = Rejections()

    def _reject(self, cause: Reject) -> None:
        self.counts.add(cause)
        self.window.add(cause)

    def refuse(self) -> None:
        """Count one refused request (out of the interlock sequence, or while running)."""
        self._reject(Reject.REFUSED_CONTROL)

    def unknown(self) -> None:
        """Count one frame of an id no database message has."""
        self.counts.unknown_frames += 1
        self.window.unknown_frames += 1

    def take_window(self) -> Rejections:
        """The counts since the last call (for ``CarSafety``)."""
        window, self.window = self.window, Rejections()
        return window

    def keyed(self, result: Decoded) -> Reject | None:
        """Check one decoded keyed frame; None when it may be obeyed."""
        if result.status is Status.BAD_CHECKSUM:
            cause: Reject | None = Reject.BAD_CRC
        elif self.master is None or result.key != self.master:
            cause = Reject.FOREIGN
        else:
            cause = self.streams[result.frame_id].check(int(result.values["Counter"]), result.timestamp)
        if cause is not None:
            self._reject(cause)
        return cause

    def control(self, values: Mapping[str, float], *, running: bool) -> ControlDecision:
        """Decide on one valid ``RigControl`` frame (module docstring)."""
        command, key, ack = int(values["Command"]), int(values["Key"]), int(values["Ack"])
        if command == Command.ESTOP:
            return ControlDecision(Command.ESTOP)
        if command == Command.NONE:
            return ControlDecision(None)
        claims = command in (Command.START, Command.HYDRAULICS_LOW) and key != 0 and ack == ACK_CODE
        if self.master is None and claims:
            self._claim(key)
        elif claims and key != self.master:
            self.codec.learn_key(key)
        deliberate = ack == ACK_CODE or command not in (Command.START, Command.RESET)
        if key == self.master and deliberate and command <= max(Command):  # 4 bits: 8..15 undefined
            return ControlDecision(Command(command))
        self._reject(Reject.REFUSED_CONTROL)
        if running and claims and command == Command.START and key != self.master:
            return ControlDecision(None, f"START from key 0x{key:04X} while running")
        return ControlDecision(None)

    def sequenced(self, result: Decoded) -> bool:
        """Counter check of an unkeyed frame with a sequence (``RigGuard``); False (counted) when out of
        order, repeated or stale."""
        cause = self.sequences[result.frame_id].check(int(result.values["Counter"]), result.timestamp)
        if cause is not None:
            self._reject(cause)
        return cause is None

    def foreign_detail(self, result: Decoded) -> str:
        """The second-master detail of a keyed frame valid under another announced key."""
        return f"{result.name} valid under key 0x{result.key:04X}"

    def _claim(self, key: int) -> None:
        self.master = key
        self.codec.key = key
        self.restart()

    def restart(self) -> None:
        """A new start: every stream's next frame is taken as its first."""
        for stream in self.streams.values():
            stream.reset()

    def release(self) -> None:
        """Drop an unpinned master (its test has ended, or its heartbeat fell silent)."""
        if not self.pinned:
            self.master = None
            self.codec.key = 0


class Interlocks:
    """Hydraulics off -> low -> high, each stage only from the one before and after the rig's
    pressurisation time; the guard; the e-stop chain (an e-stop or an open guard drops the hydraulics)."""

    def __init__(self, rig: RigSpec) -> None:
        self.rig = rig
        self.stage = Hydraulics.OFF
        self.target = Hydraulics.OFF
        self._since = 0.0
        self.guard_closed = True

    def request(self, command: Command, t_s: float) -> bool:
        """A hydraulics command; False when it is out of sequence (or the guard is open)."""
        if command == Command.HYDRAULICS_OFF:
            self.drop()
            return True
        wanted = Hydraulics.LOW if command == Command.HYDRAULICS_LOW else Hydraulics.HIGH
        if not self.guard_closed or self.stage != wanted - 1 or self.target > self.stage:
            return self.target == wanted
        self.target = wanted
        self._since = t_s
        return True

    def update(self, t_s: float) -> None:
        """Advance the pressure: the requested stage is reached after its pressurisation time."""
        if self.target > self.stage:
            need = self.rig.hydraulics_low_s if self.target == Hydraulics.LOW else self.rig.hydraulics_high_s
            if t_s - self._since >= need:
                self.stage = self.target

    def drop(self) -> None:
        """Hydraulics off (e-stop chain, open guard, release)."""
        self.stage = self.target = Hydraulics.OFF

    @property
    def ready(self) -> bool:
        """START may run: high pressure and the guard closed."""
        return self.stage == Hydraulics.HIGH and self.guard_closed


def command_violation(
    rig: RigSpec, corner: str, position_m: float, velocity_m_per_s: float, previous_velocity: float | None,
    cycle_s: float,
) -> str:
    """Why one wheelpan command is beyond the rig's limits ('' when it is within them): stroke,
    velocity, or the acceleration from the previous frame's velocity one cycle earlier (25 % margin for
    the finite difference). One LSB of tolerance on stroke and velocity."""
    spec = rig.wheelpan
    if abs(position_m) > spec.stroke_m + 5e-6:
        return f"{corner} position {position_m:.4f} m beyond the stroke +-{spec.stroke_m:g} m"
    if abs(velocity_m_per_s) > spec.velocity_m_per_s + 5e-5:
        return f"{corner} velocity {velocity_m_per_s:.3f} m/s beyond +-{spec.velocity_m_per_s:g} m/s"
    if previous_velocity is not None:
        acc = (velocity_m_per_s - previous_velocity) / cycle_s
        if abs(acc) > 1.25 * spec.acceleration_m_per_s2 + 5e-5 / cycle_s:
            return f"{corner} acceleration {acc:.1f} m/s^2 beyond +-{spec.acceleration_m_per_s2:g} m/s^2"
    return ""


def force_violation(rig: RigSpec, names: tuple[str, ...], forces: list[float]) -> str:
    """Why an aero command is beyond the force range ('' when within it; one LSB of tolerance)."""
    lo, hi = rig.aero.force_min_n, rig.aero.force_max_n
    for name, force in zip(names, forces, strict=True):
        if not lo - 0.5 <= force <= hi + 0.5:
            return f"{name} force {force:.0f} N outside {lo:g}..{hi:g} N"
    return ""
