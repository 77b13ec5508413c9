"""The car daemon in-process: actuators, pacing, supervisor/watchdog, sensors, and real-time == offline."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest
import yaml

from rig.can import Codec, load_database
from rig.car.actuators import ServoBank
from rig.car.daemon import CarDaemon
from rig.controller.plans import load_plan
from rig.core.pacing import Pacer
from rig.core.protocol import Command, State
from rig.core.rigspec import RigSpec, load_rig_file, rig_spec_from_mapping
from rig.core.sensors import Imperfection, car_imperfections
from rig.errors import ConfigError
from rig.model import car_from_dict, load_car
from rig.model.simulate import Stepper, simulate

ROOT = Path(__file__).resolve().parents[1]
CHAMPCAR = ROOT / "configs" / "cars" / "champcar_street.yaml"
SMOKE = ROOT / "configs" / "tests" / "smoke.yaml"
DB = load_database()


@pytest.fixture
def bus():
    b = can.Bus(interface="virtual", channel="test_procs_daemon", receive_own_messages=False)
    yield b
    b.shutdown()


def _drive(
    daemon: CarDaemon, traj, *, steps_per_cmd: int = 5, extra_steps: int = 0, stop_cmds_at: int | None = None
):
    """Feed a 200 Hz trajectory through the supervisor exactly as received frames would be."""
    sup = daemon.supervisor
    sup.control(Command.START, 0.0)
    n = traj.t_s.size * steps_per_cmd + extra_steps
    for k in range(n):
        t = k * daemon.dt_s
        j = k // steps_per_cmd
        if k % steps_per_cmd == 0 and j < traj.t_s.size and (stop_cmds_at is None or k < stop_cmds_at):
            for c in range(4):
                sup.wheelpan(c, traj.position_m[c, j], traj.velocity_m_per_s[c, j], t)
            sup.aero(list(traj.force_n[:, j]), t)
            sup.heartbeat(t)
        daemon.step(k, publish=False)


def test_servo_bank_matches_its_closed_loop_transfer_function():
    """Steady-state sine response of the discretised loop = |H(jw)| of
    x'' = wn^2 (xc - x) + 2 zeta wn (vc - x')."""
    dt, wn, zeta = 1e-3, 2 * np.pi * 40, 0.7
    for f, ff in ((2.0, True), (15.0, True), (15.0, False)):
        bank = ServoBank(
            count=1,
            dt_s=dt,
            order=2,
            bandwidth_hz=40,
            damping=zeta,
            lo=-1,
            hi=1,
            rate_limit=10,
            feed_forward=ff,
        )
        t = np.arange(0, 2, dt)
        w = 2 * np.pi * f
        x = np.empty(t.size)
        for k, tk in enumerate(t):  # command at the middle of each step (ZOH): no half-step phase error
            tm = tk - dt / 2
            bank.step(np.array([1e-2 * np.sin(w * tm)]), np.array([1e-2 * w * np.cos(w * tm)]))
            x[k] = bank.value[0]
        sel = t > 1
        (a, b), *_ = np.linalg.lstsq(
            np.stack([np.sin(w * t[sel]), np.cos(w * t[sel])], 1), x[sel], rcond=None
        )
        s = 1j * w
        h = (wn**2 + (2 * zeta * wn * s if ff else 0)) / (s**2 + 2 * zeta * wn * s + wn**2)
        assert np.hypot(a, b) / 1e-2 == pytest.approx(abs(h), rel=2e-3)
        assert np.arctan2(b, a) == pytest.approx(np.angle(h), abs=2e-3)


def test_servo_limits_velocity_stroke_and_first_order_force_loop():
    bank = ServoBank(
        count=2, dt_s=1e-3, order=2, bandwidth_hz=40, damping=0.7, lo=-0.05, hi=0.05, rate_limit=0.5
    )
    rates, values = [], []
    for _ in range(300):
        bank.step(np.array([0.2, -0.01]), np.zeros(2))
        rates.append(bank.rate.copy())
        values.append(bank.value.copy())
    assert np.abs(rates).max() <= 0.5 + 1e-12
    assert np.max(values) == pytest.approx(0.05)  # held at the stroke end, command 0.2 m
    assert values[-1][1] == pytest.approx(-0.01, rel=1e-3)
    force = ServoBank(
        count=1, dt_s=1e-4, order=1, bandwidth_hz=10, damping=1, lo=-1e4, hi=1e4, rate_limit=1e9
    )
    tau_steps = round(1 / (2 * np.pi * 10) / 1e-4)
    for _ in range(tau_steps):
        force.step(np.array([1000.0]), np.zeros(1))
    assert force.value[0] == pytest.approx(1000 * (1 - np.exp(-1)), rel=2e-3)


def test_pacer_absolute_deadlines_skip_ahead_and_percentiles():
    now = [0.0]

    def sleep(dt):
        now[0] += dt

    pacer = Pacer(1e-3, skip_after_s=5e-3, clock=lambda: now[0], sleep=sleep)
    pacer.start(freeze_gc=False)
    for k in range(1000):
        assert pacer.wait() == k
        now[0] += 2e-4 if k % 100 else 3.5e-3  # work; every 100th step overruns by 2.5 periods
    # each 3.5 ms step makes the next two start more than one period late (2.5 and 1.7 ms)
    assert pacer.stats().overruns == 20 and pacer.stats().skipped_steps == 0
    assert pacer.stats().max_s == pytest.approx(2.5e-3)
    now[0] += 0.0205  # a 20.5 ms stall: 19.7 ms late -> skip 19 deadlines instead of bursting
    k = pacer.wait()
    stats = pacer.stats()
    assert k == 1000 + 19 and stats.skipped_steps == 19 and stats.overruns == 21
    assert stats.max_s == pytest.approx(19.7e-3)
    assert stats.p50_s < 1e-5 and stats.p99_s == pytest.approx(2.5e-3, abs=2e-6)  # 2 us bins
    assert -2e-3 < pacer.sim_minus_wall_s() <= 0


def test_daemon_response_equals_offline_simulation(bus):
    """The real-time step path and rig.model.simulate run one model: identical to numerical precision."""
    car = load_car(CHAMPCAR)
    daemon = CarDaemon(car, bus, Codec(DB), rig=RigSpec(), dt_s=1e-3, record_inputs=True)
    traj = load_plan(SMOKE).render(200.0)
    _drive(daemon, traj)
    u, y = daemon.recorded()
    assert u.shape == (11, traj.t_s.size * 5) and np.abs(u[:4]).max() > 5e-3
    y_offline = simulate(daemon.physics.model, u, daemon.dt_s)  # modal recursion (lfilter), not the Stepper
    scale = np.abs(y).max(axis=1, keepdims=True)
    assert np.all(np.abs(y_offline - y) <= 1e-9 * scale + 1e-12)
    stepper = Stepper(
        daemon.physics.model, daemon.dt_s
    )  # a fresh Stepper over the recorded input: bit-identical
    np.testing.assert_array_equal(np.array([stepper.step(col) for col in u.T]).T, y)


def test_daemon_with_truth_elements_matches_offline_simulation_of_the_truth_model(bus):
    raw = yaml.safe_load(CHAMPCAR.read_text())
    raw["truth"] = {
        "elements": [{"type": "bump_stop", "corner": "front", "gap_m": 0.001, "rate_n_per_m": 2e5}]
    }
    car = car_from_dict(raw, "truth.yaml")
    daemon = CarDaemon(car, bus, Codec(DB), rig=RigSpec(), dt_s=1e-3, record_inputs=True)
    assert not daemon.physics.model.is_linear
    _drive(daemon, load_plan(SMOKE).render(200.0))
    u, y = daemon.recorded()
    from rig.model import build_model

    y_offline = simulate(build_model(car, include_truth=True), u, 1e-3)
    np.testing.assert_allclose(y_offline, y, rtol=0, atol=1e-9 * np.abs(y).max())


def test_watchdog_ramps_to_neutral_within_the_configured_time(bus):
    rig = rig_spec_from_mapping({"watchdog_s": 0.05, "neutral_ramp_s": 0.2}, source="rig.yaml")
    daemon = CarDaemon(load_car(CHAMPCAR), bus, Codec(DB), rig=rig, dt_s=1e-3, record_inputs=True)
    traj = load_plan(SMOKE).render(200.0)
    cut = 2000  # commands stop after 2 s (mid-run), the loop keeps stepping
    _drive(daemon, traj, stop_cmds_at=cut, extra_steps=0)
    sup = daemon.supervisor
    assert sup.state == State.FAULT and sup.watchdog_latched
    fault = sup.faults[0]
    assert fault.fault == "watchdog" and fault.t_s == pytest.approx(cut * 1e-3 + 0.05, abs=0.01)
    u, _ = daemon.recorded()
    after = u[:4, round((fault.t_s + rig.neutral_ramp_s + 0.05) / 1e-3) :]
    assert np.abs(after).max() < 2e-5  # neutral within the ramp (+ the servo's settling)
    assert np.abs(u[8:, -1]).max() < 1e-6  # aero forces unloaded too
    sup.control(Command.START, 5.0)
    assert sup.state == State.RUNNING and not sup.watchdog_latched


def test_estop_latches_until_reset(bus):
    daemon = CarDaemon(load_car(CHAMPCAR), bus, Codec(DB), rig=RigSpec(), dt_s=1e-3)
    sup = daemon.supervisor
    sup.control(Command.START, 0.0)
    sup.control(Command.ESTOP, 0.1)
    sup.control(Command.START, 0.2)
    assert sup.state == State.ESTOP and sup.estop_latched
    sup.control(Command.RESET, 0.3)
    assert sup.state == State.STOPPED and not sup.estop_latched
    sup.control(Command.START, 0.4)
    assert sup.state == State.RUNNING


def test_malformed_frames_are_counted_and_dropped(bus):
    rx = can.Bus(interface="virtual", channel="test_procs_daemon")
    daemon = CarDaemon(load_car(CHAMPCAR), rx, Codec(DB), rig=RigSpec(), dt_s=1e-3)
    good = Codec(DB).encode("RigControl", {"Command": "estop", "Mode": 1, "TestId": 1})
    bad = can.Message(
        arbitration_id=good.arbitration_id,
        data=bytes([good.data[0] ^ 0xFF]) + good.data[1:],
        is_extended_id=False,
    )
    short = can.Message(arbitration_id=good.arbitration_id, data=good.data[:3], is_extended_id=False)
    unknown = can.Message(arbitration_id=0x7AB, data=b"\x00", is_extended_id=False)
    for msg in (bad, short, unknown):
        bus.send(msg)
    daemon._receive(0.0)
    assert daemon.malformed == 3 and daemon.supervisor.state == State.IDLE
    bus.send(good)
    daemon._receive(0.0)
    assert daemon.supervisor.state == State.ESTOP
    rx.shutdown()


def test_sensor_imperfections_offset_gain_latency_noise_and_truth(bus, tmp_path):
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text(
        yaml.safe_dump(
            {
                "daq": {
                    "seed": 7,
                    "sensors": {
                        "wheelpan": {"latency_s": 0.010},
                        "acc_sprung": {"noise_sd": 0.05},
                        "load_fl": {"offset": 100.0},
                    },
                }
            }
        )
    )
    nominal = load_rig_file(str(rig_file))
    raw = yaml.safe_load(CHAMPCAR.read_text())
    raw["truth"] = {"sensors": {"load": {"gain": 1.02}}}
    car = car_from_dict(raw, "truth.yaml")
    table = car_imperfections(car, nominal.imperfections)
    assert table["load_fl"] == Imperfection(offset=102.0, gain=1.02)
    assert table["load"] == Imperfection(gain=1.02)

    def frames(seed):
        rx_codec = Codec(DB)
        daemon = CarDaemon(car, bus, Codec(DB), rig=RigSpec(), dt_s=1e-3, imperfections=table, seed=seed)
        traj = load_plan(SMOKE).render(200.0)
        daemon.supervisor.control(Command.START, 0.0)
        out, truth_pos = [], []
        for k in range(1500):
            j = k // 5
            if k % 5 == 0:
                for c in range(4):
                    daemon.supervisor.wheelpan(
                        c, traj.position_m[c, j], traj.velocity_m_per_s[c, j], k * 1e-3
                    )
                daemon.supervisor.heartbeat(k * 1e-3)
            daemon.step(k, publish=False)
            truth_pos.append(daemon.physics.wheelpans.value[0])
            out += [rx_codec.decode(m) for m in daemon.sensors.frames(k)]
        return out, np.array(truth_pos), daemon

    out, pos, daemon = frames(7)
    wheelpan = [d.values for d in out if d.name == "CarWheelpanF"]
    idx = np.array([v["SampleIdx"] for v in wheelpan], dtype=int)
    fl = np.array([v["WheelpanFL"] for v in wheelpan])
    np.testing.assert_allclose(fl[2:], pos[idx[2:] * 5 - 10], atol=3e-6)  # 10 ms late, 5 um LSB
    load = [d.values for d in out if d.name == "CarLoadF"]
    static = daemon.physics.static_loads_n["fl"]
    assert load[0]["LoadFL"] == pytest.approx(static * 1.02 + 102.0, abs=0.5)
    acc = np.array([d.values["AccSprungFL"] for d in out if d.name == "CarAccSprungF"])
    again, _, _ = frames(7)
    np.testing.assert_array_equal(acc, [d.values["AccSprungFL"] for d in again if d.name == "CarAccSprungF"])
    other, _, _ = frames(8)
    noise = acc - np.array([d.values["AccSprungFL"] for d in other if d.name == "CarAccSprungF"])
    assert np.std(noise) == pytest.approx(0.05 * np.sqrt(2), rel=0.15)


def test_rig_file_errors_are_one_line(tmp_path):
    bad = tmp_path / "rig.yaml"
    bad.write_text("rig:\n  wheelpan:\n    strok_m: 0.1\n")
    with pytest.raises(
        ConfigError, match=r"rig.yaml: rig.wheelpan.strok_m: unknown key \(did you mean 'stroke_m'"
    ):
        load_rig_file(str(bad))
    bad.write_text("daq:\n  sensors:\n    lod: {offset: 1}\n")
    with pytest.raises(ConfigError, match=r"daq.sensors.lod: unknown sensor role or family"):
        load_rig_file(str(bad))


def test_command_buffer_plays_the_plan_exactly_despite_transport_jitter():
    """Buffered mode: frames delayed by up to 25 ms (in order, as over TCP) play back exactly as
    undelayed ones; the played command is the plan 30 ms later (cubic Hermite between samples)."""
    from rig.car.daemon import Supervisor

    rig = rig_spec_from_mapping({"command_buffer_s": 0.03}, source="rig.yaml")
    plan = load_plan(SMOKE)
    traj = plan.render(200.0)
    n = traj.t_s.size

    def run(delays):
        sup = Supervisor(rig, n_aero=3, cmd_cycle_s=0.005)
        sup.control(Command.START, 0.0)
        arrival = np.maximum.accumulate(np.arange(n) * 0.005 + delays)
        out, j = [], 0
        for k in range(n * 5 + 60):
            t = k * 1e-3
            while j < n and arrival[j] <= t + 1e-12:
                for c in range(4):
                    sup.wheelpan(c, traj.position_m[c, j], traj.velocity_m_per_s[c, j], t, j % 16)
                sup.aero(list(traj.force_n[:, j]), t, j % 16)
                sup.heartbeat(t)
                j += 1
            sup.update(t)
            out.append(sup.pos_cmd.copy())
        return np.array(out).T

    rng = np.random.default_rng(5)
    delays = rng.uniform(0, 0.025, n)
    delays[0] = 0.0
    steady, jittered = run(np.zeros(n)), run(delays)
    np.testing.assert_allclose(jittered, steady, atol=1e-12)
    t = np.arange(steady.shape[1]) * 1e-3
    inside = (t > 0.03) & (t < plan.duration_s + 0.03)
    fine = plan.render(1000.0)
    expected = np.interp(t[inside] - 0.03, fine.t_s, fine.position_m[0])
    np.testing.assert_allclose(steady[0, inside], expected, atol=2e-7)
