"""Unit conversions at the import edge: a channel's unit -> SI factor, checked against its role's quantity.

Units are matched case-insensitively after removing spaces (``"G"``, ``"deg/s"``, ``"m/s^2"``); ``kg``
and ``kgf`` on a load role mean kilogram-force (load cells are often scaled that way), 9.80665 N.
An unknown unit, or a unit of the wrong quantity for the role (``mm`` on an accelerometer), raises
:class:`~rig.errors.ConfigError`.
"""

from __future__ import annotations

import math

from rig.errors import ConfigError

G0 = 9.80665
"""Standard gravity, m/s^2 (also kgf -> N)."""

UNITS: dict[str, tuple[str, float]] = {
    "g": ("acceleration", G0),
    "m/s^2": ("acceleration", 1.0),
    "m/s2": ("acceleration", 1.0),
    "m/s/s": ("acceleration", 1.0),
    "mm": ("length", 1e-3),
    "cm": ("length", 1e-2),
    "m": ("length", 1.0),
    "in": ("length", 0.0254),
    "deg/s": ("angular_rate", math.pi / 180.0),
    "dps": ("angular_rate", math.pi / 180.0),
    "rad/s": ("angular_rate", 1.0),
    "n": ("force", 1.0),
    "kn": ("force", 1e3),
    "lbf": ("force", 4.4482216152605),
    "kg": ("force", G0),
    "kgf": ("force", G0),
}
"""Normalised unit -> (quantity, factor to SI)."""

SI_UNIT = {"acceleration": "m/s^2", "length": "m", "angular_rate": "rad/s", "force": "N"}

ROLE_QUANTITIES = (
    ("acc_", "acceleration"),
    ("gyro_", "angular_rate"),
    ("load_", "force"),
    ("damper_", "length"),
    ("disp_", "length"),
    ("wheelpan_", "length"),
    ("cmd_wheelpan_", "length"),
    ("cmd_aero_", "force"),
)


def normalise(unit: str) -> str:
    """The lookup key of a unit string (lower case, no spaces, ``**`` as ``^``)."""
    return unit.strip().lower().replace(" ", "").replace("**", "^")


def role_quantity(role: str) -> str:
    """The physical quantity of a TEAM.md role (``acc_unsprung_fl`` -> ``acceleration``)."""
    for prefix, quantity in ROLE_QUANTITIES:
        if role.startswith(prefix):
            return quantity
    raise ConfigError(f"role {role!r} has no known quantity")


def si_factor(unit: str, role: str, *, where: str) -> float:
    """Factor taking ``unit`` to SI for ``role``; ``where`` names the channel in the error message."""
    key = normalise(unit)
    if key not in UNITS:
        known = ", ".join(sorted({u for u in UNITS if u not in ("m/s2", "m/s/s", "dps")}))
        raise ConfigError(f"{where}: unknown unit {unit!r}; known units: {known}")
    quantity, factor = UNITS[key]
    wanted = role_quantity(role)
    if quantity != wanted:
        raise ConfigError(
            f"{where}: unit {unit!r} measures {quantity.replace('_', ' ')}; role {role} needs "
            f"{wanted.replace('_', ' ')} ({SI_UNIT[wanted]})"
        )
    return factor


def same_unit(a: str, b: str) -> bool:
    """True when two unit strings name the same unit (both known and equal factor and quantity)."""
    ka, kb = normalise(a), normalise(b)
    return ka == kb or (ka in UNITS and kb in UNITS and UNITS[ka] == UNITS[kb])
