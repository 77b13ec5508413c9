"""The sensors and the data logger: what a team's DAQ writes of the real car's motion.

Physical quantities at every integration step (:func:`quantities`, SI): body accelerometers at the
car's sensor points (four corners, front and rear centre line), hub accelerometers, pitch and roll gyros
(at the CG), damper pots (travel at the damper), contact-patch load cells under the wheelpans (total
load, static included), the wheelpan LVDTs, the aero actuators' force commands, and for drop and hammer
tests body, hub and ground height LVDTs and the hammer's force.

The DAQ (:class:`DaqTruth`), per channel: the sensor's reading in its own unit and mounting (accelerometers
measure specific force, ``a + g``, so a body accelerometer reads +1 g at rest and a hub accelerometer
mounted upside down -1 g; the rear damper pots are mounted reversed; the gyros follow ISO 8855, pitch
positive nose down), then an anti-alias filter (a 4-pole Butterworth low-pass at ``aa_cutoff`` x the
sample rate, bilinear-transformed at the integration step, as the analogue front end of a logger), then
sampling at ``rate_hz`` at ``t - latency`` of the channel's family (linear interpolation between
integration steps), white noise per family (:data:`NOISE`, times ``noise_scale``) and the CSV's decimals
(quantisation). Channel names and units are a team's (``Acc Body FL`` in g, ``Damper RL`` in mm, ...); the
MAP file (:func:`map_mapping`) says which rig role each one is, in which unit, sign and offset.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from truthsim.car import CarTruth
from truthsim.integrate import Trajectory
from truthsim.model import G0, Model

DEG = math.pi / 180.0
UNIT_SI = {"g": G0, "mm": 1e-3, "deg/s": DEG, "N": 1.0}
DECIMALS = {"g": 5, "mm": 4, "deg/s": 4, "N": 2}
NOISE = {
    "acc_body": 0.003,  # g
    "acc_hub": 0.015,  # g
    "gyro": 0.03,  # deg/s
    "damper": 0.02,  # mm
    "load": 4.0,  # N
    "pan": 0.005,  # mm
    "lvdt": 0.02,  # mm
    "aero": 0.5,  # N
    "hammer": 2.0,  # N
}
"""White noise (1 sigma) per channel family, in the channel's unit."""
LATENCY_FAMILY = {"acc_body": "acc", "acc_hub": "acc", "damper": "damper", "load": "load", "gyro": "gyro"}
POT_STATIC_MM = {"f": 45.0, "r": 60.0}
PAN_MID_MM = 75.0
HEIGHT_MM = {"body": 300.0, "hub": 228.0, "ground": 0.0}
TAG = {"fl": "FL", "fr": "FR", "rl": "RL", "rr": "RR", "front": "Front", "rear": "Rear"}
AERO_TAG = {"aero_front": "Front", "aero_rear_left": "Rear L", "aero_rear_right": "Rear R"}


@dataclass(frozen=True)
class DaqTruth:
    """The logger as it really is (module docstring): rate, anti-alias cut-off (fraction of the rate),
    noise scale, latency per family (``acc``, ``damper``, ``load``, ``gyro``: s) and the body
    accelerometers' gain."""

    rate_hz: float = 200.0
    aa_cutoff: float = 0.25
    noise_scale: float = 1.0
    latency_s: dict[str, float] = field(default_factory=dict)
    body_acc_gain: float = 1.0


@dataclass(frozen=True)
class Channel:
    """One logged channel: ``raw = offset + sign x value / UNIT_SI[unit]`` of the role-convention value
    (``value`` SI: acceleration m/s^2 up, travel m compression positive, load N, rate rad/s nose up / left
    up); accelerometers read specific force (their ``offset`` is ``sign`` g). ``role`` None: not mapped."""

    name: str
    unit: str
    family: str
    quantity: str
    role: str | None
    sign: float = 1.0
    offset: float = 0.0
    location: tuple[float, float] | None = None


