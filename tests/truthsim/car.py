"""The real car's physical parameters, read from a car YAML of rig's schema with ``yaml`` alone.

Schema (configs/cars/fsae.yaml): ``mass`` (sprung kg, pitch and roll inertia about the CG, kg m^2),
``geometry`` (CG to front/rear axle, track widths, m), ``corners.front|rear`` (spring at the damper N/m,
motion ratio = damper travel per wheel travel, damper N s/m at the damper, tyre rate N/m and damping
N s/m, unsprung kg, per corner), ``arb`` (roll stiffness per axle, N m/rad, body to axle), ``actuators``
(the three aero actuators' points, x forward and y left of the CG, m), ``sensors`` (body accelerometer
points). A quarter-car file has ``mass.sprung_kg`` and one ``corner`` section. Corners without tyre and
unsprung mass (seed 001's 2-DoF car) act on the wheelpan directly ("rigid wheels").

:class:`CarTruth` is what the simulator integrates: the nominal values, then changed by the hidden
effects (:mod:`truthsim.effects`). Its damper is the general law of :class:`AxleTruth` (bump and
rebound coefficients, a digressive knee), so every damper effect is a change of parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

CORNERS = ("fl", "fr", "rl", "rr")
SIDE_Y = {"l": 1.0, "r": -1.0}


@dataclass(frozen=True)
class AxleTruth:
    """One axle's corners (both alike), SI. Damper force at the damper, velocity ``v`` compression
    positive: ``c v`` with ``c = bump`` for ``v > 0`` and ``rebound`` otherwise, up to ``knee``; beyond it
    the slope is ``high_ratio c`` (continuous). Friction: Coulomb ``friction_n`` at the damper. Bump stop:
    ``bump_rate (s - bump_gap)`` once the damper travel ``s`` (from static) passes the gap."""

    spring_n_per_m: float
    motion_ratio: float
    damper_bump_n_s_per_m: float
    damper_rebound_n_s_per_m: float
    tyre_k_n_per_m: float | None
    tyre_c_n_s_per_m: float
    unsprung_kg: float | None
    track_m: float = 0.0
    arb_n_m_per_rad: float = 0.0
    heave_n_per_m: float = 0.0
    damper_knee_m_per_s: float = math.inf
    damper_high_ratio: float = 1.0
    friction_n: float = 0.0
    bump_gap_m: float = math.inf
    bump_rate_n_per_m: float = 0.0
    aero_per_m: float = 0.0
    tyre_lifts: bool = False

    @property
    def rigid_wheel(self) -> bool:
        return self.unsprung_kg is None


@dataclass(frozen=True)
class CarTruth:
    """The whole real car (SI; x forward, y left of the CG). ``torsion_n_m_per_rad``: None for a rigid
    chassis, else the torsion spring joining a front and a rear body half (damping ``torsion_c``)."""

    name: str
    sprung_kg: float
    pitch_kg_m2: float
    roll_kg_m2: float
    a_m: float
    b_m: float
    front: AxleTruth
    rear: AxleTruth
    actuators: tuple[tuple[str, float, float], ...] = ()
    sensors: dict[str, tuple[float, float]] = field(default_factory=dict)
    torsion_n_m_per_rad: float | None = None
    torsion_c_n_m_s_per_rad: float = 0.0
    quarter_only: bool = False

    def axle(self, corner_or_axle: str) -> AxleTruth:
        return self.front if corner_or_axle[0] == "f" else self.rear

    def corner_point(self, corner: str) -> tuple[float, float]:
        """Where the corner's suspension meets the body: the axle line at half track."""
        x = self.a_m if corner[0] == "f" else -self.b_m
        return x, SIDE_Y[corner[1]] * self.axle(corner).track_m / 2


def _axle(section: dict[str, Any], track: float, arb: float) -> AxleTruth:
    c = float(section["damper_n_s_per_m"])
    tyre = section.get("tyre_k_n_per_m")
    return AxleTruth(
        spring_n_per_m=float(section["spring_n_per_m"]),
        motion_ratio=float(section["motion_ratio"]),
        damper_bump_n_s_per_m=c,
        damper_rebound_n_s_per_m=c,
        tyre_k_n_per_m=None if tyre is None else float(tyre),
        tyre_c_n_s_per_m=float(section.get("tyre_c_n_s_per_m", 0.0)),
        unsprung_kg=None if section.get("unsprung_kg") is None else float(section["unsprung_kg"]),
        track_m=track,
        arb_n_m_per_rad=arb,
    )


