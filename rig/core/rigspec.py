"""The rig hardware a car sits on (seed 002: four wheelpans, three aero/inertial actuators) and the rig
file that describes it.

A rig file (YAML, every key optional)::

    rig:
      wheelpan: {stroke_m: 0.05, velocity_m_per_s: 1.0, acceleration_m_per_s2: 150, bandwidth_hz: 40,
                 cushion_m: 0.005}
      aero: {force_min_n: -10000, force_max_n: 10000, rate_n_per_s: 2e5, order: 2, bandwidth_hz: 20}
      watchdog_s: 0.25
      heartbeat_timeout_s: 0.5
      command_buffer_s: 0.0
      neutral_ramp_s: 0.5
      estop_ramp_s: 0.1
      following_error_m: 0.01
      hydraulics_low_s: 0.2
      hydraulics_high_s: 0.3
    daq:
      seed: 0
      sensors: {load: {noise_sd: 4.0}, acc_sprung_front: {latency_s: 0.002}}

The car daemon runs the actuators (:mod:`rig.car.actuators`) and the safety timing; the controller checks a
plan against the same limits before anything moves; ``daq.sensors`` are the sensor chain's nominal
imperfections (:mod:`rig.core.sensors`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.core.schema import Param, check_mapping
from rig.core.sensors import Imperfection, parse_imperfections
from rig.errors import ConfigError


@dataclass(frozen=True)
class WheelpanSpec:
    """Wheelpan actuator: stroke +-``stroke_m`` about neutral, limits, servo bandwidth and damping. Beyond
    the stroke an end-stop cushion of ``cushion_m`` brings the pan to rest with a deceleration of at most
    about ``velocity_m_per_s**2 / cushion_m`` (:mod:`rig.car.actuators`)."""

    stroke_m: float = 0.05
    velocity_m_per_s: float = 1.0
    acceleration_m_per_s2: float = 150.0
    bandwidth_hz: float = 40.0
    damping: float = 0.7
    feed_forward: bool = True
    cushion_m: float = 0.005


@dataclass(frozen=True)
class AeroSpec:
    """Aero/inertial actuator force loop: range, rate limit and dynamics (order 1 or 2)."""

    force_min_n: float = -10000.0
    force_max_n: float = 10000.0
    rate_n_per_s: float = 200000.0
    order: int = 2
    bandwidth_hz: float = 20.0
    damping: float = 0.7


@dataclass(frozen=True)
class RigSpec:
    """The rig hardware the car sits on: actuators and the safety timing.

    ``watchdog_s``: no command frame for this long while running (or no RigHeartbeat for
    ``heartbeat_timeout_s``) -> fault and ramp to neutral over ``neutral_ramp_s``; a stop ramps over
    ``neutral_ramp_s`` too, an e-stop over ``estop_ramp_s``. ``command_buffer_s`` > 0 plays the
    command frames back through a jitter buffer of that delay (exact waveform, fixed latency);
    0 follows each frame at once with a second-order hold (lowest latency).

    Limits on feedback (:mod:`rig.car.safety`): a wheelpan beyond its stroke, at its velocity limit, an
    aero actuator at its force limit, or a wheelpan farther than ``following_error_m`` from its command
    trips the car to hold. Interlocks: the hydraulics reach low pressure ``hydraulics_low_s`` after the
    request and high pressure ``hydraulics_high_s`` after the next one.
    """

    wheelpan: WheelpanSpec = field(default_factory=WheelpanSpec)
    aero: AeroSpec = field(default_factory=AeroSpec)
    watchdog_s: float = 0.25
    heartbeat_timeout_s: float = 0.5
    command_buffer_s: float = 0.0
    neutral_ramp_s: float = 0.5
    estop_ramp_s: float = 0.1
    following_error_m: float = 0.01
    hydraulics_low_s: float = 0.2
    hydraulics_high_s: float = 0.3


_WHEELPAN_PARAMS = {
    "stroke_m": Param(default=WheelpanSpec.stroke_m, positive=True),
    "velocity_m_per_s": Param(default=WheelpanSpec.velocity_m_per_s, positive=True),
    "acceleration_m_per_s2": Param(default=WheelpanSpec.acceleration_m_per_s2, positive=True),
    "bandwidth_hz": Param(default=WheelpanSpec.bandwidth_hz, positive=True),
    "damping": Param(default=WheelpanSpec.damping, positive=True),
    "feed_forward": Param(bool, default=WheelpanSpec.feed_forward),
    "cushion_m": Param(default=WheelpanSpec.cushion_m, positive=True),
}
_AERO_PARAMS = {
    "force_min_n": Param(default=AeroSpec.force_min_n),
    "force_max_n": Param(default=AeroSpec.force_max_n),
    "rate_n_per_s": Param(default=AeroSpec.rate_n_per_s, positive=True),
    "order": Param(int, default=AeroSpec.order, min=1, max=2),
    "bandwidth_hz": Param(default=AeroSpec.bandwidth_hz, positive=True),
    "damping": Param(default=AeroSpec.damping, positive=True),
}
_RIG_PARAMS = {
    "wheelpan": Param(dict, default=None),
    "aero": Param(dict, default=None),
    "watchdog_s": Param(default=RigSpec.watchdog_s, positive=True),
    "heartbeat_timeout_s": Param(default=RigSpec.heartbeat_timeout_s, positive=True),
    "command_buffer_s": Param(default=RigSpec.command_buffer_s, min=0.0),
    "neutral_ramp_s": Param(default=RigSpec.neutral_ramp_s, positive=True),
    "estop_ramp_s": Param(default=RigSpec.estop_ramp_s, positive=True),
    "following_error_m": Param(default=RigSpec.following_error_m, positive=True),
    "hydraulics_low_s": Param(default=RigSpec.hydraulics_low_s, min=0.0),
    "hydraulics_high_s": Param(default=RigSpec.hydraulics_high_s, min=0.0),
}


def rig_spec_from_mapping(spec: Mapping[str, Any] | None, *, source: str) -> RigSpec:
    """Build a :class:`RigSpec` from a ``rig:`` mapping (every key optional); ConfigError on bad keys."""
    if spec is None:
        return RigSpec()
    top = check_mapping(spec, _RIG_PARAMS, source=source, where="rig", error=ConfigError)
    wheelpan = check_mapping(
        top.pop("wheelpan") or {}, _WHEELPAN_PARAMS, source=source, where="rig.wheelpan", error=ConfigError
    )
    aero = check_mapping(
        top.pop("aero") or {}, _AERO_PARAMS, source=source, where="rig.aero", error=ConfigError
    )
    if aero["force_max_n"] <= aero["force_min_n"]:
        raise ConfigError(f"{source}: rig.aero.force_max_n: must exceed force_min_n={aero['force_min_n']:g}")
    return RigSpec(wheelpan=WheelpanSpec(**wheelpan), aero=AeroSpec(**aero), **top)



@dataclass(frozen=True)
class RigFile:
    """A rig file: ``rig:`` (hardware, :class:`RigSpec`) and ``daq:`` (``seed`` and ``sensors``)."""

    rig: RigSpec
    imperfections: Mapping[str, Imperfection]
    seed: int


def load_rig_file(path: str | Path | None) -> RigFile:
    """Read a rig file (module docstring; every key optional); ``None`` gives the built-in defaults."""
    if path is None:
        return RigFile(RigSpec(), {}, 0)
    import yaml

    source = str(path)
    try:
        with open(path) as f:
            raw = yaml.safe_load(f) or {}
    except OSError as err:
        raise ConfigError(f"{source}: cannot read rig file: {err.strerror}") from err
    except yaml.YAMLError as err:
        raise ConfigError(f"{source}: not valid YAML: {str(err).splitlines()[0]}") from err
    top = check_mapping(
        raw,
        {"rig": Param(dict, default=None), "daq": Param(dict, default=None)},
        source=source,
        where="file",
        error=ConfigError,
    )
    daq = check_mapping(
        top["daq"] or {},
        {"seed": Param(int, default=0, min=0), "sensors": Param(dict, default=None)},
        source=source,
        where="daq",
        error=ConfigError,
    )
    return RigFile(
        rig_spec_from_mapping(top["rig"], source=source),
        parse_imperfections(daq["sensors"], source=source, where="daq.sensors"),
        daq["seed"],
    )
