"""The one sensor chain (rig.core.sensors): the car daemon's per-step path and the offline path over a
recorded history give identical frames, noise included; closed forms for gain, offset, latency, static
load and quantisation; the role mapping; per-channel noise streams."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest

from rig.can import Codec, load_database
from rig.can.codec import FD_DBC
from rig.car.daemon import CarDaemon
from rig.controller.plans import load_plan
from rig.core.protocol import Command
from rig.core.rigspec import RigSpec
from rig.core.sensors import (
    Imperfection,
    NoiseStream,
    RoleSource,
    SensorChain,
    SensorMessage,
    role_source,
    sensor_layout,
    true_roles,
)
from rig.errors import ConfigError
from rig.model import load_car

ROOT = Path(__file__).resolve().parents[1]
CHAMPCAR = ROOT / "configs" / "cars" / "champcar_street.yaml"
SMOKE = ROOT / "configs" / "tests" / "smoke.yaml"

# Noise well above each DBC LSB, a latency that differs per role, gains, offsets and a coarse LSB.
IMPERFECTIONS = {
    "acc_sprung": Imperfection(noise_sd=0.05, gain=1.03, offset=0.2, latency_s=0.003),
    "acc_sprung_front": Imperfection(noise_sd=0.02, latency_s=0.001),
    "acc_unsprung": Imperfection(noise_sd=0.3, lsb=0.05),
    "load": Imperfection(noise_sd=4.0, gain=0.98, offset=-25.0, lsb=2.0, latency_s=0.007),
    "damper": Imperfection(noise_sd=2e-5, latency_s=0.002),
    "gyro": Imperfection(noise_sd=5e-4, offset=0.01),
    "wheelpan": Imperfection(latency_s=0.010, gain=1.01),
}


@pytest.fixture
def bus():
    b = can.Bus(interface="virtual", channel="test_sensor_chain", receive_own_messages=False)
    yield b
    b.shutdown()


@pytest.mark.parametrize(("dbc", "steps"), [(None, 5400), (FD_DBC, 1400)], ids=["rig.dbc", "rig_fd.dbc"])
def test_daemon_and_offline_paths_give_identical_frames(bus, dbc, steps):
    """A CarDaemon stepping the smoke plan encodes its sensor frames step by step; the offline chain over
    the daemon's recorded (u, y) history encodes the same bytes and decodes to the same values. Both runs
    pass a noise block boundary (over 1024 samples of a message)."""
    db = load_database(dbc)
    car = load_car(CHAMPCAR)
    daemon = CarDaemon(
        car, bus, Codec(db), rig=RigSpec(), imperfections=IMPERFECTIONS, seed=11, record_inputs=True
    )
    traj = load_plan(SMOKE).render(200.0)
    sup = daemon.supervisor
    sup.control(Command.START, 0.0)
    online: dict[str, list[can.Message]] = {}
    for k in range(steps):
        if k % 5 == 0:
            j = min(k // 5, traj.t_s.size - 1)
            for c in range(4):
                sup.wheelpan(c, traj.position_m[c, j], traj.velocity_m_per_s[c, j], k * 1e-3)
            sup.heartbeat(k * 1e-3)
        daemon.step(k, publish=False)
        for frame in daemon.sensors.frames(k):
            online.setdefault(frame.arbitration_id, []).append(frame)

    u, y = daemon.recorded()
    model = daemon.physics.model
    chain = SensorChain(
        sensor_layout(db.messages, dt_s=1e-3),
        output_names=model.output_names,
        input_names=model.input_names,
        static_loads_n=model.static_corner_loads_n(),
        imperfections=IMPERFECTIONS,
        seed=11,
        dt_s=1e-3,
    )
    tx, rx_online, rx_offline = Codec(db), Codec(db), Codec(db)
    offline = chain.sample_history(y, u)
    assert set(offline) == {db.get_message_by_frame_id(fid).name for fid in online}
    assert max(s.index.size for s in offline.values()) > 1024
    for name, samples in offline.items():
        frames = online[db.get_message_by_name(name).frame_id]
        assert len(frames) == samples.index.size, name
        for j, frame in enumerate(frames):
            values = {sig: float(v[j]) for sig, v in samples.values.items()}
            mine = tx.encode(name, {**values, "SampleIdx": int(samples.index[j])}, timestamp=0.0)
            assert bytes(mine.data) == bytes(frame.data), (name, j)
            assert rx_offline.decode(mine).values == rx_online.decode(frame).values
    # the imperfections are in the frames: the wheelpan feedback is 10 ms late and 1 % high
    fl = offline["CarWheelpanF" if dbc is None else "CarCornersFd"]
    k = fl.index * (5 if dbc is None else 1)
    late = k >= 10
    zr = u[model.input_names.index("zr_fl")]
    np.testing.assert_allclose(fl.values["WheelpanFL"][late], 1.01 * zr[k[late] - 10], rtol=0, atol=1e-12)
    assert np.all(fl.values["WheelpanFL"][~late] == 0.0)


def _toy_chain(imperfections, *, seed=0, decimation=2):
    """Outputs acc_fl, f_cp_fl; input zr_fl; static load 1000 N at fl; one message "M" of four channels."""
    layout = [
        SensorMessage(
            "M",
            decimation,
            (("A", "acc_sprung_fl"), ("L", "load_fl"), ("W", "wheelpan_fl"), ("Y", "gyro_yaw")),
        )
    ]
    return SensorChain(
        layout,
        output_names=("acc_fl", "f_cp_fl"),
        input_names=("zr_fl",),
        static_loads_n={"fl": 1000.0},
        imperfections=imperfections,
        seed=seed,
        dt_s=1e-3,
    )


TOY_IMPERFECTIONS = {
    "acc_sprung_fl": Imperfection(gain=2.0, offset=0.5, latency_s=0.003),
    "load": Imperfection(gain=1.5, offset=10.1, lsb=0.25, latency_s=0.002),
    "gyro_yaw": Imperfection(offset=0.1),
}


def _toy_history(n: int) -> tuple[np.ndarray, np.ndarray]:
    k1 = np.arange(n, dtype=float) + 1.0
    return np.vstack([k1, 10.0 * k1]), 0.001 * k1[None, :]


def test_chain_gives_the_closed_form_samples_on_both_paths():
    """acc = k + 1, f_cp = 10 (k + 1), zr = 0.001 (k + 1) at step k; sample i at step 2i. Acc: gain 2,
    offset 0.5, 3 steps late (the car at rest, all sources 0, before step 0): 2 (2i - 2) + 0.5, else 0.5.
    Load: static 1000 N, gain 1.5, offset 10.1, 2 steps late, 0.25 N steps: 1.5 (1000 + 10 (2i - 1)) + 10.1
    -> 1525 + 30 (i - 1), else 1.5 * 1000 + 10.1 -> 1510. Wheelpan: 0.001 (2i + 1). The unmodelled yaw
    gyro reads its offset."""
    expected = {
        "SampleIdx": [0, 1, 2, 3, 4, 5],
        "A": [0.5, 0.5, 4.5, 8.5, 12.5, 16.5],
        "L": [1510.0, 1525.0, 1555.0, 1585.0, 1615.0, 1645.0],
        "W": [0.001, 0.003, 0.005, 0.007, 0.009, 0.011],
        "Y": [0.1] * 6,
    }
    y, u = _toy_history(12)
    chain = _toy_chain(TOY_IMPERFECTIONS)
    assert chain.unmodelled == ("gyro_yaw",)
    stepped = []
    for k in range(12):
        chain.record(k, y[:, k], u[:, k])
        stepped += chain.sample(k)
    assert [name for name, _ in stepped] == ["M"] * 6
    for key, want in expected.items():
        assert [v[key] for _, v in stepped] == pytest.approx(want, abs=1e-12), key
    offline = chain.sample_history(y, u)["M"]
    assert offline.index.tolist() == expected["SampleIdx"]
    for key, want in expected.items():
        if key != "SampleIdx":
            np.testing.assert_allclose(offline.values[key], want, rtol=0, atol=1e-12, err_msg=key)
    late = chain.sample_history(y, u, start_step=5)["M"]
    assert late.index.tolist() == [3, 4, 5]
    assert late.values["A"].tolist() == pytest.approx(expected["A"][3:])
    assert chain.role_samples(y, u)["load_fl"].tolist() == pytest.approx(expected["L"])


def test_noise_streams_per_channel_identical_on_both_paths():
    """Each channel draws its own stream: mean = offset, std = noise_sd, independent of the other channel;
    the per-step path (one draw per sample, refilled in blocks of 1024) equals the offline path's single
    draw over more than two blocks, also when a step is sampled twice or the stream is read backwards."""
    imps = {"acc_sprung_fl": Imperfection(noise_sd=0.5, offset=3.0), "load_fl": Imperfection(noise_sd=2.0)}
    n = 2600
    y, u = np.zeros((2, n)), np.zeros((1, n))
    chain = _toy_chain(imps, seed=5, decimation=1)
    stepped = []
    for k in range(n):
        chain.record(k, y[:, k], u[:, k])
        stepped.append(chain.sample(k)[0][1])
        assert chain.sample(k)[0][1] == stepped[-1]  # sampling a step again draws nothing new
    offline = chain.sample_history(y, u)["M"].values
    a = np.array([v["A"] for v in stepped])
    load = np.array([v["L"] for v in stepped]) - 1000.0
    np.testing.assert_array_equal(a, offline["A"])
    np.testing.assert_array_equal(load + 1000.0, offline["L"])
    assert np.mean(a) == pytest.approx(3.0, abs=4 * 0.5 / np.sqrt(n))
    assert np.std(a) == pytest.approx(0.5, rel=0.05) and np.std(load) == pytest.approx(2.0, rel=0.05)
    assert abs(np.corrcoef(a, load)[0, 1]) < 4 / np.sqrt(n)
    chain.record(0, y[:, 0], u[:, 0])
    assert chain.sample(0)[0][1] == stepped[0]  # back to the first block: the stream restarts
    again = _toy_chain(imps, seed=5, decimation=1).sample_history(y, u)["M"].values["A"]
    other = _toy_chain(imps, seed=6, decimation=1).sample_history(y, u)["M"].values["A"]
    np.testing.assert_array_equal(again, a)
    assert np.std(other - a) == pytest.approx(0.5 * np.sqrt(2), rel=0.06)


def test_blocked_generator_draws_equal_one_long_draw():
    """What the per-step path relies on: numpy Generator normals drawn in place in blocks equal one draw."""
    seed = np.random.SeedSequence([3, 77])
    block = np.empty(1024)
    blocked = []
    gen = np.random.Generator(np.random.PCG64(seed))
    for _ in range(5):
        gen.standard_normal(out=block)
        blocked.append(block.copy())
    long = np.random.Generator(np.random.PCG64(seed)).standard_normal(5 * 1024)
    np.testing.assert_array_equal(np.concatenate(blocked), long)
    stream = NoiseStream(3, "M.A")
    np.testing.assert_array_equal([stream.at(n) for n in (4000, 5, 1023, 1024, 3000)],
                                  stream.first(4001)[[4000, 5, 1023, 1024, 3000]])


@pytest.mark.parametrize(
    ("role", "source"),
    [
        ("acc_sprung_fl", RoleSource("acc_fl")),
        ("acc_sprung_front", RoleSource("acc_front")),
        ("acc_unsprung_rr", RoleSource("acc_u_rr")),
        ("gyro_pitch", RoleSource("theta_p_d")),
        ("gyro_roll", RoleSource("theta_r_d")),
        ("gyro_yaw", None),
        ("load_rl", RoleSource("f_cp_rl", static_corner="rl")),
        ("damper_fr", RoleSource("damper_x_fr")),
        ("wheelpan_fl", RoleSource("zr_fl")),
        ("cmd_wheelpan_rr", RoleSource("zr_rr")),
        ("cmd_aero_aero_front", RoleSource("f_aero_front")),
        ("vr_rl", RoleSource("vr_rl")),
        ("temperature_fl", None),
    ],
)
def test_role_sources(role, source):
    assert role_source(role) == source


def test_true_roles_add_the_static_load_and_read_inputs():
    y = np.array([[1.0, 2.0], [5.0, -5.0]])  # acc_fl, f_cp_fl
    u = np.array([[0.01, 0.02], [0.3, 0.4], [100.0, 200.0]])  # zr_fl, vr_fl, f_aero_front
    roles = true_roles(
        y,
        u,
        output_names=("acc_fl", "f_cp_fl"),
        input_names=("zr_fl", "vr_fl", "f_aero_front"),
        static_loads_n={"fl": 1000.0},
    )
    assert roles["load_fl"].tolist() == [1005.0, 995.0]
    assert roles["acc_sprung_fl"].tolist() == [1.0, 2.0]
    assert roles["wheelpan_fl"].tolist() == roles["cmd_wheelpan_fl"].tolist() == [0.01, 0.02]
    assert roles["vr_fl"].tolist() == [0.3, 0.4]
    assert roles["cmd_aero_aero_front"].tolist() == [100.0, 200.0]
    assert roles["gyro_yaw"].tolist() == roles["damper_fl"].tolist() == [0.0, 0.0]  # not modelled


def test_layout_from_the_dbc():
    db = load_database()
    layout = {m.name: m for m in sensor_layout(db.messages, dt_s=1e-3, actuators=("a", "b", "c"))}
    assert layout["CarLoadF"] == SensorMessage("CarLoadF", 5, (("LoadFL", "load_fl"), ("LoadFR", "load_fr")))
    assert layout["RigWheelpanCmdRL"] == SensorMessage(
        "RigWheelpanCmdRL", 5, (("Position", "cmd_wheelpan_rl"), ("Velocity", "vr_rl")), indexed=False
    )
    assert layout["RigAeroCmd"].channels == (
        ("ForceFront", "cmd_aero_a"), ("ForceRearLeft", "cmd_aero_b"), ("ForceRearRight", "cmd_aero_c")
    )
    assert "CarStatus" not in layout and "RigControl" not in layout
    sensors = sensor_layout(db.messages, dt_s=5e-4)
    assert {m.decimation for m in sensors} == {10} and all(m.indexed for m in sensors)
    with pytest.raises(ConfigError, match=r"CarAccSprungF: cycle time 5 ms is not a multiple of the physics"):
        sensor_layout(db.messages, dt_s=2e-3)
