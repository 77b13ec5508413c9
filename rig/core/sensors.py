"""The sensor chain: what a sensor reports of the model's outputs (roles, imperfections, schedule).

A sensor of role ``r`` reports ``round((gain * true(t - latency) + offset + noise) / lsb) * lsb``
(:class:`Imperfection`); roles and role families are those of :mod:`rig.core.protocol`. Imperfections come
from the rig file's ``daq.sensors`` (the DAQ as specified) followed in series by the car file's
``truth.sensors`` (what the "real" car's sensors do besides, never recorded): :func:`car_imperfections`.

One chain for everyone: :func:`role_source` maps a role to the model output or input it reads,
:func:`sensor_layout` gives each DBC message's sample schedule and (signal, role) pairs, and
:class:`SensorChain` applies the imperfections, per physics step (the car daemon) or over a whole history
(the synthetic sessions and the diagnosis), with identical values, noise included. Plain names and arrays
only: the model, the codec and the daemon sit above this module.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from rig.core.corners import CORNERS
from rig.core.protocol import ROLES, SIGNAL_ROLES, VELOCITY_FEEDFORWARD, WHEELPAN_COMMANDS, aero_roles
from rig.core.schema import Param, check_mapping
from rig.errors import ConfigError

_IMPERFECTION = {
    "noise_sd": Param(default=0.0, min=0.0, doc="white noise standard deviation, SI"),
    "offset": Param(default=0.0, doc="added offset, SI"),
    "gain": Param(default=1.0, doc="scale factor"),
    "lsb": Param(default=0.0, min=0.0, doc="quantisation step (0: only the DBC scaling)"),
    "latency_s": Param(default=0.0, min=0.0, doc="delay, rounded to physics steps"),
}
ROLE_FAMILIES = ("acc_sprung", "acc_unsprung", "gyro", "load", "damper", "wheelpan")
_SAMPLE_IDX = "SampleIdx"  # the sample-number header signal of the sensor messages


@dataclass(frozen=True)
class Imperfection:
    """Sensor imperfection: measured = round((gain * true(t - latency) + offset + noise) / lsb) * lsb."""

    noise_sd: float = 0.0
    offset: float = 0.0
    gain: float = 1.0
    lsb: float = 0.0
    latency_s: float = 0.0

    def combine(self, other: Imperfection) -> Imperfection:
        """Both in series (noise powers add, latencies add, the coarser quantisation wins)."""
        return Imperfection(
            noise_sd=float(np.hypot(self.noise_sd, other.noise_sd)),
            offset=self.offset * other.gain + other.offset,
            gain=self.gain * other.gain,
            lsb=max(self.lsb, other.lsb),
            latency_s=self.latency_s + other.latency_s,
        )


def parse_imperfections(raw: Any, *, source: str, where: str) -> dict[str, Imperfection]:
    """``{role or family: {noise_sd, offset, gain, lsb, latency_s}}`` -> Imperfection per key."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{source}: {where}: expected a mapping of sensor roles, got {raw!r}")
    valid = set(SIGNAL_ROLES.values()) | set(ROLE_FAMILIES)
    out = {}
    for key, spec in raw.items():
        if key not in valid:
            raise ConfigError(
                f"{source}: {where}.{key}: unknown sensor role or family "
                f"(families: {', '.join(ROLE_FAMILIES)}; or a role such as load_fl)"
            )
        out[key] = Imperfection(
            **check_mapping(spec, _IMPERFECTION, source=source, where=f"{where}.{key}", error=ConfigError)
        )
    return out


def role_family(role: str) -> str:
    return next((f for f in ROLE_FAMILIES if role.startswith(f + "_")), role)


def imperfection_for(role: str, table: Mapping[str, Imperfection]) -> Imperfection:
    """The exact role's entry, else its family's, else none."""
    return table.get(role) or table.get(role_family(role)) or Imperfection()


