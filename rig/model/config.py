"""Car configuration files (YAML): schema, validation, :class:`CarConfig`, and writing back.

A full car file has the sections ``mass``, ``geometry``, ``corners`` (``front`` and ``rear``, values per
corner), optional ``arb``, ``actuators``, ``sensors``, ``elements`` (extra named elements of the types
in :data:`rig.model.elements.ELEMENTS`, see :mod:`rig.model.library`), ``truth`` (raw data kept for the
car daemon: extra elements and sensor imperfections of the "real" car) and the track model's
``vehicle``, ``driveline`` and ``tires`` (parsed by rig.track.vehicle, kept raw here:
:attr:`CarConfig.sections`). A quarter-car-only file (``kind: quarter``) has ``mass.sprung_kg`` and one
``corner`` section instead. Every problem raises :class:`rig.errors.ConfigError` with one line
``FILE: key.path: message``.

Writing back (:func:`car_to_dict`, :func:`save_car`) keeps every section of the input in its order (a
corrected car still runs ``rig track``); sections the input did not have follow the one they follow in
the canonical order. A relative ``file:`` in the kept sections is relative to the car file, so
:func:`save_car` rewrites it relative to the file it writes.

Units are SI throughout; the key names carry them (``spring_n_per_m``: spring rate at the spring, N/m;
``motion_ratio``: damper (spring) travel per unit wheel travel, so wheel rate = rate x MR^2).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rig.core.corners import CORNERS
from rig.errors import ConfigError

KINDS = ("full7", "roll4", "bounce_pitch", "quarter")
DEFAULT_ACTUATORS = ("aero_front", "aero_rear_left", "aero_rear_right")
SENSOR_POINTS = ("fl", "fr", "rl", "rr", "front", "rear")

# Value rules: "pos" > 0, "nonneg" >= 0, "any" finite real.
_CORNER_KEYS = {
    "spring_n_per_m": "pos",
    "motion_ratio": "pos",
    "damper_n_s_per_m": "nonneg",
    "tyre_k_n_per_m": "pos",
    "tyre_c_n_s_per_m": "nonneg",
    "unsprung_kg": "pos",
}
_OPTIONAL_TOP = ("name", "description", "kind", "elements", "truth")
_TRACK_SECTIONS = ("vehicle", "driveline", "tires")  # parsed by rig.track.vehicle, ignored by the ride model
_REQUIRED_FULL = ("mass", "geometry", "corners")
_OPTIONAL_FULL = ("arb", "actuators", "sensors")
_REQUIRED_QUARTER = ("mass", "corner")


@dataclass(frozen=True)
class CornerConfig:
    """One corner: spring and damper at the damper (with motion ratio), tyre and unsprung mass at the wheel.

    ``tyre_k_n_per_m`` and ``unsprung_kg`` are ``None`` for a rigid-wheel car (seed 001's bounce-pitch model:
    the suspension acts directly on the wheelpan).
    """

    spring_n_per_m: float
    motion_ratio: float
    damper_n_s_per_m: float
    tyre_k_n_per_m: float | None
    tyre_c_n_s_per_m: float
    unsprung_kg: float | None

    @property
    def wheel_rate_n_per_m(self) -> float:
        """Spring rate referred to the wheel: k x MR^2."""
        return self.spring_n_per_m * self.motion_ratio**2

    @property
    def wheel_damping_n_s_per_m(self) -> float:
        """Damper coefficient referred to the wheel: c x MR^2."""
        return self.damper_n_s_per_m * self.motion_ratio**2

    @property
    def has_wheel(self) -> bool:
        return self.unsprung_kg is not None


@dataclass(frozen=True)
class Point:
    """A point on the sprung mass, body axes from the CG: x forward, y left (m)."""

    x_m: float
    y_m: float


@dataclass(frozen=True)
class CarConfig:
    """A validated car. Axle values apply to both corners of that axle (left-right symmetric suspension).

    For a quarter-car-only file ``front`` and ``rear`` are the same corner and the geometry is ``None``.
    Use :func:`dataclasses.replace` (or :meth:`with_corner`) to derive variants (damper sweeps).
    """

    name: str
    kinds: tuple[str, ...]
    sprung_kg: float
    pitch_inertia_kg_m2: float | None
    roll_inertia_kg_m2: float | None
    a_m: float | None
    b_m: float | None
    track_front_m: float | None
    track_rear_m: float | None
    front: CornerConfig
    rear: CornerConfig
    cg_height_m: float | None = None
    arb_front_n_m_per_rad: float = 0.0
    arb_rear_n_m_per_rad: float = 0.0
    actuators: Mapping[str, Point] = field(default_factory=dict)
    sensors: Mapping[str, Point] = field(default_factory=dict)
    elements: tuple[Mapping[str, Any], ...] = ()
    truth: Mapping[str, Any] | None = None
    description: str = ""
    path: str = "<memory>"
    sections: Mapping[str, Any] = field(default_factory=dict)
    """The input's sections for other models (``vehicle``, ``driveline``, ``tires``), raw."""
    order: tuple[str, ...] = ()
    """The input's top-level keys in their order (empty for a car not read from a mapping)."""

    @property
    def quarter_only(self) -> bool:
        return self.kinds == ("quarter",)

    @property
    def wheelbase_m(self) -> float:
        return float(self.a_m + self.b_m)

    def corner(self, corner: str) -> CornerConfig:
        """The corner config of ``fl|fr|rl|rr`` (or of an axle name ``front|rear``)."""
        return self.front if corner in ("fl", "fr", "front") else self.rear

    def track_m(self, corner: str) -> float:
        return self.track_front_m if corner in ("fl", "fr", "front") else self.track_rear_m

    def corner_point(self, corner: str) -> Point:
        """Body attachment point of a corner (on the axle line, at half track)."""
        x = self.a_m if corner[0] == "f" else -self.b_m
        t = self.track_m(corner) or 0.0
        return Point(x, t / 2 if corner[1] == "l" else -t / 2)

    def with_corner(self, axle: str, **changes: float) -> CarConfig:
        """A copy with the ``front`` or ``rear`` corner values changed (e.g. ``damper_n_s_per_m=5000``)."""
        if axle not in ("front", "rear"):
            raise ConfigError(f"{self.path}: axle: expected 'front' or 'rear', got {axle!r}")
        new = dataclasses.replace(getattr(self, axle), **changes)
        if self.quarter_only:
            return dataclasses.replace(self, front=new, rear=new)
        return dataclasses.replace(self, **{axle: new})


