"""Modal-only diagnosis of imported car logs without a road input (rig.diagnose.modal_only, issues 7, 15).

Three kinds of data, none taking its expected values from the code under test:

* the shipped sample logs (tests/data, scripts/make_sample_logs.py from the nominal FSAE model): on them
  the diagnosis must find no missing effect;
* sessions with a hidden effect made the same way (the script's own functions: free responses to hammer
  blows or drops, the DAQ's sensor conventions, noise, quantisation, candump encoding, ``rig import``)
  from a truth car with the effect in its ``truth`` section; the diagnosis sees the imported session and
  the nominal car only, and must name the effect and fit it within 15 % (10 % where stated);
* drop tests of a quarter car and of half cars (the university half-car rig with wheels, seed 001's
  rigid-wheel 2-DoF car) from an independent generator here (:class:`Plant`: its own mass, damping and
  stiffness matrices, exact ``expm`` free responses, its own CSV and MAP files through ``rig import``),
  checked against closed forms (the quarter car's undamped 2-DoF frequencies, seed 001's 5.14 and 6.53
  rad/s), the generator's own damped poles and the logarithmic decrement of its free decay.

After tests/truthsim lands on main (issue 15's independent simulator), the generator here can give way
to it; the closed-form checks stay.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import cantools
import numpy as np
import pytest
import yaml

from rig.analysis.reader import read_session
from rig.cli import main
from rig.diagnose.effects import with_truth
from rig.diagnose.modal_only import diagnose_modal, measure
from rig.io import import_log
from rig.model import build_model, load_car
from tests._html import check_self_contained

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
CAR = ROOT / "configs" / "cars" / "fsae.yaml"
N_M_PER_DEG = 180.0 / np.pi
PHYS_DT_S = 0.001  # scripts/make_sample_logs.py's physics step
G0 = 9.80665


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location(
        "make_sample_logs_modal_only", ROOT / "scripts" / "make_sample_logs.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def scaled_car(seed: int):
    """The FSAE car with springs, dampers, masses and bars scaled by 0.85-1.15 (drawn from the seed)."""
    rng = np.random.default_rng(seed)
    car = load_car(CAR)

    def s() -> float:
        return float(rng.uniform(0.85, 1.15))

    for axle in ("front", "rear"):
        c = car.corner(axle)
        car = car.with_corner(
            axle,
            spring_n_per_m=c.spring_n_per_m * s(),
            damper_n_s_per_m=c.damper_n_s_per_m * s(),
            unsprung_kg=c.unsprung_kg * s(),
        )
    return dataclasses.replace(
        car,
        name=f"fsae_scaled_{seed}",
        sprung_kg=car.sprung_kg * s(),
        roll_inertia_kg_m2=car.roll_inertia_kg_m2 * s(),
        arb_front_n_m_per_rad=car.arb_front_n_m_per_rad * s(),
        arb_rear_n_m_per_rad=car.arb_rear_n_m_per_rad * s(),
    )


def drop_outputs(model, n: int, *, drops_s=(0.5, 3.5, 6.5), speed_m_s: float = 0.4) -> np.ndarray:
    """Outputs (outputs x n) of drops of the car onto its wheels at ``drops_s``: free responses from an
    initial velocity ``-speed`` (x 1, 1.2, 1.4) of the body and every wheel, with a pitch rate of +-0.05
    rad/s (a drop is never quite level), superposed as scripts/make_sample_logs.py superposes blows."""
    from rig.model.simulate import simulate

    y = np.zeros((len(model.output_names), n))
    n_dof = len(model.dof_names)
    for i, t_drop in enumerate(drops_s):
        v0 = np.zeros(n_dof)
        for k, dof in enumerate(model.dof_names):
            if dof == "z_s" or dof.startswith("z_u_"):
                v0[k] = -speed_m_s * (1 + 0.2 * i)
        v0[model.dof_names.index("theta_p")] = 0.05 * (-1) ** i
        k0 = round(t_drop / PHYS_DT_S)
        x0 = np.concatenate([np.zeros(n_dof), v0])
        y[:, k0:] += simulate(model, np.zeros((len(model.input_names), n - k0)), PHYS_DT_S, x0=x0)
    return y


def imported_test(gen, truth, path: Path, seed: int, test: str = "hammer") -> Path:
    """A hammer test (or a drop test: :func:`drop_outputs`) of the truth car as
    scripts/make_sample_logs.py makes one, imported by ``rig import`` (a candump log of dbc/fsae_daq.dbc
    with configs/maps/fsae_daq.yaml)."""
    assert gen.PHYS_DT_S == PHYS_DT_S
    model = build_model(truth, "full7", include_truth=True)
    n = 10000
    y = gen.hammer_outputs(model, n) if test == "hammer" else drop_outputs(model, n)
    raw = gen.sensor_channels(model, y, np.random.default_rng(seed), speed_kmh=0.0)
    db = cantools.database.load_file(str(gen.DBC))
    channels = {}
    for key, v in raw.items():
        msg, sig = key.split(".")
        period = gen.SCHEDULE["Chassis_Accel.0" if msg == "Chassis_Accel" else msg][0]
        idx = np.arange(0, n, period)
        lsb = db.get_message_by_name(msg).get_signal_by_name(sig).scale
        channels[key] = (idx * gen.PHYS_DT_S, np.round(v[idx] / lsb) * lsb)
    log = gen.SampleLog(name=test, duration_s=n * gen.PHYS_DT_S, channels=channels)
    log_path = path.with_suffix(".log")
    log_path.write_text("\n".join(gen.candump_lines(log, seed=seed)) + "\n")
    import_log(
        log_path, map_path=ROOT / "configs/maps/fsae_daq.yaml", output=path, dbc=ROOT / "dbc/fsae_daq.dbc"
    )
    return path


def test_shipped_logs_no_false_positive(tmp_path, capsys):
    """``rig diagnose`` on the imported sample hammer (candump) and bump (MoTeC) logs routes to the
    modal-only comparison and finds the nominal model explains them: every measured mode within 3 sigma of
    its nominal pole, no effect named, the corrected car is the nominal."""
    hammer, bump = tmp_path / "hammer.mcap", tmp_path / "bump.mcap"
    import_log(
        DATA / "fsae_hammer.log",
        map_path=ROOT / "configs/maps/fsae_daq.yaml",
        output=hammer,
        dbc=ROOT / "dbc/fsae_daq.dbc",
    )
    import_log(DATA / "fsae_bump_motec.csv", map_path=ROOT / "configs/maps/fsae_motec.yaml", output=bump)
    out = tmp_path / "out"
    code = main(["diagnose", str(hammer), str(bump), "--model", str(CAR), "-o", str(out), "--json"])
    text, err = capsys.readouterr()
    assert code == 0, err
    result = json.loads(text)
    print(
        "\n".join(f"{r['mode']}: {r['fn_measured_hz']:.2f} vs {r['fn_nominal_hz']}" for r in result["modes"])
    )
    assert result["verdict"] == "no significant missing effect", result["steps"]
    assert result["chi2_before"] <= result["n_residuals"]
    sources = {src for r in result["modes"] for src in r["sources"]}
    assert sources == {"hammer", "bump"}
    for r in result["modes"]:
        assert r["fn_nominal_hz"] is not None, r
        assert abs(r["fn_nominal_hz"] - r["fn_measured_hz"]) <= 3 * r["sigma_fn_hz"], r
    assert {"wheel_hop_heave", "wheel_hop_roll", "roll"} <= {r["mode"] for r in result["modes"]}
    assert load_car(out / "car_corrected.yaml").elements == load_car(CAR).elements
    assert (out / "report.md").read_text().startswith("# Modal-only diagnosis: no significant")
    assert check_self_contained(out / "report.html", out / "report.md").tables == 1


@pytest.mark.parametrize(("name", "seed"), [("chassis_torsion", 61), ("unsprung_mass_rear", 62)])
def test_hidden_effect_named_and_fitted(gen, tmp_path, name, seed):
    """A hidden effect drawn from a realistic range: chassis torsion 1000-2500 N m/deg (a space frame; the
    twist mode lands between roll and wheel hop and the warp wheel-hop mode moves) or 25-40 % more rear
    unsprung mass. Named first, fitted within 15 %; the corrected model's poles explain every measured mode
    within 2 sigma."""
    car = scaled_car(seed)
    rng = np.random.default_rng(seed)
    if name == "chassis_torsion":
        k_t = float(rng.uniform(1000.0, 2500.0)) * N_M_PER_DEG
        value = 1.0 / k_t
    else:
        value = float(rng.uniform(0.25, 0.4)) * car.rear.unsprung_kg
    session = read_session(imported_test(gen, with_truth(car, [(name, [value])]), tmp_path / "s.mcap", seed))
    d = diagnose_modal(car, measure([session], car))
    print(f"\n{name}: hidden {value:.4g}, fitted {d.added}; chi2 {d.chi2_before:.1f} -> {d.chi2_after:.1f}")
    for r in d.table:
        print(
            f"  {r.mode:20s} measured {r.fn_measured_hz:6.2f} +- {r.sigma_fn_hz:.2f} Hz z "
            f"{r.zeta_measured:.3f}; nominal {r.nominal.fn_hz or float('nan'):6.2f} "
            f"corrected {r.corrected.fn_hz:6.2f} Hz ({r.corrected.mode})"
        )
    assert d.named and d.named[0] == name, (d.named, d.steps)
    assert d.added[0][1][0] == pytest.approx(value, rel=0.15), (d.added, value)
    if name == "chassis_torsion":
        assert 1.0 / d.added[0][1][0] == pytest.approx(k_t, rel=0.15)
    assert d.chi2_after < 0.1 * d.chi2_before
    for r in d.table:
        assert r.corrected.fn_hz is not None, r
        assert abs(r.corrected.fn_hz - r.fn_measured_hz) <= 2 * r.sigma_fn_hz, r


# ------------------------------------------------------------------ an independent drop-test generator


@dataclasses.dataclass
class Plant:
    """A linear plant written out here, sharing nothing with rig.model: ``M q'' + C q' + K q = 0`` about
    static equilibrium (the ground fixed: a drop test after touchdown), ``acc``: session role -> the row
    of ``q''`` an accelerometer reads, ``rate``: role -> the row of ``q'`` a gyro reads."""

    m: np.ndarray
    c: np.ndarray
    k: np.ndarray
    acc: dict[str, np.ndarray]
    rate: dict[str, np.ndarray]

    @property
    def a(self) -> np.ndarray:
        """State matrix of ``x = (q, q')``: ``[[0, I], [-M^-1 K, -M^-1 C]]``."""
        n = self.m.shape[0]
        mi = np.linalg.inv(self.m)
        return np.block([[np.zeros((n, n)), np.eye(n)], [-mi @ self.k, -mi @ self.c]])

    def poles(self) -> list[tuple[float, float]]:
        """(|lambda| / 2 pi, -Re lambda / |lambda|) of the underdamped poles, by frequency."""
        lam = np.linalg.eigvals(self.a)
        return sorted((abs(x) / (2 * np.pi), -x.real / abs(x)) for x in lam[lam.imag > 1e-9])

    def free_response(self, x0: np.ndarray, n: int, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') from ``x0`` over ``n`` steps, exact: ``x_(k+1) = expm(A dt) x_k``."""
        import scipy.linalg

        a = self.a
        phi = scipy.linalg.expm(a * dt_s)
        x = np.zeros((a.shape[0], n))
        x[:, 0] = x0
        for i in range(1, n):
            x[:, i] = phi @ x[:, i - 1]
        nq = self.m.shape[0]
        return x[:nq], x[nq:], (a @ x)[nq:]


def _stamp(mat: np.ndarray, value: float, d: np.ndarray) -> None:
    mat += value * np.outer(d, d)  # a spring or damper on the relative coordinate d . q


def quarter_plant(*, ms: float, mu: float, ks: float, cs: float, kt: float, ct: float) -> Plant:
    """``q = (z_s, z_u)``: suspension on ``z_u - z_s``, tyre on ``z_u``."""
    susp, tyre = np.array([-1.0, 1.0]), np.array([0.0, 1.0])
    k, c = np.zeros((2, 2)), np.zeros((2, 2))
    _stamp(k, ks, susp), _stamp(k, kt, tyre), _stamp(c, cs, susp), _stamp(c, ct, tyre)
    acc = {"acc_sprung_fl": np.array([1.0, 0.0]), "acc_unsprung_fl": tyre}
    return Plant(np.diag([ms, mu]), c, k, acc, {})


def half_plant(
    *, ms: float, jp: float, a: float, b: float, kf: float, cf: float, kr: float, cr: float, wheels=None
) -> Plant:
    """``q = (z_s, theta)`` (theta nose up: the front point at ``z_s + a theta``) and, with ``wheels =
    (m_uf, m_ur, k_tf, c_tf, k_tr, c_tr)``, ``z_uf, z_ur``; axle values (both sides together); without
    wheels the suspension acts on the ground (seed 001)."""
    n = 2 if wheels is None else 4
    front, rear = np.zeros(n), np.zeros(n)
    front[:2], rear[:2] = (1.0, a), (1.0, -b)
    k, c = np.zeros((n, n)), np.zeros((n, n))
    acc = {"acc_sprung_front": front, "acc_sprung_rear": rear}
    if wheels is None:
        m = np.diag([ms, jp])
        _stamp(k, kf, front), _stamp(k, kr, rear), _stamp(c, cf, front), _stamp(c, cr, rear)
    else:
        muf, mur, ktf, ctf, ktr, ctr = wheels
        m = np.diag([ms, jp, muf, mur])
        uf, ur = np.eye(4)[2], np.eye(4)[3]
        for kk, cc, d in ((kf, cf, uf - front), (kr, cr, ur - rear), (ktf, ctf, uf), (ktr, ctr, ur)):
            _stamp(k, kk, d), _stamp(c, cc, d)
        acc |= {"acc_unsprung_fl": uf, "acc_unsprung_rl": ur}
    return Plant(m, c, k, acc, {"gyro_pitch": np.eye(n)[1]})


CHANNELS = {
    "acc_sprung_fl": "BodyAcc",
    "acc_unsprung_fl": "WheelAccF",
    "acc_sprung_front": "BodyAccF",
    "acc_sprung_rear": "BodyAccR",
    "acc_unsprung_rl": "WheelAccR",
    "gyro_pitch": "PitchRate",
}
"""Session role -> the CSV column a lab DAQ would call it."""


def drop_session(
    plant: Plant, drops, path: Path, car_path: Path, *, duration_s: float, seed: int, fs_hz: float = 200.0
) -> Path:
    """A drop test as a lab DAQ logs it, through ``rig import``: free responses from ``drops`` ((t_s, x0)
    each) superposed, accelerometers in g with gravity (noise 0.01 g on the body, 0.02 g on the wheels),
    gyros in deg/s (noise 0.05 deg/s), a plain CSV at ``fs_hz`` and its MAP file."""
    n, dt = round(duration_s * fs_hz), 1.0 / fs_hz
    nq = plant.m.shape[0]
    qd, qdd = np.zeros((nq, n)), np.zeros((nq, n))
    for t_s, x0 in drops:
        k0 = round(t_s * fs_hz)
        _, v, a = plant.free_response(np.asarray(x0, float), n - k0, dt)
        qd[:, k0:] += v
        qdd[:, k0:] += a
    rng = np.random.default_rng(seed)
    cols, units, spec = [np.arange(n) * dt], ["s"], {}
    for role, row in plant.acc.items():
        sd = 0.02 if role.startswith("acc_unsprung") else 0.01
        cols.append(1.0 + row @ qdd / G0 + sd * rng.standard_normal(n))
        units.append("g")
        spec[role] = {"channel": CHANNELS[role], "unit": "g", "sign": 1, "offset": 1.0}
    for role, row in plant.rate.items():
        cols.append(np.degrees(row @ qd) + 0.05 * rng.standard_normal(n))
        units.append("deg/s")
        spec[role] = {"channel": CHANNELS[role], "unit": "deg/s", "sign": 1}
    csv = path.with_suffix(".csv")
    rows = [",".join(["Time", *(CHANNELS[r] for r in spec)]), ",".join(units)]
    rows += [",".join(f"{v:.6f}" for v in row) for row in np.array(cols).T]
    csv.write_text("\n".join(rows) + "\n")
    map_path = path.with_suffix(".map.yaml")
    map_path.write_text(yaml.safe_dump({"car": str(car_path), "time_column": "Time", "channels": spec}))
    import_log(csv, map_path=map_path, output=path)
    return path


QUARTER = {"ms": 350.0, "mu": 40.0, "ks": 20000.0, "cs": 700.0, "kt": 200000.0, "ct": 0.0}
"""A lightly damped quarter-car rig (body zeta 0.11, wheel hop zeta 0.12)."""


def quarter_car(tmp_path: Path) -> Path:
    """The nominal quarter car as a car file (kind quarter, motion ratio 1)."""
    q = QUARTER
    corner = {
        "spring_n_per_m": q["ks"],
        "motion_ratio": 1.0,
        "damper_n_s_per_m": q["cs"],
        "tyre_k_n_per_m": q["kt"],
        "tyre_c_n_s_per_m": q["ct"],
        "unsprung_kg": q["mu"],
    }
    path = tmp_path / "quarter_rig.yaml"
    path.write_text(yaml.safe_dump({"kind": "quarter", "mass": {"sprung_kg": q["ms"]}, "corner": corner}))
    return path


def quarter_drops(tmp_path: Path, truth: dict, *, sessions: int = 3) -> list:
    """``sessions`` drop tests of the truth quarter car, three drops each (0.3-0.7 m/s at touchdown)."""
    car_path, plant = quarter_car(tmp_path), quarter_plant(**truth)
    out = []
    for s in range(sessions):
        v = 0.3 + 0.1 * s
        drops = [(1.0 + 5 * i, [0.0, 0.0, -v * (1 + 0.2 * i), -v * (1 + 0.2 * i)]) for i in range(3)]
        path = drop_session(plant, drops, tmp_path / f"drop{s}.mcap", car_path, duration_s=16.0, seed=10 + s)
        out.append(read_session(path))
    return out


def log_decrement_zeta(x: np.ndarray) -> float:
    """Damping ratio of a free decay from its successive positive peaks: ``delta = ln(x_k / x_(k+1))``
    (mean), ``zeta = delta / sqrt(4 pi^2 + delta^2)``."""
    i = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)) + 1
    peaks = x[i][x[i] > 1e-3 * x[i].max()]
    delta = float(np.mean(np.log(peaks[:-1] / peaks[1:])))
    return delta / np.sqrt(4 * np.pi**2 + delta**2)


