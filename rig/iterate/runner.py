"""Run one wheelpan drive on the virtual rig and bring its responses back onto the drive's time grid.

A drive is four wheelpan displacement waveforms (m) on a uniform grid ``t = k / fs`` (plan time). It
is written as a ``replay`` drive file (CSV ``t_s,fl,fr,rl,rr``) with a plan YAML that plays it with
no fades (the drive starts and ends at rest by construction), so ``rig controller PLAN`` can play
the result later. Before anything runs the plan goes through the controller's own check
(:func:`rig.controller.plans.prepare_plan`: render + :func:`check_limits`), so a drive that would
break an actuator limit raises :class:`PlanError` naming the limit, actuator, time and values.

Runners:

* :class:`SessionRunner`: the NORMAL session path (:func:`rig.session.run_session`: bridge, car
  daemon, logger, controller as separate processes over the bus, real time), analysis off; the
  responses are read from the session MCAP by role.
* :class:`InProcessRunner`: the same daemon physics in one process, not paced: the controller's
  rendered trajectory (quantised by the DBC scaling, as the bus carries it) into the daemon's
  :class:`Supervisor` (command hold or jitter buffer), :class:`CarPhysics` (:class:`ServoBank`
  wheelpans + the :class:`Stepper` of the model, truth included) and :class:`SensorBank`
  (imperfections, latency; values quantised and saturated by the DBC scaling as a codec encode +
  decode would, checked in tests). No bus transport jitter; the sensor noise seed changes per run.

Alignment (:func:`align_to_drive`): sensor sample ``i`` is at ``t = i T`` on the car daemon's clock
(rig/daq/format.py), but plan time 0 is wherever the controller started streaming. The offset is
measured per run from the wheelpan position feedback: the expected feedback is the rendered plan
through the daemon's own command path offline (:func:`rig.car.daemon.replay_commands`: command
hold or jitter buffer, the wheelpan servo, its limits); the integer lag is the peak of the summed
cross-correlation, the fraction the weighted phase slope of the cross-spectrum,
``angle(sum_c conj(E_c) W_c) = -2 pi f delta``. All response channels are then read on the drive's
grid by a Fourier fractional shift. The servo itself stays in the response: the FRF estimated from
the drive includes it (the alignment removes only the stream start, transport and buffer delay).
:func:`playback_error` (feedback vs expected, aligned) tells a run whose wheelpans did not play the
drive (commands later than the rig's command buffer on an overloaded machine): the session runner
runs it again.
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import yaml
from scipy import signal

from rig.analysis.reader import read_session
from rig.can import Codec, load_database
from rig.car.daemon import CarPhysics, SensorBank, Supervisor, replay_commands
from rig.controller.plans import geometry_from_car, load_plan, prepare_plan
from rig.core.corners import CORNERS
from rig.core.protocol import SIGNAL_ROLES, Command
from rig.core.rigspec import RigSpec, load_rig_file
from rig.core.sensors import car_imperfections
from rig.errors import RigError
from rig.iterate.target import WHEELPAN_ROLES
from rig.model import load_car

DRIVE_FILE = "drive.csv"
PLAN_FILE = "drive_plan.yaml"
ALIGN_BAND_HZ = (0.3, 30.0)


@dataclass(frozen=True)
class Drive:
    """Wheelpan displacements ``position_m`` (4, n), fl fr rl rr, at ``fs_hz`` from plan time 0."""

    fs_hz: float
    position_m: np.ndarray

    @property
    def n(self) -> int:
        return int(self.position_m.shape[-1])

    @property
    def t_s(self) -> np.ndarray:
        return np.arange(self.n) / self.fs_hz


@dataclass(frozen=True)
class Response:
    """What one run gave on the drive's grid: ``values`` (channels, n), ``wheelpan_m`` (4, n)
    feedback; ``offset_s``: daemon time of plan time 0; ``directory``: the run's files."""

    channels: tuple[str, ...]
    values: np.ndarray
    wheelpan_m: np.ndarray
    offset_s: float
    directory: Path
    wall_s: float
    info: dict[str, Any] = field(default_factory=dict)


