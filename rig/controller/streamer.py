"""The rig controller process: streams a rendered plan onto the bus at a fixed paced rate.

Protocol (``dbc/rig.dbc`` comments): first the interlock sequence (``RigControl`` hydraulics_low, then
hydraulics_high, each once ``CarSafety.Hydraulics`` shows the stage before), then ``RigControl`` start
(with Mode and TestId) before the first command, then ``Command = none`` every 100 ms, stop after the
last command; ``RigHeartbeat`` every 100 ms; per tick the four ``RigWheelpanCmd<C>`` (position and
velocity feed-forward of the same instant) and ``RigAeroCmd``. Every frame is sent under the codec's
session key (:attr:`rig.can.codec.Codec.key`, the car's command master). The controller also listens: a
``RigControl`` e-stop from another node, a ``CarSafety`` fault (named in the reason, e.g.
``car fault: command_limit``) or a car heartbeat in state fault/estop aborts the plan.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import can

from rig.can import Codec
from rig.controller.plans import Plan, Trajectory
from rig.core.batch import FrameBatcher
from rig.core.pacing import LatenessStats, Pacer
from rig.core.protocol import (
    ACK_CODE,
    AERO_SIGNALS,
    CAR_SAFETY,
    CONTROL,
    WHEELPAN_COMMANDS,
    Command,
    Fault,
    Hydraulics,
    State,
)

START_GRACE_S = 0.3
"""Car heartbeats and CarSafety frames count only when the bus stamped them this long after the start:
older ones (sent before the car saw the start, or queued behind a flood) say nothing about the test."""
PRESSURE_TIMEOUT_S = 5.0
"""How long the interlock sequence may take before the controller gives up."""


@dataclass(frozen=True, kw_only=True)
class StreamResult:
    """How the stream of ``plan`` ended: ``completed`` (every sample sent), or the ``reason`` it stopped
    early (``interrupted``, ``estop``, ``car fault: <fault>``, ``car estop``, ``car not running: ...``,
    ``interlock: ...``), the samples sent of the total and the pacing of the stream. Its JSON
    (:meth:`to_json`) is what ``rig controller`` prints at exit."""

    plan: str
    completed: bool
    reason: str
    samples_sent: int
    total_samples: int
    pacing: LatenessStats | None = None

    @property
    def exit_code(self) -> int:
        """0 completed, 1 interrupted, 3 aborted by an e-stop or a car fault."""
        if self.completed:
            return 0
        return 1 if self.reason == "interrupted" else 3

    def to_json(self) -> dict[str, Any]:
        """``{"plan", "completed", "reason", "samples_sent", "total_samples", "pacing"}`` (pacing:
        rig.core.pacing.LatenessStats JSON or None)."""
        return {
            "plan": self.plan,
            "completed": self.completed,
            "reason": self.reason,
            "samples_sent": self.samples_sent,
            "total_samples": self.total_samples,
            "pacing": self.pacing.to_json() if self.pacing else None,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StreamResult:
        """Back from :meth:`to_json` (``rig session`` reads the controller's exit line)."""
        pacing = data.get("pacing")
        return cls(
            plan=str(data["plan"]),
            completed=bool(data["completed"]),
            reason=str(data["reason"]),
            samples_sent=int(data["samples_sent"]),
            total_samples=int(data["total_samples"]),
            pacing=LatenessStats.from_json(pacing) if pacing else None,
        )


def wait_for_nodes(
    bus: can.BusABC,
    codec: Codec,
    names: tuple[str, ...],
    *,
    timeout_s: float,
    should_stop: Callable[[], bool] = lambda: False,
) -> list[str]:
    """Receive until every node in ``names`` (``car``, ``logger``) sent a heartbeat; the missing ones."""
    wanted = {f"{n.capitalize()}Heartbeat" for n in names}
    deadline = time.monotonic() + timeout_s
    while wanted and time.monotonic() < deadline and not should_stop():
        msg = bus.recv(timeout=0.05)
        if msg is not None:
            result = codec.decode(msg)
            if result.valid:
                wanted.discard(result.name)
    return sorted(w.removesuffix("Heartbeat").lower() for w in wanted)


def send_control(bus: can.BusABC, codec: Codec, command: Command, *, mode: int = 0, test_id: int = 0) -> None:
    """One ``RigControl`` frame under the codec's session key; every request but none, stop and estop
    carries the acknowledgement (:data:`rig.core.protocol.ACK_CODE`)."""
    ack = 0 if command in (Command.NONE, Command.STOP, Command.ESTOP) else ACK_CODE
    values = {"Command": int(command), "Mode": mode, "TestId": test_id, "Ack": ack}
    bus.send(codec.encode(CONTROL, values))


class Streamer:
    """Stream ``traj`` (rendered at its own rate) for ``plan``; :meth:`run` gives a :class:`StreamResult`."""

    def __init__(
        self,
        bus: can.BusABC,
        codec: Codec,
        plan: Plan,
        traj: Trajectory,
        *,
        control_period_s: float = 0.1,
        progress: Callable[[float, float], None] | None = None,
        progress_period_s: float = 0.25,
        abort_on_car_fault: bool = True,
    ) -> None:
        self.bus = bus
        self.tx = FrameBatcher(bus)
        self.codec = codec
        self.plan = plan
        self.traj = traj
        self.period_s = 1.0 / traj.rate_hz
        self.control_every = max(1, round(control_period_s / self.period_s))
        self.progress_every = max(1, round(progress_period_s / self.period_s))
        self.progress = progress
        self.abort_on_car_fault = abort_on_car_fault
        self.state = State.IDLE
        self._cmd_names = WHEELPAN_COMMANDS
        self._pos = traj.position_m.T.tolist()
        self._vel = traj.velocity_m_per_s.T.tolist()
        self._force = traj.force_n.T.tolist()
        listened = [codec.message(n) for n in (CONTROL, CAR_SAFETY, "CarHeartbeat") if n in codec.names]
        self._listened = {(m.frame_id, m.is_extended_frame) for m in listened}
        self.hydraulics: Hydraulics | None = None
        self.car_fault = Fault.NONE
        self.t_start: float | None = None  # wall time of the START (None before)

    def _heartbeat(self) -> None:
        self.bus.send(self.codec.encode("RigHeartbeat", {"State": int(self.state)}))

    def _listen(self) -> str | None:
        """Drain received frames (at most 1024); the reason to abort, if any. Car heartbeats and
        ``CarSafety`` faults are checked only in frames stamped :data:`START_GRACE_S` after the start.
        Only RigControl, CarSafety and CarHeartbeat frames are decoded (the sensor frames, most of the
        bus, are not the controller's to read)."""
        listened = self._listened
        for _ in range(1024):
            msg = self.bus.recv(timeout=0)
            if msg is None:
                return None
            if (msg.arbitration_id, msg.is_extended_id) not in listened:
                continue
            result = self.codec.decode(msg)
            if not result.valid:
                continue
            check_car = self.t_start is not None and result.timestamp - self.t_start > START_GRACE_S
            if result.name == CONTROL and int(result.values["Command"]) == Command.ESTOP:
                return "estop"
            if result.name == CAR_SAFETY:
                try:
                    self.hydraulics = Hydraulics(int(result.values["Hydraulics"]))
                    fault = self.car_fault = Fault(int(result.values["Fault"]))
                except ValueError:  # a value this protocol does not define: not a car of this version
                    continue
                if fault is not Fault.NONE and self.abort_on_car_fault and check_car:
                    return "car estop" if fault is Fault.ESTOP else f"car fault: {fault.label}"
            if result.name == "CarHeartbeat" and self.abort_on_car_fault and check_car:
                car_state = int(result.values["State"])
                if car_state == State.FAULT and self.car_fault not in (Fault.NONE, Fault.ESTOP):
                    return f"car fault: {self.car_fault.label}"  # named by the latest CarSafety
                if car_state in (State.FAULT, State.ESTOP):
                    return f"car {State(car_state).name.lower()}"
                if car_state in (State.IDLE, State.STOPPED):
                    return "car not running: it refused the start"
        return None

    def pressurise(
        self, should_stop: Callable[[], bool], timeout_s: float = PRESSURE_TIMEOUT_S
    ) -> str | None:
        """The interlock sequence: hydraulics low, then high, each requested (every 100 ms) until
        ``CarSafety`` shows it; None once the pressure is high, else why not (the car refuses a key
        that is not its master's, an open guard, a latched e-stop)."""
        deadline = time.monotonic() + timeout_s
        next_request = 0.0
        while self.hydraulics is not Hydraulics.HIGH:
            now = time.monotonic()
            if should_stop():
                return "interrupted"
            if now > deadline:
                seen = "no CarSafety" if self.hydraulics is None else f"at {self.hydraulics.name.lower()}"
                if self.car_fault is not Fault.NONE:
                    seen += f"; car fault {self.car_fault.label} latched"
                return f"interlock: no high pressure within {timeout_s:g} s ({seen})"
            if now >= next_request:
                low = self.hydraulics in (None, Hydraulics.OFF)
                request = Command.HYDRAULICS_LOW if low else Command.HYDRAULICS_HIGH
                send_control(self.bus, self.codec, request)
                self._heartbeat()
                next_request = now + 0.1
            abort = self._listen()
            if abort is not None:
                return abort
            time.sleep(0.005)
        return None

    def send_sample(self, k: int) -> None:
        """The five command frames of sample ``k``."""
        pos, vel = self._pos[k], self._vel[k]
        for i, name in enumerate(self._cmd_names):
            self.tx.send(self.codec.encode(name, {"Position": pos[i], "Velocity": vel[i]}))
        force = self._force[k] if self._force else [0.0] * len(AERO_SIGNALS)
        self.tx.send(self.codec.encode("RigAeroCmd", dict(zip(AERO_SIGNALS, force, strict=True))))
        self.tx.flush()

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> StreamResult:
        """Start, stream every sample on absolute deadlines, stop. Heartbeats throughout."""
        n = self.traj.t_s.size
        mode, test_id = self.plan.mode_code, self.plan.test_id
        self._listen()
        refused = self.pressurise(should_stop)
        if refused is not None:
            return StreamResult(
                plan=self.plan.name, completed=False, reason=refused, samples_sent=0, total_samples=n
            )
        pacer = Pacer(self.period_s, skip_after_s=10.0)
        pacer.start()  # GC freeze first: START must be followed by commands without a gap
        self.state = State.RUNNING
        self.t_start = time.time()  # the clock the bus stamps frames with
        send_control(self.bus, self.codec, Command.START, mode=mode, test_id=test_id)
        self._heartbeat()
        reason = "completed"
        k = 0
        while k < n:
            pacer.wait()
            if should_stop():
                reason = "interrupted"
                break
            self.send_sample(k)
            if k % self.control_every == 0:
                self._heartbeat()
                send_control(self.bus, self.codec, Command.NONE, mode=mode, test_id=test_id)
            abort = self._listen()  # every tick: a flood must not pile up ahead of the car's frames
            if abort is not None:
                reason = abort
                break
            if self.progress is not None and k % self.progress_every == 0:
                self.progress(k / (n - 1), float(self.traj.t_s[k]))
            k += 1
        completed = reason == "completed"
        self.state = State.STOPPED if completed or reason == "interrupted" else State.FAULT
        if reason == "estop":
            self.state = State.ESTOP
        send_control(
            self.bus,
            self.codec,
            Command.STOP if reason != "estop" else Command.ESTOP,
            mode=mode,
            test_id=test_id,
        )
        self._heartbeat()
        if self.progress is not None and completed:
            self.progress(1.0, float(self.traj.t_s[-1]))
        time.sleep(0.05)
        return StreamResult(
            plan=self.plan.name,
            completed=completed,
            reason=reason,
            samples_sent=k,
            total_samples=n,
            pacing=pacer.stats(),
        )
