"""Synthetic MCAP sessions in the rig/daq/format.py layout, for tests and benchmarks of the analysis.

:func:`write_session` turns role-keyed signals (SI, one value per cycle) into the frames a logger
would have recorded: one decoded ``/can/<Message>`` channel per DBC message (values quantised by
the DBC scaling through :class:`rig.can.codec.Codec`), optionally ``/can/raw`` with the encoded
frames, the session metadata and the attachments (:class:`rig.daq.writer.SessionWriter`). Frames can
be dropped to test gap handling. :func:`recorded_roles` gives the role signals of a model run as the car
daemon's sensors sample them (the one sensor chain, :class:`rig.core.sensors.SensorChain`);
:func:`simulate_roles` the true role signals at every physics step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rig.can.codec import Codec
from rig.core.corners import CORNERS
from rig.core.protocol import DEFAULT_ACTUATORS
from rig.core.sensors import Imperfection, SensorChain, message_roles, sensor_layout, true_roles
from rig.daq.writer import SessionWriter, dbc_channels, raw_frame_json, session_metadata, values_json


@dataclass(frozen=True, kw_only=True)
class SynthOptions:
    """How :func:`write_session` makes the frames of a synthetic session.

    ``start_index``: SampleIdx of the first sample (16-bit, wraps like the car's); ``t0_ns``: the time of
    sample index 0 (ns since the Unix epoch); ``drop``: message -> frame numbers (0-based) left out (lost
    frames); ``late``: message -> frame numbers received just after the next frame of their message
    (reordered); ``raw``: also ``/can/raw``; ``exact``: every frame through ``Codec.encode``/``decode`` (real
    counters and checksums, about 40 us a frame), else quantised by the DBC scaling with numpy and the raw
    frames carry the packed little-endian signals with Counter/Checksum left 0 (fast; the analysis reads
    only the decoded channels); ``chunk_size``: MCAP chunk bytes. Receive times are the sample times plus
    ``latency_s`` with +-50 % jitter, plus a uniform extra delay in ``[0, jitter_s)`` (bursty delivery,
    like the controller's command frames; a frame is never received before the previous frame of its
    message, as on a CAN bus), seeded by ``seed``. ``batch``: records written in batches
    (:meth:`rig.daq.writer.SessionWriter.write_records`: the same records, but each its own sequence
    number; several times faster, for long benchmark sessions).
    """

    start_index: int = 0
    t0_ns: int = 1_800_000_000 * 10**9
    drop: Mapping[str, Sequence[int]] = field(default_factory=dict)
    late: Mapping[str, Sequence[int]] = field(default_factory=dict)
    raw: bool = False
    exact: bool = False
    chunk_size: int = 1 << 16
    latency_s: float = 0.0004
    jitter_s: float = 0.0
    seed: int = 0
    batch: bool = False


BATCH_RECORDS = 1 << 17


def write_session(
    path: str | Path,
    role_signals: Mapping[str, np.ndarray],
    *,
    codec: Codec | None = None,
    metadata: Mapping[str, str] | None = None,
    attachments: Mapping[str, bytes] | None = None,
    options: SynthOptions = SynthOptions(),
) -> Path:
    """Write a session file; returns its path.

    ``role_signals``: role -> samples, one per cycle of the role's message (the DBC cycle time),
    starting at sample index ``options.start_index``. Model input names ``vr_<c>`` fill the wheelpan
    command Velocity signals. Every message whose data signals all have a role given is written
    (:func:`rig.core.sensors.message_roles`); ``metadata`` overrides the defaults of the session record.
    """
    codec = codec or Codec()
    rng = np.random.default_rng(options.seed)
    drop = {k: set(v) for k, v in options.drop.items()}
    late = {k: set(v) for k, v in options.late.items()}
    streams = []
    for m in codec.db.messages:
        sig_roles = dict(message_roles(m, actuators=DEFAULT_ACTUATORS))
        if not sig_roles or not all(role in role_signals for role in sig_roles.values()):
            continue
        arrays = {sig: np.asarray(role_signals[role], dtype=float) for sig, role in sig_roles.items()}
        indexed = "SampleIdx" in {s.name for s in m.signals}
        streams.append((m, (m.cycle_time or 0) / 1000.0, arrays, indexed))
    streams.sort(key=lambda s: not s[3])  # sensor frames first at each sample, then the commands
    n = min(min(a.shape[-1] for a in s[2].values()) for s in streams) if streams else 0
    frames = {
        m.name: _frames(codec, m.name, arrays, n, options.start_index if indexed else None, options.exact)
        for m, _cycle, arrays, indexed in streams
    }
    meta = {
        **session_metadata(
            dbc_name="rig.dbc", physics_dt_s=0.001, source="rig.analysis.synth", start_ns=options.t0_ns
        ),
        **(metadata or {}),
    }
    with SessionWriter(
        path,
        channels=dbc_channels(m for m, *_ in streams),
        metadata=meta,
        attachments=attachments or {},
        raw=options.raw,
        attach_time_ns=options.t0_ns,
        chunk_size=options.chunk_size,
    ) as writer:
        last_ns: dict[str, int] = {}
        pending: tuple[list[int], list[str | None], list[bytes]] = ([], [], [])
        held: dict[str, tuple[bytes | None, bytes]] = {}  # a late frame, until the next one is sent

        def emit(t_ns: int, name: str, raw: bytes | None, decoded: bytes) -> None:
            if not options.batch:
                writer.write(t_ns, raw=raw, message=name, values=decoded)
                return
            if raw is not None:
                pending[0].append(t_ns)
                pending[1].append(None)
                pending[2].append(raw)
            pending[0].append(t_ns)
            pending[1].append(name)
            pending[2].append(decoded)

        for k in range(n):
            if len(pending[0]) >= BATCH_RECORDS:
                writer.write_records(*pending)
                pending = ([], [], [])
            for m, cycle_s, _arrays, _indexed in streams:
                if k in drop.get(m.name, ()):
                    continue
                decoded, data = frames[m.name]
                delay_s = options.latency_s * (0.5 + rng.random()) + (
                    options.jitter_s * rng.random() if options.jitter_s else 0.0
                )
                t_ns = max(
                    options.t0_ns + int(((options.start_index + k) * cycle_s + delay_s) * 1e9),
                    last_ns.get(m.name, 0),
                )
                last_ns[m.name] = t_ns
                raw = raw_frame_json(m.frame_id, data[k]) if options.raw else None
                if k in late.get(m.name, ()):
                    held[m.name] = (raw, decoded[k])
                    continue
                emit(t_ns, m.name, raw, decoded[k])
                if m.name in held:
                    emit(t_ns, m.name, *held.pop(m.name))
        for name, frame in held.items():
            emit(last_ns[name], name, *frame)
        writer.write_records(*pending)
        per_message = {
            m.name: {"frames": n - len(drop.get(m.name, ())), "lost": len(drop.get(m.name, ())), "corrupt": 0}
            for m, *_ in streams
        }
        writer.close({"messages": per_message, "unknown": {}})
    return Path(path)


def _frames(
    codec: Codec, msg: str, arrays: Mapping[str, np.ndarray], n: int, start_index: int | None, exact: bool
) -> tuple[list[bytes], list[bytes]]:
    """(decoded JSON payloads, raw data bytes) of ``n`` frames of one message."""
    m = codec.message(msg)
    if exact:
        payloads, datas = [], []
        for k in range(n):
            values = {sig: float(a[k]) for sig, a in arrays.items()}
            if start_index is not None:
                values["SampleIdx"] = (start_index + k) % 65536
            frame = codec.encode(msg, values, timestamp=0.0)
            payloads.append(values_json(codec.decode(frame).values))
            datas.append(bytes(frame.data))
        return payloads, datas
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
    return payloads, datas


def simulate_roles(
    model: Any, u: np.ndarray, dt_s: float, *, static_loads_n: Mapping[str, float] | None = None
) -> dict[str, np.ndarray]:
    """True role signals (SI, no sensor imperfection) at every physics step of a model simulation
    (rig.model.simulate) under inputs ``u`` (inputs x time): :func:`rig.core.sensors.true_roles`, with
    ``static_loads_n`` (corner -> N) added to the load cells."""
    from rig.model.simulate import simulate

    y = simulate(model, u, dt_s)
    return true_roles(
        y,
        u,
        output_names=model.output_names,
        input_names=model.input_names,
        static_loads_n=static_loads_n or {},
    )


def recorded_roles(
    model: Any,
    u: np.ndarray,
    dt_s: float,
    *,
    codec: Codec | None = None,
    imperfections: Mapping[str, Imperfection] = {},
    seed: int = 0,
    start_step: int = 0,
) -> dict[str, np.ndarray]:
    """Role signals of a model simulation (inputs ``u``, inputs x time, at the physics step ``dt_s``) as
    the car daemon records them: the sensor and command messages of ``codec`` (default ``dbc/rig.dbc``)
    on their DBC schedule through the one sensor chain (:class:`rig.core.sensors.SensorChain`: static
    loads, ``imperfections``, noise seeded by ``seed``); only samples from physics step ``start_step``
    on. Role -> samples, one per cycle of its message (what :func:`write_session` takes)."""
    from rig.model.simulate import simulate

    codec = codec or Codec()
    layout = sensor_layout(codec.db.messages, dt_s=dt_s, actuators=tuple(model.car.actuators))
    chain = SensorChain(
        layout,
        output_names=model.output_names,
        input_names=model.input_names,
        static_loads_n=model.static_corner_loads_n(),
        imperfections=imperfections,
        seed=seed,
        dt_s=dt_s,
    )
    return chain.role_samples(simulate(model, u, dt_s), u, start_step=start_step)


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
        "pitch": {"fl": car.a_m, "fr": car.a_m, "rl": -car.b_m, "rr": -car.b_m} if kind == "pitch" else {},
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
    seed: int = 0,
    codec: Codec | None = None,
    options: SynthOptions | None = None,
) -> Path:
    """Simulate the nominal car (rig.model, full7) under a random rig input and write it as a session.

    Physics at ``physics_dt_s`` (first-order hold), sensors sampled on the DBC schedule of ``codec``
    (:func:`recorded_roles`, ideal sensors), the car YAML attached as ``car.yaml`` (so the analysis finds
    its nominal car); ``options`` default to ``SynthOptions(seed=seed)``.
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
    roles = recorded_roles(model, u, physics_dt_s, codec=codec, seed=seed)
    meta = {"car_name": car.name, "plan_name": f"random_{kind}", "physics_dt_s": str(physics_dt_s)}
    attachments = {"car.yaml": Path(car_path).read_bytes()}
    options = options or SynthOptions(seed=seed)
    return write_session(path, roles, codec=codec, metadata=meta, attachments=attachments, options=options)