_BOUNDS: tuple[tuple[str, float, float, str], ...] = (
    ("_kg_m2", 1e-4, 1e7, "kg m^2"),
    ("_kg", 1e-3, 1e6, "kg"),
    ("_n_m_s_per_rad", 1e-6, 1e9, "N m s/rad"),
    ("_n_m_per_rad", 1e-3, 1e10, "N m/rad"),
    ("_n_s_per_m", 1e-6, 1e8, "N s/m"),
    ("_n_per_m", 1e-3, 1e10, "N/m"),
    ("_m_per_s", 1e-9, 1e3, "m/s"),
    ("_per_m", 1e-9, 1e6, "1/m"),
    ("_n", 1e-6, 1e8, "N"),
    ("_axle_m", 1e-3, 1e2, "m"),
    ("track_front_m", 1e-3, 1e2, "m"),
    ("track_rear_m", 1e-3, 1e2, "m"),
    ("_m", 1e-9, 1e3, "m"),
    ("motion_ratio", 1e-3, 1e3, ""),
    ("", 1e-12, 1e12, ""),
)
"""Sane physical magnitudes by key suffix (the key names carry the unit): a non-zero value outside
[low, high] is refused with its key, so no car reaches the model whose matrices overflow, underflow to
singular or lose every digit (a 1 g mass, a 1000 t car, a 1e10 N/m spring, a 1 km wheelbase are the
limits; the car's geometry, CG to axle and track, 1 mm to 100 m: a nanometre track leaves the roll
mode's matrices singular). The first suffix that matches applies; ``""`` is every other number."""


def number_bounds(key: str) -> tuple[float, float, str]:
    """(low, high, unit) of the magnitude of a non-zero value at ``key`` (:data:`_BOUNDS`)."""
    name = key.rsplit(".", 1)[-1]
    return next((lo, hi, unit) for suffix, lo, hi, unit in _BOUNDS if name.endswith(suffix))


