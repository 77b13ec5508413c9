"""Setup parameters of a study: dotted paths into the car YAML mapping, ranges, and unit conversion.

A parameter is any numeric leaf of :func:`rig.model.car_to_dict` addressed by a dotted path
(``corners.front.damper_n_s_per_m``, ``mass.sprung_kg``, ``arb.rear_n_m_per_rad``,
``elements.0.rebound_n_s_per_m`` or ``elements.<name>.<param>``) or by a short alias
(``front_damping``, ``rear_spring`` ...; :data:`ALIASES`). A changed car is re-validated by
:func:`rig.model.car_from_dict`, so an unphysical value (a negative spring) is a one-line
:class:`rig.errors.ConfigError` naming the key.

Units: SI inside. ``units="imperial"`` converts at the edges only, by the key's unit suffix
(:data:`IMPERIAL`): damping in lb/in/s (seed 002 Figs 5 and 8), rates in lb/in, masses in lb, lengths in in.
"""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.errors import ConfigError
from rig.model import CarConfig, car_from_dict, car_to_dict

LBF_N = 4.4482216152605
IN_M = 0.0254

ALIASES = {
    f"{axle}_{short}": f"corners.{axle}.{key}"
    for axle in ("front", "rear")
    for short, key in (
        ("damping", "damper_n_s_per_m"),
        ("spring", "spring_n_per_m"),
        ("motion_ratio", "motion_ratio"),
        ("tyre_rate", "tyre_k_n_per_m"),
        ("tyre_damping", "tyre_c_n_s_per_m"),
        ("unsprung_mass", "unsprung_kg"),
    )
} | {
    "front_arb": "arb.front_n_m_per_rad",
    "rear_arb": "arb.rear_n_m_per_rad",
    "sprung_mass": "mass.sprung_kg",
    "pitch_inertia": "mass.pitch_inertia_kg_m2",
    "roll_inertia": "mass.roll_inertia_kg_m2",
}

# key suffix -> (SI unit, imperial unit, SI value of one imperial unit); the first match wins
_UNITS = (
    ("_n_s_per_m", "N s/m", "lb/in/s", LBF_N / IN_M),
    ("_n_m_per_rad", "N m/rad", "lb ft/deg", LBF_N * 0.3048 * 180.0 / math.pi),
    ("_n_per_m", "N/m", "lb/in", LBF_N / IN_M),
    ("_kg_m2", "kg m^2", "lb in^2", 0.45359237 * IN_M**2),
    ("_kg", "kg", "lb", 0.45359237),
    ("_m_per_s", "m/s", "in/s", IN_M),
    ("_m", "m", "in", IN_M),
    ("_n", "N", "lbf", LBF_N),
    ("_ratio", "1", "1", 1.0),
)
IMPERIAL = {suffix: (imp, factor) for suffix, _, imp, factor in _UNITS}
UNIT_SYSTEMS = ("si", "imperial")


def unit_of(path: str, units: str = "si") -> tuple[str, float]:
    """``(unit label, SI value of one display unit)`` of the parameter at ``path``."""
    for suffix, si, imp, factor in _UNITS:
        if path.endswith(suffix):
            return (imp, factor) if units == "imperial" else (si, 1.0)
    return ("", 1.0)


@dataclass(frozen=True)
class Param:
    """One varied parameter: ``path`` (dotted), the name the user gave, and its values (SI)."""

    name: str
    path: str
    values: tuple[float, ...]

    def unit(self, units: str = "si") -> tuple[str, float]:
        return unit_of(self.path, units)

    @property
    def bounds(self) -> tuple[float, float]:
        return min(self.values), max(self.values)


