"""MAP files: which channel of a car's log plays which role, in which unit, sign and place.

A MAP file (YAML, example ``configs/maps/fsae_daq.yaml``)::

    rate_hz: 500                    # optional: the session's uniform rate (default: fastest mapped channel)
    car: ../cars/fsae.yaml          # optional: nominal car attached as car.yaml (relative to this file)
    time_column: Time               # optional (CSV formats): the time column, seconds
    channels:
      acc_unsprung_fl:              # a role of rig/can/roles.py (TEAM.md "Signal roles")
        channel: UnsprungAccel.AccFL   # CSV column, or DBC "Message.Signal", "0x123.Signal" (frame id)
                                       # or a unique "Signal"
        unit: g                     # optional when the log states it; must agree with it (unless calibrated)
        sign: -1                    # +1 / -1: multiplies the value into the role's convention
        offset: -1.0                # optional, in ``unit``, subtracted first (e.g. gravity, 1 g)
        location: {x_m: 0.811, y_m: 0.61}   # sensor position on the car (CG origin, x forward, y left)
      damper_travel_fr:
        channel: 0x3A1.ShockPotFR   # frame-id addressing (a DBC with two messages of one name)
        unit: mm                    # required with a calibration: the unit the calibration gives
        polynomial: [-12.5, 25.0]   # or gain: 25.0, or table: [[0.5, -50], [4.5, 50]] (raw, value)

Calibration (at most one of ``gain``, ``polynomial``, ``table``) turns the logged raw value (counts,
volts) into ``unit``: ``gain * raw``; ``polynomial: [c0, c1, ...]`` gives ``c0 + c1 raw + c2 raw^2 ...``
(increasing powers, numpy.polynomial.polynomial.polyval); ``table`` is linear interpolation between
``[raw, value]`` points with increasing raw, held at the end values outside them (numpy.interp). Then
SI value = ``sign * (cal(raw) - offset) * factor(unit)`` (:mod:`rig.io.units`). Locations of
``acc_sprung_<p>`` sensors replace the nominal car's ``sensors.<p>`` points (the analysis takes body
geometry from them).
"""

from __future__ import annotations

import difflib
import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rig.core.protocol import ROLES
from rig.errors import ConfigError
from rig.io.units import role_quantity

KNOWN_ROLES = tuple(dict.fromkeys(ROLES.values()))
_TOP_KEYS = ("format", "rate_hz", "car", "time_column", "channels", "description")
_CALIBRATIONS = ("gain", "polynomial", "table")
_CHANNEL_KEYS = ("channel", "unit", "sign", "offset", "location", *_CALIBRATIONS)


@dataclass(frozen=True)
class Calibration:
    """Raw log value -> value in the MAP unit (module docstring): ``kind`` gain, polynomial or table;
    ``coefficients`` the gain (one), the polynomial's in increasing powers, or the table's values at
    ``points`` (its raw values, increasing)."""

    kind: str
    coefficients: tuple[float, ...]
    points: tuple[float, ...] = ()

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """The calibrated values of ``raw``."""
        if self.kind == "gain":
            return self.coefficients[0] * raw
        if self.kind == "polynomial":
            return np.polynomial.polynomial.polyval(raw, self.coefficients)
        return np.interp(raw, self.points, self.coefficients)

    def to_json(self) -> dict[str, Any]:
        """``{"gain": g}``, ``{"polynomial": [c0, ...]}`` or ``{"table": [[raw, value], ...]}``."""
        if self.kind == "gain":
            return {"gain": self.coefficients[0]}
        if self.kind == "polynomial":
            return {"polynomial": list(self.coefficients)}
        return {"table": [[x, y] for x, y in zip(self.points, self.coefficients, strict=True)]}


@dataclass(frozen=True)
class ChannelMap:
    """How one log channel becomes one role (module docstring)."""

    role: str
    channel: str
    unit: str | None
    sign: float
    offset: float
    location: tuple[float, float] | None
    calibration: Calibration | None = None


@dataclass(frozen=True)
class MapFile:
    """A parsed MAP file."""

    path: str
    channels: dict[str, ChannelMap]
    rate_hz: float | None = None
    car: Path | None = None
    time_column: str | None = None
    format: str | None = None
    text: str = ""

    def to_json(self) -> dict[str, Any]:
        """JSON-ready form (session metadata ``import.map``)."""
        return {
            "path": self.path,
            "rate_hz": self.rate_hz,
            "car": str(self.car) if self.car else None,
            "channels": {
                r: {
                    "channel": c.channel,
                    "unit": c.unit,
                    "sign": c.sign,
                    "offset": c.offset,
                    "location": list(c.location) if c.location else None,
                    "calibration": c.calibration.to_json() if c.calibration else None,
                }
                for r, c in self.channels.items()
            },
        }


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    return float(value)