def channels(model: Model, *, rig: bool, aero: bool, lvdt: bool, hammer: bool) -> list[Channel]:
    """The DAQ's channels for a car of ``model``'s kind (module docstring): ``rig`` adds the wheelpan
    LVDTs, ``aero`` the aero force commands, ``lvdt`` the height LVDTs of drop and hammer tests, ``hammer``
    the hammer's load cell. A quarter car's channels carry no location (it has no body geometry); a half
    car's are named Front and Rear."""
    car, kind = model.car, model.kind
    body_points = {"full7": ("fl", "fr", "rl", "rr", "front", "rear"), "half": ("front", "rear")}.get(
        kind, ("fl",)
    )
    names = {**TAG, "fl": "Front", "rl": "Rear"} if kind == "half" else TAG

    def tag(p: str) -> str:
        return "" if kind == "quarter" else f" {names[p]}"

    def loc(point: tuple[float, float]) -> tuple[float, float] | None:
        return None if kind == "quarter" else (float(point[0]), float(point[1]))

    corners = model.corners
    out = [
        Channel(
            f"Acc Body{tag(p)}",
            "g",
            "acc_body",
            f"acc_body:{p}",
            f"acc_sprung_{p}",
            1.0,
            1.0,
            loc(car.sensors.get(p) or _axle_point(car, p)),
        )
        for p in body_points
    ]
    for c in corners if not model.rigid else ():
        sign = -1.0 if c[0] == "f" else 1.0  # front hub accelerometers mounted upside down
        out.append(
            Channel(
                f"Acc Hub{tag(c)}",
                "g",
                "acc_hub",
                f"acc_hub:{c}",
                f"acc_unsprung_{c}",
                sign,
                sign,
                loc(model.corner_point(c)),
            )
        )
    if kind != "quarter":
        out.append(Channel("Pitch Rate", "deg/s", "gyro", "rate:pitch", "gyro_pitch", -1.0, 0.0, (0.0, 0.0)))
    if kind == "full7":
        out.append(Channel("Roll Rate", "deg/s", "gyro", "rate:roll", "gyro_roll", 1.0, 0.0, (0.0, 0.0)))
    for c in corners:
        sign = 1.0 if c[0] == "f" else -1.0  # rear pots mounted reversed
        out.append(
            Channel(
                f"Damper{tag(c)}",
                "mm",
                "damper",
                f"travel:{c}",
                f"damper_{c}",
                sign,
                POT_STATIC_MM[c[0]],
                loc(model.corner_point(c)),
            )
        )
    out += [
        Channel(f"Load{tag(c)}", "N", "load", f"load:{c}", f"load_{c}", 1.0, 0.0, loc(model.corner_point(c)))
        for c in corners
    ]
    if rig:
        out += [
            Channel(
                f"Pan{tag(c)}",
                "mm",
                "pan",
                f"pan:{c}",
                f"wheelpan_{c}",
                1.0,
                PAN_MID_MM,
                loc(model.corner_point(c)),
            )
            for c in corners
        ]
    if aero:
        out += [
            Channel(f"Aero {AERO_TAG.get(n, n)}", "N", "aero", f"aero:{n}", f"cmd_aero_{n}", 1.0, 0.0, (x, y))
            for n, x, y in model.actuators
        ]
    if lvdt:
        out += [
            Channel(
                f"{part.capitalize()} Height{tag(c)}", "mm", "lvdt", f"{part}:{c}", None, 1.0, HEIGHT_MM[part]
            )
            for part in ("body", "hub", "ground")
            for c in corners
        ]
    if hammer:
        out.append(Channel("Hammer", "N", "hammer", "hammer", None))
    return out


def _axle_point(car: CarTruth, p: str) -> tuple[float, float]:
    return (car.a_m, 0.0) if p == "front" else (-car.b_m, 0.0)