def test_quarter_car_drops_closed_form_and_repeats_pooled(tmp_path) -> None:
    """Three sessions of drops of a quarter car (the model's kind follows from its one corner): the
    generator's undamped frequencies are the closed form of the 2-DoF quarter car (roots of
    ``m_s m_u w^4 - (k_s m_u + (k_s + k_t) m_s) w^2 + k_s k_t = 0``); body and wheel-hop modes are each
    one mode pooled from all three sessions (not ``unmatched_...``), within 2 % of the generator's damped
    poles in fn, their zeta within 10 % of the generator's and of the logarithmic decrement of its body
    free decay; no effect is named."""
    q = QUARTER
    plant = quarter_plant(**q)
    coeffs = [q["ms"] * q["mu"], -(q["ks"] * q["mu"] + (q["ks"] + q["kt"]) * q["ms"]), q["ks"] * q["kt"]]
    closed = np.sort(np.sqrt(np.roots(coeffs).real)) / (2 * np.pi)
    undamped = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(plant.m, plant.k)).real)) / (2 * np.pi)
    assert undamped == pytest.approx(closed, rel=1e-9)
    (f_body, z_body), (f_hop, z_hop) = plant.poles()
    z_s, _, _ = plant.free_response(np.array([0.0, 0.0, -0.4, -0.4]), 3000, 0.002)
    z_ld = log_decrement_zeta(z_s[0][150:])  # after 0.3 s: the wheel hop has died out
    print(
        f"\nquarter: body {f_body:.3f} Hz z {z_body:.4f} (log decrement {z_ld:.4f}), "
        f"hop {f_hop:.3f} z {z_hop:.4f}"
    )
    assert z_ld == pytest.approx(z_body, rel=0.05)

    car = load_car(quarter_car(tmp_path))
    measured = measure(quarter_drops(tmp_path, q), car)
    assert measured.view.kind == "quarter" and measured.view.corner == "fl"
    by_label = {m.label: m for m in measured.modes}
    assert set(by_label) == {"heave", "wheel_hop_fl"}, [m.label for m in measured.modes]
    for label, fn, zeta in (("heave", f_body, z_ld), ("wheel_hop_fl", f_hop, z_hop)):
        m = by_label[label]
        print(
            f"  {label}: {m.fn_hz:.3f} Hz z {m.zeta:.4f}, {len(m.repeats)} repeats, "
            f"spread {m.spread_fn_hz:.3g}"
        )
        assert len(m.repeats) == 3 and len(m.sessions) == 3 and m.sources == ("drop",)
        assert m.fn_hz == pytest.approx(fn, rel=0.02)
        assert m.zeta == pytest.approx(zeta, rel=0.10)
        assert m.spread_fn_hz < m.sigma_fn_hz * np.sqrt(3)
    d = diagnose_modal(car, measured)
    assert d.verdict == "no significant missing effect" and not d.unexplained
    assert "damper_rate_rear" in d.not_tested  # a quarter-car file: front and rear are one corner


