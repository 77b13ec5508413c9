"""Issue 15 on rig's own synthetic sessions (cars and sizes drawn from seeds, sensor noise on every channel;
the independent 7-DoF, half-car and quarter-car truth simulator runs in scripts/diagnose_battery.py):

- round trip: the nominal car carrying the hidden effects at their hidden values (the answer), written as
  car_corrected.yaml and loaded back, names nothing more, for every effect of the library (in groups that
  share the sessions their signatures need); and the whole path once (hide a digressive damper, diagnose,
  write, diagnose against the written car);
- every model kind (quarter car, half car on two wheelpans, roll plane) with the effects that do not apply
  left out with the reason;
- a delay on every channel family, a damper with less bump than rebound damping, a worn and a stiffer
  damper, tyre damping of a few hundred N s/m, two effects at once (with a warp test), and a cause the
  library does not hold.
"""

import dataclasses

import numpy as np
import pytest
from test_diagnose_effects_more import aero_load, drive_for
from test_diagnose_workflow import random_car

from rig.analysis.synth import excitation
from rig.diagnose.effects import EFFECTS, with_truth
from rig.diagnose.fit import diagnose, realise, visible
from rig.diagnose.measure import frfs_from_signals
from rig.diagnose.report import corrected_car, write_outputs
from rig.diagnose.synthetic import truth_signals
from rig.model import build_model, load_car, save_car

DURATION_S = 16.0
STANDARD = (("heave", 0.03), ("pitch", 0.03), ("roll", 0.06))


def warp_inputs(car, seed: int, velocity_rms_m_per_s: float = 0.05) -> dict[str, np.ndarray]:
    """A warp (diagonal) input at the physics step: fl and rr up while fr and rl go down."""
    base = excitation(
        "fl", round(DURATION_S / 0.001), 0.001, car=car, seed=seed, velocity_rms_m_per_s=velocity_rms_m_per_s
    )
    sign = {"fl": 1.0, "fr": -1.0, "rl": -1.0, "rr": 1.0}
    return {f"{q}_{c}": sign[c] * base[f"{q}_fl"] for q in ("zr", "vr") for c in sign}


def sessions(truth, nominal, seed, plan=STANDARD, **kw):
    out = []
    for i, (kind, vel, *extra) in enumerate(plan):
        opts = {"aero_n": extra[0]} if extra else {}
        if kind == "warp":
            opts["inputs"] = warp_inputs(nominal, 100 * seed + i)
        sig, fs = truth_signals(
            truth, kind, duration_s=DURATION_S, seed=100 * seed + i, velocity_rms_m_per_s=vel, **opts, **kw
        )
        out.append(frfs_from_signals(f"{kind}_{i}", sig, fs, nominal))
    return out


def written(car, tmp_path, name="car_corrected.yaml"):
    """The car through save_car / load_car (what a user's next run reads)."""
    save_car(car, tmp_path / name)
    return load_car(tmp_path / name)


# ------------------------------------------------------------------------------------------- round trip


def _amplitudes(car):
    return (("heave", 0.015), ("heave", 0.05), ("pitch", 0.03))


def _stops(car):
    return (("heave", 0.02), ("heave", drive_for(car, "heave", "damper_fl", 0.0025)), ("pitch", 0.05))


def _liftoff(car):
    static = build_model(car).static_corner_loads_n()["rl"]
    return (("heave", 0.02), ("heave", drive_for(car, "heave", "load_rl", 0.6 * static)))


def _aero(car):
    load = aero_load(car, 0.8 * car.sprung_kg * 9.81)
    return (("heave", 0.03, load), ("pitch", 0.03, load), ("roll", 0.06))