def quantities(model: Model, traj: Trajectory, hammer_n: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every physical quantity of :func:`channels` (SI, role conventions; (steps, batch)) at the
    integration steps of ``traj``. ``hammer_n``: the hammer force (steps, batch)."""
    nq = model.n_q
    q, qd, qdd = traj.x[:, :nq], traj.x[:, nq:], traj.xd[:, nq:]
    sl = traj.layout.slices(nq)
    r = traj.u[:, sl["r"]]
    out: dict[str, np.ndarray] = {}
    car = model.car
    points = dict(car.sensors) if model.kind == "full7" else {}
    if model.kind == "half":
        points = {"front": (car.a_m, 0.0), "rear": (-car.b_m, 0.0)}
    if model.kind == "quarter":
        points = {"fl": (0.0, 0.0)}
    for p, (x, y) in points.items():
        row = model.point(x, y)
        out[f"acc_body:{p}"] = np.einsum("j,kjb->kb", row, qdd)
    for i, c in enumerate(model.corners):
        body = np.einsum("j,kjb->kb", model.point(*model.corner_point(c)), q)
        hub = r[:, i]
        if not model.rigid:
            j = model.index[f"z_{c}"]
            out[f"acc_hub:{c}"] = qdd[:, j]
            hub = q[:, j]
        out[f"body:{c}"], out[f"hub:{c}"], out[f"ground:{c}"] = body, hub, r[:, i]
        out[f"pan:{c}"] = r[:, i]
    w = np.einsum("cj,kjb->kcb", model.W, q) + np.einsum("cd,kdb->kcb", model.Wr, r)
    for i, c in enumerate(model.corners):
        out[f"travel:{c}"] = model.mr[i, 0] * w[:, i]
    if model.kind != "quarter":
        out["rate:pitch"] = qd[:, model.index["th"]]
    if model.kind == "full7":
        out["rate:roll"] = np.einsum("j,kjb->kb", model.point(0.0, 1.0) - model.point(0.0, 0.0), qd)
    loads = _loads(model, traj)
    for i, c in enumerate(model.corners):
        out[f"load:{c}"] = loads[:, i]
    for i, (name, _x, _y) in enumerate(model.actuators):
        out[f"aero:{name}"] = traj.u[:, sl["fa"]][:, i]
    if hammer_n is not None:
        out["hammer"] = hammer_n
    return out


def _loads(model: Model, traj: Trajectory) -> np.ndarray:
    nq, nc = model.n_q, len(model.corners)
    steps, _, batch = traj.x.shape
    xs = traj.x.transpose(1, 0, 2).reshape(2 * nq, -1)
    us = traj.u.transpose(1, 0, 2).reshape(traj.u.shape[1], -1)
    f = model.tyre_loads(xs[:nq], xs[nq:], us, traj.layout, model.static_loads(), traj.lifts)
    return f.reshape(nc, steps, batch).transpose(1, 0, 2)


def aa_filter(x: np.ndarray, h_s: float, daq: DaqTruth) -> np.ndarray:
    """The logger's analogue anti-alias filter (module docstring) along axis 0, from rest."""
    sos = signal.butter(4, daq.aa_cutoff * daq.rate_hz, fs=1.0 / h_s, output="sos")
    return signal.sosfilt(sos, x, axis=0)


def sample(
    x: np.ndarray, h_s: float, t_start_s: float, n: int, rate_hz: float, latency_s: float
) -> np.ndarray:
    """Values of ``x`` (integration steps on axis 0, ``t = k h``) at ``t_start + i / rate - latency``
    (i = 0 .. n-1), linearly interpolated between steps."""
    t = t_start_s + np.arange(n) / rate_hz - latency_s
    pos = t / h_s
    k = np.clip(np.floor(pos).astype(int), 0, x.shape[0] - 2)
    frac = (pos - k)[:, None] if x.ndim > 1 else pos - k
    return x[k] * (1.0 - frac) + x[k + 1] * frac


def record(
    chans: list[Channel],
    values: dict[str, np.ndarray],
    *,
    h_s: float,
    t_start_s: float,
    duration_s: float,
    daq: DaqTruth,
    seed: int,
) -> dict[str, np.ndarray]:
    """Channel name -> logged samples (raw units, before the CSV's decimals) of one test: reading,
    anti-alias filter, sampling with latency, noise (module docstring). ``values``: quantity -> (steps,)."""
    n = round(duration_s * daq.rate_hz)
    out = {}
    for ch in chans:
        value = values[ch.quantity]
        if ch.family in ("acc_body", "acc_hub"):
            gain = daq.body_acc_gain if ch.family == "acc_body" else 1.0
            raw = ch.sign * gain * (value + G0) / G0
        else:
            raw = ch.offset + ch.sign * value / UNIT_SI[ch.unit]
        filtered = aa_filter(raw - raw[0], h_s, daq) + raw[0]
        tau = daq.latency_s.get(LATENCY_FAMILY.get(ch.family, ""), 0.0)
        sampled = sample(filtered, h_s, t_start_s, n, daq.rate_hz, tau)
        rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(ch.name.encode())]))
        out[ch.name] = sampled + NOISE[ch.family] * daq.noise_scale * rng.standard_normal(n)
    return out


def write_csv(path: str, chans: list[Channel], data: dict[str, np.ndarray], rate_hz: float) -> None:
    """A plain CSV: channel-name row (``Time`` first), units row, one row per sample, each channel
    rounded to its unit's decimals (:data:`DECIMALS`)."""
    n = next(iter(data.values())).size
    cols = [np.round(np.arange(n) / rate_hz, 6)] + [np.round(data[c.name], DECIMALS[c.unit]) for c in chans]
    fmts = ["%.5f"] + [f"%.{DECIMALS[c.unit]}f" for c in chans]
    table = np.column_stack(cols)
    header = ",".join(["Time", *(c.name for c in chans)]) + "\n" + ",".join(["s", *(c.unit for c in chans)])
    np.savetxt(path, table, fmt=fmts, delimiter=",", header=header, comments="")


def map_mapping(chans: list[Channel], *, car_file: str, description: str) -> dict[str, object]:
    """The MAP file (rig/io/mapping.py format) of the mapped channels: role -> channel, unit, sign, offset,
    location; ``car`` the nominal car YAML next to it."""
    out: dict[str, object] = {}
    for ch in chans:
        if ch.role is None:
            continue
        spec: dict[str, object] = {
            "channel": ch.name,
            "unit": ch.unit,
            "sign": int(ch.sign),
            "offset": ch.offset,
        }
        if ch.location is not None:
            spec["location"] = {
                "x_m": round(float(ch.location[0]), 6),
                "y_m": round(float(ch.location[1]), 6),
            }
        out[ch.role] = spec
    return {"description": description, "car": car_file, "time_column": "Time", "channels": out}
