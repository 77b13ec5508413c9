"""The sensor chain: what a sensor reports of the model's outputs (roles, imperfections).

A sensor of role ``r`` reports ``round((gain * true(t - latency) + offset + noise) / lsb) * lsb``
(:class:`Imperfection`); roles and role families are those of :mod:`rig.core.protocol`. Imperfections come
from the rig file's ``daq.sensors`` (the DAQ as specified) followed in series by the car file's
``truth.sensors`` (what the "real" car's sensors do besides, never recorded).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from rig.core.protocol import SIGNAL_ROLES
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
