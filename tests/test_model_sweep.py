"""Seed 002's damping study (Figs 5 and 8) with the batched FRFs: heave floor, pitch direction, trade-off."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig.model import build_model, load_car
from rig.model.frf import damping_sweep_state_space, frf_batch_modal, input_vectors

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"


def test_champcar_damping_contours():
    car = load_car(CARS / "champcar_street.yaml")
    model = build_model(car)
    c = np.linspace(1000.0, 20000.0, 20)
    cf, cr = (g.ravel() for g in np.meshgrid(c, c, indexing="ij"))
    a, b, cc, d = damping_sweep_state_space(model, cf, cr, outputs=["z_s", "theta_p"])
    u0, u1 = input_vectors(model, ["heave"])
    h = frf_batch_modal(a, b, cc, d, u0, u1, 2 * np.pi * np.linspace(0.5, 20.0, 400))
    heave = np.abs(h[:, 0, 0]).max(axis=-1).reshape(20, 20)
    pitch = np.abs(h[:, 1, 0]).max(axis=-1).reshape(20, 20)
    # "the heave response cannot be pushed much below about 2 by damping alone" (the paper: about 1.75)
    assert 1.7 < heave.min() < 2.3
    # the case study's direction from the nominal setup: less front and more rear damping lowers pitch
    i = int(np.argmin(abs(c - car.front.damper_n_s_per_m)))
    j = int(np.argmin(abs(c - car.rear.damper_n_s_per_m)))
    assert pitch[i, j + 1] < pitch[i, j] and pitch[i - 1, j] < pitch[i, j]
    # heave and pitch cannot be minimised together
    best_pitch = np.unravel_index(np.argmin(pitch), pitch.shape)
    assert heave[best_pitch] > 1.05 * heave.min()