def test_quarter_car_damping_three_times_the_model(tmp_path) -> None:
    """Measured damping three times the model's (the dampers three times as stiff): the signed damper
    scale is named first and fitted within 10 % of 3 (the library's bound reaches 5); the corrected
    model's poles explain both modes within 2 sigma."""
    car = load_car(quarter_car(tmp_path))
    d = diagnose_modal(
        car, measure(quarter_drops(tmp_path, QUARTER | {"cs": 3 * QUARTER["cs"]}, sessions=2), car)
    )
    print(f"\n3x damper: {d.verdict}; {d.added}; chi2 {d.chi2_before:.1f} -> {d.chi2_after:.2f}")
    assert d.named == ["damper_rate_front"], d.steps
    assert d.added[0][1][0] == pytest.approx(3.0, rel=0.10)
    for r in d.table:
        assert abs(r.corrected.fn_hz - r.fn_measured_hz) <= 2 * r.sigma_fn_hz, r
        assert abs(r.corrected.zeta - r.zeta_measured) <= 2 * r.sigma_zeta, r


def test_unexplained_modal_deltas_are_named_in_the_verdict(tmp_path) -> None:
    """A quarter car whose wheel is 25 % heavier than the model's: with only damping effects to try,
    nothing explains the wheel-hop frequency, and the verdict says which mode is left (never "no
    significant missing effect"); with the whole library the unsprung mass is named and fitted within
    10 % of the hidden 10 kg."""
    car = load_car(quarter_car(tmp_path))
    measured = measure(quarter_drops(tmp_path, QUARTER | {"mu": 1.25 * QUARTER["mu"]}, sessions=2), car)
    d = diagnose_modal(car, measured, effects=["damper_rate_front", "tyre_damping_front"])
    print(f"\ndamping only: {d.verdict}")
    assert d.verdict.startswith("no effect in the library explains the modal deltas: unexplained residual in")
    assert "wheel_hop_fl" in d.verdict and "fn +" in d.verdict
    assert d.unexplained and d.to_json()["unexplained"] == list(d.unexplained)
    assert dataclasses.replace(d, added=(("tyre_damping_front", [1.0]),)).verdict.startswith(
        "missing effect(s): tyre_damping_front (an approximation: unexplained residual in wheel_hop_fl"
    )
    full = diagnose_modal(car, measured)
    print(f"whole library: {full.verdict}; {full.added}")
    assert full.named[0] == "unsprung_mass_front" and not full.unexplained
    assert full.added[0][1][0] == pytest.approx(0.25 * QUARTER["mu"], rel=0.10)