def _sizes(car, names):
    """Hidden values: each parameter 30 % of the way from its start to its upper bound, but for a few a
    race engineer would recognise: latency 4, 2, 3 and 6 ms (whole physics steps), 40 N of friction, a
    damper 0.3 c0 softer in bump and 0.45 c0 stiffer in rebound, a tyre that lifts off at 80 % of its static
    load."""
    c0 = {a: car.corner(a).damper_n_s_per_m for a in ("front", "rear")}
    fixed = {
        "sensor_latency": [0.004, 0.002, 0.003, 0.006],
        **{f"friction_{a}": [40.0] for a in c0},
        **{f"damper_asymmetry_{a}": [-0.3 * c, 0.45 * c] for a, c in c0.items()},
        **{f"tyre_liftoff_{a}": [0.8] for a in c0},
    }
    return [
        (name, fixed.get(name) or [p.start + 0.3 * (p.hi - p.start) for p in EFFECTS[name].params(car)])
        for name in names
    ]


# a truth car's roll inertia error (an inertia element) and its chassis halves (split from the car file's
# inertia) are another car than the corrected one (the halves split from the corrected inertia): not together
ROUND_TRIP_GROUPS = {
    "body": (
        ("arb_front", "arb_rear", "heave_spring_front", "heave_spring_rear", "wheel_rate_front",
         "wheel_rate_rear", "damper_rate_front", "damper_rate_rear", "pitch_inertia", "roll_inertia"),
        lambda car: STANDARD,
    ),
    "wheels_sensors": (
        ("tyre_damping_front", "tyre_damping_rear", "unsprung_mass_front", "unsprung_mass_rear",
         "tyre_rate_front", "tyre_rate_rear", "chassis_torsion", "sensor_latency", "acc_sprung_scale"),
        lambda car: STANDARD,
    ),
    "friction_digressive": (
        ("friction_front", "friction_rear", "digressive_damper_front", "digressive_damper_rear"), _amplitudes
    ),
    "asymmetry_stops": (
        ("damper_asymmetry_front", "damper_asymmetry_rear", "bump_stop_front", "bump_stop_rear"), _stops
    ),
    "aero": (("aero_ride_height_front", "aero_ride_height_rear"), _aero),
    "liftoff": (("tyre_liftoff_front", "tyre_liftoff_rear"), _liftoff),
}  # fmt: skip


def test_round_trip_groups_cover_the_library():
    assert sorted(n for names, _ in ROUND_TRIP_GROUPS.values() for n in names) == sorted(EFFECTS)


@pytest.mark.parametrize("group", list(ROUND_TRIP_GROUPS))
def test_round_trip_names_nothing_more(group, tmp_path):
    """The truth's effects added to the nominal car at their hidden values (non-linear ones as elements,
    sensor ones in truth.sensors), written and read back: diagnosing the same sessions against it names
    nothing, and its residual shows no unexplained band."""
    names, plan = ROUND_TRIP_GROUPS[group]
    car = random_car(301 + sorted(ROUND_TRIP_GROUPS).index(group))
    hidden = _sizes(car, names)
    meas = sessions(with_truth(car, hidden), car, 77, plan(car))
    corrected = written(corrected_car(realise(car, hidden)), tmp_path)
    d = diagnose(corrected, meas)
    assert d.named == [], (d.verdict, [(s.winner.effect, s.winner.delta_bic) for s in d.steps if s.winner])
    assert d.verdict == "no significant missing effect", d.verdict


def test_digressive_damper_round_trip_through_the_written_car(tmp_path):
    """Issue 15's failure: a digressive damper hidden, diagnosed, car_corrected.yaml written; diagnosing the
    same sessions against that file names nothing more and its time-domain check stays finite (it raised
    ValueError: array must not contain infs or NaNs)."""
    car = random_car(311)
    meas = sessions(with_truth(car, [("digressive_damper_rear", [0.015, 0.35])]), car, 311, _amplitudes(car))
    first = diagnose(car, meas)
    assert first.named[:1] == ["digressive_damper_rear"], first.verdict
    write_outputs(first, tmp_path, plots=False)
    again = diagnose(load_car(tmp_path / "car_corrected.yaml"), meas)
    assert again.named == [], again.verdict
    for sg in again.resimulated.corrected:
        assert np.isfinite(sg.gap.gap_db) and sg.gap.excess_db <= 0.15, sg


# ---------------------------------------------------------------------------------------- model kinds