class _Checker:
    """Validation helpers that raise one-line ConfigErrors ``FILE: key.path: message``."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, key: str, message: str) -> ConfigError:
        return ConfigError(f"{self.path}: {key}: {message}" if key else f"{self.path}: {message}")

    def mapping(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a mapping, got {type(value).__name__} {value!r}")
        return value

    def keys(
        self, section: Mapping[str, Any], key: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
    ) -> None:
        allowed = required + optional
        for name in section:
            if name not in allowed:
                guess = _did_you_mean(str(name), allowed)
                hint = f" (did you mean {guess!r}?)" if guess else ""
                raise self.fail(_join(key, name), f"unknown key{hint}; valid keys: {', '.join(allowed)}")
        for name in required:
            if name not in section:
                raise self.fail(_join(key, name), "missing required key")

    def number(self, value: Any, key: str, rule: str = "any") -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, got {type(value).__name__} {value!r}")
        try:
            x = float(value)
        except OverflowError:  # an integer past the float range
            x = math.inf
        if not math.isfinite(x):
            raise self.fail(key, f"expected a finite number, got {value!r}")
        if rule == "pos" and x <= 0:
            raise self.fail(key, f"must be > 0, got {value!r}")
        if rule == "nonneg" and x < 0:
            raise self.fail(key, f"must be >= 0, got {value!r}")
        lo, hi, unit = number_bounds(key)
        if x != 0 and not lo <= abs(x) <= hi:
            zero = "" if rule == "pos" else " (or 0)"
            unit = f" {unit}" if unit else ""
            raise self.fail(key, f"out of range: magnitude {lo:g} to {hi:g}{unit}{zero}, got {value!r}")
        return x


def _did_you_mean(name: str, allowed: tuple[str, ...]) -> str | None:
    """Closest valid key (difflib), or one that starts with what was typed."""
    guess = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
    if guess:
        return guess[0]
    starts = [a for a in allowed if a.startswith(name) or name.startswith(a)]
    return starts[0] if starts else None


def _join(key: str, name: Any) -> str:
    return f"{key}.{name}" if key else str(name)


def _parse_kinds(chk: _Checker, raw: Any, quarter_file: bool) -> tuple[str, ...]:
    if raw is None:
        return ("quarter",) if quarter_file else KINDS
    items = [raw] if isinstance(raw, str) else raw
    if not isinstance(items, list) or not items:
        raise chk.fail("kind", f"expected a model kind or a list of them ({', '.join(KINDS)}), got {raw!r}")
    for item in items:
        if item not in KINDS:
            guess = difflib.get_close_matches(str(item), KINDS, n=1)
            hint = f" (did you mean {guess[0]!r}?)" if guess else ""
            raise chk.fail("kind", f"unknown model kind {item!r}{hint}; valid kinds: {', '.join(KINDS)}")
    kinds = tuple(dict.fromkeys(items))
    if quarter_file and kinds != ("quarter",):
        raise chk.fail("kind", f"a file with a single 'corner' section supports only 'quarter', got {raw!r}")
    return kinds


def _parse_corner(chk: _Checker, raw: Any, key: str, rigid_ok: bool) -> CornerConfig:
    sec = chk.mapping(raw, key)
    required = ("spring_n_per_m", "motion_ratio", "damper_n_s_per_m")
    wheel = ("tyre_k_n_per_m", "unsprung_kg")
    chk.keys(
        sec, key, required + (() if rigid_ok else wheel), ("tyre_c_n_s_per_m",) + (wheel if rigid_ok else ())
    )
    vals = {k: chk.number(sec[k], _join(key, k), _CORNER_KEYS[k]) for k in _CORNER_KEYS if k in sec}
    present = [k for k in wheel if k in sec]
    if len(present) == 1:
        missing = next(k for k in wheel if k not in sec)
        raise chk.fail(_join(key, missing), f"missing required key (needed with {present[0]})")
    if not present and "tyre_c_n_s_per_m" in sec:
        raise chk.fail(_join(key, "tyre_c_n_s_per_m"), "tyre damping needs tyre_k_n_per_m and unsprung_kg")
    return CornerConfig(
        spring_n_per_m=vals["spring_n_per_m"],
        motion_ratio=vals["motion_ratio"],
        damper_n_s_per_m=vals["damper_n_s_per_m"],
        tyre_k_n_per_m=vals.get("tyre_k_n_per_m"),
        tyre_c_n_s_per_m=vals.get("tyre_c_n_s_per_m", 0.0),
        unsprung_kg=vals.get("unsprung_kg"),
    )


def _parse_points(chk: _Checker, raw: Any, key: str) -> dict[str, Point]:
    sec = chk.mapping(raw, key)
    out = {}
    for name, val in sec.items():
        p = chk.mapping(val, _join(key, name))
        chk.keys(p, _join(key, name), ("x_m", "y_m"))
        out[str(name)] = Point(
            chk.number(p["x_m"], _join(key, f"{name}.x_m")), chk.number(p["y_m"], _join(key, f"{name}.y_m"))
        )
    return out


def _parse_elements(chk: _Checker, raw: Any, key: str, car: CarConfig) -> tuple[dict[str, Any], ...]:
    from rig.model.elements import validate_element_spec

    if not isinstance(raw, list):
        raise chk.fail(key, f"expected a list of element mappings, got {type(raw).__name__}")
    return tuple(
        validate_element_spec(chk.mapping(spec, f"{key}[{i}]"), f"{key}[{i}]", car, chk)
        for i, spec in enumerate(raw)
    )


def car_from_dict(data: Any, path: str = "<memory>") -> CarConfig:
    """Validate a parsed car mapping (as read from YAML) into a :class:`CarConfig`."""
    chk = _Checker(path)
    data = chk.mapping(data, "")
    quarter_file = "corner" in data and "corners" not in data
    if quarter_file:
        chk.keys(data, "", _REQUIRED_QUARTER, _OPTIONAL_TOP)
    else:
        chk.keys(data, "", _REQUIRED_FULL, _OPTIONAL_TOP + _OPTIONAL_FULL + _TRACK_SECTIONS)
    kinds = _parse_kinds(chk, data.get("kind"), quarter_file)
    name = str(data.get("name", Path(path).stem))
    description = str(data.get("description", ""))
    mass = chk.mapping(data["mass"], "mass")
    if quarter_file:
        chk.keys(mass, "mass", ("sprung_kg",))
        corner = _parse_corner(chk, data["corner"], "corner", rigid_ok=False)
        car = CarConfig(
            name=name,
            kinds=kinds,
            sprung_kg=chk.number(mass["sprung_kg"], "mass.sprung_kg", "pos"),
            pitch_inertia_kg_m2=None,
            roll_inertia_kg_m2=None,
            a_m=None,
            b_m=None,
            track_front_m=None,
            track_rear_m=None,
            front=corner,
            rear=corner,
            description=description,
            path=path,
        )
    else:
        needs_roll = bool({"full7", "roll4"} & set(kinds))
        needs_pitch = bool({"full7", "bounce_pitch"} & set(kinds))
        m_req = (
            ("sprung_kg",)
            + (("pitch_inertia_kg_m2",) if needs_pitch else ())
            + (("roll_inertia_kg_m2",) if needs_roll else ())
        )
        m_opt = tuple(k for k in ("pitch_inertia_kg_m2", "roll_inertia_kg_m2") if k not in m_req)
        chk.keys(mass, "mass", m_req, m_opt)
        m = {k: chk.number(v, f"mass.{k}", "pos") for k, v in mass.items()}
        geo = chk.mapping(data["geometry"], "geometry")
        g_req = ("cg_to_front_axle_m", "cg_to_rear_axle_m") + (
            ("track_front_m", "track_rear_m") if needs_roll else ()
        )
        g_opt = tuple(k for k in ("track_front_m", "track_rear_m", "cg_height_m") if k not in g_req)
        chk.keys(geo, "geometry", g_req, g_opt)
        g = {k: chk.number(v, f"geometry.{k}", "pos") for k, v in geo.items()}
        corners = chk.mapping(data["corners"], "corners")
        chk.keys(corners, "corners", ("front", "rear"))
        rigid_ok = set(kinds) <= {"bounce_pitch"}
        front = _parse_corner(chk, corners["front"], "corners.front", rigid_ok)
        rear = _parse_corner(chk, corners["rear"], "corners.rear", rigid_ok)
        if front.has_wheel != rear.has_wheel:
            raise chk.fail("corners.rear", "front and rear must both have tyres/unsprung masses or neither")
        arb = chk.mapping(data.get("arb", {}), "arb")
        chk.keys(arb, "arb", (), ("front_n_m_per_rad", "rear_n_m_per_rad"))
        arb_v = {k: chk.number(v, f"arb.{k}", "nonneg") for k, v in arb.items()}
        if any(arb_v.values()) and not needs_roll:
            raise chk.fail("arb", "anti-roll bars need track widths (add kind full7 or roll4)")
        car = CarConfig(
            name=name,
            kinds=kinds,
            sprung_kg=m["sprung_kg"],
            pitch_inertia_kg_m2=m.get("pitch_inertia_kg_m2"),
            roll_inertia_kg_m2=m.get("roll_inertia_kg_m2"),
            a_m=g["cg_to_front_axle_m"],
            b_m=g["cg_to_rear_axle_m"],
            track_front_m=g.get("track_front_m"),
            track_rear_m=g.get("track_rear_m"),
            cg_height_m=g.get("cg_height_m"),
            front=front,
            rear=rear,
            arb_front_n_m_per_rad=arb_v.get("front_n_m_per_rad", 0.0),
            arb_rear_n_m_per_rad=arb_v.get("rear_n_m_per_rad", 0.0),
            description=description,
            path=path,
        )
        car = dataclasses.replace(
            car,
            actuators=_actuators(chk, data.get("actuators"), car),
            sensors=_sensors(chk, data.get("sensors"), car),
        )
    if "elements" in data:
        car = dataclasses.replace(car, elements=_parse_elements(chk, data["elements"], "elements", car))
    if "truth" in data:
        truth = dict(chk.mapping(data["truth"], "truth"))
        if "elements" in truth:
            truth["elements"] = list(_parse_elements(chk, truth["elements"], "truth.elements", car))
        if "sensors" in truth:
            chk.mapping(truth["sensors"], "truth.sensors")
        car = dataclasses.replace(car, truth=truth)
    return dataclasses.replace(
        car,
        sections={k: copy.deepcopy(data[k]) for k in _TRACK_SECTIONS if k in data},
        order=tuple(str(k) for k in data),
    )


def _actuators(chk: _Checker, raw: Any, car: CarConfig) -> dict[str, Point]:
    if raw is None:
        half = (car.track_rear_m or 0.0) / 4
        return {
            "aero_front": Point(car.a_m, 0.0),
            "aero_rear_left": Point(-car.b_m, half),
            "aero_rear_right": Point(-car.b_m, -half),
        }
    pts = _parse_points(chk, raw, "actuators")
    if len(pts) != 3:
        raise chk.fail("actuators", f"expected exactly 3 actuators, got {len(pts)} ({', '.join(pts)})")
    return pts


def _sensors(chk: _Checker, raw: Any, car: CarConfig) -> dict[str, Point]:
    pts = {c: car.corner_point(c) for c in CORNERS}
    pts["front"] = Point(car.a_m, 0.0)
    pts["rear"] = Point(-car.b_m, 0.0)
    if raw is not None:
        pts.update(_parse_points(chk, raw, "sensors"))
    return pts


def load_car(path: str | Path) -> CarConfig:
    """Read and validate a car YAML file (see module docstring for the schema)."""
    p = str(path)
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise ConfigError(f"{p}: cannot read car file: {err.strerror or err}") from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1} column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{p}: malformed YAML: {where}{problem}") from err
    return car_from_dict(data, p)


def _corner_dict(c: CornerConfig) -> dict[str, float]:
    d = {
        "spring_n_per_m": c.spring_n_per_m,
        "motion_ratio": c.motion_ratio,
        "damper_n_s_per_m": c.damper_n_s_per_m,
    }
    if c.has_wheel:
        d.update(
            tyre_k_n_per_m=c.tyre_k_n_per_m, tyre_c_n_s_per_m=c.tyre_c_n_s_per_m, unsprung_kg=c.unsprung_kg
        )
    return d


def car_to_dict(car: CarConfig) -> dict[str, Any]:
    """The YAML mapping of a car; ``car_from_dict(car_to_dict(car))`` gives back an equal car."""
    out: dict[str, Any] = {"name": car.name}
    if car.description:
        out["description"] = car.description
    out["kind"] = list(car.kinds)
    if car.quarter_only:
        out["mass"] = {"sprung_kg": car.sprung_kg}
        out["corner"] = _corner_dict(car.front)
    else:
        out["mass"] = {
            k: v
            for k, v in (
                ("sprung_kg", car.sprung_kg),
                ("pitch_inertia_kg_m2", car.pitch_inertia_kg_m2),
                ("roll_inertia_kg_m2", car.roll_inertia_kg_m2),
            )
            if v is not None
        }
        out["geometry"] = {
            k: v
            for k, v in (
                ("cg_to_front_axle_m", car.a_m),
                ("cg_to_rear_axle_m", car.b_m),
                ("track_front_m", car.track_front_m),
                ("track_rear_m", car.track_rear_m),
                ("cg_height_m", car.cg_height_m),
            )
            if v is not None
        }
        out["corners"] = {"front": _corner_dict(car.front), "rear": _corner_dict(car.rear)}
        if car.arb_front_n_m_per_rad or car.arb_rear_n_m_per_rad or "arb" in car.order:
            out["arb"] = {
                "front_n_m_per_rad": car.arb_front_n_m_per_rad,
                "rear_n_m_per_rad": car.arb_rear_n_m_per_rad,
            }
        out["actuators"] = {n: {"x_m": p.x_m, "y_m": p.y_m} for n, p in car.actuators.items()}
        out["sensors"] = {n: {"x_m": p.x_m, "y_m": p.y_m} for n, p in car.sensors.items()}
    if car.elements:
        out["elements"] = [dict(e) for e in car.elements]
    if car.truth is not None:
        out["truth"] = dict(car.truth)
    out |= copy.deepcopy(dict(car.sections))
    return {k: out[k] for k in _in_order(list(out), car.order)}


def _in_order(keys: list[str], order: tuple[str, ...]) -> list[str]:
    """``keys`` (in canonical order) in the input's ``order``; a key the input lacked goes right after the
    nearest key before it in the canonical order (first when there is none)."""
    out = [k for k in order if k in keys]
    for i, k in enumerate(keys):
        if k not in out:
            before = [j for j in keys[:i] if j in out]
            out.insert(out.index(before[-1]) + 1 if before else 0, k)
    return out


def _rebased(obj: Any, src: Path, dst: Path) -> Any:
    """``obj`` with every relative ``file:`` (relative to directory ``src``) made relative to ``dst``, or
    absolute when the two share no directory but the root."""
    if isinstance(obj, Mapping):
        return {
            k: _rebased_file(v, src, dst) if k == "file" else _rebased(v, src, dst) for k, v in obj.items()
        }
    if isinstance(obj, list):
        return [_rebased(v, src, dst) for v in obj]
    return obj


def _rebased_file(value: Any, src: Path, dst: Path) -> Any:
    if Path(str(value)).is_absolute():
        return value
    target = Path(os.path.normpath(src / str(value)))
    if Path(os.path.commonpath([target, dst])) == Path(target.anchor):
        return str(target)
    return os.path.relpath(target, dst)


def save_car(car: CarConfig, path: str | Path, *, header: str = "") -> None:
    """Write ``car`` as YAML (with an optional comment ``header``), readable by :func:`load_car`: every
    section in the input's order, relative ``file:`` references of :attr:`CarConfig.sections` rebased
    from the car's own file to ``path`` (module docstring)."""
    data = car_to_dict(car)
    if car.path != "<memory>":
        src, dst = Path(car.path).resolve().parent, Path(path).resolve().parent
        data |= {k: _rebased(v, src, dst) for k, v in data.items() if k in car.sections}
    text = yaml.safe_dump(_plain(data), sort_keys=False)
    lines = "".join(f"# {line}\n" for line in header.splitlines())
    Path(path).write_text(lines + text)


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if hasattr(obj, "item"):
        return obj.item()
    return obj
