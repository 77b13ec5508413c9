"""The real-time car daemon: the ride model on the rig's actuators, paced at 1 kHz, on a CAN bus.

Per physics step k (t = k dt from the daemon's start):

1. drain the bus (non-blocking): commands, RigControl, RigHeartbeat; malformed frames are counted
   and dropped;
2. :class:`Supervisor` turns the latest commands into actuator set-points (a second-order hold from
   each frame's position and velocity and the acceleration between frames), evaluated at the middle
   of the step (the servo's zero-order hold then has no half-step phase lead), or a cosine ramp
   to neutral after a stop, an
   e-stop or a watchdog trip (no command frame for ``watchdog_s`` or no RigHeartbeat for
   ``heartbeat_timeout_s``);
3. :class:`CarPhysics` steps the servo-hydraulic actuators (:mod:`rig.car.actuators`) and feeds what
   they achieved (zr, vr, aero forces) into the SAME :class:`rig.model.simulate.Stepper` that
   :func:`rig.model.simulate.simulate` uses offline;
4. :class:`SensorBank` samples the sensor messages whose DBC cycle time is due, with sample index
   ``k / decimation`` and the configured noise, offset, gain, quantisation and latency (the one
   sensor chain, :class:`rig.core.sensors.SensorChain`, that the synthetic sessions use offline); their
   frames go out over the following steps (a few per step, wheelpan feedback first) so that no
   single step pays for encoding them all.

The car file's ``truth`` section (extra elements, ``truth.sensors`` imperfections) is applied here
and nowhere else: it is never sent on the bus nor recorded.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np

from rig.can import Codec, Status
from rig.car.actuators import aero_bank, wheelpan_bank
from rig.car.safety import CommandGuard, Interlocks, Rejections, command_violation, force_violation
from rig.core.batch import FrameBatcher
from rig.core.corners import CORNERS
from rig.core.pacing import LatenessStats, Pacer
from rig.core.protocol import (
    AERO_COMMAND,
    AERO_SIGNALS,
    CAR_SAFETY,
    CONTROL,
    GUARD,
    HEARTBEAT,
    WHEELPAN_COMMANDS,
    Command,
    Fault,
    State,
)
from rig.core.rigspec import RigSpec
from rig.core.sensors import Imperfection, SensorChain, sensor_layout
from rig.errors import ConfigError
from rig.model import build_model
from rig.model.config import CarConfig
from rig.model.simulate import Stepper

MAX_DRAIN = 1024
"""Frames the daemon takes off the bus per step at most (a flood beyond it waits for the next step)."""


class CarPhysics:
    """Actuators + model: ``step(pos_cmd, vel_cmd, force_cmd)`` advances one ``dt_s`` and returns y.

    ``u`` (model input order) holds what the actuators achieved; ``y`` the model outputs.
    """

    def __init__(
        self, car: CarConfig, *, rig: RigSpec, dt_s: float, kind: str = "full7", include_truth: bool = True
    ) -> None:
        self.car = car
        self.dt_s = dt_s
        self.model = build_model(car, kind, include_truth=include_truth)
        self.stepper = Stepper(self.model, dt_s)
        self.actuator_names = tuple(car.actuators)
        self.wheelpans = wheelpan_bank(rig.wheelpan, dt_s=dt_s)
        self.aero = aero_bank(rig.aero, count=len(self.actuator_names), dt_s=dt_s)
        names = self.model.input_names
        self._zr = np.array([names.index(f"zr_{c}") for c in CORNERS])
        self._vr = np.array([names.index(f"vr_{c}") for c in CORNERS])
        self._f = np.array([names.index(f"f_{a}") for a in self.actuator_names], dtype=int)
        self.u = np.zeros(len(names))
        self.y = np.zeros(len(self.model.output_names))
        self.static_loads_n = self.model.static_corner_loads_n()
        self._zero_rates = [0.0] * len(self.actuator_names)
        self.steps = 0

    def step(self, pos_cmd: np.ndarray, vel_cmd: np.ndarray, force_cmd: np.ndarray) -> np.ndarray:
        if self.steps:
            self.wheelpans.step(pos_cmd, vel_cmd)
            self.aero.step(force_cmd, self._zero_rates)
        self.u[self._zr] = self.wheelpans.value
        self.u[self._vr] = self.wheelpans.rate
        self.u[self._f] = self.aero.value
        self.stepper.step(self.u, out=self.y)
        self.steps += 1
        return self.y


@dataclass
class FaultEvent:
    fault: str
    t_s: float
    detail: str = ""


class CommandBuffer:
    """Jitter buffer of one command message: samples played back on their own time base.

    Sample n (numbered by the frame's 4-bit Counter, unwrapped in arrival order) belongs at
    t0 + n T, where t0 is the arrival time of the first frame after the start (fixed: moving it would
    stretch or squeeze the played waveform in time). Playback at t reads
    the stream at s = (t - delay - t0) / T: a cubic Hermite between samples floor(s) and floor(s) + 1
    from their values x and rates v (h00 x0 + h10 T v0 + h01 x1 + h11 T v1; linear without rates),
    the last sample held when the stream has not reached s yet. Transport jitter below ``delay`` then
    leaves the played waveform exactly the commanded one, ``delay`` later.
    """

    SIZE = 64

    def __init__(self, *, width: int, period_s: float, delay_s: float, rates: bool) -> None:
        self.period_s = period_s
        self.delay_s = delay_s
        self.has_rates = rates
        self.values = np.zeros((self.SIZE, width))
        self.rates = np.zeros((self.SIZE, width))
        self._still = np.zeros(width)  # the rate while holding the last sample (read-only)
        self.reset()

    def reset(self) -> None:
        self.seq = -1
        self.counter: int | None = None
        self.t0 = np.inf

    def push(self, counter: int, values: list[float], rates: list[float] | None, t_s: float) -> None:
        step = 0 if self.counter is None else ((counter - self.counter) % 16 or 16)
        first = self.seq + 1
        self.seq += step if self.counter is not None else 1
        for n in range(max(first, self.seq - self.SIZE + 1), self.seq + 1):  # lost frames: repeat
            self.values[n % self.SIZE] = values
            self.rates[n % self.SIZE] = rates if rates is not None else 0.0
        self.counter = counter
        if self.seq == 0:
            self.t0 = t_s

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """(values, rates) at ``t_s``, or None before the first frame."""
        if self.seq < 0:
            return None
        s = (t_s - self.delay_s - self.t0) / self.period_s
        oldest = max(0, self.seq - self.SIZE + 2)
        if s >= self.seq:
            return self.values[self.seq % self.SIZE], self._still
        s = max(s, float(oldest))
        i = int(s)
        u = s - i
        x0, x1 = self.values[i % self.SIZE], self.values[(i + 1) % self.SIZE]
        T = self.period_s
        if not self.has_rates:
            return x0 + u * (x1 - x0), (x1 - x0) / T
        v0, v1 = self.rates[i % self.SIZE], self.rates[(i + 1) % self.SIZE]
        u2, u3 = u * u, u * u * u
        x = (
            (2 * u3 - 3 * u2 + 1) * x0
            + (u3 - 2 * u2 + u) * T * v0
            + (3 * u2 - 2 * u3) * x1
            + (u3 - u2) * T * v1
        )
        v = (
            (6 * u2 - 6 * u) * x0
            + (3 * u2 - 4 * u + 1) * T * v0
            + (6 * u - 6 * u2) * x1
            + (3 * u2 - 2 * u) * T * v1
        ) / T
        return x, v


class Supervisor:
    """Rig state machine and watchdog: which set-points the actuators get at time ``t``.

    States: idle (neutral, waiting for start), running (following commands), stopped (ramped to
    neutral by a stop), fault (watchdog: ramped to neutral, cleared by start or reset; any other
    fault, :meth:`trip`: to hold, i.e. each wheelpan decelerates at most at the rig's acceleration limit
    to standstill and stays there, the aero forces ramp to zero; a stop or a reset then ramps to
    neutral, a start is refused until then), estop (ramped to neutral over ``estop_ramp_s``, latched
    until reset). The heartbeat watchdog runs from the start command, the command watchdog from the
    first command frame after it. ``fault`` is the latest :class:`rig.core.protocol.Fault`.
    """

    def __init__(self, rig: RigSpec, *, n_aero: int, cmd_cycle_s: float) -> None:
        self.rig = rig
        self.state = State.IDLE
        self.faults: list[FaultEvent] = []
        self.watchdog_latched = False
        self.estop_latched = False
        self.fault = Fault.NONE
        self.holding = False
        self._hold_from = (np.zeros(4), np.zeros(4), 0.0)
        self.hold_s = 1.5 * cmd_cycle_s
        self.pos = np.zeros(4)
        self.vel = np.zeros(4)
        self.acc = np.zeros(4)
        self.t_cmd = np.zeros(4)
        self.cmd_cycle_s = cmd_cycle_s
        self.force = np.zeros(n_aero)
        self.last_cmd_s = 0.0
        self.last_heartbeat_s = 0.0
        self.armed = False
        self._ramp_from: tuple[np.ndarray, np.ndarray] | None = None
        self._ramp_t0 = 0.0
        self._ramp_s = rig.neutral_ramp_s
        self.pos_cmd = np.zeros(4)
        self.vel_cmd = np.zeros(4)
        self.force_cmd = np.zeros(n_aero)
        self.buffered = rig.command_buffer_s > 0
        self._stop_at: float | None = None
        self._wheelpan_buffers = [
            CommandBuffer(width=1, period_s=cmd_cycle_s, delay_s=rig.command_buffer_s, rates=True)
            for _ in range(4)
        ]
        self._aero_buffer = CommandBuffer(
            width=n_aero, period_s=cmd_cycle_s, delay_s=rig.command_buffer_s, rates=False
        )

    def control(self, command: int, t_s: float) -> None:
        if command == Command.START and not (self.estop_latched or self.holding):
            self.state = State.RUNNING
            self.fault = Fault.NONE
            self.armed = False
            self.watchdog_latched = False
            self.last_cmd_s = self.last_heartbeat_s = t_s
            self.pos[:] = self.pos_cmd
            self.vel[:] = 0.0
            self.acc[:] = 0.0
            self.t_cmd[:] = t_s
            self.force[:] = self.force_cmd
            self._ramp_from = None
            self._stop_at = None
            for buffer in (*self._wheelpan_buffers, self._aero_buffer):
                buffer.reset()
        elif command == Command.STOP and self.holding:
            self.holding = False
            self._to_neutral(State.FAULT, t_s, self.rig.neutral_ramp_s)
        elif command == Command.STOP and self.state == State.RUNNING:
            if self.buffered:  # the buffer still holds the last command_buffer_s of the plan
                self._stop_at = t_s + self.rig.command_buffer_s
            else:
                self._to_neutral(State.STOPPED, t_s, self.rig.neutral_ramp_s)
        elif command == Command.ESTOP:
            if not self.estop_latched:
                self.faults.append(FaultEvent("estop", t_s))
            self.estop_latched = True
            self.fault = Fault.ESTOP
            if self.state != State.ESTOP:
                self.holding = False
                self._to_neutral(State.ESTOP, t_s, self.rig.estop_ramp_s)
        elif command == Command.RESET:
            self.estop_latched = False
            self.watchdog_latched = False
            self.fault = Fault.NONE
            if self.holding:
                self.holding = False
                self._to_neutral(State.STOPPED, t_s, self.rig.neutral_ramp_s)
            elif self.state in (State.ESTOP, State.FAULT):
                self.state = State.STOPPED

    def trip(self, fault: Fault, t_s: float, detail: str = "") -> None:
        """A fault while running (second master, a command beyond the limits, feedback beyond them, an
        open guard): recorded, and the actuators go to hold (class docstring). Ignored when not running:
        the first fault has already stopped the motion."""
        if self.state != State.RUNNING:
            return
        self.faults.append(FaultEvent(fault.label, t_s, detail))
        self.fault = fault
        self.state = State.FAULT
        self.holding = True
        self._stop_at = None
        self._hold_from = (self.pos_cmd.copy(), self.vel_cmd.copy(), t_s)
        self._ramp_from = (self.pos_cmd.copy(), self.force_cmd.copy())
        self._ramp_t0 = t_s
        self._ramp_s = self.rig.neutral_ramp_s

    def _to_neutral(self, state: State, t_s: float, ramp_s: float) -> None:
        self.state = state
        self._ramp_from = (self.pos_cmd.copy(), self.force_cmd.copy())
        self._ramp_t0 = t_s
        self._ramp_s = ramp_s

    def wheelpan(
        self, corner: int, position_m: float, velocity_m_per_s: float, t_s: float, counter: int | None = None
    ) -> None:
        """A command frame: position and velocity of one instant. Buffered mode (``command_buffer_s``
        > 0 and a ``counter``): into the jitter buffer. Hold mode: the acceleration is estimated
        from the previous frame's velocity when it came about one cycle earlier."""
        if self.state == State.RUNNING and self.buffered and counter is not None:
            self._wheelpan_buffers[corner].push(counter, [position_m], [velocity_m_per_s], t_s)
            self.last_cmd_s = t_s
            self.armed = True
        elif self.state == State.RUNNING:
            gap = t_s - self.t_cmd[corner]
            ok = 0.5 * self.cmd_cycle_s < gap < 2.5 * self.cmd_cycle_s
            self.acc[corner] = (velocity_m_per_s - self.vel[corner]) / gap if ok else 0.0
            self.pos[corner] = position_m
            self.vel[corner] = velocity_m_per_s
            self.t_cmd[corner] = t_s
            self.last_cmd_s = t_s
            self.armed = True

    def aero(self, forces: list[float], t_s: float, counter: int | None = None) -> None:
        if self.state == State.RUNNING and self.buffered and counter is not None:
            self._aero_buffer.push(counter, forces, None, t_s)
            self.last_cmd_s = t_s
        elif self.state == State.RUNNING:
            self.force[:] = forces
            self.last_cmd_s = t_s

    def heartbeat(self, t_s: float) -> None:
        self.last_heartbeat_s = t_s

    def update(self, t_s: float) -> None:
        """Check the watchdog and compute ``pos_cmd``, ``vel_cmd``, ``force_cmd`` for time ``t_s``."""
        if self.state == State.RUNNING and self._stop_at is not None and t_s >= self._stop_at:
            self._stop_at = None
            self._to_neutral(State.STOPPED, t_s, self.rig.neutral_ramp_s)
        if self.state == State.RUNNING and self._stop_at is None:
            silent_cmd = t_s - self.last_cmd_s if self.armed else 0.0
            silent_hb = t_s - self.last_heartbeat_s
            if silent_cmd > self.rig.watchdog_s or silent_hb > self.rig.heartbeat_timeout_s:
                which = "commands" if silent_cmd > self.rig.watchdog_s else "RigHeartbeat"
                self.faults.append(
                    FaultEvent("watchdog", t_s, f"no {which} for {max(silent_cmd, silent_hb):.3f} s")
                )
                self.watchdog_latched = True
                self.fault = Fault.WATCHDOG
                self._to_neutral(State.FAULT, t_s, self.rig.neutral_ramp_s)
        if self.state == State.RUNNING and self.buffered:
            for c, buffer in enumerate(self._wheelpan_buffers):
                got = buffer.sample(t_s)
                if got is not None:
                    self.pos_cmd[c], self.vel_cmd[c] = got[0][0], got[1][0]
            got = self._aero_buffer.sample(t_s)
            if got is not None:
                self.force_cmd[:] = got[0]
        elif self.state == State.RUNNING:
            # second-order hold: x + v age + a age^2 / 2 (and v + a age), frozen after hold_s
            age = np.clip(t_s - self.t_cmd, 0.0, self.hold_s)
            fresh = t_s - self.t_cmd < self.hold_s
            self.pos_cmd[:] = self.pos + age * (self.vel + 0.5 * self.acc * age)
            self.vel_cmd[:] = np.where(fresh, self.vel + self.acc * age, 0.0)
            self.force_cmd[:] = self.force
        elif self.holding:
            pos0, vel0, t0 = self._hold_from
            decel = self.rig.wheelpan.acceleration_m_per_s2
            tau = np.minimum(max(t_s - t0, 0.0), np.abs(vel0) / decel)
            sign = np.sign(vel0)
            self.pos_cmd[:] = pos0 + vel0 * tau - 0.5 * sign * decel * tau**2
            self.vel_cmd[:] = vel0 - sign * decel * tau
            force0 = self._ramp_from[1] if self._ramp_from is not None else self.force_cmd
            u = min(max((t_s - t0) / self._ramp_s, 0.0), 1.0)
            self.force_cmd[:] = force0 * 0.5 * (1 + np.cos(np.pi * u))
        elif self._ramp_from is not None:
            pos0, force0 = self._ramp_from
            u = min(max((t_s - self._ramp_t0) / self._ramp_s, 0.0), 1.0)
            s = 0.5 * (1 - np.cos(np.pi * u))
            ds = 0.5 * np.pi / self._ramp_s * np.sin(np.pi * u) if u < 1 else 0.0
            self.pos_cmd[:] = pos0 * (1 - s)
            self.vel_cmd[:] = -pos0 * ds
            self.force_cmd[:] = force0 * (1 - s)
        else:
            self.pos_cmd[:] = 0.0
            self.vel_cmd[:] = 0.0
            self.force_cmd[:] = 0.0


class SensorBank:
    """The daemon's sensors: the :class:`rig.core.sensors.SensorChain` of the codec's sensor messages over
    the physics' model outputs ``y`` and achieved inputs ``u`` (wheelpan positions, aero forces).

    Messages are ordered for sending: wheelpan feedback first.
    """

    def __init__(
        self, physics: CarPhysics, codec: Codec, *, imperfections: Mapping[str, Imperfection], seed: int
    ) -> None:
        layout = sensor_layout(codec.db.messages, dt_s=physics.dt_s)
        self.physics = physics
        self.codec = codec
        self.chain = SensorChain(
            sorted(layout, key=lambda m: not m.name.startswith("CarWheelpan")),
            output_names=physics.model.output_names,
            input_names=physics.model.input_names,
            static_loads_n=physics.static_loads_n,
            imperfections=imperfections,
            seed=seed,
            dt_s=physics.dt_s,
        )
        self.messages = self.chain.messages
        self.unmodelled = self.chain.unmodelled

    def record(self, k: int) -> None:
        """Store this step's sources in the latency line."""
        self.chain.record(k, self.physics.y, self.physics.u)

    def frames(self, k: int) -> list[can.Message]:
        """Every sensor frame sampled at step ``k`` (sample index k / decimation), encoded now."""
        return [self.codec.encode(name, values) for name, values in self.chain.sample(k)]

    def sample(self, k: int) -> list[tuple[str, dict[str, float]]]:
        """The (message, values) of every sensor message whose sample falls on step ``k``."""
        return self.chain.sample(k)


@dataclass(frozen=True, kw_only=True)
class DaemonSummary:
    """What the daemon prints at exit (``rig car``; a session's ``car_summary.json``): physics steps
    run, their pacing, the least simulated-minus-wall time (s), frames sent, received and malformed,
    the supervisor's final state and its faults, the roles the model cannot produce, the
    ``scheduling`` the process got (set by the command; None in-process), the command-path frames it
    rejected by cause (:class:`rig.car.safety.Rejections`), and the most frames of unknown ids in one
    second (a flood; counted over 100 ms windows, times ten)."""

    steps: int
    pacing: LatenessStats
    sim_minus_wall_min_s: float
    frames_sent: int
    frames_received: int
    malformed_frames: int
    state: str
    faults: tuple[FaultEvent, ...]
    unmodelled_roles: tuple[str, ...]
    scheduling: str | None = None
    rejections: Rejections = field(default_factory=Rejections)
    unknown_per_s_max: int = 0

    def to_json(self) -> dict[str, Any]:
        """The fields by name; ``pacing`` as rig.core.pacing.LatenessStats JSON, each fault as
        ``{"fault", "t_s", "detail"}``."""
        return {
            "steps": self.steps,
            "pacing": self.pacing.to_json(),
            "sim_minus_wall_min_s": self.sim_minus_wall_min_s,
            "frames_sent": self.frames_sent,
            "frames_received": self.frames_received,
            "malformed_frames": self.malformed_frames,
            "state": self.state,
            "faults": [{"fault": f.fault, "t_s": f.t_s, "detail": f.detail} for f in self.faults],
            "unmodelled_roles": list(self.unmodelled_roles),
            "scheduling": self.scheduling,
            "rejections": self.rejections.to_json(),
            "unknown_per_s_max": self.unknown_per_s_max,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> DaemonSummary:
        """Back from :meth:`to_json` (``rig session`` reads the car's summary file)."""
        return cls(
            steps=int(data["steps"]),
            pacing=LatenessStats.from_json(data["pacing"]),
            sim_minus_wall_min_s=float(data["sim_minus_wall_min_s"]),
            frames_sent=int(data["frames_sent"]),
            frames_received=int(data["frames_received"]),
            malformed_frames=int(data["malformed_frames"]),
            state=str(data["state"]),
            faults=tuple(
                FaultEvent(str(f["fault"]), float(f["t_s"]), str(f.get("detail", ""))) for f in data["faults"]
            ),
            unmodelled_roles=tuple(data["unmodelled_roles"]),
            scheduling=data.get("scheduling"),
            rejections=Rejections.from_json(data.get("rejections", {})),
            unknown_per_s_max=int(data.get("unknown_per_s_max", 0)),
        )


class CarDaemon:
    """The paced loop: bus in, supervisor, physics, sensors, status out. :meth:`run` until told to stop."""

    def __init__(
        self,
        car: CarConfig,
        bus: can.BusABC,
        codec: Codec,
        *,
        rig: RigSpec,
        dt_s: float = 1e-3,
        imperfections: Mapping[str, Imperfection] = {},
        seed: int = 0,
        kind: str = "full7",
        record_inputs: bool = False,
        session_key: int | None = None,
    ) -> None:
        self.bus = bus
        self.tx = FrameBatcher(bus, threaded=True)
        self.codec = codec
        self.dt_s = dt_s
        self.physics = CarPhysics(car, rig=rig, dt_s=dt_s, kind=kind)
        if len(self.physics.actuator_names) != len(AERO_SIGNALS):
            raise ConfigError(
                f"{car.path}: actuators: RigAeroCmd carries {len(AERO_SIGNALS)} forces, the car "
                f"defines {len(self.physics.actuator_names)}"
            )
        cmd_cycle_s = codec.command_cycle_s
        self.supervisor = Supervisor(rig, n_aero=len(self.physics.actuator_names), cmd_cycle_s=cmd_cycle_s)
        self.sensors = SensorBank(self.physics, codec, imperfections=imperfections, seed=seed)
        # Values are sampled at their instant; the frames of one sample are encoded and sent over the
        # next steps (wheelpan feedback first), a few per step, so no step carries them all.
        self._per_step = math.ceil(sum(1 / m.decimation for m in self.sensors.messages)) + 1
        self._pending: deque[tuple[str, dict[str, float]]] = deque()
        self.pacer = Pacer(dt_s)
        self.status_every = round(codec.cycle_s("CarStatus", default_ms=100) / dt_s)
        self.heartbeat_every = round(codec.cycle_s("CarHeartbeat", default_ms=100) / dt_s)
        self._cmd_ids = {
            codec.message(name).frame_id: i for i, name in enumerate(WHEELPAN_COMMANDS)
        }
        self._aero_id = codec.message(AERO_COMMAND).frame_id
        self._control_id = codec.message(CONTROL).frame_id
        self._hb_id = codec.message(HEARTBEAT).frame_id
        self._guard_id = codec.message(GUARD).frame_id
        self._command_path = {*self._cmd_ids, self._aero_id, self._control_id, self._hb_id, self._guard_id}
        self.rig = rig
        self.guard = CommandGuard(codec, key=session_key)
        self.interlocks = Interlocks(rig)
        self._last_velocity: list[float | None] = [None] * 4
        self._master_heard_s = 0.0
        self._safety_shown: tuple[int, int] = (-1, -1)
        self._unknown_second: deque[int] = deque(maxlen=round(1.0 / (self.status_every * dt_s)))
        self.unknown_per_s_max = 0
        self.frames_sent = 0
        self.frames_received = 0
        self.malformed = 0
        self._malformed_window = 0
        self._saturations = 0
        self.sim_minus_wall_min_s = 0.0
        self.record_inputs = record_inputs
        self._u_log: list[np.ndarray] = []
        self._y_log: list[np.ndarray] = []

    def _receive(self, t_s: float) -> None:
        """Drain what has arrived (at most :data:`MAX_DRAIN` frames), then handle the command path
        (commands, RigControl, RigHeartbeat, RigGuard) before anything else, so a flood of other frames
        cannot delay a command behind it."""
        frames = []
        for _ in range(MAX_DRAIN):
            msg = self.bus.recv(timeout=0)
            if msg is None:
                break
            frames.append(msg)
        self.frames_received += len(frames)
        path = self._command_path
        rest = []
        for msg in frames:
            if msg.arbitration_id in path and not msg.is_extended_id:
                self._command(msg, t_s)
            else:
                rest.append(msg)
        for msg in rest:
            status = self.codec.decode(msg).status
            if status is Status.UNKNOWN_ID:
                self.guard.unknown()
            if status in (Status.BAD_DLC, Status.BAD_CHECKSUM, Status.UNKNOWN_ID):
                self._malformed()

    def _malformed(self) -> None:
        self.malformed += 1
        self._malformed_window += 1

    def _command(self, msg: can.Message, t_s: float) -> None:
        """One frame of the command path: checked by the guard, the interlocks and the limits, then
        handed to the supervisor."""
        result = self.codec.decode(msg)
        fid, sup = result.frame_id, self.supervisor
        if fid in self.guard.streams:
            if result.status is Status.BAD_DLC:
                self._malformed()
                return
            if self.guard.keyed(result) is not None:
                if result.status is Status.BAD_CHECKSUM:
                    self._malformed()
                elif result.key is not None and result.key != self.guard.master:
                    sup.trip(Fault.SECOND_MASTER, t_s, self.guard.foreign_detail(result))
                return
        elif not result.valid:
            self._malformed()
            return
        values = result.values
        if fid in self._cmd_ids:
            corner = self._cmd_ids[fid]
            self._wheelpan(corner, values["Position"], values["Velocity"], t_s, int(values["Counter"]))
        elif fid == self._aero_id:
            forces = [values[s] for s in AERO_SIGNALS]
            why = force_violation(self.rig, self.physics.actuator_names, forces)
            if why and sup.state == State.RUNNING:
                sup.trip(Fault.COMMAND_LIMIT, t_s, why)
            elif not why:
                sup.aero(forces, t_s, int(values["Counter"]))
        elif fid == self._hb_id:
            sup.heartbeat(t_s)
            self._master_heard_s = t_s
        elif fid == self._control_id:
            self._control(values, t_s)
        elif fid == self._guard_id and self.guard.sequenced(result):
            self._guard(bool(values["Closed"]), t_s)

    def _wheelpan(self, corner: int, position: float, velocity: float, t_s: float, counter: int) -> None:
        sup = self.supervisor
        if sup.state != State.RUNNING:
            return
        previous, cycle = self._last_velocity[corner], self.codec.command_cycle_s
        why = command_violation(self.rig, CORNERS[corner], position, velocity, previous, cycle)
        if why:
            sup.trip(Fault.COMMAND_LIMIT, t_s, why)
            return
        self._last_velocity[corner] = velocity
        sup.wheelpan(corner, position, velocity, t_s, counter)

    def _control(self, values: Mapping[str, float], t_s: float) -> None:
        sup = self.supervisor
        running = sup.state == State.RUNNING
        decision = self.guard.control(values, running=running)
        if decision.second_master:
            sup.trip(Fault.SECOND_MASTER, t_s, decision.second_master)
        command = decision.command
        if command is None:
            return
        self._master_heard_s = t_s
        if command in (Command.HYDRAULICS_LOW, Command.HYDRAULICS_HIGH, Command.HYDRAULICS_OFF):
            if running or sup.estop_latched or not self.interlocks.request(command, t_s):
                self.guard.refuse()
            return
        if command == Command.START:
            if running or not self.interlocks.ready:
                self.guard.refuse()
                return
            self.guard.restart()
            self._last_velocity = [None] * 4
        elif command == Command.ESTOP:
            self.interlocks.drop()
        sup.control(command, t_s)

    def _guard(self, closed: bool, t_s: float) -> None:
        self.interlocks.guard_closed = closed
        if not closed:
            self.interlocks.drop()
            self.supervisor.trip(Fault.GUARD, t_s, "guard opened while running")

    def _supervise(self, t_s: float) -> None:
        """Per step: pressure, the limits on feedback, and the release of an unpinned master that has
        gone quiet while the car is not running."""
        self.interlocks.update(t_s)
        sup = self.supervisor
        if sup.state == State.RUNNING:
            why = self._feedback_violation()
            if why is not None:
                sup.trip(why[0], t_s, why[1])
        elif (
            self.guard.master is not None
            and not self.guard.pinned
            and not (sup.estop_latched or sup.holding)
            and t_s - self._master_heard_s > self.rig.heartbeat_timeout_s
        ):
            self.guard.release()
            self.interlocks.drop()

    def _feedback_violation(self) -> tuple[Fault, str] | None:
        """The first limit on feedback the actuators are beyond (stroke, velocity, force, following
        error; :class:`rig.core.rigspec.RigSpec`), or None."""
        pans, aero, rig = self.physics.wheelpans, self.physics.aero, self.rig
        stroke, vmax = rig.wheelpan.stroke_m, rig.wheelpan.velocity_m_per_s
        cmd = self.supervisor.pos_cmd
        for c, (x, v) in enumerate(zip(pans.value, pans.rate, strict=True)):
            if abs(x) > stroke:
                return Fault.DISPLACEMENT, f"{CORNERS[c]} at {x:.4f} m, beyond the stroke +-{stroke:g} m"
            if abs(v) >= vmax:
                return Fault.VELOCITY, f"{CORNERS[c]} at {v:.3f} m/s, the velocity limit {vmax:g} m/s"
            if abs(cmd[c] - x) > rig.following_error_m:
                return Fault.FOLLOWING_ERROR, (
                    f"{CORNERS[c]} {abs(cmd[c] - x) * 1e3:.1f} mm from its command "
                    f"(limit {rig.following_error_m * 1e3:g} mm)"
                )
        for name, f in zip(self.physics.actuator_names, aero.value, strict=True):
            if f <= aero.lo or f >= aero.hi:
                return Fault.FORCE, f"{name} at {f:.0f} N, its force limit"
        return None

    def _safety(self, *, cyclic: bool) -> None:
        """``CarSafety``: interlocks, the latest fault, the rejections of the window. The cyclic frame
        closes the 100 ms window (and feeds the per-second flood peak); one sent at once on a change
        shows the window so far."""
        if cyclic:
            window = self.guard.take_window()
            self._unknown_second.append(window.unknown_frames)
            if len(self._unknown_second) == self._unknown_second.maxlen:
                self.unknown_per_s_max = max(self.unknown_per_s_max, sum(self._unknown_second))
        else:
            window = self.guard.window
        sup = self.supervisor
        self._safety_shown = (int(self.interlocks.stage), int(sup.fault))
        self._send(
            self.codec.encode(
                CAR_SAFETY,
                {
                    "Hydraulics": int(self.interlocks.stage),
                    "GuardClosed": int(self.interlocks.guard_closed),
                    "Mastered": int(self.guard.master is not None),
                    "Fault": int(sup.fault),
                    "RejectedCrc": min(window.bad_crc, 255),
                    "RejectedForeign": min(window.foreign, 255),
                    "RejectedRepeated": min(window.repeated, 255),
                    "RejectedSequence": min(window.out_of_order + window.stale + window.refused_control, 255),
                    "UnknownFrames": min(window.unknown_frames, 4080),
                },
            )
        )

    def _send(self, msg: can.Message) -> None:
        self.tx.send(msg)
        self.frames_sent += 1

    def _status(self) -> None:
        window = self.pacer.take_window()
        sup = self.supervisor
        self._send(
            self.codec.encode(
                "CarStatus",
                {
                    "FaultWatchdog": int(sup.watchdog_latched),
                    "FaultEstop": int(sup.estop_latched),
                    "FaultActuatorLimit": int(self._limit_hit()),
                    "FaultSensorSat": int(self._saturated()),
                    "LatenessP50": window.p50_s,
                    "LatenessP99": window.p99_s,
                    "LatenessMax": window.max_s,
                    "Overruns": window.overruns + window.skipped_steps,
                    "MalformedFrames": self._malformed_window,
                },
            )
        )
        self._malformed_window = 0

    def _saturated(self) -> bool:
        """Any sensor value saturated by the codec since the last status frame."""
        count = sum(self.codec.saturations[m.name] for m in self.sensors.messages)
        changed = count != self._saturations
        self._saturations = count
        return changed

    def _limit_hit(self) -> bool:
        """A wheelpan beyond its stroke (in the end-stop cushion) or an aero actuator at its force limit."""
        phys = self.physics
        stroke, aero = self.rig.wheelpan.stroke_m, phys.aero
        return any(abs(x) > stroke for x in phys.wheelpans.value) or any(
            f <= aero.lo or f >= aero.hi for f in aero.value
        )

    def step(self, k: int, *, publish: bool = True) -> None:
        """Physics step k: supervisor set-points -> actuators -> model -> sensor samples; with
        ``publish``, send queued frames, the heartbeat and the status when due."""
        t_s = k * self.dt_s
        sup = self.supervisor
        sup.update(t_s - 0.5 * self.dt_s)
        y = self.physics.step(sup.pos_cmd, sup.vel_cmd, sup.force_cmd)
        self._supervise(t_s)
        if self.record_inputs:
            self._u_log.append(self.physics.u.copy())
            self._y_log.append(y.copy())
        self.sensors.record(k)
        self._pending.extend(self.sensors.sample(k))
        if publish:
            # a backlog (after skipped deadlines) drains at twice the normal rate: late, never lost
            quota = self._per_step if len(self._pending) <= 2 * self._per_step else 2 * self._per_step
            for _ in range(min(quota, len(self._pending))):
                name, values = self._pending.popleft()
                self._send(self.codec.encode(name, values))
            if k % self.heartbeat_every == 0:
                self._send(self.codec.encode("CarHeartbeat", {"State": int(sup.state)}))
            if k % self.status_every == 0 and k:
                self._status()
                self._safety(cyclic=True)
            elif self._safety_shown != (int(self.interlocks.stage), int(sup.fault)):
                self._safety(cyclic=False)
            self.tx.flush()

    def run(self, should_stop: Callable[[], bool], *, duration_s: float | None = None) -> DaemonSummary:
        """Paced loop until ``should_stop()`` or ``duration_s``.

        After skipped deadlines the missed physics steps run at once (simulated time stays on the
        wall clock); their sensor samples are queued and sent late rather than dropped."""
        self.pacer.start()
        k_done = -1
        end = None if duration_s is None else round(duration_s / self.dt_s)
        while not should_stop():
            k = self.pacer.wait()
            if end is not None and k > end:
                break
            for missed in range(k_done + 1, k):
                self.step(missed, publish=False)
            self._receive(k * self.dt_s)
            self.step(k)
            k_done = k
            drift = self.pacer.sim_minus_wall_s()
            if drift < self.sim_minus_wall_min_s:
                self.sim_minus_wall_min_s = drift
        while self._pending:
            name, values = self._pending.popleft()
            self._send(self.codec.encode(name, values))
        self.tx.close()
        return self.summary()

    def summary(self) -> DaemonSummary:
        sup = self.supervisor
        return DaemonSummary(
            steps=self.physics.steps,
            pacing=self.pacer.stats(),
            sim_minus_wall_min_s=self.sim_minus_wall_min_s,
            frames_sent=self.frames_sent,
            frames_received=self.frames_received,
            malformed_frames=self.malformed,
            state=sup.state.name.lower(),
            faults=tuple(sup.faults),
            unmodelled_roles=tuple(self.sensors.unmodelled),
            rejections=self.guard.counts,
            unknown_per_s_max=self.unknown_per_s_max,
        )

    def recorded(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, y) of every step when ``record_inputs``: (inputs, steps) and (outputs, steps)."""
        n_u, n_y = self.physics.u.size, self.physics.y.size
        u = np.array(self._u_log).T if self._u_log else np.zeros((n_u, 0))
        y = np.array(self._y_log).T if self._y_log else np.zeros((n_y, 0))
        return u, y


def replay_commands(
    t_cmd_s: np.ndarray,
    position_m: np.ndarray,
    velocity_m_per_s: np.ndarray,
    *,
    rig: RigSpec,
    dt_s: float = 1e-3,
    cmd_cycle_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The daemon's wheelpan path offline: command samples (4, n) at times ``t_cmd_s`` -> the
    supervisor's first-order hold -> the servo bank at ``dt_s``. Returns (t, position, velocity)
    of what the actuators achieved, (4, steps) each."""
    cycle = cmd_cycle_s or float(t_cmd_s[1] - t_cmd_s[0])
    sup = Supervisor(rig, n_aero=0, cmd_cycle_s=cycle)
    bank = wheelpan_bank(rig.wheelpan, dt_s=dt_s)
    sup.control(Command.START, 0.0)
    steps = round(t_cmd_s[-1] / dt_s) + 1
    pos = np.empty((4, steps))
    vel = np.empty((4, steps))
    j = 0
    for k in range(steps):
        t = k * dt_s
        while j < t_cmd_s.size and t_cmd_s[j] <= t + 1e-12:
            for c in range(4):
                sup.wheelpan(c, float(position_m[c, j]), float(velocity_m_per_s[c, j]), t, j % 16)
            sup.heartbeat(t)
            j += 1
        sup.update(t - 0.5 * dt_s)
        if k:
            bank.step(sup.pos_cmd, sup.vel_cmd)
        pos[:, k] = bank.value
        vel[:, k] = bank.rate
    return np.arange(steps) * dt_s, pos, vel