def test_quarter_car_rig():
    """One wheelpan under a quarter-car file (seed 002's passenger quarter car): the quarter model, a
    softer spring named as the wheel rate; effects of a full car left out with the reason."""
    car = load_car("configs/cars/passenger_quarter.yaml")
    truth = with_truth(car, [("wheel_rate_front", [0.85])])
    meas = sessions(truth, car, 321, (("heave", 0.05), ("heave", 0.1)), model_kind="quarter", corners=("fl",))
    assert {m.kind for m in meas} == {"quarter"} and "sprung_fl" in meas[0].names
    d = diagnose(car, meas)
    assert d.named[:1] == ["wheel_rate_front"], d.verdict
    assert abs(d.final.added[0][1][0] - 0.85) <= 0.02
    assert "not part of a quarter model" in d.not_tested["arb_front"]
    assert "holds no rear corner" in d.not_tested["damper_rate_rear"]
    assert "not part of a quarter model" in d.not_tested["heave_spring_front"]


def test_half_car_on_two_wheelpans():
    """A left-right symmetric car on a front and a rear wheelpan (the fl and rl channels recorded): the
    bounce-pitch model with tied wheels, a worn rear damper (0.6 x) found as such; roll effects left out."""
    car = random_car(331)
    truth = with_truth(car, [("damper_rate_rear", [0.6])])
    meas = sessions(truth, car, 331, (("heave", 0.03), ("pitch", 0.03)), corners=("fl", "rl"))
    assert {m.kind for m in meas} == {"bounce_pitch"}
    assert not any("_fr" in n or "_rr" in n for n in meas[0].names)
    d = diagnose(car, meas)
    assert d.named[:1] == ["damper_rate_rear"], d.verdict
    assert abs(d.final.added[0][1][0] - 0.6) <= 0.05
    assert "not part of a bounce_pitch model" in d.not_tested["arb_front"]


def test_roll_plane_rig():
    """A roll-plane rig (a left and a right wheelpan, front and rear of a side tied): the roll model, a
    front anti-roll bar error found."""
    car = random_car(341)
    value = 0.25 * car.arb_front_n_m_per_rad
    truth = with_truth(car, [("arb_front", [value])])
    meas = sessions(
        truth, car, 341, (("roll", 0.06), ("heave", 0.03)), model_kind="roll4", corners=("fl", "fr")
    )
    assert {m.kind for m in meas} == {"roll4"}
    d = diagnose(car, meas)
    assert d.named and d.named[0].startswith("arb_"), d.verdict
    assert "not part of a roll4 model" in d.not_tested["pitch_inertia"]


def test_kind_the_car_file_does_not_support_is_one_line_error():
    """A half-car rig's sessions against a car file that allows only the roll-plane model."""
    from rig.errors import ConfigError

    car = random_car(351)
    sig, fs = truth_signals(car, "heave", duration_s=4.0, seed=1, corners=("fl", "rl"))
    with pytest.raises(ConfigError, match=r"supports roll4; .* at fl, rl need bounce_pitch or full7") as err:
        frfs_from_signals("half", sig, fs, dataclasses.replace(car, kinds=("roll4",)))
    assert "\n" not in str(err.value)


# ------------------------------------------------------------------------------------- what the issue saw


def test_delay_on_every_channel_is_latency_alone():
    """Accelerometers 4 ms, pots 2 ms, load cells 3 ms, gyros 6 ms (whole physics steps): one effect,
    sensor_latency, each delay within 0.3 ms, and no spurious wheel rate."""
    car = random_car(361)
    hidden = [0.004, 0.002, 0.003, 0.006]
    d = diagnose(car, sessions(with_truth(car, [("sensor_latency", hidden)]), car, 361))
    assert d.named == ["sensor_latency"], d.verdict
    np.testing.assert_allclose(d.final.added[0][1], hidden, atol=3e-4)


def test_less_bump_than_rebound_damping():
    """A rear damper at 0.6 c0 in bump and 1.4 c0 in rebound (mean c0: the FRFs alone see nothing; the
    mean damper travel jacks down): the asymmetry named with both coefficients within 15 % of 0.4 c0."""
    car = random_car(371)
    c0 = car.rear.damper_n_s_per_m
    hidden = [-0.4 * c0, 0.4 * c0]
    d = diagnose(car, sessions(with_truth(car, [("damper_asymmetry_rear", hidden)]), car, 371))
    assert d.named[:1] == ["damper_asymmetry_rear"], d.verdict
    for f, v in zip(d.final.added[0][1], hidden, strict=True):
        assert abs(f - v) <= 0.15 * abs(v), (d.final.added, hidden)


