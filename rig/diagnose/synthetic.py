"""Sessions recorded on a "real" car whose effects are hidden in its ``truth`` section (tests, benchmark,
walkthrough), without the real-time rig.

What the car daemon does per session, offline: the truth model (``build_model(include_truth=True)``) under a
random wheelpan input (rig.analysis.synth.excitation) at the 1 kHz physics step, the sensor roles
(rig.analysis.synth.simulate_roles), the ``truth.sensors`` imperfections and sensor noise
(rig.car.daemon.Imperfection: ``gain * true(t - latency) + offset + noise``, latency rounded to physics
steps),
then sampled at the 200 Hz DBC rate. Only the nominal car (truth removed) is attached to the MCAP file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import yaml

from rig.analysis.synth import excitation, simulate_roles, write_session
from rig.controller.plans import geometry_from_car, plan_from_mapping
from rig.core.corners import CORNERS
from rig.core.sensors import car_imperfections, imperfection_for
from rig.model import CarConfig, build_model, car_to_dict
from rig.model.config import _plain

DEFAULT_NOISE = {
    "acc_sprung": 0.03,
    "acc_unsprung": 0.15,
    "load": 4.0,
    "damper": 2e-5,
    "gyro": 5e-4,
    "wheelpan": 0.0,
}
"""Sensor noise standard deviations by role family (SI), a few DBC LSBs each."""
AERO_LEAD_S = 4.0


def truth_signals(
    car: CarConfig,
    kind: str,
    *,
    duration_s: float = 30.0,
    seed: int = 0,
    velocity_rms_m_per_s: float = 0.03,
    noise: Mapping[str, float] | None = None,
    physics_dt_s: float = 0.001,
    sample_dt_s: float = 0.005,
    aero_n: Mapping[str, float] | None = None,
    inputs: Mapping[str, np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], float]:
    """Role signals (SI, at ``sample_dt_s``) of the truth car under a ``heave|pitch|roll|<corner>`` input.

    ``inputs``: instead of that random input, given model inputs (``zr_<c>``, ``vr_<c>`` -> values at the
    physics step, e.g. a rendered road plan); ``duration_s`` is then their length.

    ``aero_n``: a static aero load (actuator -> N, downforce positive) held through the session, recorded as
    ``cmd_aero_<actuator>``; it is ramped in (half cosine) during an unrecorded ``AERO_LEAD_S`` lead-in so
    that the recording starts settled on the loaded ride height.
    """
    model = build_model(car, "full7", include_truth=True)
    if inputs is None:
        n = round(duration_s / physics_dt_s)
        exc = excitation(kind, n, physics_dt_s, car=car, seed=seed, velocity_rms_m_per_s=velocity_rms_m_per_s)
    else:
        exc = {k: np.asarray(v, float) for k, v in inputs.items()}
        n = next(iter(exc.values())).size
    lead, ramp = aero_ramp(n, physics_dt_s) if aero_n else (0, np.ones(n))
    u = np.zeros((len(model.input_names), lead + n))
    for i, name in enumerate(model.input_names):
        if name in exc:
            u[i, lead:] = exc[name]
    for name, force in (aero_n or {}).items():
        u[model.input_index(f"f_{name}")] = force * ramp
    roles = simulate_roles(model, u, physics_dt_s, static_loads_n=model.static_corner_loads_n())
    roles = {r: v[lead:] for r, v in roles.items()}
    for name, force in (aero_n or {}).items():
        roles[f"cmd_aero_{name}"] = np.full(n, float(force))
    imps = car_imperfections(car, {})
    sd = {**DEFAULT_NOISE, **(noise or {})}
    rng = np.random.default_rng(seed + 7919)
    step = round(sample_dt_s / physics_dt_s)
    out = {}
    for role, x in roles.items():
        if role.startswith("vr_"):
            continue
        imp = imperfection_for(role, imps)
        lag = round(imp.latency_s / physics_dt_s)
        y = np.concatenate([np.full(lag, x[0]), x[: x.size - lag]]) if lag else x
        y = imp.gain * y[::step] + imp.offset
        family = next((f for f in sd if role.startswith(f + "_")), None)
        noise_sd = float(np.hypot(imp.noise_sd, sd.get(family, 0.0) if family else 0.0))
        if noise_sd and not role.startswith("cmd_"):
            y = y + noise_sd * rng.standard_normal(y.size)
        out[role] = y
    return out, 1.0 / sample_dt_s


def road_inputs(
    car: CarConfig, *, duration_s: float, seed: int, speed_m_per_s: float = 20.0, physics_dt_s: float = 0.001
) -> dict[str, np.ndarray]:
    """Model inputs (``zr_<c>``, ``vr_<c>``) of configs/tests/random_road.yaml's road (ISO 8608 class B,
    0.5-25 Hz, the rear replaying the front; its own ``seed``) rendered at the physics step, for the
    ``inputs`` of :func:`truth_signals`."""
    road = {
        "type": "iso8608_road",
        "road_class": "B",
        "speed_m_per_s": speed_m_per_s,
        "duration_s": duration_s,
        "f_min_hz": 0.5,
        "f_max_hz": 25.0,
        "seed": seed,
        "components": 2000,
    }
    plan = plan_from_mapping(
        {"name": "road", "ramp_in_s": 1.0, "ramp_out_s": 1.0, "wheelpan": [road]},
        source="random_road.yaml",
        geometry=geometry_from_car(car),
    )
    traj = plan.render(1.0 / physics_dt_s)
    out = {}
    for k, c in enumerate(CORNERS):
        out[f"zr_{c}"], out[f"vr_{c}"] = traj.position_m[k], traj.velocity_m_per_s[k]
    return out


def aero_ramp(n: int, physics_dt_s: float) -> tuple[int, np.ndarray]:
    """(lead-in samples, force profile over lead-in + ``n``): a half-cosine ramp over the first half of the
    ``AERO_LEAD_S`` lead-in, then held, so a static aero load starts settled."""
    lead = round(AERO_LEAD_S / physics_dt_s)
    ramp = np.ones(lead + n)
    ramp[: lead // 2] = 0.5 - 0.5 * np.cos(np.pi * np.arange(lead // 2) / max(lead // 2, 1))
    return lead, ramp


def nominal_yaml(car: CarConfig) -> bytes:
    """The car file the diagnosis is handed: the car without its ``truth`` section."""
    return yaml.safe_dump(_plain(car_to_dict(dataclasses.replace(car, truth=None))), sort_keys=False).encode()


def write_truth_session(path: str | Path, car: CarConfig, kind: str, **kw: object) -> Path:
    """A session file (MCAP, rig/daq/format.py) of :func:`truth_signals`; attaches only the nominal car."""
    signals, _ = truth_signals(car, kind, **kw)
    meta = {"car_name": car.name, "plan_name": f"random_{kind}", "physics_dt_s": "0.001"}
    return write_session(path, signals, metadata=meta, attachments={"car.yaml": nominal_yaml(car)})