HALF = {"ms": 500.0, "jp": 500.0, "a": 1.1, "b": 1.3, "k": 11000.0, "kr": 13000.0, "c": 300.0, "cr": 350.0}
"""The university half-car rig: per corner springs (motion ratio 1) and dampers, 20 kg front and 35 kg rear
wheels on 100 kN/m tyres (body modes 1.43 and 1.83 Hz, wheel hop 11.9 Hz front and 9.0 Hz rear)."""
WHEEL_KG = {"front": 20.0, "rear": 35.0}


def half_car(tmp_path: Path) -> Path:
    h = HALF
    corners = {
        axle: {
            "spring_n_per_m": h["k" if axle == "front" else "kr"],
            "motion_ratio": 1.0,
            "damper_n_s_per_m": h["c" if axle == "front" else "cr"],
            "tyre_k_n_per_m": 100000.0,
            "tyre_c_n_s_per_m": 0.0,
            "unsprung_kg": WHEEL_KG[axle],
        }
        for axle in ("front", "rear")
    }
    doc = {
        "kind": "bounce_pitch",
        "mass": {"sprung_kg": h["ms"], "pitch_inertia_kg_m2": h["jp"]},
        "geometry": {"cg_to_front_axle_m": h["a"], "cg_to_rear_axle_m": h["b"]},
        "corners": corners,
    }
    path = tmp_path / "half_rig.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize("tyre_c", [0.0, 400.0])
