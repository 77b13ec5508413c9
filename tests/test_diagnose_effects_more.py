"""Issue 7 Must-show for the bump stop, tyre lift-off, sprung pitch/roll inertia and aero ride-height
sensitivity effects: hidden in random cars (tests/test_diagnose_workflow.random_car, seeds the examples do not
use) at sizes drawn from a seed, recorded with sensor noise; the right effect is named first, >= 80 % of
the excess gap over the noise floor is removed and the parameters are within 15 %. The aero effect is only
identifiable with static aero load in the plan: without it the diagnosis must say so. No false positive
in null sessions that carry the signatures' data (amplitudes, aero load)."""

import dataclasses

import numpy as np
import pytest
from scipy import signal, stats
from test_diagnose_workflow import random_car, sessions

from rig.analysis.frf import estimate_frf
from rig.analysis.synth import excitation
from rig.diagnose.effects import EFFECTS, with_truth
from rig.diagnose.fit import diagnose, law_input, realise
from rig.diagnose.measure import DIAGNOSE_FRF, frfs_from_signals, input_frf, load_floor
from rig.diagnose.synthetic import aero_ramp, truth_signals
from rig.model import build_model, car_from_dict, car_to_dict, load_car
from rig.model.library import axle_actuators
from rig.model.simulate import simulate

DURATION_S = 20.0


def drive_for(car, kind: str, role: str, target: float, *, probe=0.05) -> float:
    """Wheelpan velocity RMS that gives the nominal (linear) car ``target`` RMS on ``role``: an engineer
    sets a high-amplitude test to reach a travel or load level."""
    sig, _ = truth_signals(car, kind, duration_s=DURATION_S, seed=1, velocity_rms_m_per_s=probe)
    return probe * target / float(np.std(sig[role]))


def amplitude_sessions(truth, nominal, seed, high_m_per_s):
    out = []
    for i, (kind, vel) in enumerate((("heave", 0.02), ("heave", high_m_per_s), ("pitch", 0.05))):
        sig, fs = truth_signals(
            truth, kind, duration_s=DURATION_S, seed=100 * seed + i, velocity_rms_m_per_s=vel
        )
        out.append(frfs_from_signals(f"{kind}_{vel:.3f}", sig, fs, nominal))
    return out


def aero_load(car, total_n: float) -> dict[str, float]:
    """A static downforce ``total_n`` split 45 % front / 55 % rear over the car's actuators."""
    out = {}
    for axle, share in (("front", 0.45), ("rear", 0.55)):
        acts = axle_actuators(car, axle)
        out.update(dict.fromkeys(acts, share * total_n / len(acts)))
    return out


def aero_sessions(truth, nominal, seed, load):
    """Heave and pitch under the static aero load, roll without (rig test plans hold the load per test)."""
    out = []
    for i, (kind, vel, aero) in enumerate(
        (("heave", 0.03, load), ("pitch", 0.03, load), ("roll", 0.06, None))
    ):
        sig, fs = truth_signals(
            truth, kind, duration_s=DURATION_S, seed=100 * seed + i, velocity_rms_m_per_s=vel, aero_n=aero
        )
        out.append(frfs_from_signals(kind, sig, fs, nominal))
    return out


def assert_found(d, name, hidden):
    assert d.named and d.named[0] == name, (d.named, hidden)
    assert d.excess_reduction >= 0.8, (d.excess_reduction, d.gap_before, d.gap_after)
    fitted = dict(d.final.added)[name]
    for f, v in zip(fitted, hidden, strict=True):
        assert abs(f - v) <= 0.15 * abs(v), (fitted, hidden)


# ----------------------------------------------------------------------------------------- references


