"""Effect library: the hidden (truth-element) form and the corrected-car form of each linear effect give the
same model (FRFs and modes), and every effect is documented with its signature."""

import numpy as np
import pytest

from rig.diagnose.effects import EFFECTS, with_truth
from rig.model import build_model, car_from_dict, car_to_dict, load_car
from rig.model.frf import frf

CAR = "configs/cars/fsae.yaml"
LINEAR = [n for n, e in EFFECTS.items() if e.kind == "linear"]


@pytest.mark.parametrize("name", LINEAR)
def test_truth_and_corrected_forms_agree(name):
    car = load_car(CAR)
    p = EFFECTS[name].params(car)[0]
    value = p.start + 0.3 * (p.hi - p.start)
    truth = with_truth(car, [(name, [value])])
    truth = car_from_dict(car_to_dict(truth))  # the truth section survives YAML validation
    hidden = build_model(truth, "full7", include_truth=True)
    corrected = build_model(EFFECTS[name].apply(car, [value]), "full7")
    nominal = build_model(car, "full7")
    f = np.linspace(0.5, 25.0, 60)
    inputs, outputs = (
        ["FL", "FR", "RL", "RR"],
        ["z_s", "theta_p", "theta_r", "acc_u_fl", "acc_u_rr", "f_cp_fl"],
    )
    h_hidden = frf(hidden, f, inputs=inputs, outputs=outputs)
    h_corr = frf(corrected, f, inputs=inputs, outputs=outputs)
    h_nom = frf(nominal, f, inputs=inputs, outputs=outputs)
    scale = np.max(np.abs(h_nom), axis=-1, keepdims=True) + 1e-30
    assert np.max(np.abs(h_hidden - h_corr) / scale) < 1e-9
    assert np.max(np.abs(h_hidden - h_nom) / scale) > 1e-3  # the effect does change the car


def test_every_effect_states_its_signature_and_bounds():
    car = load_car(CAR)
    for e in EFFECTS.values():
        assert len(e.signature) > 40
        for p in e.params(car):
            assert p.lo <= p.start <= p.hi and p.lo < p.hi