def test_half_car_rig_drops(tmp_path, tyre_c) -> None:
    """Drops of the half-car rig (wheel and body accelerometers front and rear on one side, a pitch gyro:
    the bounce-pitch model with wheels), two sessions of three near-level drops: heave, pitch and both
    wheel-hop modes identified (wheel hop from the drops), each pooled over both sessions, fn within 2 %
    of the generator's poles. Clean: nothing named. Rear tyre damping of 400 N s/m per corner hidden (rear
    hop zeta 0.09 -> 0.23): the rear tyre damping named, fitted within 15 %."""
    h = HALF
    wheels = (2 * WHEEL_KG["front"], 2 * WHEEL_KG["rear"], 200000.0, 0.0, 200000.0, 2 * tyre_c)
    plant = half_plant(
        ms=h["ms"], jp=h["jp"], a=h["a"], b=h["b"], kf=2 * h["k"], cf=2 * h["c"], kr=2 * h["kr"],
        cr=2 * h["cr"], wheels=wheels,
    )  # fmt: skip
    car_path = half_car(tmp_path)
    sessions = []
    for s in range(2):
        drops = []
        for i in range(3):
            v, w = 0.3 + 0.1 * i, (0.1, -0.08, 0.05)[i]
            drops.append((1.0 + 5 * i, [0, 0, 0, 0, -v, w, -v + h["a"] * w, -v - h["b"] * w]))
        path = drop_session(plant, drops, tmp_path / f"h{s}.mcap", car_path, duration_s=16.0, seed=20 + s)
        sessions.append(read_session(path))
    car = load_car(car_path)
    measured = measure(sessions, car)
    assert measured.view.kind == "bounce_pitch"
    d = diagnose_modal(car, measured)
    print(f"\nhalf car, rear tyre c {tyre_c}: {d.verdict}; {d.added}")
    labels = {m.label: m for m in measured.modes}
    names = ("heave", "pitch", "wheel_hop_rear", "wheel_hop_front")
    assert set(labels) == set(names), list(labels)
    for (fn, _zeta), label in zip(plant.poles(), names, strict=True):
        print(f"  {label}: {labels[label].fn_hz:.3f} Hz z {labels[label].zeta:.4f} vs {fn:.3f} z {_zeta:.4f}")
        assert labels[label].fn_hz == pytest.approx(fn, rel=0.02), label
        assert len(labels[label].sessions) == 2
    assert "drop" in labels["wheel_hop_front"].sources and "drop" in labels["wheel_hop_rear"].sources
    if tyre_c == 0.0:
        assert d.verdict == "no significant missing effect"
        return
    assert d.named == ["tyre_damping_rear"], d.steps
    assert d.added[0][1][0] == pytest.approx(tyre_c, rel=0.15)


