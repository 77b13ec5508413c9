"""The element interface: a new effect is one class in the element registry, usable from YAML; built-ins'
closed forms."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
import yaml

from rig.model import ELEMENTS, ConnectionElement, build_model, car_from_dict, load_car
from rig.model import elements as elements_module
from rig.model.frf import frf
from rig.model.library import BumpStop, HeaveSpring
from rig.model.model import G_M_PER_S2
from rig.model.simulate import simulate

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"


@pytest.fixture
def digressive(monkeypatch):
    registry = copy.deepcopy(ELEMENTS)  # the model's own table stays as it is for the other tests
    monkeypatch.setattr(elements_module, "ELEMENTS", registry)

    @registry.register
    class DigressiveDamper(ConnectionElement):
        """Extra damper with a knee: c1 below v_knee, c2 above (test-only element)."""

        type_name = "test_digressive_damper"
        params: ClassVar[dict[str, str]] = {
            "c1_n_s_per_m": "nonneg",
            "c2_n_s_per_m": "nonneg",
            "knee_m_per_s": "pos",
        }

        def __init__(self, name, corner, c1_n_s_per_m, c2_n_s_per_m, knee_m_per_s):
            super().__init__(name, corner)
            self.c1, self.c2, self.knee = c1_n_s_per_m, c2_n_s_per_m, knee_m_per_s
            self.lin_c = c1_n_s_per_m

        def law(self, delta, delta_d, t):
            v = abs(delta_d)
            f = self.c1 * v if v < self.knee else self.c1 * self.knee + self.c2 * (v - self.knee)
            return f if delta_d >= 0 else -f

    return DigressiveDamper


def test_new_element_is_one_class_usable_from_yaml(digressive):
    data = yaml.safe_load((CARS / "fsae.yaml").read_text())
    data["elements"] = [
        {
            "type": "test_digressive_damper",
            "corner": "all",
            "c1_n_s_per_m": 2000.0,
            "c2_n_s_per_m": 200.0,
            "knee_m_per_s": 0.05,
        }
    ]
    car = car_from_dict(data, "fsae.yaml")
    model = build_model(car)
    assert [e.name for e in model.nonlinear] == [
        f"test_digressive_damper_{c}" for c in ("fl", "fr", "rl", "rr")
    ]
    n = 2000
    t = np.arange(n) * 1e-3
    u = np.zeros((len(model.input_names), n))
    u[:4] = 0.01 * np.sin(2 * np.pi * 4 * t)
    u[4:8] = 0.01 * 2 * np.pi * 4 * np.cos(2 * np.pi * 4 * t)
    y = simulate(model, u, 1e-3)
    y_lin = simulate(model.linearised(), u, 1e-3)
    i = model.output_index("z_s")
    assert np.abs(y[i] - y_lin[i]).max() > 1e-4  # the knee is crossed: the response differs
    # modal analysis uses the linearisation: c1 in parallel at the damper (added to each damper coefficient)
    stiffer = load_car(CARS / "fsae.yaml")
    for axle in ("front", "rear"):
        c = stiffer.corner(axle)
        stiffer = stiffer.with_corner(axle, damper_n_s_per_m=c.damper_n_s_per_m + 2000.0)
    assert np.allclose(model.linearised().C, build_model(stiffer).C, rtol=1e-12)


def test_unknown_element_type_lists_valid_ones(tmp_path):
    data = yaml.safe_load((CARS / "fsae.yaml").read_text())
    data["elements"] = [{"type": "no_such_element", "corner": "fl"}]
    with pytest.raises(Exception, match=r"unknown element type 'no_such_element'; valid types: ") as err:
        car_from_dict(data, "fsae.yaml")
    # every optional element type is listed, sorted, whatever else was imported
    listed = str(err.value).split("valid types: ")[1].split(", ")
    assert listed == sorted(listed)
    assert {"bilinear_damper", "bump_stop", "chassis_torsion", "friction", "heave_spring"} <= set(listed)
    assert {"roll_stiffness", "digressive_damper", "aero_ride_height", "tyre_liftoff"} <= set(listed)


def test_bump_stop_force_law_at_the_damper():
    car = load_car(CARS / "fsae.yaml")
    stop = BumpStop("b", "fl", 0.01, 1e5)
    assert stop.law(0.005, 0.0, 0.0) == 0.0 and stop.law(0.015, 0.0, 0.0) == pytest.approx(500.0)
    model = build_model(car, elements=[stop])
    d, e, ev = model.nonlinear[0].connection
    # connection is MR x (wheel - body point) at fl: unit wheel travel gives MR of damper travel
    assert d[model.dof_names.index("z_u_fl")] == pytest.approx(car.front.motion_ratio)
    assert d[model.dof_names.index("z_s")] == pytest.approx(-car.front.motion_ratio)
    assert not e.any() and not ev.any()


def test_heave_spring_stiffens_heave_not_roll():
    car = load_car(CARS / "fsae.yaml")
    base = build_model(car)
    hs = build_model(car, elements=[HeaveSpring("third", "front", 20000.0)])
    zr = frf(base, np.array([0.0]), inputs=["roll"], outputs=["theta_r"])
    assert np.allclose(
        frf(hs, np.array([2.0]), inputs=["roll"], outputs=["theta_r"]),
        frf(base, np.array([2.0]), inputs=["roll"], outputs=["theta_r"]),
    )
    assert zr[0, 0, 0] == pytest.approx(1.0)
    f_down = {"aero_front": 1000.0}
    q0 = base.static_deflection(f_down) - base.static_deflection()
    q1 = hs.static_deflection(f_down) - hs.static_deflection()
    assert abs(q1[0] + car.a_m * q1[1]) < abs(q0[0] + car.a_m * q0[1])


def test_rigid_wheel_car_static_loads_and_contact_outputs():
    car = load_car(CARS / "bounce_pitch_2dof.yaml")
    model = build_model(car, "bounce_pitch")
    loads = model.static_corner_loads_n()
    assert sum(loads.values()) == pytest.approx(2000 * G_M_PER_S2, rel=1e-12)
    assert loads["fl"] == pytest.approx(2000 * G_M_PER_S2 * 1.5 / 2.5 / 2, rel=1e-12)
    assert "f_cp_fl" in model.output_names and "damper_x_rr" in model.output_names