class HasTruth(Protocol):
    """What :func:`car_imperfections` reads of a car (a :class:`rig.model.CarConfig`)."""

    path: str
    truth: Mapping[str, Any] | None


def car_imperfections(car: HasTruth, nominal: Mapping[str, Imperfection]) -> dict[str, Imperfection]:
    """The nominal (rig file) imperfections followed in series by the car's ``truth.sensors``."""
    truth = parse_imperfections((car.truth or {}).get("sensors"), source=car.path, where="truth.sensors")
    out = dict(nominal)
    for key, imp in truth.items():
        out[key] = imperfection_for(key, nominal).combine(imp)
    # a truth entry for a family also applies to roles that have their own nominal entry
    for key, imp in truth.items():
        if key in ROLE_FAMILIES:
            for role in [r for r in nominal if role_family(r) == key and r not in truth]:
                out[role] = nominal[role].combine(imp)
    return out


# ---- roles -> model outputs and inputs -------------------------------------------------------------


@dataclass(frozen=True)
class RoleSource:
    """Where a role's true value comes from: the model output or input ``name`` (the two name sets are
    disjoint); a load cell adds the static load of corner ``static_corner`` (gravity) to the dynamic
    ``f_cp``."""

    name: str
    static_corner: str | None = None


_GYRO_OUTPUTS = {"gyro_pitch": "theta_p_d", "gyro_roll": "theta_r_d"}
_ROLE_PREFIXES: tuple[tuple[str, str], ...] = (
    ("acc_sprung_", "acc_{}"),
    ("acc_unsprung_", "acc_u_{}"),
    ("load_", "f_cp_{}"),
    ("damper_", "damper_x_{}"),
    ("wheelpan_", "zr_{}"),  # the achieved wheelpan position is the model's road input
    ("cmd_wheelpan_", "zr_{}"),
    ("cmd_aero_", "f_{}"),
    ("vr_", "vr_{}"),  # the wheelpan commands' velocity feed-forward
)


def role_source(role: str) -> RoleSource | None:
    """The one mapping from roles to the model (None: no model quantity, e.g. ``gyro_yaw``).

    ``acc_sprung_<p>`` <- output ``acc_<p>``, ``acc_unsprung_<c>`` <- ``acc_u_<c>``, ``gyro_pitch`` /
    ``gyro_roll`` <- ``theta_p_d`` / ``theta_r_d``, ``load_<c>`` <- static load + ``f_cp_<c>``,
    ``damper_<c>`` <- ``damper_x_<c>``; inputs: ``wheelpan_<c>`` and ``cmd_wheelpan_<c>`` <- ``zr_<c>``
    (the achieved and the commanded position are one input offline), ``cmd_aero_<a>`` <- ``f_<a>``,
    ``vr_<c>`` <- ``vr_<c>``.
    """
    if role in _GYRO_OUTPUTS:
        return RoleSource(_GYRO_OUTPUTS[role])
    for prefix, template in _ROLE_PREFIXES:
        if role.startswith(prefix):
            rest = role[len(prefix) :]
            return RoleSource(template.format(rest), rest if prefix == "load_" else None)
    return None


def model_roles(input_names: Sequence[str]) -> tuple[str, ...]:
    """Every role a model run can give: the sensor roles, the wheelpan commands with their velocity
    feed-forward, and ``cmd_aero_<a>`` for each aero force input ``f_<a>``."""
    aero = tuple(f"cmd_aero_{name[2:]}" for name in input_names if name.startswith("f_"))
    commands = tuple(r for c in CORNERS for r in (f"cmd_wheelpan_{c}", f"vr_{c}"))
    return (*SIGNAL_ROLES.values(), *commands, *aero)