def write_drive(drive: Drive, directory: Path, *, name: str = "iterate_drive", description: str = "") -> Path:
    """Write ``drive.csv`` and ``drive_plan.yaml`` (replay, no fades) into ``directory``; the plan path."""
    directory.mkdir(parents=True, exist_ok=True)
    with (directory / DRIVE_FILE).open("w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["t_s", *CORNERS])
        for k, row in enumerate(drive.position_m.T):
            out.writerow([f"{k / drive.fs_hz:.6f}", *(f"{v:.9g}" for v in row)])
    plan = {
        "name": name,
        "description": description or "wheelpan drive from rig iterate",
        "test_id": 10,
        "ramp_in_s": 0.0,
        "ramp_out_s": 0.0,
        "wheelpan": [{"type": "replay", "file": DRIVE_FILE}],
    }
    path = directory / PLAN_FILE
    path.write_text(yaml.safe_dump(plan, sort_keys=False))
    return path


def check_plan(plan_path: Path, *, car_path: str, rig: RigSpec, codec: Codec) -> Any:
    """The controller's load + render + limit check; returns the rendered trajectory."""
    _, traj, _ = prepare_plan(
        plan_path, car=load_car(car_path), rig=rig, rate_hz=None, cycle_s=codec.command_cycle_s
    )
    return traj


def fractional_shift(x: np.ndarray, shift_samples: float) -> np.ndarray:
    """``y[k] = x(k + shift)`` along the last axis by a Fourier phase ramp (circular; pad first)."""
    n = x.shape[-1]
    f = np.fft.rfftfreq(n)
    return np.fft.irfft(np.fft.rfft(x, axis=-1) * np.exp(2j * np.pi * f * shift_samples), n=n, axis=-1)


def estimate_offset(expected: np.ndarray, measured: np.ndarray, fs_hz: float) -> tuple[int, float]:
    """Lag of ``measured`` (4, n_rec) behind ``expected`` (4, n): integer samples + fraction (module doc)."""
    n = expected.shape[-1]
    corr = sum(
        signal.correlate(measured[c], expected[c], mode="full", method="fft")
        for c in range(expected.shape[0])
    )
    lags = signal.correlation_lags(measured.shape[-1], n, mode="full")
    lag = int(lags[int(np.argmax(corr))])
    seg = _segment(measured, lag, n)
    f = np.fft.rfftfreq(n, 1.0 / fs_hz)
    cross = np.sum(np.conj(np.fft.rfft(expected, axis=-1)) * np.fft.rfft(seg, axis=-1), axis=0)
    band = (f >= ALIGN_BAND_HZ[0]) & (f <= ALIGN_BAND_HZ[1])
    w = np.abs(cross[band])
    if not band.any() or w.sum() == 0:
        return lag, 0.0
    phase = np.angle(cross[band])
    omega = 2 * np.pi * f[band]
    delta_s = -float(np.sum(w * omega * phase) / np.sum(w * omega**2))
    return lag, delta_s * fs_hz


def _segment(x: np.ndarray, start: int, n: int) -> np.ndarray:
    """``x[:, start:start + n]`` with zeros outside the record."""
    out = np.zeros((x.shape[0], n))
    lo, hi = max(start, 0), min(start + n, x.shape[-1])
    if hi > lo:
        out[:, lo - start : hi - start] = x[:, lo:hi]
    return out


def expected_feedback(traj: Any, rig: RigSpec, fs_hz: float) -> np.ndarray:
    """The wheelpan positions the daemon's own command path gives for a rendered plan
    (:func:`rig.car.daemon.replay_commands`: command hold or jitter buffer, servo, limits), sampled at
    ``fs_hz`` from the first command, the jitter buffer's fixed delay taken out (so sample j is when
    command j takes effect, and a replayed feedback lines up with the record it came from): (4, n)."""
    dt = 1e-3
    cycle = float(traj.t_s[1] - traj.t_s[0])
    extra = int(np.ceil(rig.command_buffer_s / cycle)) + 2  # the buffer plays on after the last command
    t_cmd = np.concatenate([traj.t_s, traj.t_s[-1] + cycle * np.arange(1, extra + 1)])
    position = np.concatenate([traj.position_m, np.repeat(traj.position_m[:, -1:], extra, axis=1)], axis=1)
    velocity = np.concatenate([traj.velocity_m_per_s, np.zeros((4, extra))], axis=1)
    _, pos, _ = replay_commands(t_cmd, position, velocity, rig=rig, dt_s=dt, cmd_cycle_s=cycle)
    delay = round(rig.command_buffer_s / dt)
    if delay:
        pos = np.concatenate([pos[:, delay:], np.repeat(pos[:, -1:], delay, axis=1)], axis=1)
    return pos[:, :: max(1, round(1.0 / (fs_hz * dt)))]


def align_to_drive(
    expected: np.ndarray, t0_s: float, wheelpan_m: np.ndarray, values: np.ndarray, *, fs_hz: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Put a run's channels (``values`` (ch, n_rec), first sample at daemon time ``t0_s``) on the
    grid of ``expected`` (4, n) (:func:`expected_feedback`); returns (values (ch, n), wheelpan (4, n),
    daemon time of expected sample 0)."""
    n = expected.shape[-1]
    wheelpan_m = wheelpan_m - wheelpan_m[:, :1]
    values = (
        values - np.median(values[:, : max(1, min(values.shape[-1], round(0.2 * fs_hz)))], axis=-1)[:, None]
    )
    lag, frac = estimate_offset(expected, wheelpan_m, fs_hz)
    margin = round(0.5 * fs_hz)
    both = np.vstack([values, wheelpan_m])
    seg = _segment(both, lag - margin, n + 2 * margin)
    seg = fractional_shift(seg, frac)[:, margin : margin + n]
    return seg[: values.shape[0]], seg[values.shape[0] :], t0_s + (lag + frac) / fs_hz


def playback_error(expected: np.ndarray, wheelpan_m: np.ndarray) -> float:
    """Largest over wheelpans of RMS(feedback - expected) / RMS(expected) (aligned feedback): how far
    the rig's wheelpans were from playing the drive (late or lost commands show here first)."""
    ref = np.sqrt(np.mean(expected**2, axis=-1))
    err = np.sqrt(np.mean((wheelpan_m - expected) ** 2, axis=-1))
    return float(np.max(np.divide(err, ref, out=np.zeros_like(err), where=ref > 0)))


class Runner(Protocol):
    """Runs one drive; the responses on the drive grid."""

    fs_hz: float

    def run(self, drive: Drive, directory: Path, *, label: str) -> Response: ...


class _RunnerBase:
    def __init__(self, *, car: str, rig: str | None, channels: tuple[str, ...], dbc: list[str] | None = None):
        self.car_path = car
        self.rig_path = rig
        self.rig_file = load_rig_file(rig)
        self.rig: RigSpec = self.rig_file.rig
        self.channels = channels
        self.dbc = dbc
        self.codec = Codec(load_database(dbc))
        self.fs_hz = self._sensor_rate()

    def _sensor_rate(self) -> float:
        """The sample rate of the channels' and the wheelpan feedback's sensor messages (one rate)."""
        rates = set()
        for role in (*self.channels, *WHEELPAN_ROLES):
            signal_name = next(s for s, r in SIGNAL_ROLES.items() if r == role)
            msg = next(
                (m for m in self.codec.db.messages if signal_name in {s.name for s in m.signals}), None
            )
            if msg is None or not msg.cycle_time:
                raise RigError(f"DBC has no periodic message carrying {role} ({signal_name})")
            rates.add(1000.0 / msg.cycle_time)
        if len(rates) != 1:
            raise RigError(
                f"channels are sampled at different rates {sorted(rates)} Hz; pick one message rate"
            )
        return rates.pop()

    def check(self, plan_path: Path) -> Any:
        """The controller's limit check (PlanError); the rendered trajectory."""
        return check_plan(plan_path, car_path=self.car_path, rig=self.rig, codec=self.codec)

    def _expected(self, drive: Drive, traj: Any) -> np.ndarray:
        """:func:`expected_feedback` on the drive's grid (n samples)."""
        exp = expected_feedback(traj, self.rig, drive.fs_hz)
        out = np.zeros((4, drive.n))
        m = min(drive.n, exp.shape[-1])
        out[:, :m] = exp[:, :m]
        return out

    def check_unlimited(self, plan_path: Path) -> Any:
        """The plan rendered as the controller would, without the limit check."""
        plan = load_plan(plan_path, geometry=geometry_from_car(load_car(self.car_path)))
        return plan.render(plan.rate_hz or 1.0 / self.codec.command_cycle_s)


class SessionRunner(_RunnerBase):
    """Each run is a real ``rig session`` (see module docstring). A session that fails (a car
    watchdog on a loaded machine, say) is run again up to ``RETRIES`` times; the failures are kept
    in the response's ``info``; so is a run whose wheelpans did not play the drive
    (:func:`playback_error` above ``max_playback_error``: commands late beyond the rig's command
    buffer when the machine is overloaded)."""

    RETRIES = 3
    max_playback_error = 0.02

    def run(self, drive: Drive, directory: Path, *, label: str) -> Response:
        from rig.session import SessionOptions, run_session

        t_start = time.monotonic()
        plan = write_drive(drive, directory, name=f"iterate_{label}")
        expected = self._expected(drive, self.check(plan))
        options = SessionOptions(
            plan=str(plan),
            car=self.car_path,
            outdir=directory,
            rig=self.rig_path,
            dbc=self.dbc,
            analysis=False,
        )
        failures: list[str] = []
        for _ in range(1 + self.RETRIES):
            result = run_session(options)
            if "interrupted" in result.problems:
                raise KeyboardInterrupt
            if result.exit_code != 0:
                failures.append(f"session failed: {'; '.join(result.problems)}")
                continue
            response = self._read(drive, expected, directory, label)
            error = response.info["playback_error"]
            if error <= self.max_playback_error:
                response.info["retried_after"] = failures
                return replace(response, wall_s=time.monotonic() - t_start)
            failures.append(
                f"wheelpans did not play the drive: playback error {100 * error:.1f} % > "
                f"{100 * self.max_playback_error:g} %"
            )
        raise RigError(f"run {label}: {failures[-1]} ({directory}; tried {len(failures)} times)")

    def _read(self, drive: Drive, expected: np.ndarray, directory: Path, label: str) -> Response:
        from rig.session import SESSION_FILE

        session = read_session(directory / SESSION_FILE)
        t, data = session.aligned([*self.channels, *WHEELPAN_ROLES])
        if abs(1.0 / (t[1] - t[0]) - drive.fs_hz) > 1e-6 * drive.fs_hz:
            raise RigError(
                f"run {label}: session sampled at {1 / (t[1] - t[0]):g} Hz, drive at {drive.fs_hz:g} Hz"
            )
        n_ch = len(self.channels)
        values, wheelpan, offset = align_to_drive(
            expected, float(t[0]), data[n_ch:], data[:n_ch], fs_hz=drive.fs_hz
        )
        info = {
            "frames_lost": session.summary().lost,
            "playback_error": playback_error(expected, wheelpan),
        }
        return Response(self.channels, values, wheelpan, offset, directory, 0.0, info)


class InProcessRunner(_RunnerBase):
    """The daemon's physics in one process, unpaced (see module docstring); ``record_sessions``: also
    write each run as ``session.mcap`` (role channels only)."""

    LEAD_S = 0.5
    SETTLE_S = 1.0

    def __init__(self, *, car: str, rig: str | None, channels: tuple[str, ...], dbc: list[str] | None = None):
        super().__init__(car=car, rig=rig, channels=channels, dbc=dbc)
        self.car = load_car(car)
        self.imperfections = car_imperfections(self.car, self.rig_file.imperfections)
        self.runs = 0
        self.record_sessions = False
        self._scaling: dict[tuple[str, str], tuple[float, float, float | None, float | None]] = {}

    def run(self, drive: Drive, directory: Path, *, label: str) -> Response:
        t_start = time.monotonic()
        plan = write_drive(drive, directory, name=f"iterate_{label}")
        traj = self.check(plan)
        dt = 1e-3
        physics = CarPhysics(self.car, rig=self.rig, dt_s=dt)
        sensors = SensorBank(
            physics, self.codec, imperfections=self.imperfections, seed=self.rig_file.seed + self.runs
        )
        self.runs += 1
        cycle = 1.0 / traj.rate_hz
        sup = Supervisor(self.rig, n_aero=len(physics.actuator_names), cmd_cycle_s=cycle)
        pos, vel = self._quantised(traj.position_m, traj.velocity_m_per_s)
        lead = round(self.LEAD_S / dt)
        t_cmd = self.LEAD_S + np.arange(pos.shape[-1]) * cycle
        steps = lead + round((t_cmd[-1] - self.LEAD_S + self.SETTLE_S) / dt) + 1
        samples: dict[str, list[float]] = {}
        first_index: dict[str, int] = {}
        force = np.zeros(len(physics.actuator_names))
        j = 0
        started = stopped = False
        for k in range(steps):
            t = k * dt
            if not started and t >= self.LEAD_S - 1e-12:
                sup.control(Command.START, t)
                started = True
            while started and j < t_cmd.size and t_cmd[j] <= t + 1e-12:
                for c in range(4):
                    sup.wheelpan(c, float(pos[c, j]), float(vel[c, j]), t, j % 16)
                j += 1
            if started and not stopped and j >= t_cmd.size and t >= t_cmd[-1] + cycle - 1e-12:
                sup.control(Command.STOP, t)
                stopped = True
            sup.heartbeat(t)
            sup.update(t - 0.5 * dt)
            physics.step(sup.pos_cmd, sup.vel_cmd, force)
            sensors.record(k)
            for name, vals in sensors.sample(k):
                for sig, value in vals.items():
                    role = SIGNAL_ROLES.get(sig)
                    if role is not None:
                        first_index.setdefault(role, k)
                        samples.setdefault(role, []).append(self._dbc(name, sig, value))
        order = [*self.channels, *WHEELPAN_ROLES]
        missing = [r for r in order if r not in samples]
        if missing:
            raise RigError(f"run {label}: the DBC carries no sensor for {', '.join(missing)}")
        n = min(len(v) for v in samples.values())
        if self.record_sessions:
            self._write_session(directory, samples, n, plan)
        data = np.array([samples[r][:n] for r in order])
        t0 = first_index[order[0]] * dt
        n_ch = len(self.channels)
        expected = self._expected(drive, traj)
        values, wheelpan, offset = align_to_drive(expected, t0, data[n_ch:], data[:n_ch], fs_hz=drive.fs_hz)
        info = {"playback_error": playback_error(expected, wheelpan)}
        return Response(self.channels, values, wheelpan, offset, directory, time.monotonic() - t_start, info)

    def _write_session(self, directory: Path, samples: dict[str, list[float]], n: int, plan: Path) -> None:
        """The run as a session MCAP (rig/daq/format.py layout, via :func:`rig.io.session.write_uniform`)."""
        from rig.daq.format import ATTACH_CAR, ATTACH_PLAN
        from rig.daq.writer import nominal_car_yaml
        from rig.io.session import Uniform, write_uniform

        uni = Uniform(
            dt_s=1.0 / self.fs_hz,
            k0=0,
            values={r: np.asarray(v[:n]) for r, v in samples.items()},
            methods={},
        )
        write_uniform(
            directory / "session.mcap",
            uni,
            t_zero_ns=time.time_ns(),
            metadata={"source": "rig iterate (in-process runner)", "car_name": self.car.name},
            attachments={ATTACH_CAR: nominal_car_yaml(self.car_path), ATTACH_PLAN: plan.read_bytes()},
        )

    def _dbc(self, message: str, signal_name: str, value: float) -> float:
        """``value`` as the bus carries it: DBC scale/offset quantisation, saturated to the range
        (what :class:`rig.can.Codec` encode + decode give for a data signal, without the frame)."""
        key = (message, signal_name)
        spec = self._scaling.get(key)
        if spec is None:
            sig = self.codec.db.get_message_by_name(message).get_signal_by_name(signal_name)
            spec = (float(sig.scale), float(sig.offset), sig.minimum, sig.maximum)
            self._scaling[key] = spec
        scale, offset, lo, hi = spec
        v = round((value - offset) / scale) * scale + offset
        if lo is not None and v < lo:
            return float(lo)
        if hi is not None and v > hi:
            return float(hi)
        return v

    def _quantised(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Command values as the car decodes them (DBC scaling of RigWheelpanCmd Position/Velocity)."""
        out_p, out_v = np.empty_like(pos), np.empty_like(vel)
        for c, corner in enumerate(CORNERS):
            name = f"RigWheelpanCmd{corner.upper()}"
            out_p[c] = [self._dbc(name, "Position", float(v)) for v in pos[c]]
            out_v[c] = [self._dbc(name, "Velocity", float(v)) for v in vel[c]]
        return out_p, out_v