def _unknown_keys(given: Mapping[str, Any], allowed: tuple[str, ...], where: str) -> None:
    extra = [k for k in given if k not in allowed]
    if extra:
        raise ConfigError(f"{where}: unknown keys {extra}; allowed: {list(allowed)}")


def _calibration(spec: Mapping[str, Any], where: str) -> Calibration | None:
    given = [k for k in _CALIBRATIONS if k in spec]
    if not given:
        return None
    if len(given) > 1:
        raise ConfigError(f"{where}: give one calibration of {list(_CALIBRATIONS)}, got {given}")
    kind = given[0]
    if spec.get("unit") is None:
        raise ConfigError(f"{where}: a {kind} calibration needs 'unit' (the unit it gives)")
    value = spec[kind]
    if kind == "gain":
        return Calibration("gain", (_number(value, f"{where}.gain"),))
    if kind == "polynomial":
        if not isinstance(value, list) or not value:
            raise ConfigError(f"{where}.polynomial: expected a list [c0, c1, ...], got {value!r}")
        return Calibration(
            "polynomial", tuple(_number(c, f"{where}.polynomial[{i}]") for i, c in enumerate(value))
        )
    if not isinstance(value, list) or len(value) < 2 or not all(
        isinstance(p, list) and len(p) == 2 for p in value
    ):
        raise ConfigError(f"{where}.table: expected at least two [raw, value] points, got {value!r}")
    raw = [_number(p[0], f"{where}.table[{i}][0]") for i, p in enumerate(value)]
    if any(b <= a for a, b in itertools.pairwise(raw)):
        raise ConfigError(f"{where}.table: raw values must increase, got {raw}")
    return Calibration(
        "table", tuple(_number(p[1], f"{where}.table[{i}][1]") for i, p in enumerate(value)), tuple(raw)
    )


def _role(role: Any, where: str) -> str:
    if role not in KNOWN_ROLES:
        close = difflib.get_close_matches(str(role), KNOWN_ROLES, n=3)
        hint = f"did you mean {close}?" if close else f"roles: {', '.join(KNOWN_ROLES)}"
        raise ConfigError(f"{where}: unknown role {role!r}; {hint}")
    role_quantity(role)
    return role


def parse_map(data: Any, *, path: str = "<memory>", text: str = "") -> MapFile:
    """Validate a parsed MAP mapping (one-line ConfigError naming file and key)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path}: expected a mapping with a 'channels' section, got {type(data).__name__}")
    _unknown_keys(data, _TOP_KEYS, path)
    raw_channels = data.get("channels")
    if not isinstance(raw_channels, Mapping) or not raw_channels:
        raise ConfigError(f"{path}: channels: expected a non-empty mapping role -> channel spec")
    channels: dict[str, ChannelMap] = {}
    for role, spec in raw_channels.items():
        where = f"{path}: channels.{role}"
        _role(role, where)
        if isinstance(spec, str):
            spec = {"channel": spec}
        if not isinstance(spec, Mapping) or "channel" not in spec:
            raise ConfigError(
                f"{where}: expected a mapping with 'channel' (and unit, sign, offset, location, "
                f"gain / polynomial / table)"
            )
        _unknown_keys(spec, _CHANNEL_KEYS, where)
        sign = _number(spec.get("sign", 1), f"{where}.sign")
        if sign not in (1.0, -1.0):
            raise ConfigError(f"{where}.sign: expected +1 or -1, got {spec['sign']!r}")
        location = None
        if spec.get("location") is not None:
            loc = spec["location"]
            if not isinstance(loc, Mapping) or set(loc) != {"x_m", "y_m"}:
                raise ConfigError(f"{where}.location: expected {{x_m: .., y_m: ..}}, got {loc!r}")
            location = (
                _number(loc["x_m"], f"{where}.location.x_m"),
                _number(loc["y_m"], f"{where}.location.y_m"),
            )
        unit = spec.get("unit")
        channels[role] = ChannelMap(
            role=role,
            channel=str(spec["channel"]),
            unit=None if unit is None else str(unit),
            sign=sign,
            offset=_number(spec.get("offset", 0.0), f"{where}.offset"),
            location=location,
            calibration=_calibration(spec, where),
        )
    rate = data.get("rate_hz")
    if rate is not None and _number(rate, f"{path}: rate_hz") <= 0:
        raise ConfigError(f"{path}: rate_hz: expected > 0, got {rate!r}")
    car = None
    if data.get("car") is not None:
        car = Path(str(data["car"]))
        if not car.is_absolute() and path != "<memory>":
            car = Path(path).parent / car
    return MapFile(
        path=path,
        channels=channels,
        rate_hz=None if rate is None else float(rate),
        car=car,
        time_column=None if data.get("time_column") is None else str(data["time_column"]),
        format=None if data.get("format") is None else str(data["format"]),
        text=text,
    )


def load_map(path: str | Path) -> MapFile:
    """Read and validate a MAP file."""
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read MAP file: {err.strerror}") from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {str(err).splitlines()[0]}") from err
    return parse_map(data, path=str(path), text=text)