def true_roles(
    y: np.ndarray,
    u: np.ndarray,
    *,
    output_names: Sequence[str],
    input_names: Sequence[str],
    static_loads_n: Mapping[str, float],
) -> dict[str, np.ndarray]:
    """The true value (SI, no imperfection) of every role of :func:`model_roles` at every step, from
    outputs ``y`` (outputs, steps) and inputs ``u`` (inputs, steps) (:func:`role_source`); a role the
    model does not produce reads 0, as the car daemon's sensor of it does."""
    rows = {**dict(zip(output_names, y, strict=True)), **dict(zip(input_names, u, strict=True))}
    out: dict[str, np.ndarray] = {}
    for role in model_roles(input_names):
        src = role_source(role)
        if src is None or src.name not in rows:
            out[role] = np.zeros(y.shape[-1])
        elif src.static_corner is not None:
            out[role] = static_loads_n.get(src.static_corner, 0.0) + rows[src.name]
        else:
            out[role] = rows[src.name]
    return out


# ---- the sample schedule of the DBC messages -------------------------------------------------------


_WHEELPAN_COMMAND_ROLES = {
    **{key: role for key, role in ROLES.items() if key[0] in WHEELPAN_COMMANDS},
    **VELOCITY_FEEDFORWARD,
}


class _Named(Protocol):
    name: str


class DbcMessageLike(Protocol):
    """What the layout reads of a DBC message (a cantools ``Message``)."""

    name: str
    cycle_time: int | None

    @property
    def signals(self) -> Sequence[_Named]: ...


@dataclass(frozen=True)
class SensorMessage:
    """One sampled message: sample ``i`` is taken at physics step ``i * decimation``; ``channels`` are its
    (signal, role) pairs; ``indexed``: it carries ``SampleIdx`` (= i, wrapped by the codec)."""

    name: str
    decimation: int
    channels: tuple[tuple[str, str], ...]
    indexed: bool = True


def message_roles(
    message: DbcMessageLike, *, actuators: Sequence[str] | None = None
) -> tuple[tuple[str, str], ...]:
    """(signal, role) pairs of one DBC message: in a sensor message (one with ``SampleIdx``) each signal
    with a role in :data:`SIGNAL_ROLES`; with ``actuators`` (the car's aero actuators, YAML order) also the
    command signals (``RigWheelpanCmd<C>`` Position and Velocity, the ``RigAeroCmd`` forces)."""
    names = [s.name for s in message.signals]
    if _SAMPLE_IDX in names:
        return tuple((sig, SIGNAL_ROLES[sig]) for sig in names if sig in SIGNAL_ROLES)
    if actuators is None:
        return ()
    commands = {**_WHEELPAN_COMMAND_ROLES, **aero_roles(actuators)}
    return tuple((sig, commands[(message.name, sig)]) for sig in names if (message.name, sig) in commands)


def sensor_layout(
    messages: Iterable[DbcMessageLike], *, dt_s: float, actuators: Sequence[str] | None = None
) -> tuple[SensorMessage, ...]:
    """The sampled messages of a database at physics step ``dt_s``: every sensor message (``SampleIdx``
    and a cycle time) and, with ``actuators``, the command messages (:func:`message_roles`). A cycle
    time that is not a whole number of physics steps is a ConfigError naming the message."""
    out = []
    for message in messages:
        channels = message_roles(message, actuators=actuators)
        indexed = any(s.name == _SAMPLE_IDX for s in message.signals)
        if not message.cycle_time or not (indexed or channels):
            continue
        cycle_s = message.cycle_time * 1e-3
        decimation = round(cycle_s / dt_s)
        if decimation < 1 or abs(decimation * dt_s - cycle_s) > 1e-9:
            raise ConfigError(
                f"{message.name}: cycle time {message.cycle_time} ms is not a multiple of the "
                f"physics step {dt_s * 1e3:g} ms"
            )
        out.append(SensorMessage(message.name, decimation, channels, indexed))
    return tuple(out)


# ---- the chain ----------------------------------------------------------------------------------------

NOISE_BLOCK = 1024
"""Normal draws per refill of a channel's noise stream on the per-step path (the values do not depend
on it: blocked draws of a numpy Generator equal one long draw)."""