@pytest.mark.parametrize(("scale", "seed"), [(0.6, 381), (1.4, 382)])
def test_worn_and_stiffer_damper_found_as_damper(scale, seed):
    car = random_car(seed)
    d = diagnose(car, sessions(with_truth(car, [("damper_rate_front", [scale])]), car, seed))
    assert d.named == ["damper_rate_front"], d.verdict
    assert abs(d.final.added[0][1][0] - scale) <= 0.03


def test_tyre_damping_of_a_few_hundred_n_s_per_m():
    """300 N s/m more tyre damping per rear tyre on the FSAE car (about 12 % of the wheel hop's critical
    damping): named, within 15 %, no excess left."""
    car = load_car("configs/cars/fsae.yaml")
    d = diagnose(car, sessions(with_truth(car, [("tyre_damping_rear", [300.0])]), car, 391))
    assert d.named == ["tyre_damping_rear"], d.verdict
    assert abs(d.final.added[0][1][0] - 300.0) <= 45.0
    assert d.gap_after.excess_db <= 0.05, d.gap_after


def test_two_effects_at_once_with_a_warp_test():
    """A 20 % stiffer front wheel rate and a front heave spring of 60 % of the wheel rate, heave, pitch,
    roll and warp sessions jointly. A wheel rate ``dk`` per corner is exactly a heave spring ``2 dk`` plus a
    roll stiffness ``dk t^2 / 2`` on that axle (for every input: the same stiffness matrix), so no rig
    session tells "wheel rate + heave spring" from "bigger heave spring + stiffer bar". The diagnosis must
    name two effects that give the truth's axle heave and roll stiffness (within 5 %), not one bigger heave
    spring, and say that the alternative fits as well."""
    car = random_car(401)
    kw, t = car.front.wheel_rate_n_per_m, car.track_front_m
    hidden = [("wheel_rate_front", [1.2]), ("heave_spring_front", [0.6 * kw])]
    plan = (*STANDARD, ("warp", 0.05))
    d = diagnose(car, sessions(with_truth(car, hidden), car, 401, plan))
    assert len(d.named) == 2 and "heave_spring_front" in d.named, d.verdict
    fitted = dict(d.final.added)
    heave = fitted["heave_spring_front"][0] + 2 * kw * (fitted.get("wheel_rate_front", [1.0])[0] - 1.0)
    roll = fitted.get("arb_front", [0.0])[0] + kw * t**2 / 2 * (
        fitted.get("wheel_rate_front", [1.0])[0] - 1.0
    )
    assert heave == pytest.approx(0.6 * kw + 2 * 0.2 * kw, rel=0.05)
    assert roll == pytest.approx(0.2 * kw * t**2 / 2, rel=0.05)
    assert d.verdict.startswith("missing effect(s): ") and "cannot tell them apart" in d.verdict, d.verdict
    assert "arb_front" in d.verdict and "wheel_rate_front" in d.verdict
    assert all(visible(d.base, d.final.added, e.effect, d.meas) for e in d.final_effects)


def test_cause_outside_the_library_is_an_approximation():
    """One corner's spring 50 % stiffer (the library's effects are per axle): the verdict must not claim a
    clean find; it calls the named effects an approximation or says nothing explains the residual, and
    says where the residual is."""
    car = random_car(411)
    rate = 0.5 * car.rear.wheel_rate_n_per_m
    truth = dataclasses.replace(
        car,
        truth={"elements": [{"type": "wheel_rate", "name": "rl_only", "corner": "rl", "rate_n_per_m": rate}]},
    )
    d = diagnose(car, sessions(truth, car, 411, (*STANDARD, ("warp", 0.05))))
    assert d.verdict.startswith(("best approximation:", "no effect of the library explains")), d.verdict
    assert d.unexplained and "unexplained residual at" in d.verdict