def car_from_mapping(data: dict[str, Any], name: str = "car") -> CarTruth:
    """The nominal car of a parsed car YAML (the schema of the module docstring)."""
    mass = data["mass"]
    if "corner" in data and "corners" not in data:
        axle = _axle(data["corner"], 0.0, 0.0)
        return CarTruth(
            name=str(data.get("name", name)),
            sprung_kg=float(mass["sprung_kg"]),
            pitch_kg_m2=0.0,
            roll_kg_m2=0.0,
            a_m=0.0,
            b_m=0.0,
            front=axle,
            rear=axle,
            quarter_only=True,
        )
    geo = data["geometry"]
    arb = data.get("arb") or {}
    a, b = float(geo["cg_to_front_axle_m"]), float(geo["cg_to_rear_axle_m"])
    tf, tr = float(geo.get("track_front_m", 0.0)), float(geo.get("track_rear_m", 0.0))
    acts = data.get("actuators") or {
        "aero_front": {"x_m": a, "y_m": 0.0},
        "aero_rear_left": {"x_m": -b, "y_m": tr / 4},
        "aero_rear_right": {"x_m": -b, "y_m": -tr / 4},
    }
    car = CarTruth(
        name=str(data.get("name", name)),
        sprung_kg=float(mass["sprung_kg"]),
        pitch_kg_m2=float(mass.get("pitch_inertia_kg_m2", 0.0)),
        roll_kg_m2=float(mass.get("roll_inertia_kg_m2", 0.0)),
        a_m=a,
        b_m=b,
        front=_axle(data["corners"]["front"], tf, float(arb.get("front_n_m_per_rad", 0.0))),
        rear=_axle(data["corners"]["rear"], tr, float(arb.get("rear_n_m_per_rad", 0.0))),
        actuators=tuple((n, float(p["x_m"]), float(p["y_m"])) for n, p in acts.items()),
    )
    points = {c: car.corner_point(c) for c in CORNERS}
    points |= {"front": (a, 0.0), "rear": (-b, 0.0)}
    for n, p in (data.get("sensors") or {}).items():
        points[str(n)] = (float(p["x_m"]), float(p["y_m"]))
    return CarTruth(**{**car.__dict__, "sensors": points})


def read_car_yaml(path: str | Path) -> tuple[CarTruth, dict[str, Any]]:
    """The nominal car of a car YAML and the parsed mapping (without any ``truth`` section)."""
    data = yaml.safe_load(Path(path).read_text())
    data.pop("truth", None)
    return car_from_mapping(data, Path(path).stem), data


def half_car_mapping(full: dict[str, Any]) -> dict[str, Any]:
    """A lab half car from a full car YAML: the same car with roll locked and left and right tied
    (``kind: bounce_pitch``): masses, pitch inertia, axle positions and corners kept, no bars or roll."""
    mass = {k: full["mass"][k] for k in ("sprung_kg", "pitch_inertia_kg_m2")}
    geo = {k: full["geometry"][k] for k in ("cg_to_front_axle_m", "cg_to_rear_axle_m")}
    return {
        "name": f"{full.get('name', 'car')}_half",
        "description": f"half car (heave and pitch on two wheelpans) of {full.get('name', 'car')}",
        "kind": "bounce_pitch",
        "mass": mass,
        "geometry": geo,
        "corners": {k: dict(v) for k, v in full["corners"].items()},
    }


def quarter_car_mapping(full: dict[str, Any], corner: str = "fl") -> dict[str, Any]:
    """A quarter car of one corner of a full car YAML: the corner's static share of the sprung mass
    (``m b / (a + b) / 2`` for a front corner) over that corner's suspension and tyre."""
    a = float(full["geometry"]["cg_to_front_axle_m"])
    b = float(full["geometry"]["cg_to_rear_axle_m"])
    share = (b if corner[0] == "f" else a) / (a + b) / 2
    axle = "front" if corner[0] == "f" else "rear"
    return {
        "name": f"{full.get('name', 'car')}_quarter_{corner}",
        "description": f"quarter car: corner {corner} of {full.get('name', 'car')} with its static share",
        "kind": "quarter",
        "mass": {"sprung_kg": round(float(full["mass"]["sprung_kg"]) * share, 4)},
        "corner": dict(full["corners"][axle]),
    }
