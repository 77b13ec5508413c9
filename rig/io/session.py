"""``rig import``: a car's log + MAP file -> an MCAP session in the rig/daq/format.py layout.

The session is written by the logger's writer (:class:`rig.daq.writer.SessionWriter`), so
:func:`rig.analysis.reader.read_session` (``rig process``, ``rig modal``) reads it unchanged: each role goes
into the decoded channel ``/can/<Message>`` with the signal name that carries that role on the rig
(rig/core/protocol.py, the ``dbc/rig.dbc`` grouping: ``acc_unsprung_fl`` -> ``/can/CarAccUnsprungF``
``AccUnsprungFL``), SI values, a ``SampleIdx`` per sample and the channel metadata ``cycle_time_ms`` =
1000 / rate. Sample ``k`` of the uniform time base is at ``t = k / rate`` from the log's time zero (its
first frame, or the CSV time 0),
``SampleIdx = k`` and ``log_time`` = the log's absolute start + t. A CAN log's frames go to ``/can/raw``
unchanged (with their recorded times), so ``rig replay SESSION.mcap`` plays the car's own bus.

Resampling onto one uniform time base at ``rate_hz`` (MAP ``rate_hz``, default the fastest mapped
channel), over the span all mapped channels cover (:func:`to_uniform`):

* first every channel's times are snapped to its own sample grid (``j / own_rate`` from the time zero)
  when all lie within a quarter of its period of it: a CAN frame arrives a bus latency after its sample
  was taken, and that latency is not sampling time (the largest shift is recorded as ``snap_shift_s``);
* ``on-grid``: a channel at the session rate is placed on the grid by its sample numbers (no
  interpolation, values exact); missing samples are filled linearly and counted;
* ``linear``: a slower channel is interpolated linearly onto the grid (upsampling; no new content; its
  own samples fall on grid points when the rates are integer multiples, and are kept exactly);
* ``polyphase``: a faster channel is placed on its own uniform grid, then decimated with
  ``scipy.signal.resample_poly`` (anti-aliasing FIR, Kaiser window beta 5, the scipy default), then put on
  the session grid by linear interpolation when the two grids are offset.

The method per role is recorded in the session metadata (``import.resample``, JSON).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import orjson
import yaml
from tqdm import tqdm

from rig.core.protocol import ROLES
from rig.core.resample import POLYPHASE_WINDOW, polyphase
from rig.core.results import jsonable
from rig.daq import format as fmt
from rig.daq.writer import DecodedChannel, SessionWriter, nominal_car_yaml, raw_frame_json, session_metadata
from rig.errors import ConfigError, SessionReadError
from rig.io.formats import SourceLog, format_for
from rig.io.mapping import MapFile, load_map
from rig.io.units import SI_UNIT, role_quantity, same_unit, si_factor

if TYPE_CHECKING:
    import can

WRAP = 65536
PROGRESS_SAMPLES = 100_000
"""Sessions of at least this many samples get a bar while written (``progress``)."""
SNAP_TOLERANCE = 0.25
"""Largest distance (in sample periods) of an ``on-grid`` sample from its grid point."""

ROLE_SIGNALS: dict[str, tuple[str, str]] = {}
for _key, _role in ROLES.items():
    ROLE_SIGNALS.setdefault(_role, _key)
"""Role -> (message, signal) of the rig session layout (first, i.e. dbc/rig.dbc, grouping)."""


@dataclass
class Uniform:
    """Role signals on one grid ``t = (k0 + k) * dt_s`` (k = 0 .. n-1), SI, with how each was made."""

    dt_s: float
    k0: int
    values: dict[str, np.ndarray]
    methods: dict[str, dict[str, Any]]

    @property
    def n(self) -> int:
        return int(next(iter(self.values.values())).shape[-1])

    @property
    def t_s(self) -> np.ndarray:
        return (self.k0 + np.arange(self.n)) * self.dt_s


@dataclass(frozen=True)
class ImportResult:
    """What ``rig import`` wrote: the session file, the source format, the session rate (Hz), its samples
    from ``t0_s`` (s after the log's time zero), per role where it came from and how it was resampled
    (channel, unit, factor, sign, offset, location, method, ...: the session's ``import.resample``),
    the warnings, the raw CAN frames copied and the frames (or lines) skipped, by cause.

    JSON (``rig import --json``): ``output``, ``format``, ``rate_hz``, ``samples``, ``t0_s``,
    ``duration_s``, ``raw_frames``, ``skipped``, ``roles``, ``warnings``. :meth:`summary`: the same for a
    reader."""

    output: Path
    format: str
    rate_hz: float
    n_samples: int
    t0_s: float
    roles: Mapping[str, Mapping[str, Any]]
    warnings: tuple[str, ...] = ()
    raw_frames: int = 0
    skipped: Mapping[str, int] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.rate_hz

    @property
    def methods(self) -> list[str]:
        """The resampling methods used (on-grid, linear, polyphase), each once, sorted."""
        return sorted({r["method"] for r in self.roles.values()})

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {
                "output": str(self.output),
                "format": self.format,
                "rate_hz": self.rate_hz,
                "samples": self.n_samples,
                "t0_s": self.t0_s,
                "duration_s": self.duration_s,
                "raw_frames": self.raw_frames,
                "skipped": self.skipped,
                "roles": self.roles,
                "warnings": self.warnings,
            }
        )

    def summary(self) -> str:
        """Lines for a reader: the session, one line per role (channel, source rate, method), the
        frames skipped by cause."""
        lines = [
            f"{self.output}: {self.format}, {self.n_samples} samples at {self.rate_hz:g} Hz from "
            f"t = {self.t0_s:g} s ({self.duration_s:g} s)",
            f"roles ({len(self.roles)}):",
        ]
        width = max((len(r) for r in self.roles), default=0)
        for role, info in self.roles.items():
            rate = info.get("source_rate_hz")
            cal = info.get("calibration")
            lines.append(
                f"  {role:<{width}}  <- {info['channel']} [{info['unit']}]"
                + (f" {next(iter(cal))}" if cal else "")
                + (f", {rate:g} Hz" if rate else "")
                + f", {info.get('method', '?')}"
            )
        if self.raw_frames:
            lines.append(f"CAN frames: {self.raw_frames} copied to /can/raw")
        skipped = ", ".join(f"{n} {cause}" for cause, n in self.skipped.items())
        lines.append(f"skipped: {skipped or 'nothing'}")
        return "\n".join(lines)


def _period_s(t: np.ndarray, where: str) -> float:
    if t.size < 2:
        raise SessionReadError(f"{where}: {t.size} sample(s); cannot find its sample rate")
    period = float(np.median(np.diff(t)))
    if period <= 0:
        raise SessionReadError(f"{where}: samples share one time stamp; cannot find its sample rate")
    return period


def _nice_rate(rate_hz: float) -> float:
    """A measured rate rounded to the nearest integer Hz when within 0.5 % of it (timestamp jitter)."""
    r = round(rate_hz)
    return float(r) if r > 0 and abs(rate_hz / r - 1.0) < 0.005 else rate_hz


def _snap(t: np.ndarray, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, int, float] | None:
    """Sample numbers ``round(t / dt)`` and values (duplicates dropped), their count and the largest
    shift (s), or None when some sample is more than SNAP_TOLERANCE periods off the grid."""
    pos = t / dt
    k = np.round(pos).astype(np.int64)
    shift = float(np.max(np.abs(pos - k)))
    if shift > SNAP_TOLERANCE:
        return None
    keep = np.concatenate([[True], np.diff(k) > 0])
    return k[keep], v[keep], int(np.count_nonzero(~keep)), shift * dt


def to_uniform(
    series: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    rate_hz: float | None = None,
    where: Mapping[str, str] | None = None,
) -> Uniform:
    """Put role series ``role -> (t_s, values)`` on one uniform grid (module docstring).

    First each channel's times are snapped to its own sample grid ``j / own_rate`` when every sample
    lies within SNAP_TOLERANCE periods of it (a CAN frame arrives a bus latency after its sample was
    taken: the latency is not sampling time); the shift is recorded (``snap_shift_s``).
    """
    where = where or {}
    periods = {r: _period_s(t, where.get(r, r)) for r, (t, _v) in series.items()}
    rate = float(rate_hz) if rate_hz else _nice_rate(1.0 / min(periods.values()))
    dt = 1.0 / rate
    placed: dict[str, tuple[np.ndarray, np.ndarray, float, dict[str, Any]]] = {}
    for role, (t, v) in series.items():
        own_rate = _nice_rate(1.0 / periods[role])
        if abs(own_rate / rate - 1.0) < 0.01:
            own_rate = rate
        info: dict[str, Any] = {"source_rate_hz": own_rate, "source_samples": int(t.size)}
        snapped = _snap(t, v, 1.0 / own_rate)
        if snapped is not None:
            k, vals, info["duplicates"], info["snap_shift_s"] = snapped
            placed[role] = (k / own_rate, vals, own_rate, info)
        else:
            info["snap_shift_s"] = None
            placed[role] = (t, v, own_rate, info)
    start = max(float(p[0][0]) for p in placed.values())
    end = min(float(p[0][-1]) for p in placed.values())
    if end <= start:
        spans = {r: (round(float(p[0][0]), 6), round(float(p[0][-1]), 6)) for r, p in placed.items()}
        raise SessionReadError(f"mapped channels do not overlap in time: {spans}")
    k0 = int(np.ceil(start / dt - 1e-6))
    n = int(np.floor(end / dt + 1e-6)) - k0 + 1
    grid = k0 + np.arange(n)
    grid_t = grid * dt
    values: dict[str, np.ndarray] = {}
    methods: dict[str, dict[str, Any]] = {}
    for role, (t, v, own_rate, info) in placed.items():
        if own_rate == rate and info["snap_shift_s"] is not None:
            k = np.round(t * rate).astype(np.int64)
            values[role] = np.interp(grid, k, v)
            info["filled"] = int(np.count_nonzero(~np.isin(grid, k)))
            info["method"] = "on-grid"
        elif own_rate <= rate:
            values[role] = np.interp(grid_t, t, v)
            info["method"] = "linear"
        else:
            own_dt = 1.0 / own_rate
            j0 = int(np.round(t[0] / own_dt))
            own_t = (j0 + np.arange(int(np.round(t[-1] / own_dt)) - j0 + 1)) * own_dt
            own_v = np.interp(own_t, t, v)
            dec, up, down = polyphase(own_v, own_rate, rate)
            dec_t = own_t[0] + np.arange(dec.size) / rate
            values[role] = np.interp(grid_t, dec_t, dec)
            info.update(
                method="polyphase",
                up=up,
                down=down,
                window=POLYPHASE_WINDOW,
                filled=max(0, int(own_t.size - t.size)),
            )
        methods[role] = info
    return Uniform(dt_s=dt, k0=k0, values=values, methods=methods)


def _si_series(
    log: SourceLog, mapping: MapFile
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], dict[str, dict[str, Any]]]:
    series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    info: dict[str, dict[str, Any]] = {}
    for role, spec in mapping.channels.items():
        where = f"{mapping.path}: channels.{role}"
        ch = log.channel(spec.channel, where=where)
        unit = spec.unit if spec.unit is not None else ch.unit
        if not unit:
            raise ConfigError(
                f"{where}: channel {ch.name!r} of {log.path} states no unit; give 'unit' "
                f"(needs a {role_quantity(role).replace('_', ' ')}, e.g. {SI_UNIT[role_quantity(role)]})"
            )
        factor = si_factor(unit, role, where=f"{where} ({ch.name})")
        cal = spec.calibration
        if cal is None and spec.unit is not None and ch.unit and not same_unit(spec.unit, ch.unit):
            raise ConfigError(
                f"{where}: MAP unit {spec.unit!r} disagrees with {log.path}'s unit {ch.unit!r} "
                f"for {ch.name!r}"
            )
        if ch.t_s.size < 2:
            raise SessionReadError(f"{where}: channel {ch.name!r} has {ch.t_s.size} sample(s) in {log.path}")
        value = ch.values if cal is None else cal.apply(ch.values)
        series[role] = (ch.t_s, spec.sign * (value - spec.offset) * factor)
        info[role] = {
            "channel": ch.name,
            "unit": unit,
            "factor": factor,
            "sign": spec.sign,
            "offset": spec.offset,
            "location": list(spec.location) if spec.location else None,
            "calibration": cal.to_json() if cal else None,
            "source_unit": ch.unit,
        }
    return series, info


def _car_attachment(mapping: MapFile, car: str | Path | None) -> tuple[bytes | None, str]:
    """The nominal car YAML (truth removed) with the MAP's sprung sensor locations as its sensor points
    (not for a quarter-car-only file, whose body is the one point it moves)."""
    path = car if car is not None else mapping.car
    if path is None:
        return None, ""
    from rig.model import car_from_dict

    data = yaml.safe_load(nominal_car_yaml(path))
    if not car_from_dict(data, path=str(path)).quarter_only:  # a quarter car's body is one point
        sensors = dict(data.get("sensors") or {})
        for role, spec in mapping.channels.items():
            if role.startswith("acc_sprung_") and spec.location is not None:
                sensors[role[len("acc_sprung_") :]] = {"x_m": spec.location[0], "y_m": spec.location[1]}
        if sensors:
            data["sensors"] = sensors
            car_from_dict(data, path=str(path))
    return yaml.safe_dump(data, sort_keys=False).encode(), str(data.get("name", ""))


def import_log(
    log_path: str | Path,
    *,
    map_path: str | Path,
    output: str | Path,
    dbc: str | Path | Sequence[str | Path] | None = None,
    strict: bool = True,
    format_name: str | None = None,
    car: str | Path | None = None,
    rate_hz: float | None = None,
    progress: bool = False,
) -> ImportResult:
    """Import one log as a session (module docstring). Raises RigError subclasses; warnings are returned.
    ``progress``: tqdm bars on stderr for a large log (reading, :data:`rig.io.formats.LARGE_LOG_BYTES`)
    and for writing a long session."""
    mapping = load_map(map_path)
    cls = format_for(log_path, format_name or mapping.format)
    car_yaml, car_name = _car_attachment(mapping, car)
    log = cls(log_path, dbc=dbc, strict=strict, time_column=mapping.time_column, progress=progress).read()
    series, info = _si_series(log, mapping)
    uni = to_uniform(
        series,
        rate_hz=rate_hz or mapping.rate_hz,
        where={r: f"{mapping.path}: channels.{r} ({info[r]['channel']})" for r in series},
    )
    if uni.k0 < 0 or uni.k0 >= WRAP:
        raise SessionReadError(
            f"{log_path}: data start {uni.k0 * uni.dt_s:g} s after the log's time zero is outside "
            f"0 .. {WRAP * uni.dt_s:g} s (the session's 16-bit sample index at {1 / uni.dt_s:g} Hz)"
        )
    for role, m in uni.methods.items():
        info[role].update(m)
    t_zero_ns = log.t_zero_ns if log.t_zero_ns is not None else 0
    warnings = log.warnings.summary()
    for role, m in uni.methods.items():
        if m.get("filled"):
            warnings.append(
                f"{info[role]['channel']} ({role}): {m['filled']} missing sample(s) filled by "
                f"linear interpolation"
            )
    warnings += _role_warnings(series)
    attachments = {"map.yaml": mapping.text.encode()}
    if car_yaml is not None:
        attachments[fmt.ATTACH_CAR] = car_yaml
    for dbc_path in log.dbc_paths:
        attachments[Path(dbc_path).name] = Path(dbc_path).read_bytes()
    metadata = {
        **session_metadata(
            car_name=car_name,
            plan_name=f"import:{Path(log_path).stem}",
            dbc_name=",".join(Path(p).name for p in log.dbc_paths),
            source=f"rig import ({log.format})",
            start_ns=t_zero_ns,
        ),
        "import.format": log.format,
        "import.source_file": str(log_path),
        "import.rate_hz": repr(1.0 / uni.dt_s),
        "import.t0_s": repr(uni.k0 * uni.dt_s),
        "import.time_zero_ns": str(t_zero_ns),
        "import.resample": json.dumps(uni.methods),
        "import.map": json.dumps(mapping.to_json()),
        "import.header": json.dumps(log.header),
        "import.warnings": json.dumps(warnings),
    }
    write_uniform(
        output,
        uni,
        sources={role: str(info[role]["channel"]) for role in uni.values},
        t_zero_ns=t_zero_ns,
        metadata=metadata,
        attachments=attachments,
        frames=log.frames,
        progress=progress and uni.n >= PROGRESS_SAMPLES,
    )
    return ImportResult(
        output=Path(output),
        format=log.format,
        rate_hz=1.0 / uni.dt_s,
        n_samples=uni.n,
        t0_s=uni.k0 * uni.dt_s,
        roles=info,
        warnings=tuple(warnings),
        raw_frames=len(log.frames),
        skipped=dict(log.skipped),
    )


_MOTION_PREFIXES = ("acc_", "gyro_", "disp_", "wheelpan_", "cmd_", "load_")


def _role_warnings(roles: Iterable[str]) -> list[str]:
    """A map whose only motion channels are damper travel: the session gives no modes (an output-only
    analysis needs accelerations or displacements against the ground); name the roles a body, wheel or
    road displacement sensor maps to instead."""
    roles = sorted(roles)
    dampers = [r for r in roles if r.startswith("damper_")]
    if not dampers or any(r.startswith(_MOTION_PREFIXES) for r in roles):
        return []
    return [
        f"only damper travel is mapped ({', '.join(dampers)}): damper_<c> is wheel-to-body travel (a shock "
        f"pot); a body, wheel or road displacement sensor (LVDT, laser, string pot) maps to "
        f"disp_sprung_<c>, disp_unsprung_<c> or disp_road_<c>; modes need one of those or acc_unsprung_<c>"
    ]


def write_uniform(
    path: str | Path,
    uni: Uniform,
    *,
    sources: Mapping[str, str] | None = None,
    t_zero_ns: int,
    metadata: Mapping[str, str],
    attachments: Mapping[str, bytes],
    frames: Sequence[can.Message] = (),
    progress: bool = False,
) -> Path:
    """Write role signals on their grid as a session (module docstring layout): each role into the
    decoded channel of its rig message (:data:`ROLE_SIGNALS`), one record per grid sample at
    ``t_zero_ns + t``, and ``frames`` (a CAN log's own frames) on ``/can/raw`` in time order among them,
    in one batch through :meth:`SessionWriter.write_records` (a tqdm bar with ``progress``). Each
    signal's schema names its role and, from ``sources`` (role -> the log's own channel name), the
    channel it came from."""
    names = dict(sources or {})
    groups: dict[str, dict[str, str]] = {}
    for role in uni.values:
        msg, sig = ROLE_SIGNALS[role]
        groups.setdefault(msg, {})[sig] = role
    channels = [
        DecodedChannel(
            msg,
            {**{sig: SI_UNIT[role_quantity(role)] for sig, role in sig_roles.items()}, "SampleIdx": ""},
            cycle_time_ms=1000.0 * uni.dt_s,
            source="rig import",
            roles=sig_roles,
            sources={sig: names[role] for sig, role in sig_roles.items() if role in names},
        )
        for msg, sig_roles in groups.items()
    ]
    columns = {
        msg: [(sig, uni.values[role].tolist()) for sig, role in sig_roles.items()]
        for msg, sig_roles in groups.items()
    }
    stats = {
        "messages": {msg: {"frames": uni.n, "lost": 0, "corrupt": 0} for msg in groups},
        "unknown": {},
        "totals": {"frames": uni.n * len(groups), "lost": 0, "corrupt": 0, "unknown": 0},
    }
    with SessionWriter(
        path,
        channels=channels,
        metadata=metadata,
        attachments=attachments,
        raw=bool(frames),
        attach_time_ns=t_zero_ns,
    ) as writer:
        records = _Records(uni, columns, frames, t_zero_ns)
        bar = tqdm(total=uni.n, desc="writing", unit="sample", disable=not progress, leave=False)
        for lo in range(0, max(uni.n, 1), _WRITE_BLOCK):
            hi = min(lo + _WRITE_BLOCK, uni.n)
            writer.write_records(*records.block(lo, hi))
            bar.update(hi - lo)
        bar.close()
        writer.close(stats)
    return Path(path)


_WRITE_BLOCK = 4096


class _Records:
    """The records of :func:`write_uniform` in file order, a block of grid samples at a time: per sample
    the log's frames at or before it (after the previous sample, in log order), then one row per
    message; frames after the last sample at the end."""

    def __init__(
        self,
        uni: Uniform,
        columns: Mapping[str, list[tuple[str, list[float]]]],
        frames: Sequence[can.Message],
        t_zero_ns: int,
    ) -> None:
        self.uni, self.columns, self.frames = uni, columns, frames
        self.names: list[str | None] = list(columns)
        self.raw_ns = np.array([round(m.timestamp * 1e9) for m in frames], dtype=np.int64)
        self.grid_ns = t_zero_ns + np.rint((uni.k0 + np.arange(uni.n)) * uni.dt_s * 1e9).astype(np.int64)
        self.frame_at = np.searchsorted(self.grid_ns, np.maximum.accumulate(self.raw_ns), side="left")

    def block(self, lo: int, hi: int) -> tuple[np.ndarray, list[str | None], list[bytes]]:
        """Times, messages and payloads of samples ``lo:hi`` and their frames (all the rest at the end)."""
        j_lo, j_hi = np.searchsorted(self.frame_at, [lo, hi if hi < self.uni.n else self.uni.n + 1])
        payloads: list[bytes] = []
        for k in range(lo, hi):
            index = (self.uni.k0 + k) % WRAP
            for cols in self.columns.values():
                row = {sig: col[k] for sig, col in cols}
                row["SampleIdx"] = index
                payloads.append(orjson.dumps(row))
        payloads += [_raw_json(self.frames[j]) for j in range(j_lo, j_hi)]
        per = len(self.names)
        times = np.concatenate([np.repeat(self.grid_ns[lo:hi], per), self.raw_ns[j_lo:j_hi]])
        # twice the sample a record goes with, plus one for a message row: a sample's frames come first
        slot = np.concatenate([2 * np.repeat(np.arange(lo, hi), per) + 1, 2 * self.frame_at[j_lo:j_hi]])
        messages = self.names * (hi - lo) + [None] * int(j_hi - j_lo)
        order = np.argsort(slot, kind="stable")
        pick = order.tolist()
        return times[order], [messages[i] for i in pick], [payloads[i] for i in pick]


def _raw_json(msg: can.Message) -> bytes:
    return raw_frame_json(msg.arbitration_id, bytes(msg.data), extended=msg.is_extended_id, fd=msg.is_fd)