def test_rigid_half_car_seed_001(tmp_path) -> None:
    """Seed 001's 2-DoF bounce-pitch car (no wheels: the suspension on the ground; configs/cars/
    bounce_pitch_2dof.yaml) dropped twice in each of two sessions, with body accelerometers front and
    rear and a pitch gyro: the generator's undamped frequencies are seed 001's 5.14 and 6.53 rad/s; heave
    and pitch identified within 2 % of the generator's damped poles (zeta within 10 %); no wheel-hop
    band (the model has no wheels); nothing named."""
    car_path = ROOT / "configs" / "cars" / "bounce_pitch_2dof.yaml"
    plant = half_plant(ms=2000.0, jp=2500.0, a=1.0, b=1.5, kf=30000.0, cf=3000.0, kr=30000.0, cr=3000.0)
    undamped = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(plant.m, plant.k)).real))
    assert undamped == pytest.approx([5.14, 6.53], abs=0.01)
    sessions = []
    for s in range(2):
        drops = [(1.0 + 8 * i, [0.0, 0.0, -0.2 - 0.05 * i, (0.06, -0.05)[i] * (1 + s)]) for i in range(2)]
        path = drop_session(plant, drops, tmp_path / f"r{s}.mcap", car_path, duration_s=17.0, seed=30 + s)
        sessions.append(read_session(path))
    car = load_car(car_path)
    measured = measure(sessions, car)
    assert measured.view.kind == "bounce_pitch" and measured.plan.hop_band_hz is None
    labels = {m.label: m for m in measured.modes}
    assert set(labels) == {"heave", "pitch"}
    for (fn, zeta), label in zip(plant.poles(), ("heave", "pitch"), strict=True):
        print(f"\n{label}: {labels[label].fn_hz:.4f} Hz z {labels[label].zeta:.4f} vs {fn:.4f} z {zeta:.4f}")
        assert labels[label].fn_hz == pytest.approx(fn, rel=0.02)
        assert labels[label].zeta == pytest.approx(zeta, rel=0.10)
    assert diagnose_modal(car, measured).verdict == "no significant missing effect"


