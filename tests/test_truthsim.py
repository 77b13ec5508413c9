"""The truth simulator (tests/truthsim) against closed forms and independent references, never against
rig.model: the quarter car's 2-DoF characteristic polynomial, seed 001's bounce-pitch frequencies, statics,
energy conservation of the undamped car, low-frequency transmissibility, a heave spring's closed-form
frequency shift, the integrator's step, sensor latency, Newton for the whole car in a drop onto the
wheels, and the CSV + MAP through ``rig import``."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import linalg, signal
from truthsim import DaqTruth, Model, RigTest, read_car_yaml, simulate_tests
from truthsim.daq import quantities
from truthsim.effects import ArbRate, Friction, HeaveSpring, SensorLatency, real_car
from truthsim.excitation import LEAD_S, RELEASE_S, DropTest, grid, session_inputs, stack_inputs
from truthsim.integrate import simulate
from truthsim.model import G0, Layout, natural_frequencies_hz
from truthsim.session import write_case

ROOT = Path(__file__).resolve().parents[1]
FSAE = ROOT / "configs" / "cars" / "fsae.yaml"
QUARTER = ROOT / "configs" / "cars" / "passenger_quarter.yaml"
SEED001 = ROOT / "configs" / "cars" / "bounce_pitch_2dof.yaml"
QUIET = DaqTruth(noise_scale=0.0)


def quarter_poly(ms: float, mu: float, k: float, c: float, kt: float, ct: float) -> np.ndarray:
    """det([[ms s^2 + c s + k, -(c s + k)], [-(c s + k), mu s^2 + (c + ct) s + k + kt]]) (seed 002 eqs
    6-7 with tyre damping), highest power first."""
    return np.array(
        [ms * mu, ms * (c + ct) + mu * c, ms * (k + kt) + mu * k + c * ct, c * kt + k * ct, k * kt]
    )


def quarter_state_matrix(ms: float, mu: float, k: float, c: float, kt: float, ct: float) -> np.ndarray:
    """x = [x_s, x_u, x_s', x_u'] of seed 002 eqs 6-7 (plus tyre damping), road still."""
    return np.array(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [-k / ms, k / ms, -c / ms, c / ms],
            [k / mu, -(k + kt) / mu, c / mu, -(c + ct) / mu],
        ]
    )


@pytest.mark.parametrize("path", [QUARTER, FSAE])
def test_quarter_car_poles_match_the_closed_form_2dof_solution(path: Path) -> None:
    car, _ = read_car_yaml(path)
    model = Model(car, "quarter", corner="fl")
    ax = car.front
    ms = car.sprung_kg if car.quarter_only else car.sprung_kg * car.b_m / (car.a_m + car.b_m) / 2
    k, c = ax.spring_n_per_m * ax.motion_ratio**2, ax.damper_bump_n_s_per_m * ax.motion_ratio**2
    poly = quarter_poly(ms, ax.unsprung_kg, k, c, ax.tyre_k_n_per_m, ax.tyre_c_n_s_per_m)
    roots = np.sort_complex(np.roots(poly))
    a, _ = model.matrices(Layout(1, 0, False))
    eig = np.sort_complex(np.linalg.eigvals(a))
    assert np.allclose(eig, roots, rtol=1e-9, atol=1e-9)
    # damping ratios and damped frequencies of the two modes from the polynomial
    zeta = -roots.real / np.abs(roots)
    assert np.allclose(np.sort(-eig.real / np.abs(eig)), np.sort(zeta), atol=1e-9)
    # undamped: w^4 - w^2 (k/ms + (k + kt)/mu) + k kt / (ms mu) = 0
    kt, mu = ax.tyre_k_n_per_m, ax.unsprung_kg
    b = k / ms + (k + kt) / mu
    disc = math.sqrt(b * b - 4 * k * kt / (ms * mu))
    w = np.sqrt([(b - disc) / 2, (b + disc) / 2]) / (2 * math.pi)
    assert np.allclose(natural_frequencies_hz(model), w, rtol=1e-10)


def test_quarter_car_free_decay_matches_the_exact_solution() -> None:
    """RK4 at the default step against expm of seed 002's quarter car: a dropped body's free decay."""
    car, _ = read_car_yaml(QUARTER)
    model = Model(car, "quarter", corner="fl")
    ax, h = car.front, 0.0005
    a_exact = quarter_state_matrix(
        car.sprung_kg,
        ax.unsprung_kg,
        ax.spring_n_per_m,
        ax.damper_bump_n_s_per_m,
        ax.tyre_k_n_per_m,
        ax.tyre_c_n_s_per_m,
    )
    x0 = np.array([0.01, 0.0, 0.0, 0.0])
    n = 4000
    layout = Layout(1, 0, False)
    traj = simulate(model, np.zeros((2 * n + 1, 2, 1)), layout, h_s=h, x0=x0[:, None])
    t = np.arange(n + 1) * h
    exact = np.stack([linalg.expm(a_exact * ti) @ x0 for ti in t[::400]])
    assert np.allclose(traj.x[::400, :, 0], exact, atol=1e-9)


def test_half_car_rigid_wheels_gives_seed_001_bounce_pitch_frequencies() -> None:
    """Seed 001: M 2000 kg, J 2500 kg m^2, k1 = k2 = 30 kN/m at l1 = 1 m, l2 = 1.5 m: 5.14 and 6.53 rad/s
    (seed: 5.1, 6.5), from the closed-form 2x2 eigenproblem."""
    car, _ = read_car_yaml(SEED001)
    model = Model(car, "half")
    w = 2 * math.pi * natural_frequencies_hz(model)
    m, j, k1, k2, l1, l2 = 2000.0, 2500.0, 30000.0, 30000.0, 1.0, 1.5
    kk = np.array([[k1 + k2, -k1 * l1 + k2 * l2], [-k1 * l1 + k2 * l2, k1 * l1**2 + k2 * l2**2]])
    closed = np.sqrt(np.sort(np.linalg.eigvals(np.diag([1 / m, 1 / j]) @ kk).real))
    assert np.allclose(w, closed, rtol=1e-10)
    assert np.allclose(w, [5.14, 6.53], atol=0.006)


def test_fsae_natural_frequencies_are_seed_000s_row() -> None:
    """configs/cars/fsae.yaml was tuned to 3.31 / 5.24 / 10.88 Hz (heave, pitch, roll)."""
    car, _ = read_car_yaml(FSAE)
    fn = natural_frequencies_hz(Model(car))
    assert np.allclose(fn[:3], [3.31, 5.24, 10.88], rtol=0.01)


def test_static_tyre_loads_sum_to_weight_plus_aero_load() -> None:
    car, _ = read_car_yaml(FSAE)
    model = Model(car)
    weight = (car.sprung_kg + 2 * car.front.unsprung_kg + 2 * car.rear.unsprung_kg) * G0
    aero = {"aero_front": 400.0, "aero_rear_left": 250.0, "aero_rear_right": 150.0}
    assert model.static_loads().sum() == pytest.approx(weight, rel=1e-12)
    assert model.static_loads(aero).sum() == pytest.approx(weight + 800.0, rel=1e-12)
    # front/rear split by moments about the CG
    front = model.static_loads()[:2].sum()
    assert front == pytest.approx(
        car.sprung_kg * G0 * car.b_m / (car.a_m + car.b_m) + 2 * 11.0 * G0, rel=1e-12
    )
    # and in a recorded session: the load cells of a car held still under the aero load
    rec = simulate_tests(car, (), [RigTest("still", "heave", 0.0, aero_n=aero)], duration_s=4.0, daq=QUIET)[0]
    total = sum(rec.data[f"Load {c}"] for c in ("FL", "FR", "RL", "RR"))
    assert np.allclose(total, weight + 800.0, rtol=1e-6)


def energy(car, model: Model, x: np.ndarray) -> np.ndarray:
    """Kinetic plus potential energy of the full car, element by element (J), from the test's own
    kinematics: corner point z + x th + y ph; wheel travel z_c - body; the springs at the damper
    (``k (MR w)^2 / 2``), the bars ``K / t^2 (w_l - w_r)^2 / 2``, the heave springs ``k (mean w)^2 / 2``, the
    tyres ``kt z_c^2 / 2`` (road still)."""
    n = model.n_q
    q, qd = x[:n], x[n:]
    kinetic = 0.5 * np.einsum("i,i...->...", model.mass, qd**2)
    z, th, ph = q[0], q[1], q[2]
    wheel = {c: q[3 + i] for i, c in enumerate(("fl", "fr", "rl", "rr"))}
    travel = {}
    for c in wheel:
        px = car.a_m if c[0] == "f" else -car.b_m
        ax = car.axle(c)
        py = (ax.track_m / 2) * (1 if c[1] == "l" else -1)
        travel[c] = wheel[c] - (z + px * th + py * ph)
    pot = 0.0
    for c in wheel:
        ax = car.axle(c)
        pot = (
            pot
            + 0.5 * ax.spring_n_per_m * (ax.motion_ratio * travel[c]) ** 2
            + 0.5 * ax.tyre_k_n_per_m * wheel[c] ** 2
        )
    for left, right in (("fl", "fr"), ("rl", "rr")):
        ax = car.axle(left)
        pot = pot + 0.5 * ax.arb_n_m_per_rad / ax.track_m**2 * (travel[left] - travel[right]) ** 2
        pot = pot + 0.5 * ax.heave_n_per_m * ((travel[left] + travel[right]) / 2) ** 2
    return kinetic + pot


def test_undamped_car_conserves_energy() -> None:
    """No dampers, no tyre damping: the energy of a released, twisted, pitched car is conserved up to RK4's
    own dissipation. RK4's amplification on an undamped mode is ``|R(i w h)| = 1 - (w h)^6 / 144 + ...``
    (Hairer, Norsett & Wanner, Solving ODEs I, IV.2), so over ``T / h`` steps the energy falls by at most
    ``2 (T / h) (w_max h)^6 / 144``: 2.4e-4 over 5 s at 0.5 ms (an equivalent damping ratio of
    ``(w h)^5 / 144 = 1e-7``, nothing against the car's 0.05-0.5), and by 2^5 less at half the step."""
    nominal, _ = read_car_yaml(FSAE)
    car = real_car(nominal, (HeaveSpring("rear", 20000.0),))
    undamped = {"damper_bump_n_s_per_m": 0.0, "damper_rebound_n_s_per_m": 0.0, "tyre_c_n_s_per_m": 0.0}
    car = dataclasses.replace(
        car, front=dataclasses.replace(car.front, **undamped), rear=dataclasses.replace(car.rear, **undamped)
    )
    model = Model(car)
    x0 = np.zeros(2 * model.n_q)
    x0[:7] = [0.01, 0.004, -0.006, 0.002, -0.003, 0.001, 0.0]
    x0[7:] = [0.05, -0.02, 0.1, 0.3, -0.2, 0.0, 0.1]
    w_max = 2 * math.pi * natural_frequencies_hz(model)[-1]
    drift = []
    for h in (0.0005, 0.00025):
        n = round(5.0 / h)
        traj = simulate(model, np.zeros((2 * n + 1, 11, 1)), Layout(4, 3, False), h_s=h, x0=x0[:, None])
        e = energy(car, model, traj.x[:, :, 0].T)
        drift.append(np.max(np.abs(e / e[0] - 1.0)))
        assert drift[-1] < 2 * n * (w_max * h) ** 6 / 144
        assert np.ptp(traj.x[:, 0, 0]) > 0.01  # it moved
    assert drift[0] / drift[1] == pytest.approx(32.0, rel=0.2)


def test_transmissibility_is_one_at_low_frequency() -> None:
    """A 0.1 Hz heave of all wheelpans: the body and every wheel follow with gain 1 and no phase lag
    (base excitation: ``H - 1 = m w^2 / (k - m w^2 + i w c) = O((f / fn)^2)``)."""
    car, _ = read_car_yaml(FSAE)
    model = Model(car)
    h, n = 0.002, 25000
    t = np.arange(2 * n + 1) * h / 2
    w = 2 * math.pi * 0.1
    u = np.zeros((t.size, 11, 1))
    u[:, 0:4, 0] = (0.01 * np.sin(w * t))[:, None]
    u[:, 4:8, 0] = (0.01 * w * np.cos(w * t))[:, None]
    traj = simulate(model, u, Layout(4, 3, False), h_s=h)
    late = slice(n // 2, None)
    road = 0.01 * np.sin(w * t[::2][late])
    for dof in (0, 3, 4, 5, 6):
        assert np.max(np.abs(traj.x[late, dof, 0] - road)) < 0.01 * 0.01  # within 1 % of the amplitude
    # the body's inertia at the CG couples a little pitch in (front and rear rates differ), O((f / fn)^2)
    assert np.max(np.abs(traj.x[late, 1, 0])) * (car.a_m + car.b_m) < 1e-3 * 0.01
    assert np.max(np.abs(traj.x[late, 2, 0])) < 1e-12  # a symmetric car does not roll


def test_heave_spring_raises_the_bounce_frequencies_by_the_closed_form() -> None:
    """Seed 001's 2-DoF car with a front heave spring of 10 kN/m on the axle's mean travel: the front
    axle rate goes from k1 to k1 + k_h, and the 2x2 closed form gives both new frequencies."""
    nominal, _ = read_car_yaml(SEED001)
    model = Model(real_car(nominal, (HeaveSpring("front", 10000.0),)), "half")
    m, j, k1, k2, l1, l2 = 2000.0, 2500.0, 30000.0 + 10000.0, 30000.0, 1.0, 1.5
    kk = np.array([[k1 + k2, -k1 * l1 + k2 * l2], [-k1 * l1 + k2 * l2, k1 * l1**2 + k2 * l2**2]])
    closed = np.sqrt(np.sort(np.linalg.eigvals(np.diag([1 / m, 1 / j]) @ kk).real)) / (2 * math.pi)
    assert np.allclose(natural_frequencies_hz(model), closed, rtol=1e-10)
    assert closed[0] > 5.14 / (2 * math.pi) * 1.05


def test_anti_roll_bar_changes_roll_only() -> None:
    """A stiffer front bar on a symmetric car: heave and pitch untouched, roll up."""
    nominal, _ = read_car_yaml(FSAE)
    before = natural_frequencies_hz(Model(nominal))
    after = natural_frequencies_hz(Model(real_car(nominal, (ArbRate("front", 200000.0),))))
    assert np.allclose(after[:2], before[:2], rtol=1e-12)
    assert after[2] > before[2] * 1.005  # the FSAE roll mode rides mostly on its tyres (fsae.yaml)


def frf(x: np.ndarray, y: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    f, pxy = signal.csd(x, y, fs=fs, nperseg=800)
    _, pxx = signal.welch(x, fs=fs, nperseg=800)
    return f, pxy / pxx


@pytest.mark.parametrize("effects", [(), (Friction("rear", 25.0),)], ids=["linear", "friction"])
def test_halving_the_step_changes_the_frfs_far_below_the_noise_floor(effects: tuple) -> None:
    """The same heave test at h and h / 2 (the input is one Fourier series, sampled on either grid):
    every FRF against the wheelpan in 0.75-20 Hz moves by less than 0.05 % in magnitude and 0.03 deg
    in phase, against the diagnosis' noise floor of at least 1 % (rig's SIGMA_MIN)."""
    car, _ = read_car_yaml(FSAE)
    tests = [RigTest("heave", "heave", 0.03, seed=3)]
    runs = [
        simulate_tests(car, effects, tests, duration_s=8.0, daq=QUIET, h_s=h)[0] for h in (0.0005, 0.00025)
    ]
    for name in ("Acc Body Front", "Acc Body RL", "Acc Hub FL", "Load RR", "Damper RL"):
        hs = []
        for rec in runs:
            f, hh = frf(rec.data["Pan FL"], rec.data[name], rec.rate_hz)
            hs.append(hh)
        band = (f >= 0.75) & (f <= 20.0)
        ratio = hs[1][band] / hs[0][band]
        assert np.max(np.abs(np.abs(ratio) - 1.0)) < 5e-4, name
        assert np.max(np.abs(np.angle(ratio, deg=True))) < 0.03, name


def test_latency_shifts_its_family_by_the_stated_delay() -> None:
    """10 ms on the accelerometers (two 5 ms samples: the record shifts by exactly two samples), 3 ms on
    the pots (a fraction of a sample: their phase against the on-time run is -2 pi f tau); load cells,
    gyros and wheelpan LVDTs are unchanged sample for sample."""
    car, _ = read_car_yaml(FSAE)
    tests = [RigTest("heave", "heave", 0.03, seed=4)]
    on_time = simulate_tests(car, (), tests, duration_s=12.0, daq=QUIET)[0]
    lagged = (SensorLatency(acc_s=0.010, damper_s=0.003),)
    late = simulate_tests(car, lagged, tests, duration_s=12.0, daq=QUIET)[0]
    for name in ("Acc Body FL", "Acc Hub RR", "Acc Body Rear"):
        assert np.allclose(late.data[name][2:], on_time.data[name][:-2], rtol=0, atol=1e-12), name
    f, h = frf(on_time.data["Damper FR"], late.data["Damper FR"], on_time.rate_hz)
    band = (f >= 1.0) & (f <= 20.0)
    slope = np.polyfit(2 * np.pi * f[band], np.unwrap(np.angle(h[band])), 1)[0]
    assert -slope == pytest.approx(0.003, rel=0.01)
    assert np.allclose(np.abs(h[band]), 1.0, atol=0.01)  # Welch's scatter on a shifted record
    for name in ("Load FL", "Pan RR", "Pitch Rate"):
        assert np.array_equal(on_time.data[name], late.data[name]), name


def test_csv_and_map_go_through_rig_import_with_the_roles_in_si(tmp_path: Path) -> None:
    """``rig import CSV --map MAP``: every mapped role is in the session, in SI and rig's conventions
    (compared with the simulator's own true quantities, not with rig's model)."""
    from rig.analysis.reader import read_session

    car, mapping = read_car_yaml(FSAE)
    aero = {"aero_front": 300.0, "aero_rear_left": 150.0, "aero_rear_right": 150.0}
    tests = [RigTest("pitch", "pitch", 0.04, seed=5, aero_n=aero)]
    car_path, files = write_case(
        tmp_path, car_mapping=mapping, source=FSAE, effects=(), tests=tests, duration_s=8.0, daq=QUIET
    )
    csv, mp = files[0]
    out = tmp_path / "pitch.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "rig", "import", str(csv), "--map", str(mp), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    session = read_session(out)
    roles = set(session.channels)
    expected = {
        f"{k}_{c}" for k in ("acc_unsprung", "load", "damper", "wheelpan") for c in ("fl", "fr", "rl", "rr")
    }
    expected |= {f"acc_sprung_{p}" for p in ("fl", "fr", "rl", "rr", "front", "rear")}
    expected |= {"gyro_pitch", "gyro_roll", *(f"cmd_aero_{a}" for a in aero)}
    assert expected <= roles
    t, values = session.aligned(sorted(expected))
    sig = dict(zip(sorted(expected), values, strict=True))
    assert 1.0 / float(t[1] - t[0]) == pytest.approx(200.0)
    # against the simulator's own statics and kinematics
    model = Model(car)
    static = model.static_loads(aero)
    for i, c in enumerate(("fl", "fr", "rl", "rr")):
        assert np.mean(sig[f"load_{c}"]) == pytest.approx(static[i], abs=2.0)
    assert np.mean(sig["cmd_aero_aero_front"]) == pytest.approx(300.0)
    # pitch input: front wheelpans against the rear, 0.04 m/s RMS velocity, positions in m
    vel = np.gradient(sig["wheelpan_fl"], 1 / 200.0)
    assert np.std(vel) == pytest.approx(0.04, rel=0.1)
    assert np.corrcoef(sig["wheelpan_fl"], sig["wheelpan_rr"])[0, 1] < -0.99
    # nose-up pitch rate (rig: theta_p positive nose up) = d/dt of (front - rear body heights) / wheelbase
    pitch = (np.cumsum(sig["acc_sprung_front"] - sig["acc_sprung_rear"]) / 200.0) / (car.a_m + car.b_m)
    pitch -= np.mean(pitch)
    assert np.corrcoef(pitch[400:], sig["gyro_pitch"][400:])[0, 1] > 0.9
    # damper travel compression positive, in m about the static car: the aero load compresses every
    # damper by MR x the wheel travel of the simulator's own statics (gravity + aero minus gravity)
    lin_q = np.linalg.solve(
        model.stiffness(), model.EA @ np.array([aero[a] for a, _x, _y in model.actuators])
    )
    travel = model.mr[:, 0] * (model.W @ lin_q)
    for i, c in enumerate(("fl", "fr", "rl", "rr")):
        assert np.mean(sig[f"damper_{c}"]) == pytest.approx(travel[i], rel=0.05)
        assert travel[i] > 1e-4
    # accelerations in m/s^2 about zero; at low frequency the hubs and the body follow the wheelpans
    acc_pan = np.gradient(vel, 1 / 200.0)
    b, a = signal.butter(2, 2.0, fs=200.0)
    for role in ("acc_sprung_fl", "acc_sprung_front", "acc_unsprung_fl"):
        assert abs(np.mean(sig[role])) < 0.05
        low = signal.filtfilt(b, a, sig[role] - np.mean(sig[role]))
        assert np.corrcoef(low[200:-200], signal.filtfilt(b, a, acc_pan)[200:-200])[0, 1] > 0.9, role
    assert car_path.exists()


def test_car_dropped_onto_its_wheels_obeys_newton_for_the_whole_car() -> None:
    """A drop from 20 mm (tyres unilateral): at every step the masses' specific forces sum to the contact
    loads, ``m_s (a_cg + g) + sum m_u (a_u + g) = sum F_c`` (Newton for the whole car, from the
    simulator's recorded quantities); all loads are zero until the first tyre touches down, which cannot be
    before the free-fall time ``sqrt(2 h / g)``; the car comes to rest on its static loads."""
    car, _ = read_car_yaml(FSAE)
    model = Model(car)
    h = 0.0005
    t = grid(4.0, h)
    drop = DropTest("drop", "car", height_m=0.02)
    u, layout, x0 = stack_inputs(model, [session_inputs(drop, model, t)])
    traj = simulate(model, u, layout, h_s=h, x0=x0, unilateral=np.ones(4, bool))
    v = {k: a[:, 0] for k, a in quantities(model, traj).items()}
    a_cg = (car.b_m * v["acc_body:front"] + car.a_m * v["acc_body:rear"]) / (car.a_m + car.b_m)
    lhs = car.sprung_kg * (a_cg + G0) + sum(
        car.axle(c).unsprung_kg * (v[f"acc_hub:{c}"] + G0) for c in ("fl", "fr", "rl", "rr")
    )
    loads = sum(v[f"load:{c}"] for c in ("fl", "fr", "rl", "rr"))
    release = LEAD_S + RELEASE_S
    t_steps = t[::2]
    after = t_steps > release
    assert np.allclose(lhs[after], loads[after], atol=1e-6 * loads[-1])
    touch = t_steps[after][np.argmax(loads[after] > 0)]
    assert touch - release >= math.sqrt(2 * 0.02 / G0) - h
    assert np.all(loads[(t_steps > release) & (t_steps < touch)] == 0.0)
    assert np.allclose(
        [v[f"load:{c}"][-1] for c in ("fl", "fr", "rl", "rr")], model.static_loads(), rtol=1e-3
    )
