"""Issue 7 on a random-road session (configs/tests/random_road.yaml's ISO 8608 class B road: independent
left and right tracks, the rear axle replaying the front one wheelbase / speed later, so the four wheelpan
inputs have rank 2). A single-input H1 against one wheelpan blames the other track's share on noise and
misses a hidden effect; the diagnosis takes the reduced-rank multi-input path (rig.diagnose.measure) and
compares with the model driven the same way, ``H_model [I; T]``.

Cars and effect sizes drawn from a seed (tests/test_diagnose_workflow.py's ranges, not the shipped
examples), sensor noise on every channel (rig.diagnose.synthetic). The multi-input sigma is an upper bound
(chi2 / N of the truth car is 0.2-0.6 here, measured), so the excess gap is measured against the truth
car's own residual: ``(chi2_nominal - chi2_truth)`` must shrink by >= 80 %."""

import numpy as np
import pytest
from test_diagnose_workflow import hidden_value, random_car

from rig.diagnose import synthetic
from rig.diagnose.effects import with_truth
from rig.diagnose.fit import diagnose, realise, residuals
from rig.diagnose.measure import frfs_from_signals
from rig.diagnose.synthetic import truth_signals

DURATION_S = 30.0
SPEED_M_PER_S = 20.0


def road_inputs(car, seed: int) -> dict[str, np.ndarray]:
    """The random_road plan's road (30 s, its own seed) rendered at the 1 kHz physics step."""
    return synthetic.road_inputs(car, duration_s=DURATION_S, seed=seed, speed_m_per_s=SPEED_M_PER_S)


def road_session(truth, nominal, seed: int):
    sig, fs = truth_signals(truth, "road", inputs=road_inputs(nominal, 8600 + seed), seed=seed)
    return frfs_from_signals("road", sig, fs, nominal)


def chi2(state, meas) -> float:
    r = residuals(state, meas)
    return float(r @ r)


@pytest.mark.parametrize(("name", "seed"), [("arb_rear", 32), ("heave_spring_front", 37)])
def test_road_hidden_effect_named_fitted_and_gap_closed(name, seed):
    car = random_car(seed)
    value = hidden_value(name, car, np.random.default_rng(seed))
    meas = [road_session(with_truth(car, [(name, [value])]), car, seed)]
    m = meas[0]
    assert m.inputs == ("wheelpan_fl", "wheelpan_fr") and m.dependent == ("wheelpan_rl", "wheelpan_rr")
    d = diagnose(car, meas)
    assert d.named and d.named[0] == name, (d.named, value)
    fitted = d.final.added[0][1][0]
    assert abs(fitted - value) <= 0.15 * abs(value), (fitted, value)
    floor = chi2(realise(car, [(name, [value])]), meas)
    before, after = chi2(realise(car, []), meas), chi2(d.final, meas)
    assert before - floor > 0
    assert (after - floor) <= 0.2 * (before - floor), (before, after, floor)


@pytest.mark.parametrize("seed", [21, 22])
def test_road_no_hidden_effect_no_false_positive(seed):
    car = random_car(seed)
    d = diagnose(car, [road_session(car, car, seed)])
    assert d.named == [], [(s.winner.effect, s.winner.delta_bic) for s in d.steps if s.winner]
    assert d.verdict == "no significant missing effect"


def test_single_input_estimate_misses_what_the_road_shows():
    """What this path fixes: the same road session's FRFs against the most driven wheelpan alone (what the
    diagnosis did before) blame the other wheelpans' share on noise and hide most of the evidence for the
    rear bar that the multi-input estimate names (its delta BIC at most a tenth of the multi-input one's;
    the engine's score test still finds the bar in what is left)."""
    car = random_car(32)
    value = hidden_value("arb_rear", car, np.random.default_rng(32))
    sig, fs = truth_signals(
        with_truth(car, [("arb_rear", [value])]), "road", inputs=road_inputs(car, 8632), seed=32
    )
    siso = frfs_from_signals("road", sig, fs, car, multi_input=False)
    mimo = frfs_from_signals("road", sig, fs, car)
    assert siso.inputs == () and mimo.inputs

    def evidence(meas):
        checks = {c.effect: c.delta_bic for c in diagnose(car, [meas]).checks}
        return checks.get("arb_rear", 0.0)

    assert evidence(siso) <= 0.1 * evidence(mimo), (evidence(siso), evidence(mimo))


def test_library_entry_point_refuses_mixed_car_logs_and_rig_sessions(tmp_path):
    """rig.diagnose.diagnose_sessions routes by wheelpan channels: a car log (none) among rig sessions is a
    one-line ConfigError naming it (the FRF and modal-only routes run on their own)."""
    from rig.analysis.synth import write_session
    from rig.diagnose import diagnose_sessions
    from rig.errors import ConfigError

    car = random_car(22)
    sig, _ = truth_signals(car, "heave", duration_s=4.0, seed=1)
    rig_path = write_session(tmp_path / "rig.mcap", sig)
    log = {r: v for r, v in sig.items() if not r.startswith(("wheelpan_", "cmd_wheelpan_"))}
    log_path = write_session(tmp_path / "log.mcap", log)
    with pytest.raises(ConfigError, match=r"log\.mcap: no wheelpan channels") as err:
        diagnose_sessions([rig_path, log_path], car, tmp_path / "out")
    assert "\n" not in str(err.value)