def test_input_frf_equals_the_welch_estimator():
    """The fit's fast H1 of a force signal (segment spectra cached) equals rig.analysis.frf.estimate_frf."""
    car = random_car(131)
    sig, fs = truth_signals(car, "heave", duration_s=DURATION_S, seed=3, velocity_rms_m_per_s=0.05)
    meas = frfs_from_signals("heave", sig, fs, car)
    force = 5e4 * np.maximum(sig["damper_fl"] - 0.5 * np.std(sig["damper_fl"]), 0.0)
    est = estimate_frf(sig[meas.reference][None], force[None], fs, options=DIAGNOSE_FRF)
    ref = est.h1[0, 0, np.searchsorted(est.f_hz, meas.f_hz - 1e-9)]
    assert np.max(np.abs(input_frf(meas, force) - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_pot_fed_bump_stop_matches_gaussian_closed_form():
    """A bump stop ``F = k max(x - g, 0)`` enters the fit as its own law on the recorded damper travel: on a
    Gaussian travel (a wheelpan of band-limited noise, 0.5-20 Hz, 2000 s at 200 Hz, the pot recording
    0.3 x it) its mean force is ``k (s phi(g/s) - g Q(g/s))`` and its H1 against the wheelpan, over the
    travel's, is the equivalent rate ``k Q(g/s)`` (Price's theorem). At ``g = s / 2`` the mean's sampling
    error is about 0.7 % (78000 independent samples), so both are held to 3 %."""
    car = load_car("configs/cars/fsae.yaml")
    fs, n = 200.0, 400_000
    spec = np.fft.rfft(np.random.default_rng(6).standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    spec[(f < 0.5) | (f > 20.0)] = 0.0
    road = np.fft.irfft(spec, n)
    s_x, k = 0.002, 8e4
    gap = 0.5 * s_x
    road *= s_x / 0.3 / np.std(road)
    sig = {f"wheelpan_{c}": road for c in ("fl", "fr", "rl", "rr")} | {"damper_fl": 0.3 * road}
    meas = frfs_from_signals("gauss", sig, fs, car)
    state = realise(car, [("bump_stop_front", [gap, k])])
    stop = next(e for e in meas.model(state.car).nonlinear if e.corner == "fl")
    weight, mean, _ = law_input(stop, meas, (1.0, 0.0))
    z = gap / s_x
    assert mean == pytest.approx(k * (s_x * stats.norm.pdf(z) - gap * stats.norm.sf(z)), rel=0.03)
    band = (meas.f_hz > 1.0) & (meas.f_hz < 15.0)
    ratio = (weight / input_frf(meas, sig["damper_fl"]))[band]
    assert np.median(ratio.real) == pytest.approx(k * stats.norm.sf(z), rel=0.03)
    assert abs(np.median(ratio.imag)) <= 0.01 * k * stats.norm.sf(z)  # a static law: no phase lag


def test_unloaded_fraction_sees_a_floor_not_a_tail():
    rng = np.random.default_rng(9)
    smooth = 700.0 + 250.0 * rng.standard_normal(40_000)  # a linear car: crosses zero smoothly
    clipped = np.maximum(700.0 + 450.0 * rng.standard_normal(40_000), 0.0) + 4.0 * rng.standard_normal(40_000)
    assert abs(load_floor(smooth)[0]) < 0.002
    assert load_floor(clipped)[0] == pytest.approx(stats.norm.cdf(-700 / 450), abs=0.01)


def test_load_floor_under_a_loggers_anti_alias_filter():
    """A band-limited contact load (0-8 Hz) clipped at zero (in the air 6.4 % of the time), recorded through a
    4-pole Butterworth anti-alias filter at 50 Hz (200 Hz logger): the filter rings down to about -40 N at
    each lift-off and landing, so the floor is not the record's minimum; it is still found, near 0 N, with
    most of the time in the air piled on it (the minimum-based band saw none)."""
    rng = np.random.default_rng(10)
    fs, n = 200.0, 60_000
    g = signal.lfilter(*signal.butter(4, 8.0, fs=fs), rng.standard_normal(n))
    load = np.maximum(700.0 + 450.0 * g / np.std(g), 0.0)
    rec = signal.lfilter(*signal.butter(4, 50.0, fs=fs), load) + 4.0 * rng.standard_normal(n)
    assert rec.min() < -30.0
    fraction, level = load_floor(rec)
    assert fraction >= 0.5 * np.mean(load <= 0.0) and abs(level) <= 0.03 * 700.0


def test_aero_element_settles_on_its_linearisation():
    """The bilinear aero element (force from the actuator input times the ride height, stepped in the time
    domain) settles under a ramped static downforce where its linearisation at that downforce (a spring
    -s F0 on the axle's ride height) puts the static solution."""
    car = load_car("configs/cars/fsae.yaml")
    load = aero_load(car, 1500.0)
    f_front = sum(load[a] for a in axle_actuators(car, "front"))
    spec = {"type": "aero_ride_height", "axle": "front", "sensitivity_per_m": 25.0}
    truth = car_from_dict(car_to_dict(dataclasses.replace(car, elements=(spec,))))
    model = build_model(truth)
    n = 2000
    lead, ramp = aero_ramp(n, 0.001)
    u = np.zeros((len(model.input_names), lead + n))
    for a, f in load.items():
        u[model.input_index(f"f_{a}")] = f * ramp
    y = simulate(model, u, 0.001)
    lin = build_model(
        dataclasses.replace(car, elements=({**spec, "linear_downforce_n": f_front},)), "full7"
    ).linearised()
    q = np.linalg.solve(lin.K, lin.B @ lin.static_inputs(load))
    for dof in ("z_s", "theta_p"):
        i = model.dof_names.index(dof)
        assert y[model.output_index(dof), -1] == pytest.approx(q[i], rel=1e-4)
    nominal = np.linalg.solve(build_model(car).K, build_model(car).B @ lin.static_inputs(load))
    assert abs(q[0] - nominal[0]) > 0.1 * abs(nominal[0])  # the sensitivity matters at this load


@pytest.mark.parametrize("name", ["bump_stop_rear", "tyre_liftoff_front", "aero_ride_height_rear"])
def test_nonlinear_truth_and_corrected_forms_agree(name):
    """The hidden (truth) and corrected-car forms of each new non-linear effect survive YAML validation and
    give the same time-domain response (large heave input under aero load)."""
    car = load_car("configs/cars/fsae.yaml")
    values = [p.start + 0.3 * (p.hi - p.start) for p in EFFECTS[name].params(car)]
    truth = build_model(car_from_dict(car_to_dict(with_truth(car, [(name, values)]))), include_truth=True)
    corrected = build_model(car_from_dict(car_to_dict(EFFECTS[name].apply(car, values))))
    assert len(truth.nonlinear) == len(corrected.nonlinear) > 0
    exc = excitation("heave", 3000, 0.001, car=car, seed=2, velocity_rms_m_per_s=0.3)
    u = np.zeros((len(truth.input_names), 3000))
    for i, nm in enumerate(truth.input_names):
        u[i] = exc.get(nm, aero_load(car, 1500.0).get(nm[2:], 0.0))
    y_t, y_c = simulate(truth, u, 0.001), simulate(corrected, u, 0.001)
    assert np.allclose(y_t, y_c, rtol=1e-9, atol=1e-9 * np.max(np.abs(y_t)))
    assert not np.allclose(y_t, simulate(build_model(car), u, 0.001), rtol=1e-3)


# ---------------------------------------------------------------------------------------- must-show


@pytest.mark.parametrize(("axle", "seed"), [("front", 141), ("rear", 142)])
def test_bump_stop_named_and_fitted(axle, seed):
    """Gap 1.5-3 mm from static and rate 1-3 x the spring (at the damper); the high-amplitude heave test is
    driven to 2.5 mm RMS damper travel on the nominal car, the others stay off the stop."""
    car = random_car(seed)
    rng = np.random.default_rng(seed)
    hidden = [
        float(rng.uniform(0.0015, 0.003)),
        float(rng.uniform(1.0, 3.0) * car.corner(axle).spring_n_per_m),
    ]
    corner = "fl" if axle == "front" else "rl"
    high = drive_for(car, "heave", f"damper_{corner}", 0.0025)
    d = diagnose(car, amplitude_sessions(with_truth(car, [(f"bump_stop_{axle}", hidden)]), car, seed, high))
    assert any(a.amplitude_dependent for a in d.amplitude)
    assert_found(d, f"bump_stop_{axle}", hidden)


def test_tyre_liftoff_named_and_fitted():
    """Contact preload 60-90 % of the static corner load; the high-amplitude heave test is driven to a
    contact-load RMS of 0.6 x static on the nominal car (a wheel-hop test at the edge of lift-off)."""
    seed, name = 151, "tyre_liftoff_rear"
    car = random_car(seed)
    hidden = [float(np.random.default_rng(seed).uniform(0.6, 0.9))]
    static = build_model(car).static_corner_loads_n()["rl"]
    high = drive_for(car, "heave", "load_rl", 0.6 * static)
    meas = amplitude_sessions(with_truth(car, [(name, hidden)]), car, seed, high)
    assert meas[1].unloaded["rl"] > 0.02 and max(meas[0].unloaded.values()) < 0.005  # clipped only when high
    # the load cell sits on the floor the preload leaves (noise 4 N)
    assert np.min(meas[1].signals["load_rl"]) == pytest.approx((1 - hidden[0]) * static, abs=20.0)
    d = diagnose(car, meas)
    assert_found(d, name, hidden)
    # the corrected car's lift-off element itself, re-simulated on the recorded wheelpans, closes the gap
    high_nominal, high_corrected = d.resimulated.nominal[1].gap, d.resimulated.corrected[1].gap
    assert high_corrected.excess_db <= 0.25 * high_nominal.excess_db, (high_nominal, high_corrected)


@pytest.mark.parametrize(("dof", "seed"), [("pitch", 161), ("roll", 162)])
def test_inertia_error_named_and_fitted(dof, seed):
    car = random_car(seed)
    rng = np.random.default_rng(seed)
    hidden = [float(1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.12, 0.3))]
    d = diagnose(car, sessions(with_truth(car, [(f"{dof}_inertia", hidden)]), car, seed))
    name = f"{dof}_inertia"
    assert d.named and d.named[0] == name, d.named
    assert d.excess_reduction >= 0.8
    fitted = dict(d.final.added)[name][0]
    assert abs((fitted - 1.0) - (hidden[0] - 1.0)) <= 0.15 * abs(hidden[0] - 1.0), (fitted, hidden)


@pytest.mark.parametrize(("axle", "seed"), [("front", 171), ("rear", 172)])
def test_aero_ride_height_named_and_fitted_only_with_aero_load(axle, seed):
    """Sensitivity 10-30 %/(10 mm) either sign, static downforce 0.6-1.0 x the sprung weight."""
    car = random_car(seed)
    rng = np.random.default_rng(seed)
    hidden = [float(rng.choice([-1.0, 1.0]) * rng.uniform(10.0, 30.0))]
    load = aero_load(car, float(rng.uniform(0.6, 1.0)) * car.sprung_kg * 9.81)
    name = f"aero_ride_height_{axle}"
    truth = with_truth(car, [(name, hidden)])
    assert_found(diagnose(car, aero_sessions(truth, car, seed, load)), name, hidden)
    # the same car tested without aero load: nothing to see, and the diagnosis says why
    d = diagnose(car, aero_sessions(truth, car, seed, None))
    assert d.named == []
    assert "static aero load" in d.not_tested[name]


@pytest.mark.parametrize("seed", [181, 182])
def test_no_false_positive_with_aero_load_and_amplitudes(seed):
    """Null cars tested under aero load and at two amplitudes: the signatures' data are there (aero
    load, a high-amplitude session), so the new candidates are in play, and none is named."""
    car = random_car(seed)
    load = aero_load(car, 0.8 * car.sprung_kg * 9.81)
    meas = aero_sessions(car, car, seed, load) + amplitude_sessions(car, car, seed, 0.1)[1:2]
    d = diagnose(car, meas)
    assert d.named == [], [(s.winner.effect, s.winner.delta_bic) for s in d.steps if s.winner]
    assert "aero_ride_height_front" not in d.not_tested
