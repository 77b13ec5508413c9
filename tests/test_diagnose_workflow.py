"""Must-show of issue 7 on cars and effect sizes drawn at random from a seed (not the shipped examples):
each effect named first with >= 80 % of the excess gap removed and its parameter within 15 %; no false
positive without a hidden effect; two hidden effects both named; seed 000's pattern diagnosed."""

import dataclasses

import numpy as np
import pytest

from rig.diagnose.effects import with_truth
from rig.diagnose.fit import diagnose
from rig.diagnose.measure import frfs_from_signals
from rig.diagnose.synthetic import truth_signals
from rig.model import load_car

DURATION_S = 20.0


def random_car(seed: int):
    """A car near the FSAE or Champcar file with every mass, inertia, rate and damper scaled by 0.8-1.25."""
    rng = np.random.default_rng(seed)
    car = load_car("configs/cars/fsae.yaml" if seed % 2 else "configs/cars/champcar_street.yaml")

    def s():
        return float(rng.uniform(0.8, 1.25))

    for axle in ("front", "rear"):
        c = car.corner(axle)
        car = car.with_corner(
            axle,
            spring_n_per_m=c.spring_n_per_m * s(),
            damper_n_s_per_m=c.damper_n_s_per_m * s(),
            unsprung_kg=c.unsprung_kg * s(),
            tyre_k_n_per_m=c.tyre_k_n_per_m * s(),
        )
    arb = 40000.0 * s() if car.arb_front_n_m_per_rad == 0 else None
    return dataclasses.replace(
        car,
        name=f"random_{seed}",
        sprung_kg=car.sprung_kg * s(),
        pitch_inertia_kg_m2=car.pitch_inertia_kg_m2 * s(),
        roll_inertia_kg_m2=car.roll_inertia_kg_m2 * s(),
        arb_front_n_m_per_rad=arb if arb else car.arb_front_n_m_per_rad * s(),
        arb_rear_n_m_per_rad=0.8 * arb if arb else car.arb_rear_n_m_per_rad * s(),
    )


def hidden_value(name: str, car, rng) -> float:
    """A realistic effect size for ``name`` on ``car`` (sign and size at random)."""
    sign = rng.choice([-1.0, 1.0])
    axle = "front" if name.endswith("front") else "rear"
    if name.startswith("arb_"):
        nominal = getattr(car, f"arb_{axle}_n_m_per_rad")
        total = nominal + car.corner(axle).wheel_rate_n_per_m * car.track_m(axle) ** 2 / 2
        size = rng.uniform(0.15, 0.3) * total
        return float(size if size > 0.7 * nominal else sign * size)  # a bar cannot go below zero
    if name.startswith("heave_spring"):
        return float(car.corner(axle).wheel_rate_n_per_m * rng.uniform(0.3, 0.9))
    if name.startswith("wheel_rate"):
        return float(1.0 + sign * rng.uniform(0.12, 0.3))
    if name.startswith("unsprung"):
        return float(car.corner(axle).unsprung_kg * sign * rng.uniform(0.2, 0.4))
    if name.startswith("tyre_damping"):
        c = car.corner(axle)
        return float(2 * np.sqrt(c.tyre_k_n_per_m * c.unsprung_kg) * rng.uniform(0.04, 0.08))
    if name == "sensor_latency":
        return float(rng.integers(4, 13) * 1e-3)  # the daemon rounds latency to 1 ms physics steps
    if name == "acc_sprung_scale":
        return float(1.0 + sign * rng.uniform(0.06, 0.15))
    raise KeyError(name)


def sessions(truth, nominal, seed: int, kinds=("heave", "pitch", "roll")):
    out = []
    for i, kind in enumerate(kinds):
        # a roll input moves each wheelpan half as much as heave does: drive it twice as hard
        vel = 0.06 if kind == "roll" else 0.03
        sig, fs = truth_signals(
            truth, kind, duration_s=DURATION_S, seed=100 * seed + i, velocity_rms_m_per_s=vel
        )
        out.append(frfs_from_signals(kind, sig, fs, nominal))
    return out


@pytest.mark.parametrize(
    ("name", "seed"),
    [
        ("arb_front", 11),
        ("arb_rear", 12),
        ("heave_spring_front", 13),
        ("heave_spring_rear", 14),
        ("wheel_rate_rear", 15),
        ("unsprung_mass_front", 16),
        ("tyre_damping_rear", 17),
        ("sensor_latency", 18),
        ("acc_sprung_scale", 19),
    ],
)
def test_hidden_effect_named_fitted_and_gap_closed(name, seed):
    car = random_car(seed)
    value = hidden_value(name, car, np.random.default_rng(seed))
    # the latency effect has one delay per sensor family: here the accelerometers' alone
    values = [value, 0.0, 0.0, 0.0] if name == "sensor_latency" else [value]
    d = diagnose(car, sessions(with_truth(car, [(name, values)]), car, seed))
    assert d.named and d.named[0] == name, (d.named, value)
    assert d.excess_reduction >= 0.8, (d.gap_before, d.gap_after)
    fitted = d.final.added[0][1][0]
    ref = value - 1.0 if name.endswith(("wheel_rate_rear", "scale")) else value  # the size of the error
    est = fitted - 1.0 if name.endswith(("wheel_rate_rear", "scale")) else fitted
    assert abs(est - ref) <= 0.15 * abs(ref), (fitted, value)