class NoiseStream:
    """The standard normal draws z_0, z_1, ... of one channel: one numpy ``Generator`` (PCG64) per
    channel, seeded by ``SeedSequence([seed, crc32(key)])``, so every channel has its own stream and
    sample ``n`` of a channel gets ``z_n`` whichever path asks, in whatever order."""

    def __init__(self, seed: int, key: str) -> None:
        self._seed = np.random.SeedSequence([seed, zlib.crc32(key.encode())])
        self._block = np.empty(NOISE_BLOCK)
        self._gen = self._generator()
        self._drawn = 0  # blocks drawn from _gen; _block holds the last of them
        self._start = -NOISE_BLOCK  # draw number of _block[0]

    def _generator(self) -> np.random.Generator:
        return np.random.Generator(np.random.PCG64(self._seed))

    def at(self, n: int) -> float:
        """z_n, refilling the block in place when ``n`` leaves it (no allocation per draw)."""
        j = n - self._start
        if j < 0 or j >= NOISE_BLOCK:
            block = n // NOISE_BLOCK
            if block < self._drawn:  # behind the stream: start it again
                self._gen, self._drawn = self._generator(), 0
            while self._drawn <= block:
                self._gen.standard_normal(out=self._block)
                self._drawn += 1
            self._start = block * NOISE_BLOCK
            j = n - self._start
        return self._block[j]

    def first(self, count: int) -> np.ndarray:
        """z_0 .. z_{count-1} in one draw (the offline path)."""
        return self._generator().standard_normal(count)


@dataclass
class _Channel:
    signal: str
    source: int  # index in the source vector [y, u, 0]
    gain: float
    offset: float  # gain * static load + imperfection offset
    noise_sd: float
    lsb: float
    delay: int  # physics steps
    noise: NoiseStream


@dataclass(frozen=True)
class MessageSamples:
    """One message over a history: the sample numbers ``index`` (sample i taken at step i * decimation)
    and each data signal's values (SI, before the DBC scaling), all of shape (samples,)."""

    name: str
    index: np.ndarray
    values: dict[str, np.ndarray]


