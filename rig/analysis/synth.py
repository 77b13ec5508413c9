"""Synthetic MCAP sessions in the rig/daq/format.py layout, for tests and benchmarks of the analysis.

:func:`write_session` turns role-keyed signals (SI, one value per cycle) into the frames a logger
would have recorded: one decoded ``/can/<Message>`` channel per DBC message (values quantised by
the DBC scaling through :class:`rig.can.codec.Codec`), optionally ``/can/raw`` with the encoded
frames, the session metadata and the attachments. Frames can be dropped to test gap handling.
:func:`simulate_roles` produces the role signals from the vehicle model (rig.model.simulate).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from rig.can.codec import Codec
from rig.core.corners import CORNERS
from rig.core.protocol import ROLES, VELOCITY_FEEDFORWARD
from rig.daq.format import (
    META_SESSION,
    META_STATS,
    RAW_FRAME_SCHEMA,
    TOPIC_RAW,
    decoded_schema,
    decoded_topic,
)

HEADER = ("Checksum", "Counter", "SampleIdx")


def write_session(
    path: str | Path,
    role_signals: Mapping[str, np.ndarray],
    *,
    codec: Codec | None = None,
    start_index: int = 0,
    t0_ns: int = 1_800_000_000 * 10**9,
    drop: Mapping[str, Sequence[int]] | None = None,
    metadata: Mapping[str, str] | None = None,
    attachments: Mapping[str, bytes] | None = None,
    raw: bool = False,
    exact: bool = False,
    chunk_size: int = 1 << 16,
    latency_s: float = 0.0004,
    jitter_s: float = 0.0,
    seed: int = 0,
) -> Path:
    """Write a session file; returns its path.

    ``role_signals``: role -> samples, one per cycle of the role's message (the DBC cycle time),
    starting at sample index ``start_index`` (16-bit SampleIdx wraps like the car's). Model input
    names ``vr_<c>`` fill the wheelpan command Velocity signals. Every message whose data signals are
    all given is written; ``drop``: message -> frame numbers (0-based) left out (lost frames).
    Receive times are the sample times plus ``latency_s`` with +-50 % jitter, plus a uniform extra
    delay in ``[0, jitter_s)`` (bursty delivery, like the controller's command frames; a frame is
    never received before the previous frame of its message, as on a CAN bus), all seeded.
    ``exact``: every frame through ``Codec.encode``/``decode`` (real counters and checksums, about
    40 us a frame); otherwise values are quantised by the DBC scaling with numpy and the raw frames
    carry the packed little-endian signals with Counter/Checksum left 0 (fast; the analysis reads
    only the decoded channels).
    """
    codec = codec or Codec()
    rng = np.random.default_rng(seed)
    by_msg: dict[str, dict[str, str]] = {}
    for (msg, sig), role in {**ROLES, **VELOCITY_FEEDFORWARD}.items():
        if msg in codec.names:
            by_msg.setdefault(msg, {})[sig] = role
    drop = {k: set(v) for k, v in (drop or {}).items()}
    with Path(path).open("wb") as fh:
        writer = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="", library="rig.analysis.synth")
        raw_id = None
        if raw:
            schema = writer.register_schema(
                "rig.CanFrame", "jsonschema", json.dumps(RAW_FRAME_SCHEMA).encode()
            )
            raw_id = writer.register_channel(TOPIC_RAW, "json", schema)
        streams = []
        for msg, sig_roles in by_msg.items():
            if not all(role in role_signals for role in sig_roles.values()):
                continue
            m = codec.message(msg)
            cycle_s = (m.cycle_time or 0) / 1000.0
            units = {s.name: s.unit or "" for s in m.signals}
            schema = writer.register_schema(f"rig.{msg}", "jsonschema", decoded_schema(msg, units))
            cid = writer.register_channel(
                decoded_topic(msg),
                "json",
                schema,
                metadata={"frame_id": hex(m.frame_id), "cycle_time_ms": str(m.cycle_time)},
            )
            arrays = {sig: np.asarray(role_signals[role], dtype=float) for sig, role in sig_roles.items()}
            streams.append((msg, cid, cycle_s, arrays, "SampleIdx" in {s.name for s in m.signals}))
        n = min(min(a.shape[-1] for a in s[3].values()) for s in streams) if streams else 0
        frames = {
            msg: _frames(codec, msg, arrays, n, start_index if indexed else None, exact)
            for msg, _cid, _cycle, arrays, indexed in streams
        }
        seq = 0
        last_ns: dict[str, int] = {}
        for k in range(n):
            for msg, cid, cycle_s, _arrays, _indexed in streams:
                if k in drop.get(msg, ()):
                    continue
                decoded_json, frame_id, data = frames[msg][0][k], frames[msg][1], frames[msg][2][k]
                delay_s = latency_s * (0.5 + rng.random()) + (jitter_s * rng.random() if jitter_s else 0.0)
                t_ns = max(t0_ns + int(((start_index + k) * cycle_s + delay_s) * 1e9), last_ns.get(msg, 0))
                last_ns[msg] = t_ns
                if raw_id is not None:
                    payload = b'{"id": %d, "extended": false, "fd": false, "dlc": %d, "data": "%s"}' % (
                        frame_id,
                        len(data),
                        base64.b64encode(data),
                    )
                    writer.add_message(raw_id, t_ns, payload, t_ns, seq)
                writer.add_message(cid, t_ns, decoded_json, t_ns, seq)
                seq += 1
        meta = {
            "software_version": "synthetic",
            "start_time_utc": "2026-01-01T00:00:00Z",
            "car_name": "",
            "plan_name": "",
            "dbc_name": "rig.dbc",
            "physics_dt_s": "0.001",
            "source": "rig.analysis.synth",
        }
        meta.update(metadata or {})
        writer.add_metadata(META_SESSION, dict(meta))
        for name, data in (attachments or {}).items():
            writer.add_attachment(t0_ns, t0_ns, name, "application/yaml", data)
        per_message = {
            msg: {"frames": n - len(drop.get(msg, ())), "lost": len(drop.get(msg, ())), "corrupt": 0}
            for msg, *_ in streams
        }
        stats = {"messages": per_message, "unknown": {}}
        writer.add_metadata(META_STATS, {"stats": json.dumps(stats)})
        writer.finish()
    return Path(path)


def _frames(
    codec: Codec, msg: str, arrays: Mapping[str, np.ndarray], n: int, start_index: int | None, exact: bool
) -> tuple[list[bytes], int, list[bytes]]:
    """(decoded JSON payloads, frame id, raw data bytes) of ``n`` frames of one message."""
    m = codec.message(msg)
    if exact:
        payloads, datas = [], []
        for k in range(n):
            values = {sig: float(a[k]) for sig, a in arrays.items()}
            if start_index is not None:
                values["SampleIdx"] = (start_index + k) % 65536
            frame = codec.encode(msg, values, timestamp=0.0)
            payloads.append(json.dumps(codec.decode(frame).values).encode())
            datas.append(bytes(frame.data))
        return payloads, m.frame_id, datas
    ints: dict[str, np.ndarray] = {}
    phys: dict[str, np.ndarray] = {}
    for sig in m.signals:
        if sig.name in arrays:
            v = np.asarray(arrays[sig.name][:n], dtype=float)
            lo = sig.minimum if sig.minimum is not None else -np.inf
            hi = sig.maximum if sig.maximum is not None else np.inf
            raw_int = np.round((np.clip(v, lo, hi) - sig.offset) / sig.scale).astype(np.int64)
        elif sig.name == "SampleIdx" and start_index is not None:
            raw_int = (start_index + np.arange(n, dtype=np.int64)) % 65536
        elif sig.name == "Counter":
            raw_int = np.arange(n, dtype=np.int64) % 16
        else:
            raw_int = np.zeros(n, dtype=np.int64)
        ints[sig.name] = raw_int
        phys[sig.name] = raw_int * sig.scale + sig.offset
    word = np.zeros(n, dtype=np.uint64)
    for sig in m.signals:
        mask = np.uint64((1 << sig.length) - 1)
        word |= (ints[sig.name].astype(np.uint64) & mask) << np.uint64(sig.start)
    names = [sig.name for sig in m.signals]
    template = "{" + ", ".join(f'"{name}": %r' for name in names) + "}"
    is_int = [sig.scale == 1 and sig.offset == 0 and not sig.is_float for sig in m.signals]
    cols = [ints[nm].tolist() if flag else phys[nm].tolist() for nm, flag in zip(names, is_int, strict=True)]
    payloads = [(template % row).encode() for row in zip(*cols, strict=True)]
    datas = [w.to_bytes(8, "little")[: m.length] for w in word.tolist()]
    return payloads, m.frame_id, datas


def simulate_roles(
    model: Any,
    u: np.ndarray,
    dt_s: float,
    *,
    car: Any = None,
    static_loads_n: Mapping[str, float] | None = None,
) -> dict[str, np.ndarray]:
    """Role signals from a model simulation (rig.model.simulate): inputs ``u`` (inputs x time).

    Roles: ``acc_sprung_<p>`` <- ``acc_<p>``, ``acc_unsprung_<c>`` <- ``acc_u_<c>``, ``load_<c>``
    <- static load + ``f_cp_<c>``, ``damper_<c>`` <- ``damper_x_<c>``, ``wheelpan_<c>`` and
    ``cmd_wheelpan_<c>`` <- ``zr_<c>``, ``vr_<c>`` (command feed-forward), gyros from the rates.
    """
    from rig.model.simulate import simulate

    y = simulate(model, u, dt_s)
    out_ix = {name: i for i, name in enumerate(model.output_names)}
    in_ix = {name: i for i, name in enumerate(model.input_names)}
    loads = dict(static_loads_n or {})
    roles: dict[str, np.ndarray] = {}
    for p in ("fl", "fr", "rl", "rr", "front", "rear"):
        if f"acc_{p}" in out_ix:
            roles[f"acc_sprung_{p}"] = y[out_ix[f"acc_{p}"]]
    for name, role in (("theta_p_d", "gyro_pitch"), ("theta_r_d", "gyro_roll")):
        if name in out_ix:
            roles[role] = y[out_ix[name]]
    roles["gyro_yaw"] = np.zeros(y.shape[-1])
    for c in CORNERS:
        if f"acc_u_{c}" in out_ix:
            roles[f"acc_unsprung_{c}"] = y[out_ix[f"acc_u_{c}"]]
        if f"f_cp_{c}" in out_ix:
            roles[f"load_{c}"] = loads.get(c, 0.0) + y[out_ix[f"f_cp_{c}"]]
        if f"damper_x_{c}" in out_ix:
            roles[f"damper_{c}"] = y[out_ix[f"damper_x_{c}"]]
        if f"zr_{c}" in in_ix:
            roles[f"wheelpan_{c}"] = u[in_ix[f"zr_{c}"]]
            roles[f"cmd_wheelpan_{c}"] = u[in_ix[f"zr_{c}"]]
        if f"vr_{c}" in in_ix:
            roles[f"vr_{c}"] = u[in_ix[f"vr_{c}"]]
    return roles


def excitation(
    kind: str,
    n: int,
    dt_s: float,
    *,
    car: Any,
    velocity_rms_m_per_s: float = 0.03,
    band_hz: tuple[float, float] = (0.3, 22.0),
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Band-limited random wheelpan motion (m and m/s per corner) for a ``heave``/``pitch``/``roll``
    input or one corner (``fl`` ..). The velocity is white in ``band_hz`` (the road model with N = 1,
    like seed 002's constant-velocity sweep), ``velocity_rms_m_per_s`` RMS; the position is its
    spectral integral (zero mean), so both are consistent; a 1 s half-cosine fade-in (applied to the
    position, with its derivative added to the velocity) avoids a start-up step.
    """
    rng = np.random.default_rng(seed)
    f = np.fft.rfftfreq(n, dt_s)
    spec = np.fft.rfft(rng.standard_normal(n))
    spec[(f < band_hz[0]) | (f > band_hz[1])] = 0.0
    vel = np.fft.irfft(spec, n)
    scale = velocity_rms_m_per_s / np.std(vel)
    vel *= scale
    with np.errstate(divide="ignore", invalid="ignore"):
        disp_spec = np.where(f > 0, spec * scale / (2j * np.pi * np.where(f > 0, f, 1.0)), 0.0)
    base = np.fft.irfft(disp_spec, n)
    ramp_n = min(n, round(1.0 / dt_s))
    fade = np.ones(n)
    fade[:ramp_n] = 0.5 - 0.5 * np.cos(np.pi * np.arange(ramp_n) / ramp_n)
    fade_rate = np.zeros(n)
    fade_rate[:ramp_n] = 0.5 * np.pi / (ramp_n * dt_s) * np.sin(np.pi * np.arange(ramp_n) / ramp_n)
    vel = fade * vel + fade_rate * base
    base = fade * base
    weights = {
        "heave": dict.fromkeys(CORNERS, 1.0),
        "pitch": {"fl": car.a_m, "fr": car.a_m, "rl": -car.b_m, "rr": -car.b_m},
        "roll": {"fl": 0.5, "fr": -0.5, "rl": 0.5, "rr": -0.5},
    }.get(kind, {kind: 1.0})
    out = {}
    for c in CORNERS:
        w = weights.get(c, 0.0)
        out[f"zr_{c}"] = w * base
        out[f"vr_{c}"] = w * vel
    return out


def simulated_session(
    path: str | Path,
    car_path: str | Path,
    *,
    duration_s: float = 60.0,
    kind: str = "heave",
    physics_dt_s: float = 0.001,
    sample_dt_s: float = 0.005,
    seed: int = 0,
    raw: bool = False,
    **write_kw: Any,
) -> Path:
    """Simulate the nominal car (rig.model, full7) under a random rig input and write it as a session.

    Physics at ``physics_dt_s`` (first-order hold), sensors sampled every ``sample_dt_s`` (the DBC
    rate), the car YAML attached as ``car.yaml`` (so the analysis finds its nominal car).
    """
    from rig.model import build_model, load_car

    car = load_car(car_path)
    model = build_model(car, "full7")
    n = round(duration_s / physics_dt_s)
    exc = excitation(kind, n, physics_dt_s, car=car, seed=seed)
    u = np.zeros((len(model.input_names), n))
    for i, name in enumerate(model.input_names):
        if name in exc:
            u[i] = exc[name]
    roles = simulate_roles(model, u, physics_dt_s, static_loads_n=model.static_corner_loads_n())
    step = round(sample_dt_s / physics_dt_s)
    sampled = {r: v[::step] for r, v in roles.items()}
    for name in model.input_names:
        if name.startswith("f_"):
            sampled[f"cmd_aero_{name[2:]}"] = np.zeros(sampled["wheelpan_fl"].shape[-1])
    meta = {"car_name": car.name, "plan_name": f"random_{kind}", "physics_dt_s": str(physics_dt_s)}
    attachments = {"car.yaml": Path(car_path).read_bytes()}
    return write_session(
        path, sampled, metadata=meta, attachments=attachments, raw=raw, seed=seed, **write_kw
    )
