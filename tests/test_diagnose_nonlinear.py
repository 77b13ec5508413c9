"""Non-linear effects (issue 7 Must-show, issue 15 item 8): friction and a digressive damper hidden in the
truth car, recorded at two heave amplitudes (their signature: damping that changes with amplitude); the
diagnosis must flag the amplitude dependence, name the effect first, remove >= 80 % of the excess gap and
fit the parameters within 15 %. The fit is on FRFs with each non-linear element's own force law evaluated
on the recorded damper travel and velocity as one more input (rig.diagnose.fit.session_model); the truth
car is simulated with the non-linear element itself (rig.model Stepper, 1 kHz). With their hidden values,
the effects must leave no gap over the noise floor (a statistical linearisation at each session's RMS
velocity left 0.8-1.5 dB, issue 15)."""

import numpy as np
import pytest
from test_diagnose_workflow import random_car

from rig.diagnose.effects import with_truth
from rig.diagnose.fit import State, diagnose, realise, resimulated_gaps, session_gaps
from rig.diagnose.measure import frfs_from_signals
from rig.diagnose.synthetic import truth_signals


def amplitude_sessions(truth, nominal, seed):
    out = []
    for i, (kind, vel) in enumerate((("heave", 0.015), ("heave", 0.045), ("pitch", 0.03))):
        sig, fs = truth_signals(truth, kind, duration_s=20.0, seed=100 * seed + i, velocity_rms_m_per_s=vel)
        out.append(frfs_from_signals(f"{kind}_{vel}", sig, fs, nominal))
    return out


@pytest.mark.parametrize(
    ("name", "values", "seed"),
    [("friction_rear", [30.0], 57), ("digressive_damper_front", [0.012, 0.35], 58)],
)
def test_true_nonlinear_values_leave_no_gap(name, values, seed):
    """The nominal car plus the hidden effect at its hidden values (the answer, not a fit) predicts every
    session at the noise floor: excess gap <= 0.1 dB and chi2 per residual <= 1.1 in each session, where the
    nominal car leaves >= 0.3 dB in some session. In the time domain too: the same car re-simulated on the
    recorded wheelpans at 0.5 ms leaves <= 0.15 dB of excess (issue 15: 0.03 dB at 0.5 ms)."""
    car = random_car(seed)
    meas = amplitude_sessions(with_truth(car, [(name, values)]), car, seed)
    nominal = session_gaps(State(car), meas)
    exact = realise(car, [(name, values)])
    assert max(g.excess_db for g in nominal) >= 0.3, nominal
    for g in session_gaps(exact, meas):
        assert g.excess_db <= 0.1 and g.chi2 / g.n <= 1.1, g
    for sg in resimulated_gaps(exact.car, meas[:2]):
        assert sg.gap.excess_db <= 0.15, sg


@pytest.mark.parametrize(("name", "seed"), [("friction_front", 51), ("digressive_damper_rear", 53)])
def test_nonlinear_effect_named_and_fitted(name, seed):
    car = random_car(seed)
    rng = np.random.default_rng(seed)
    if name.startswith("friction"):
        values = [float(rng.uniform(15.0, 40.0))]
    else:
        values = [float(rng.uniform(0.01, 0.02)), float(rng.uniform(0.25, 0.5))]
    d = diagnose(car, amplitude_sessions(with_truth(car, [(name, values)]), car, seed))
    assert any(a.amplitude_dependent for a in d.amplitude)
    assert d.named and d.named[0] == name, d.named
    assert d.excess_reduction >= 0.8
    fitted = dict(d.final.added)[name]
    for f, v in zip(fitted, values, strict=True):
        assert abs(f - v) <= 0.15 * abs(v), (fitted, values)


def test_corrected_nonlinear_car_closes_gap_in_time_domain_resimulation():
    """The corrected car's friction element itself (not its linearisation), re-simulated on the recorded
    wheelpan motion, reproduces the measured FRFs: its gap is near the noise floor, the nominal's is not."""
    car = random_car(55)
    d = diagnose(car, amplitude_sessions(with_truth(car, [("friction_rear", [30.0])]), car, 55))
    assert d.named[0] == "friction_rear"
    for nominal, corrected in zip(d.resimulated.nominal, d.resimulated.corrected, strict=True):
        assert corrected.gap.excess_db <= 0.25 * max(nominal.gap.excess_db, 0.2), (nominal, corrected)


def test_damper_asymmetry_named_from_jacking():
    """Extra rebound damping (bilinear_damper, 30-80 % of the nominal coefficient) jacks the axle down: the
    mean damper travels move off static by many standard errors (the null sessions stay within 1-2); the
    fit uses the FRFs (mean coefficient) and the mean travels (E[law] = (c_b - c_r) sigma_v / sqrt(2 pi))."""
    from test_diagnose_workflow import sessions

    car = random_car(61)
    rebound = float(np.random.default_rng(61).uniform(0.3, 0.8)) * car.front.damper_n_s_per_m
    d = diagnose(car, sessions(with_truth(car, [("damper_asymmetry_front", [0.0, rebound])]), car, 61))
    assert d.named and d.named[0] == "damper_asymmetry_front", d.named
    bump, fitted = dict(d.final.added)["damper_asymmetry_front"]
    assert abs(fitted - rebound) <= 0.15 * rebound and bump <= 0.15 * rebound
    assert d.excess_reduction >= 0.8
