"""Seed 002's damping study (Figs 2, 5 and 8) and case study on configs/cars/champcar_street.yaml."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rig.model import load_car
from rig.model.modal import root_locus
from rig.study import SweepOptions, parse_vary, run_sweep
from rig.study.optimise import optimise
from rig.study.report import improvement_text, steepest_direction

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"


@pytest.fixture(scope="module")
def car():
    return load_car(CARS / "champcar_street.yaml")


@pytest.fixture(scope="module")
def study(car):
    """Fig 5: front (y) and rear (x) damping 10-150 lb/in/s, peak heave and pitch FRF under pure heave."""
    params = [
        parse_vary(car, "front_damping=10:150:29", units="imperial"),
        parse_vary(car, "rear_damping=10:150:29", units="imperial"),
    ]
    return run_sweep(car, params, SweepOptions(metrics=("peak_heave", "peak_pitch")))


def test_imperial_units_are_seed_002s(car):
    # the root-locus marker: 49 lb/(in/s) = 8581 N/(m/s)
    p = parse_vary(car, "front_damping=49,60", units="imperial")
    assert p.values[0] == pytest.approx(8581.0, rel=1e-3)


def test_heave_floor_that_damping_cannot_lower(study, car):
    heave = study.metrics[:, 0]
    # the paper reports about 1.75; Table 1 as we read it gives about 1.9
    assert 1.85 < heave.min() < 1.95
    # widening the damping range does not lower the floor: the tyre sets it
    wide = run_sweep(
        car,
        [parse_vary(car, "front_damping=500:60000:25:log"), parse_vary(car, "rear_damping=500:60000:25:log")],
        SweepOptions(metrics=("peak_heave",)),
    )
    assert wide.metrics.min() > 0.99 * heave.min()
    # ... and the tyre rate moves it (stiffer tyres: lower floor)
    stiff = run_sweep(
        car.with_corner("front", tyre_k_n_per_m=2 * 315234.0).with_corner(
            "rear", tyre_k_n_per_m=2 * 332747.0
        ),
        study.params,
        SweepOptions(metrics=("peak_heave",)),
    )
    assert stiff.metrics.min() < 0.95 * heave.min()


def test_lower_pitch_needs_more_rear_damping_which_raises_heave(study):
    heave, pitch = study.metrics[:, 0], study.metrics[:, 1]
    i_p, i_h = int(np.argmin(pitch)), int(np.argmin(heave))
    rear = study.values[:, 1]
    assert rear[i_p] > study.start_values[1] and rear[i_p] > rear[i_h]
    assert heave[i_p] > 1.2 * heave.min()  # both cannot be minimised at once
    # Fig 8's arrow at the operating point: less front and more rear damping improves pitch
    d = steepest_direction(study, "peak_pitch")
    assert d["front_damping"] < 0 < d["rear_damping"]
    # along the rear-damping line through the pitch optimum, heave rises with rear damping past the floor
    line = study.values[:, 0] == study.values[i_p, 0]
    h_line = heave[line]
    k = int(np.argmin(h_line))
    assert np.all(np.diff(h_line[k:]) > 0) and k < int(np.flatnonzero(rear[line] == rear[i_p])[0])


def test_root_locus_front_corner_locks_the_shock(car):
    c = np.linspace(4000.0, 16000.0, 61)
    tracks = root_locus(car, "front", c, kind="quarter").to_json()["modes"]
    zeta = np.array(tracks["heave"]["zeta"], dtype=float)
    # sprung damping ratio about 0.2 at the paper's 8581 N s/m marker, a maximum near 8.6-10 kN s/m
    assert np.interp(8581.0, c, zeta) == pytest.approx(0.2, abs=0.015)
    assert 8600.0 <= c[np.argmax(zeta)] <= 10000.0
    # ... and more damping past it LOWERS the sprung mode's damping ratio
    beyond = zeta[c >= 10000.0]
    assert np.all(np.diff(beyond) < 0) and beyond[-1] < 0.85 * zeta.max()
    # the wheel-hop poles reach the real axis (critically damped) close to the marker
    hop = np.array(tracks["wheel_hop_fl"]["zeta"], dtype=float)
    assert 6500.0 < c[np.argmax(hop >= 1.0)] < 9000.0  # 7 kN s/m with the file's 250 N s/m tyre damping


def test_case_study_optimisation_in_seed_002_terms(car):
    # pitch first (the case study), heave weighted less; bounds around the operating point
    params = [
        parse_vary(car, "front_damping=30:60", units="imperial", bounds_only=True),
        parse_vary(car, "rear_damping=20:80", units="imperial", bounds_only=True),
    ]
    opts = SweepOptions(metrics=("peak_pitch", "peak_heave"), n_freq=300)
    res = optimise(car, params, opts, weights={"peak_pitch": 1.0, "peak_heave": 1.0}, maxiter=25)
    # a grid over the same box never beats the optimiser by more than its resolution
    grid = run_sweep(
        car,
        [
            parse_vary(car, "front_damping=30:60:16", units="imperial"),
            parse_vary(car, "rear_damping=20:80:31", units="imperial"),
        ],
        opts,
    )
    j_grid = (grid.metrics / res.start_metrics).sum(axis=1).min()
    j_opt = (res.best.metrics / res.start_metrics).sum()
    assert j_opt <= j_grid + 1e-3
    assert res.best.percent["peak_pitch"] < -25.0
    assert res.best.change.startswith("pitch -")
    assert improvement_text(["peak_pitch", "peak_heave"], np.array([1.0, 1.0]), np.array([0.57, 1.11])) == (
        "pitch -43 %, heave +11 %"
    )
    # the pitch gain comes from more rear damping (the case study raised the rear rebound damping)
    assert res.best.values[1] > 1.5 * res.start_values[1]