class SensorChain:
    """Model outputs and inputs -> sensor values, per physics step (the car daemon) or over a whole
    history (the synthetic sessions), with identical values, noise included.

    Source vector of step k: ``s_k = [y_k, u_k, 0]`` (model outputs, model inputs, a zero for roles the
    model does not produce, listed in :attr:`unmodelled`; :func:`role_source`). Sample ``i`` of a message
    of decimation ``D`` is taken at step ``k = i D``; a channel of imperfection (:class:`Imperfection`)
    gain g, offset o, noise sd, quantisation q and latency L steps (``round(latency_s / dt_s)``) reports

        v_i = round((g s_{k-L} + (g F + o) + sd z_i) / q) q

    with F the static corner load for a load cell (else 0), z_i draw i of the channel's
    :class:`NoiseStream` and ``s_{k-L} = 0`` before the first step (the car at rest); no rounding when
    q = 0. The per-step path keeps the last ``max(L) + 1`` source vectors in a ring (:meth:`record`,
    written in place) and allocates only the values dict of each due message (:meth:`sample`).
    """

    def __init__(
        self,
        messages: Sequence[SensorMessage],
        *,
        output_names: Sequence[str],
        input_names: Sequence[str],
        static_loads_n: Mapping[str, float],
        imperfections: Mapping[str, Imperfection],
        seed: int,
        dt_s: float,
    ) -> None:
        self.messages = tuple(messages)
        self._n_y, self._n_u = len(output_names), len(input_names)
        index = {
            **{name: i for i, name in enumerate(output_names)},
            **{name: self._n_y + i for i, name in enumerate(input_names)},
        }
        zero = self._n_y + self._n_u
        unmodelled: list[str] = []
        self._channels: list[tuple[_Channel, ...]] = []
        for message in self.messages:
            channels = []
            for signal, role in message.channels:
                src = role_source(role)
                source = index.get(src.name, zero) if src is not None else zero
                if source == zero:
                    unmodelled.append(role)
                static = static_loads_n.get(src.static_corner, 0.0) if src and src.static_corner else 0.0
                imp = imperfection_for(role, imperfections)
                channels.append(
                    _Channel(
                        signal,
                        source,
                        imp.gain,
                        static * imp.gain + imp.offset,
                        imp.noise_sd,
                        imp.lsb,
                        round(imp.latency_s / dt_s),
                        NoiseStream(seed, f"{message.name}.{signal}"),
                    )
                )
            self._channels.append(tuple(channels))
        self.unmodelled = tuple(unmodelled)
        self.depth = max((ch.delay for chs in self._channels for ch in chs), default=0) + 1
        self.history = np.zeros((self.depth, zero + 1))

    def record(self, k: int, y: np.ndarray, u: np.ndarray) -> None:
        """Store step ``k``'s outputs and inputs in the latency ring (every step, before :meth:`sample`)."""
        row = self.history[k % self.depth]  # written in place; its last (zero) source stays 0
        row[: self._n_y] = y
        row[self._n_y : self._n_y + self._n_u] = u

    def sample(self, k: int) -> list[tuple[str, dict[str, float]]]:
        """The (message, values) of every message whose sample falls on step ``k`` (``SampleIdx`` = the
        sample number), from the ring :meth:`record` filled."""
        out = []
        history, depth = self.history, self.depth
        for message, channels in zip(self.messages, self._channels, strict=True):
            if k % message.decimation:
                continue
            i = k // message.decimation
            values: dict[str, float] = {_SAMPLE_IDX: i} if message.indexed else {}
            for ch in channels:
                v = history[(k - ch.delay) % depth, ch.source] * ch.gain + ch.offset
                if ch.noise_sd:
                    v += ch.noise_sd * ch.noise.at(i)
                if ch.lsb:
                    v = round(v / ch.lsb) * ch.lsb
                values[ch.signal] = float(v)
            out.append((message.name, values))
        return out

    def sample_history(
        self, y: np.ndarray, u: np.ndarray, *, start_step: int = 0
    ) -> dict[str, MessageSamples]:
        """Every message's samples over a whole history, vectorised: outputs ``y`` (outputs, steps) and
        inputs ``u`` (inputs, steps) of steps 0 .. n-1; only the samples taken at steps >= ``start_step``
        (a recording that starts later). Values equal those of :meth:`sample` step by step."""
        n = y.shape[-1]
        sources = [*y, *u]  # rows, as views; the zero source is past their end
        zeros = np.zeros(n)
        out = {}
        for message, channels in zip(self.messages, self._channels, strict=True):
            index = np.arange(-(-start_step // message.decimation), (n - 1) // message.decimation + 1)
            steps = index * message.decimation
            values = {}
            for ch in channels:
                source = sources[ch.source] if ch.source < len(sources) else zeros
                lagged = steps - ch.delay
                x = np.where(lagged >= 0, source[np.maximum(lagged, 0)], 0.0)
                v = x * ch.gain + ch.offset
                if ch.noise_sd and index.size:
                    v = v + ch.noise_sd * ch.noise.first(int(index[-1]) + 1)[index]
                if ch.lsb:
                    v = np.round(v / ch.lsb) * ch.lsb
                values[ch.signal] = v
            out[message.name] = MessageSamples(message.name, index, values)
        return out

    def role_samples(self, y: np.ndarray, u: np.ndarray, *, start_step: int = 0) -> dict[str, np.ndarray]:
        """:meth:`sample_history` keyed by role: role -> its samples (one per cycle of its message)."""
        sampled = self.sample_history(y, u, start_step=start_step)
        return {
            role: sampled[message.name].values[signal]
            for message in self.messages
            for signal, role in message.channels
        }