def test_fsae_drops_and_hammer_pooled_worn_rear_dampers(gen, tmp_path) -> None:
    """The FSAE car with rear dampers at half their rate (worn, the commonest rig finding): a drop
    session and a hammer session of rig's own generator; the wheel-hop mode that both tests see is one
    mode pooled from drops and blows; the signed damper scale of the rear axle is named first and fitted
    within 10 % of 0.5."""
    car = load_car(CAR)
    truth = with_truth(car, [("damper_rate_rear", [0.5])])
    sessions = [
        read_session(imported_test(gen, truth, tmp_path / f"{test}{seed}.mcap", seed, test))
        for seed, test in ((1, "drop"), (3, "hammer"))
    ]
    measured = measure(sessions, car)
    assert any({"drop", "hammer"} <= set(m.sources) for m in measured.modes), measured.modes
    d = diagnose_modal(car, measured)
    print(f"\nworn rear dampers: {d.verdict}; {d.added}; chi2 {d.chi2_before:.1f} -> {d.chi2_after:.2f}")
    assert d.named[0] == "damper_rate_rear", d.steps
    assert d.added[0][1][0] == pytest.approx(0.5, rel=0.10)


def test_corrected_car_keeps_every_section_for_rig_track_and_rig_modes(gen, tmp_path, capsys) -> None:
    """``rig diagnose`` of a hammer test with 35 % more rear unsprung mass, against the FSAE car (which
    has the track model's vehicle, driveline and tires sections): car_corrected.yaml holds the fitted
    mass and every section of configs/cars/fsae.yaml in its order, and ``rig modes`` and ``rig track``
    run on it (the tyre file found from the output directory)."""
    car = load_car(CAR)
    value = 0.35 * car.rear.unsprung_kg
    session = imported_test(gen, with_truth(car, [("unsprung_mass_rear", [value])]), tmp_path / "h.mcap", 5)
    out = tmp_path / "out"
    assert main(["diagnose", str(session), "--model", str(CAR), "-o", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["named"][0] == "unsprung_mass_rear", result["steps"]
    corrected = out / "car_corrected.yaml"
    written, original = yaml.safe_load(corrected.read_text()), yaml.safe_load(CAR.read_text())
    assert [k for k in written if k in original] == list(original)
    for key in ("vehicle", "driveline"):
        assert written[key] == original[key]
    assert written["corners"]["rear"]["unsprung_kg"] == pytest.approx(car.rear.unsprung_kg + value, rel=0.15)
    assert main(["modes", str(corrected), "--json"]) == 0
    assert {m["name"] for m in json.loads(capsys.readouterr().out)["modes"]} >= {"heave", "pitch", "roll"}
    spec = yaml.safe_load((ROOT / "configs/manoeuvres/sine_steer.yaml").read_text())
    spec.update(duration_s=1.5, at_s=0.3, frequency_hz=1.0, cycles=1)
    manoeuvre = tmp_path / "sine.yaml"
    manoeuvre.write_text(yaml.safe_dump(spec))
    assert (
        main(["track", str(manoeuvre), "--car", str(corrected), "-o", str(tmp_path / "t"), "--no-plots"]) == 0
    )
    assert (tmp_path / "t" / "track_summary.json").stat().st_size > 0
