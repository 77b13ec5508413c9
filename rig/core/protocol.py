"""The bus protocol of the rig databases (``dbc/rig.dbc``, ``dbc/rig_fd.dbc``; their comments are the
specification): node states, control commands, and the signal roles.

Nodes: the rig controller (``RigControl``, ``RigHeartbeat``, the ``RigWheelpanCmd<C>`` and ``RigAeroCmd``
commands), the car (``CarHeartbeat``, ``CarStatus`` and the sensor messages) and the logger
(``LoggerHeartbeat``). Every heartbeat carries a :class:`State`; ``RigControl.Command`` a
:class:`Command`.

Signal roles: which (DBC message, signal) carries which physical quantity. Roles are what the logger,
the importers and the analysis key on; the DBC layout is free to change underneath. Signal names are
unique across the shipped databases (``dbc/rig.dbc`` and the CAN FD variant ``dbc/rig_fd.dbc``) apart from
the frame header signals in :data:`HEADER_SIGNALS`, so :data:`SIGNAL_ROLES` alone identifies a role;
:data:`ROLES` spells the full mapping per message.

The three aero command slots follow the car YAML's actuator order; with the default actuator names
(:data:`DEFAULT_ACTUATORS`) their roles are ``cmd_aero_<actuator>``. :func:`aero_roles` gives the
roles for other actuator names.

Command integrity (issue 17; the DBC comments of ``RigControl``, the command messages and ``CarSafety``
are the specification):

* One command master. A session key (16 bits, :func:`new_session_key`; ``rig session`` makes one and
  gives it to the car and the controller) is carried in ``RigControl.Key`` and mixed into the checksum
  of every frame of :data:`KEYED_MESSAGES` without being sent (AUTOSAR E2E Data ID,
  :mod:`rig.can.checksum`). A car started without a key takes the key of the first acknowledged
  HYDRAULICS_LOW or START (the start of a controller's sequence) as its master's and keeps it until the
  car is not running (no e-stop latched, no fault hold) and the master has been silent (no RigHeartbeat,
  no request) for the heartbeat timeout; the hydraulics then go off.
* Per keyed frame the car checks the CRC with the master's key, the counter (exactly +1 per message,
  modulo 16), and freshness (bus timestamp not older than :data:`FRESHNESS_S` against the last good
  frame of that message); it rejects and counts bad CRC, foreign (valid under another announced key),
  repeated, out-of-order and stale frames (:class:`Reject`).
* A START or RESET must carry ``Ack`` = :data:`ACK_CODE` (a deliberate acknowledgement) and the
  master's key; anyone may e-stop. A second master (its START or its valid commands while the car
  runs) is a fault that brings the car to hold.
* Interlocks: the hydraulics go off -> low -> high pressure only in that order (``RigControl.Command``
  :attr:`Command.HYDRAULICS_LOW`, then :attr:`Command.HYDRAULICS_HIGH`, each acknowledged by
  ``CarSafety.Hydraulics``); START is refused until the pressure is high, the guard (``RigGuard``) is
  closed and no e-stop is latched. An e-stop or an open guard drops the hydraulics to off.
"""


from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

from rig.core.corners import CORNERS, SPRUNG_POINTS
from rig.errors import ConfigError


class State(IntEnum):
    """Heartbeat states (``VAL_`` of the State signals of every heartbeat)."""

    INIT = 0
    IDLE = 1
    RUNNING = 2
    STOPPED = 3
    FAULT = 4
    ESTOP = 5


class Command(IntEnum):
    """``RigControl.Command`` values."""

    NONE = 0
    START = 1
    STOP = 2
    ESTOP = 3
    RESET = 4
    HYDRAULICS_LOW = 5
    HYDRAULICS_HIGH = 6
    HYDRAULICS_OFF = 7


class Hydraulics(IntEnum):
    """``CarSafety.Hydraulics``: the hydraulic power unit's pressure stage."""

    OFF = 0
    LOW = 1
    HIGH = 2


class Fault(IntEnum):
    """``CarSafety.Fault``: what tripped the car (the latest fault; none until one happens)."""

    NONE = 0
    WATCHDOG = 1
    ESTOP = 2
    SECOND_MASTER = 3
    COMMAND_LIMIT = 4
    DISPLACEMENT = 5
    VELOCITY = 6
    FORCE = 7
    FOLLOWING_ERROR = 8
    GUARD = 9

    @property
    def label(self) -> str:
        """The fault's name as reports spell it (``second_master``)."""
        return self.name.lower()