def _leaves(obj: Any, prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            out |= _leaves(v, f"{prefix}{k}.")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out |= _leaves(v, f"{prefix}{i}.")
            if isinstance(v, Mapping) and isinstance(v.get("name"), str):
                out |= _leaves(v, f"{prefix}{v['name']}.")
    elif isinstance(obj, int | float) and not isinstance(obj, bool):
        out[prefix[:-1]] = float(obj)
    return out


def numeric_paths(car: CarConfig) -> dict[str, float]:
    """Every numeric parameter of ``car`` by dotted path, with its current value (SI)."""
    leaves = _leaves({k: v for k, v in car_to_dict(car).items() if k != "truth"})
    if not car.quarter_only:
        leaves.setdefault("arb.front_n_m_per_rad", car.arb_front_n_m_per_rad)
        leaves.setdefault("arb.rear_n_m_per_rad", car.arb_rear_n_m_per_rad)
    return leaves


def resolve(car: CarConfig, name: str) -> str:
    """The dotted path of ``name`` (a path or an alias); unknown names get a did-you-mean."""
    paths = numeric_paths(car)
    path = ALIASES.get(name, name)
    if path in paths:
        return path
    choices = list(ALIASES) + list(paths)
    guess = difflib.get_close_matches(name, choices, n=1, cutoff=0.5)
    hint = f" (did you mean {guess[0]!r}?)" if guess else ""
    raise ConfigError(
        f"{car.path}: parameter {name!r}: not a numeric car parameter{hint}; "
        f"aliases: {', '.join(ALIASES)}; or a dotted path such as corners.front.spring_n_per_m"
    )


def _set(tree: Any, path: str, value: float) -> None:
    keys = path.split(".")
    node = tree
    for k in keys[:-1]:
        if isinstance(node, list):
            idx = int(k) if k.isdigit() else next(i for i, e in enumerate(node) if e.get("name") == k)
            node = node[idx]
        else:
            node = node.setdefault(k, {})
    node[keys[-1]] = float(value)


def apply(car: CarConfig, paths: Sequence[str], values: Sequence[float]) -> CarConfig:
    """A validated copy of ``car`` with each ``paths[i]`` set to ``values[i]`` (SI)."""
    tree = copy.deepcopy(car_to_dict(car))
    for p, v in zip(paths, values, strict=True):
        _set(tree, p, v)
    return car_from_dict(tree, car.path)


def parse_vary(car: CarConfig, text: str, *, units: str = "si", bounds_only: bool = False) -> Param:
    """``NAME=LO:HI:N`` (N values, linear), ``NAME=LO:HI:N:log``, ``NAME=V1,V2,...`` or, for optimisation
    (``bounds_only``), ``NAME=LO:HI``; values in ``units``. Both ends are checked on the car."""
    name, sep, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not sep or not name or not spec:
        form = "NAME=LO:HI" if bounds_only else "NAME=LO:HI:N or NAME=V1,V2,..."
        raise ConfigError(f"--vary {text!r}: expected {form}")
    path = resolve(car, name)
    _, factor = unit_of(path, units)

    def num(s: str) -> float:
        try:
            x = float(s)
        except ValueError:
            raise ConfigError(f"--vary {text!r}: {s!r} is not a number") from None
        if not math.isfinite(x):
            raise ConfigError(f"--vary {text!r}: {s!r} is not finite")
        return x

    if "," in spec and not bounds_only:
        vals = [num(s) for s in spec.split(",") if s.strip()]
        if not vals:
            raise ConfigError(f"--vary {text!r}: empty value list")
    else:
        parts = spec.split(":")
        n_parts = (2,) if bounds_only else (3, 4)
        if len(parts) not in n_parts or (len(parts) == 4 and parts[3] not in ("lin", "log")):
            form = "LO:HI" if bounds_only else "LO:HI:N or LO:HI:N:log"
            raise ConfigError(f"--vary {text!r}: expected {form}, got {spec!r}")
        lo, hi = num(parts[0]), num(parts[1])
        if hi <= lo:
            raise ConfigError(f"--vary {text!r}: empty range: HI ({hi:g}) must be greater than LO ({lo:g})")
        if bounds_only:
            vals = [lo, hi]
        else:
            try:
                n = int(parts[2])
            except ValueError:
                raise ConfigError(f"--vary {text!r}: N {parts[2]!r} is not an integer") from None
            if n < 2:
                raise ConfigError(f"--vary {text!r}: empty range: N must be >= 2, got {n}")
            if len(parts) == 4 and parts[3] == "log":
                if lo <= 0:
                    raise ConfigError(f"--vary {text!r}: a log range needs LO > 0, got {lo:g}")
                vals = list(np.geomspace(lo, hi, n))
            else:
                vals = list(np.linspace(lo, hi, n))
    si = tuple(float(v) * factor for v in vals)
    for v in (min(si), max(si)):
        try:
            apply(car, [path], [v])
        except ConfigError as err:
            raise ConfigError(f"--vary {text!r}: unphysical value: {err}") from None
    return Param(name=name, path=path, values=si)


def grid(params: Sequence[Param]) -> np.ndarray:
    """Full factorial of the parameter values: (setups, params), the LAST parameter varying fastest."""
    mesh = np.meshgrid(*[np.asarray(p.values) for p in params], indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)
