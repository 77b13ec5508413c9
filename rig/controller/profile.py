"""Measured longitudinal road profiles: the CSV a profilometer exports (distance, left and right elevation).

A profile file is a CSV with a header row naming a distance column and one elevation column per wheel
track (``#`` lines and blank rows skipped); distance increases strictly. Distances are in m or ft,
elevations in m, mm or in (``distance_units``, ``elevation_units``); :class:`RoadProfile` holds SI
values. A single-track profile names the same column for both tracks.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.errors import ConfigError

DISTANCE_UNITS_M = {"m": 1.0, "ft": 0.3048}
ELEVATION_UNITS_M = {"m": 1.0, "mm": 1e-3, "in": 0.0254}


@dataclass(frozen=True)
class RoadProfile:
    """Distance (n,) and left/right track elevation (n,) in m, z up, distance strictly increasing."""

    source: str
    distance_m: np.ndarray
    left_m: np.ndarray
    right_m: np.ndarray

    @property
    def tracks(self) -> tuple[np.ndarray, np.ndarray]:
        return self.left_m, self.right_m

    @property
    def length_m(self) -> float:
        return float(self.distance_m[-1] - self.distance_m[0])


def read_profile(
    path: str | Path,
    *,
    distance: str = "distance",
    left: str = "left",
    right: str = "right",
    distance_units: str = "m",
    elevation_units: str = "m",
) -> RoadProfile:
    """Read a profile CSV (module docstring); ConfigError naming the file and column on any problem."""
    path = Path(path)
    if distance_units not in DISTANCE_UNITS_M:
        raise ConfigError(f"{path}: distance_units {distance_units!r}: valid: {', '.join(DISTANCE_UNITS_M)}")
    if elevation_units not in ELEVATION_UNITS_M:
        raise ConfigError(
            f"{path}: elevation_units {elevation_units!r}: valid: {', '.join(ELEVATION_UNITS_M)}"
        )
    try:
        with path.open(newline="") as f:
            rows = [r for r in csv.reader(f) if r and r[0].strip() and not r[0].lstrip().startswith("#")]
    except OSError as err:
        raise ConfigError(f"{path}: cannot read road profile: {err.strerror}") from err
    header = [h.strip() for h in rows[0]] if rows else []
    wanted = (distance, left, right)
    missing = [c for c in dict.fromkeys(wanted) if c not in header]
    if missing:
        raise ConfigError(
            f"{path}: header must name the columns {', '.join(dict.fromkeys(wanted))}; missing "
            f"{', '.join(missing)} (header: {', '.join(header) or 'none'})"
        )
    cols = [header.index(c) for c in wanted]
    try:
        data = np.array([[float(r[c]) for c in cols] for r in rows[1:]], dtype=float)
    except (ValueError, IndexError) as err:
        raise ConfigError(f"{path}: non-numeric or short row: {err}") from err
    if data.shape[0] < 2 or not np.isfinite(data).all():
        raise ConfigError(f"{path}: need >= 2 rows of finite distance and elevation values")
    bad = np.flatnonzero(np.diff(data[:, 0]) <= 0)
    if bad.size:
        row = bad[0] + 2
        raise ConfigError(f"{path}: column {distance}: distance must increase, data row {row} does not")
    dist = data[:, 0] * DISTANCE_UNITS_M[distance_units]
    gain = ELEVATION_UNITS_M[elevation_units]
    return RoadProfile(source=str(path), distance_m=dist, left_m=data[:, 1] * gain, right_m=data[:, 2] * gain)


def uniform_grid(distance_m: np.ndarray, elevation_m: np.ndarray) -> tuple[float, np.ndarray]:
    """A track on a uniform grid of its median spacing dx from its first sample (linear interpolation):
    (dx, z); the grid is ``distance_m[0] + dx k`` up to the last sample."""
    dx = float(np.median(np.diff(distance_m)))
    count = int(np.floor((distance_m[-1] - distance_m[0]) / dx + 1e-9)) + 1
    return dx, np.interp(distance_m[0] + dx * np.arange(count), distance_m, elevation_m)