class Reject(IntEnum):
    """Why the car rejected a command-path frame (counted per cause; ``CarSafety`` carries them)."""

    BAD_CRC = 0
    FOREIGN = 1
    REPEATED = 2
    OUT_OF_ORDER = 3
    STALE = 4
    REFUSED_CONTROL = 5


def label(enum: type[IntEnum], value: float) -> str:
    """The lower-case name of ``value`` in ``enum`` (``State``, ``Hydraulics``, ``Fault``), ``"?"`` for a
    value it does not define."""
    try:
        return enum(int(value)).name.lower()
    except ValueError:
        return "?"


ACK_CODE = 0xA5
"""``RigControl.Ack`` of a deliberate START or RESET."""
FRESHNESS_S = 0.05
"""A keyed frame whose bus timestamp is older than this against the last good frame of its message is
stale."""


WHEELPAN_COMMANDS: tuple[str, ...] = tuple(f"RigWheelpanCmd{c.upper()}" for c in CORNERS)
"""The wheelpan command message of each corner, in corner order."""
AERO_COMMAND = "RigAeroCmd"
CONTROL = "RigControl"
HEARTBEAT = "RigHeartbeat"
GUARD = "RigGuard"
CAR_SAFETY = "CarSafety"
KEYED_MESSAGES: tuple[str, ...] = (*WHEELPAN_COMMANDS, AERO_COMMAND, HEARTBEAT)
"""The controller's frames whose checksum mixes in the session key (module docstring)."""
DEFAULT_COMMAND_CYCLE_MS = 5
DEFAULT_ACTUATORS = ("aero_front", "aero_rear_left", "aero_rear_right")
AERO_SIGNALS = ("ForceFront", "ForceRearLeft", "ForceRearRight")
HEADER_SIGNALS = ("Checksum", "Counter", "SampleIdx")


def _tag(point: str) -> str:
    return point.upper() if len(point) == 2 else point.capitalize()


SIGNAL_ROLES: dict[str, str] = {
    **{f"AccSprung{_tag(p)}": f"acc_sprung_{p}" for p in SPRUNG_POINTS},
    **{f"Gyro{a.capitalize()}": f"gyro_{a}" for a in ("pitch", "roll", "yaw")},
    **{f"AccUnsprung{c.upper()}": f"acc_unsprung_{c}" for c in CORNERS},
    **{f"Load{c.upper()}": f"load_{c}" for c in CORNERS},
    **{f"Damper{c.upper()}": f"damper_{c}" for c in CORNERS},
    **{f"Wheelpan{c.upper()}": f"wheelpan_{c}" for c in CORNERS},
}
"""Sensor signal name -> role."""

SENSOR_MESSAGES: dict[str, tuple[str, ...]] = {
    # dbc/rig.dbc (classic CAN, 200 Hz)
    "CarAccSprungF": ("AccSprungFL", "AccSprungFR"),
    "CarAccSprungR": ("AccSprungRL", "AccSprungRR"),
    "CarAccSprungC": ("AccSprungFront", "AccSprungRear"),
    "CarGyro": ("GyroPitch", "GyroRoll"),
    "CarGyroYaw": ("GyroYaw",),
    "CarAccUnsprungF": ("AccUnsprungFL", "AccUnsprungFR"),
    "CarAccUnsprungR": ("AccUnsprungRL", "AccUnsprungRR"),
    "CarLoadF": ("LoadFL", "LoadFR"),
    "CarLoadR": ("LoadRL", "LoadRR"),
    "CarDamperF": ("DamperFL", "DamperFR"),
    "CarDamperR": ("DamperRL", "DamperRR"),
    "CarWheelpanF": ("WheelpanFL", "WheelpanFR"),
    "CarWheelpanR": ("WheelpanRL", "WheelpanRR"),
    # dbc/rig_fd.dbc (CAN FD, 1 kHz)
    "CarChassisFd": (*(f"AccSprung{_tag(p)}" for p in SPRUNG_POINTS), "GyroPitch", "GyroRoll", "GyroYaw"),
    "CarCornersFd": tuple(f"{kind}{c.upper()}" for kind in ("AccUnsprung", "Load", "Damper", "Wheelpan")
                          for c in CORNERS),
}
"""Sensor message -> its data signals (header signals excluded), for both shipped databases."""

