"""Sessions recorded on a "real" car whose effects are hidden in its ``truth`` section (tests, benchmark,
walkthrough), without the real-time rig.

What the car daemon does per session, offline: the truth model (``build_model(include_truth=True)``) under a
random wheelpan input (rig.analysis.synth.excitation) at the 1 kHz physics step, then the car daemon's own
sensor chain (rig.core.sensors.SensorChain, via rig.analysis.synth.recorded_roles): the roles, the
nominal DAQ imperfections (:data:`NOMINAL_DAQ`) followed by the car's ``truth.sensors``
(``gain * true(t - latency) + offset + noise``, latency rounded to physics steps), sampled on the DBC
schedule (200 Hz for ``dbc/rig.dbc``). Only the nominal car (truth removed) is attached to the MCAP file.

Other model kinds than the 7-DoF car (a quarter-car rig, a half car on two wheelpans, a roll-plane rig):
the truth model of that kind (:func:`role_model` gives its tied wheels and a quarter car's body the
sensor roles of their corners), and only the roles the kind has, of the corners the rig records.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from rig.analysis.synth import excitation, recorded_roles, write_session
from rig.can.codec import Codec
from rig.controller.plans import geometry_from_car, plan_from_mapping
from rig.core.corners import CORNERS
from rig.core.protocol import DEFAULT_ACTUATORS
from rig.core.sensors import Imperfection, car_imperfections, role_source, sensor_layout
from rig.daq.format import ATTACH_CAR
from rig.daq.writer import nominal_car_yaml
from rig.diagnose.measure import corner_group
from rig.errors import ConfigError
from rig.model import CarConfig, Model, build_model

NOMINAL_DAQ: dict[str, Imperfection] = {
    "acc_sprung": Imperfection(noise_sd=0.03),
    "acc_unsprung": Imperfection(noise_sd=0.15),
    "load": Imperfection(noise_sd=4.0),
    "damper": Imperfection(noise_sd=2e-5),
    "gyro": Imperfection(noise_sd=5e-4),
}
"""The synthetic sessions' DAQ as specified (a rig file's ``daq.sensors``): white noise by role family
(SI), a few DBC LSBs each; the car's ``truth.sensors`` follow in series (:func:`car_imperfections`)."""
AERO_LEAD_S = 4.0


def role_model(model: Model) -> Model:
    """``model`` with the outputs its kind lacks for the sensor roles of its corners
    (rig.core.sensors.role_source): a tied wheel's accelerometer reads its group's wheel (``acc_u_fl`` =
    ``acc_u_front`` in a bounce-pitch model), a quarter car's body accelerometers its sprung mass
    (``acc_<point>`` = ``z_s_dd``), a tied corner's wheelpan its group's input (``zr_fl`` = ``zr_front``,
    and ``vr_fl``). Unchanged for a 7-DoF model."""
    names, rows = list(model.output_names), [model.Oq, model.Ov, model.Oa, model.Ou]
    extra: list[tuple[str, list[np.ndarray]]] = []
    zero_n, zero_m = np.zeros(model.n_dof), np.zeros(len(model.input_names))

    def copy_of(name: str) -> list[np.ndarray]:
        i = names.index(name)
        return [r[i] for r in rows]

    for c in model.corners:
        g = corner_group(model, c)
        if f"acc_u_{c}" not in names and f"acc_u_{g}" in names:
            extra.append((f"acc_u_{c}", copy_of(f"acc_u_{g}")))
        for q in ("zr", "vr"):
            if f"{q}_{c}" not in model.input_names:
                ou = zero_m.copy()
                ou[model.input_index(f"{q}_{g}")] = 1.0
                extra.append((f"{q}_{c}", [zero_n, zero_n, zero_n, ou]))
    if model.kind == "quarter":
        extra += [
            (f"acc_{p}", copy_of("z_s_dd")) for p in (*CORNERS, "front", "rear") if f"acc_{p}" not in names
        ]
    if not extra:
        return model
    return dataclasses.replace(
        model,
        output_names=(*names, *(n for n, _ in extra)),
        **{
            k: np.vstack([r, *(e[i] for _, e in extra)])
            for i, (k, r) in enumerate(zip(("Oq", "Ov", "Oa", "Ou"), rows, strict=True))
        },
    )