@pytest.mark.parametrize("seed", [21, 22, 23])
def test_no_hidden_effect_no_false_positive(seed):
    car = random_car(seed)
    d = diagnose(car, sessions(car, car, seed))
    assert d.named == [], [(s.winner.effect, s.winner.delta_bic) for s in d.steps if s.winner]
    assert d.verdict == "no significant missing effect"


@pytest.mark.parametrize(
    ("pair", "seed"), [(("arb_front", "unsprung_mass_rear"), 31), (("arb_front", "heave_spring_rear"), 33)]
)
def test_two_hidden_effects_both_named(pair, seed):
    car = random_car(seed)
    rng = np.random.default_rng(seed)
    hidden = [(n, [hidden_value(n, car, rng)]) for n in pair]
    d = diagnose(car, sessions(with_truth(car, hidden), car, seed))
    assert set(d.named[:2]) == set(pair), d.named
    fitted = dict(d.final.added)
    for name, (v,) in hidden:
        assert abs(fitted[name][0] - v) <= 0.15 * abs(v)
    assert d.excess_reduction >= 0.8


def test_seed000_pattern_pitch_19_percent_high():
    """Seed 000's table: measured pitch about 19 % above the model and a split roll mode (10.48/11.90 Hz
    there, 10.88 in theory). Hidden here: a sprung pitch inertia error sized so the truth car's pitch pole is
    19 % above the nominal's, and chassis torsional compliance with k_t drawn in 300-600 N m/deg (a soft FSAE
    space frame; uncoupled, this car's front and rear halves would roll on their own axles at 10.45 and
    12.05 Hz, 15 % apart, so no k_t gives the seed's 13.5 % split). The diagnosis must name both and fit
    them within 15 %, and the corrected model must reproduce the measured table: the same circle fit (seed
    000's method) on its FRFs and on the measured ones agrees within 3 % per mode (1.3 lines of 0.25 Hz at
    the 11 Hz roll mode; measured: within 0.4 %), including both peaks of the split roll mode (here roll
    11.1 Hz and chassis twist 15.6 Hz)."""
    import scipy.optimize

    from rig.analysis.modal_id import circle_fit
    from rig.diagnose.fit import State, predictions
    from rig.model import build_model
    from rig.model.modal import modes

    car = random_car(41)
    k_t = float(np.random.default_rng(41).uniform(300.0, 600.0)) * 180.0 / np.pi  # N m/rad
    torsion = ("chassis_torsion", [1.0 / k_t])

    def poles(c, truth=True):
        return {m.name: m.wn_hz for m in modes(build_model(c, include_truth=truth))}

    def pitch_hz(scale):
        return poles(with_truth(car, [("pitch_inertia", [scale]), torsion]))["pitch"]

    nominal_poles = poles(car, truth=False)
    scale = scipy.optimize.brentq(lambda s: pitch_hz(s) - 1.19 * nominal_poles["pitch"], 0.6, 1.0)
    truth = with_truth(car, [("pitch_inertia", [scale]), torsion])
    d = diagnose(car, sessions(truth, car, 41))
    assert sorted(d.named) == ["chassis_torsion", "pitch_inertia"], d.named
    fitted = dict(d.final.added)
    assert abs(fitted["pitch_inertia"][0] - scale) <= 0.15 * abs(1.0 - scale), (fitted, scale)
    assert 1.0 / fitted["chassis_torsion"][0] == pytest.approx(k_t, rel=0.15), (fitted, k_t)
    # the corrected model's poles are the truth car's (heave, pitch, roll and the new twist mode)
    corrected_poles, truth_poles = poles(d.final.car, truth=False), poles(truth)
    for mode in ("heave", "pitch", "roll", "twist"):
        assert corrected_poles[mode] == pytest.approx(truth_poles[mode], rel=0.01), mode
    assert "twist" not in nominal_poles
    assert corrected_poles["pitch"] / nominal_poles["pitch"] == pytest.approx(1.19, abs=0.02)
    # like for like: the same circle fit on the model's FRFs and on the measured ones (seed 000's method)
    rows = {r.mode: (r, c) for r, c in zip(d.modal.nominal, d.modal.corrected, strict=True)}
    for mode in ("heave", "pitch", "roll"):
        nominal, corrected = rows[mode]
        measured = corrected.fn_measured_hz[0]
        assert abs(corrected.fn_model_fit_hz[0] - measured) <= 0.03 * measured, (mode, corrected)
    # seed 000's comparison: measured pitch about 19 % above the nominal model
    nominal, _ = rows["pitch"]
    assert nominal.fn_measured_hz[0] / nominal.fn_model_fit_hz[0] == pytest.approx(1.19, abs=0.04)
    # the split roll mode: every peak of the roll session's roll FRF, circle-fitted
    k = [m.name for m in d.meas].index("roll")
    m = d.meas[k]
    i = m.names.index("roll")

    def roll_fits(h):
        spec = m.specs[i]
        kw = {"output_order": spec.shown_output_order, "input_order": spec.shown_input_order}
        fits = circle_fit(
            m.f_hz, h, band_hz=(5.0, 20.0), valid=m.coherence[i] >= 0.8, prominence_rel=0.02, **kw
        )
        return [c.fn_hz for c in fits]

    measured = roll_fits(m.h[i])
    assert len(measured) == 2 and measured[0] == pytest.approx(truth_poles["roll"], rel=0.03), measured
    assert measured[1] == pytest.approx(truth_poles["twist"], rel=0.03), measured
    assert len(roll_fits(predictions(State(car), d.meas)[k][i])) == 1
    np.testing.assert_allclose(roll_fits(predictions(d.final, d.meas)[k][i]), measured, rtol=0.03)