DISPLACEMENT_KINDS = ("sprung", "unsprung", "road")
DISPLACEMENT_MESSAGES: dict[str, tuple[str, ...]] = {
    f"LabDisp{kind.capitalize()}": tuple(f"Disp{kind.capitalize()}{c.upper()}" for c in CORNERS)
    for kind in DISPLACEMENT_KINDS
}
"""Lab displacement sensors (LVDT, laser, string pot) per corner: the body above the wheel
(``disp_sprung_<c>``), the wheel (``disp_unsprung_<c>``) and the road or wheelpan under it
(``disp_road_<c>``); m, positive up. No rig DBC carries them: they reach a session through ``rig import``
only, in these decoded channels."""
DISPLACEMENT_ROLES: dict[tuple[str, str], str] = {
    (msg, sig): f"disp_{kind}_{c}"
    for kind, (msg, sigs) in zip(DISPLACEMENT_KINDS, DISPLACEMENT_MESSAGES.items(), strict=True)
    for sig, c in zip(sigs, CORNERS, strict=True)
}

COMMAND_MESSAGES: dict[str, tuple[str, ...]] = {
    **dict.fromkeys(WHEELPAN_COMMANDS, ("Position", "Velocity")),
    AERO_COMMAND: AERO_SIGNALS,
}
"""Command message -> its data signals."""


def new_session_key() -> int:
    """A random session key, 1..65535 (0 is what a sender without a key uses)."""
    import secrets

    return 1 + secrets.randbelow(0xFFFF)


def aero_roles(actuators: Sequence[str] = DEFAULT_ACTUATORS) -> dict[tuple[str, str], str]:
    """Roles of the three ``RigAeroCmd`` slots for the car's actuator names, in YAML order."""
    if len(actuators) != len(AERO_SIGNALS):
        raise ConfigError(
            f"RigAeroCmd has {len(AERO_SIGNALS)} force slots, car defines {len(actuators)} actuators: "
            f"{list(actuators)}"
        )
    pairs = zip(AERO_SIGNALS, actuators, strict=True)
    return {(AERO_COMMAND, sig): f"cmd_aero_{name}" for sig, name in pairs}


ROLES: dict[tuple[str, str], str] = {
    **{(msg, sig): SIGNAL_ROLES[sig] for msg, sigs in SENSOR_MESSAGES.items() for sig in sigs},
    **{(msg, "Position"): f"cmd_wheelpan_{c}" for msg, c in zip(WHEELPAN_COMMANDS, CORNERS, strict=True)},
    **aero_roles(),
    **DISPLACEMENT_ROLES,
}
"""(message, signal) -> role for every data signal of both shipped databases (default actuators), and
the lab displacement roles (:data:`DISPLACEMENT_ROLES`)."""

VELOCITY_FEEDFORWARD: dict[tuple[str, str], str] = {
    (msg, "Velocity"): f"vr_{c}" for msg, c in zip(WHEELPAN_COMMANDS, CORNERS, strict=True)
}
"""Wheelpan velocity feed-forward signals -> the model input they feed (m/s)."""


def role_of(message: str, signal: str) -> str | None:
    """The role of one signal, or None for header, control and status signals."""
    return ROLES.get((message, signal))


def signals_by_role(message_names: Sequence[str]) -> dict[str, tuple[str, str]]:
    """Role -> (message, signal) over the given messages (e.g. the messages of one loaded DBC)."""
    wanted = set(message_names)
    return {role: key for key, role in ROLES.items() if key[0] in wanted}


REORDER_WINDOW = 32
"""Frames a SampleIdx may step back and still be a late or repeated frame (not a wrap)."""


def reorder_window(modulo: int) -> int:
    """How far back (exclusive) a frame count (``SampleIdx``, ``Counter``) of period ``modulo`` may step
    and be a late or repeated frame rather than a wrap: :data:`REORDER_WINDOW`, at most a quarter of the
    period (4 for the 4-bit Counter, so a run of 12 to 14 lost frames in a row reads as a late frame
    there). The codec's receive checks and the session reader both count with it."""
    return min(REORDER_WINDOW, modulo // 4)