def truth_signals(
    car: CarConfig,
    kind: str,
    *,
    duration_s: float = 30.0,
    seed: int = 0,
    velocity_rms_m_per_s: float = 0.03,
    daq: Mapping[str, Imperfection] = NOMINAL_DAQ,
    physics_dt_s: float = 0.001,
    codec: Codec | None = None,
    aero_n: Mapping[str, float] | None = None,
    inputs: Mapping[str, np.ndarray] | None = None,
    model_kind: str = "full7",
    corners: Sequence[str] | None = None,
) -> tuple[dict[str, np.ndarray], float]:
    """Role signals (SI) of the truth car under a ``heave|pitch|roll|<corner>`` input, as recorded, and
    their sample rate (Hz): the sensor messages of ``codec`` (default ``dbc/rig.dbc``), which must share
    one cycle time, through the one sensor chain (rig.analysis.synth.recorded_roles) with the
    imperfections ``daq`` followed by the car's ``truth.sensors``; noise seeded by ``seed``. The command
    roles are the plan's: ``cmd_wheelpan_<c>`` and, with ``aero_n``, ``cmd_aero_<actuator>``.

    ``inputs``: instead of that random input, given model inputs (``zr_<c>``, ``vr_<c>`` -> values at the
    physics step, e.g. a rendered road plan); ``duration_s`` is then their length.

    ``aero_n``: a static aero load (actuator -> N, downforce positive) held through the session, recorded as
    ``cmd_aero_<actuator>``; it is ramped in (half cosine) during an unrecorded ``AERO_LEAD_S`` lead-in so
    that the recording starts settled on the loaded ride height.

    ``model_kind``: the truth model's kind (full7, bounce_pitch, roll4, quarter; a quarter car's corner is
    the first of ``corners``); ``corners``: the corners whose channels the rig records (default the
    model's), e.g. ``("fl", "rl")`` for a half car on two wheelpans. A tied group's input is the mean of
    its corners' inputs; only roles the kind has are recorded (no gyro on a quarter car).
    """
    codec = codec or Codec()
    cycles = {m.decimation for m in sensor_layout(codec.db.messages, dt_s=physics_dt_s)}
    if len(cycles) != 1:
        shown = ", ".join(f"{d * physics_dt_s * 1e3:g} ms" for d in sorted(cycles))
        raise ConfigError(f"truth signals need one sensor sample rate; the DBC's sensor messages: {shown}")
    corner = corners[0] if corners else "fl"
    model = role_model(build_model(car, model_kind, corner=corner, include_truth=True))
    recorded = set(corners or model.corners)
    if inputs is None:
        n = round(duration_s / physics_dt_s)
        exc = excitation(kind, n, physics_dt_s, car=car, seed=seed, velocity_rms_m_per_s=velocity_rms_m_per_s)
    else:
        exc = {k: np.asarray(v, float) for k, v in inputs.items()}
        n = next(iter(exc.values())).size
    lead, ramp = aero_ramp(n, physics_dt_s) if aero_n else (0, np.ones(n))
    u = np.zeros((len(model.input_names), lead + n))
    for i, name in enumerate(model.input_names):
        if name[:3] in ("zr_", "vr_"):
            tied = [f"{name[:3]}{c}" for c in CORNERS if corner_group(model, c) == name[3:]]
            u[i, lead:] = np.mean([exc[k] for k in tied if k in exc] or [np.zeros(n)], axis=0)
    for name, force in (aero_n or {}).items():
        u[model.input_index(f"f_{name}")] = force * ramp
    if not model.car.actuators:  # a quarter-car file: the DBC's aero command still has its three slots
        model = dataclasses.replace(
            model, car=dataclasses.replace(car, actuators=dict.fromkeys(DEFAULT_ACTUATORS))
        )
    roles = recorded_roles(
        model,
        u,
        physics_dt_s,
        codec=codec,
        imperfections=car_imperfections(car, daq),
        seed=seed,
        start_step=lead,
    )
    held = {f"cmd_aero_{name}" for name in aero_n or {}}
    sources = {*model.output_names, *model.input_names}
    signals = {
        r: v
        for r, v in roles.items()
        if (not r.startswith(("vr_", "cmd_aero_")) or r in held) and _recorded(r, sources, recorded)
    }
    return signals, 1.0 / (cycles.pop() * physics_dt_s)


def _recorded(role: str, sources: set[str], corners: set[str]) -> bool:
    """Whether a rig of these model ``sources`` recording ``corners`` has the sensor of ``role``."""
    src = role_source(role)
    corner = role.rsplit("_", 1)[-1]
    return src is not None and src.name in sources and (corner not in CORNERS or corner in corners)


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


def write_truth_session(path: str | Path, car: CarConfig, kind: str, **kw: object) -> Path:
    """A session file (MCAP, rig/daq/format.py) of :func:`truth_signals`; attaches only the nominal car."""
    signals, _ = truth_signals(car, kind, **kw)
    meta = {"car_name": car.name, "plan_name": f"random_{kind}", "physics_dt_s": "0.001"}
    return write_session(path, signals, metadata=meta, attachments={ATTACH_CAR: nominal_car_yaml(car)})
