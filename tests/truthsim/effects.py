"""Hidden effects: how the real car differs from its nominal YAML, each in the units a race engineer
uses, written as a change of the physical parameters of :class:`truthsim.car.CarTruth` (the force laws
that use them are in :mod:`truthsim.model`) or of the DAQ (:class:`truthsim.daq.DaqTruth`).

Each effect also states its value in the terms of rig's effect library (rig/diagnose/effects.py), as
:class:`RigTerm` (effect name and parameter values), computed here from the physics, so a diagnosis can
be compared with the truth: e.g. a damper of ``c_true`` on an axle whose YAML says ``c_nominal`` is
rig's ``damper_rate_<axle>`` with ``damper_scale = c_true / c_nominal``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

from truthsim.car import AxleTruth, CarTruth
from truthsim.daq import DaqTruth


@dataclass(frozen=True)
class RigTerm:
    """An effect in rig's library terms: ``effect`` (e.g. ``heave_spring_rear``) and its parameters."""

    effect: str
    values: dict[str, float]

    def to_json(self) -> dict[str, object]:
        return {"effect": self.effect, "values": dict(self.values)}


class Effect:
    """A hidden effect: ``apply`` gives the real car, ``apply_daq`` the real DAQ (default unchanged)."""

    kind: ClassVar[str] = ""

    def apply(self, car: CarTruth) -> CarTruth:
        return car

    def apply_daq(self, daq: DaqTruth) -> DaqTruth:
        return daq

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError

    def to_json(self) -> dict[str, object]:
        return {"kind": self.kind, **dataclasses.asdict(self), "physical": self.describe()}


def _with_axle(car: CarTruth, axle: str, **changes: object) -> CarTruth:
    new = dataclasses.replace(getattr(car, axle), **changes)
    if car.quarter_only:
        return dataclasses.replace(car, front=new, rear=new)
    return dataclasses.replace(car, **{axle: new})


def _ax(car: CarTruth, axle: str) -> AxleTruth:
    return getattr(car, axle)


class AxleSetting(Effect):
    """An effect that sets parameters of one axle: ``sets`` maps the effect's fields to the
    :class:`truthsim.car.AxleTruth` fields they replace."""

    sets: ClassVar[dict[str, str]] = {}
    axle: str

    def apply(self, car: CarTruth) -> CarTruth:
        return _with_axle(car, self.axle, **{dst: getattr(self, src) for src, dst in self.sets.items()})


@dataclass(frozen=True)
class ArbRate(AxleSetting):
    """The axle's anti-roll bar has roll stiffness ``roll_n_m_per_rad`` (body to axle), not the YAML's."""

    kind: ClassVar[str] = "arb_rate"
    sets: ClassVar[dict[str, str]] = {"roll_n_m_per_rad": "arb_n_m_per_rad"}
    axle: str
    roll_n_m_per_rad: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        delta = self.roll_n_m_per_rad - _ax(nominal, self.axle).arb_n_m_per_rad
        return (RigTerm(f"arb_{self.axle}", {"delta_roll_n_m_per_rad": delta}),)

    def describe(self) -> str:
        return f"{self.axle} anti-roll bar {self.roll_n_m_per_rad:.0f} N m/rad"


@dataclass(frozen=True)
class HeaveSpring(Effect):
    """A third (heave) spring on the axle: ``rate_n_per_m`` at the wheel on the mean of the axle's two
    wheel travels (``F = k (w_l + w_r) / 2``, half of it on each corner; no roll stiffness)."""

    kind: ClassVar[str] = "heave_spring"
    axle: str
    rate_n_per_m: float

    def apply(self, car: CarTruth) -> CarTruth:
        return _with_axle(car, self.axle, heave_n_per_m=_ax(car, self.axle).heave_n_per_m + self.rate_n_per_m)

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm(f"heave_spring_{self.axle}", {"rate_n_per_m": self.rate_n_per_m}),)

    def describe(self) -> str:
        return f"{self.axle} heave spring {self.rate_n_per_m / 1e3:.1f} N/mm at the wheel"


@dataclass(frozen=True)
class TyreDamping(AxleSetting):
    """The axle's tyres have vertical damping ``c_n_s_per_m`` (per tyre), not the YAML's."""

    kind: ClassVar[str] = "tyre_damping"
    sets: ClassVar[dict[str, str]] = {"c_n_s_per_m": "tyre_c_n_s_per_m"}
    axle: str
    c_n_s_per_m: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        delta = self.c_n_s_per_m - _ax(nominal, self.axle).tyre_c_n_s_per_m
        return (RigTerm(f"tyre_damping_{self.axle}", {"delta_c_n_s_per_m": delta}),)

    def describe(self) -> str:
        return f"{self.axle} tyre damping {self.c_n_s_per_m:.0f} N s/m per tyre"


@dataclass(frozen=True)
class SpringRate(AxleSetting):
    """The axle's springs are ``spring_n_per_m`` (at the damper), not the YAML's: a wheel rate error."""

    kind: ClassVar[str] = "spring_rate"
    sets: ClassVar[dict[str, str]] = {"spring_n_per_m": "spring_n_per_m"}
    axle: str
    spring_n_per_m: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        scale = self.spring_n_per_m / _ax(nominal, self.axle).spring_n_per_m
        return (RigTerm(f"wheel_rate_{self.axle}", {"rate_scale": scale}),)

    def describe(self) -> str:
        return f"{self.axle} springs {self.spring_n_per_m / 1e3:.1f} N/mm at the damper"


@dataclass(frozen=True)
class DamperRate(Effect):
    """The axle's dampers are linear at ``damper_n_s_per_m`` (at the damper), bump and rebound alike:
    worn or set softer (less than the YAML) or stiffer."""

    kind: ClassVar[str] = "damper_rate"
    axle: str
    damper_n_s_per_m: float

    def apply(self, car: CarTruth) -> CarTruth:
        c = self.damper_n_s_per_m
        return _with_axle(car, self.axle, damper_bump_n_s_per_m=c, damper_rebound_n_s_per_m=c)

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        scale = self.damper_n_s_per_m / _ax(nominal, self.axle).damper_bump_n_s_per_m
        return (RigTerm(f"damper_rate_{self.axle}", {"damper_scale": scale}),)

    def describe(self) -> str:
        return f"{self.axle} dampers {self.damper_n_s_per_m:.0f} N s/m at the damper"


@dataclass(frozen=True)
class UnsprungMass(AxleSetting):
    """The axle's unsprung mass is ``unsprung_kg`` per corner (with its weight), not the YAML's."""

    kind: ClassVar[str] = "unsprung_mass"
    sets: ClassVar[dict[str, str]] = {"unsprung_kg": "unsprung_kg"}
    axle: str
    unsprung_kg: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        delta = self.unsprung_kg - (_ax(nominal, self.axle).unsprung_kg or 0.0)
        return (RigTerm(f"unsprung_mass_{self.axle}", {"delta_mass_kg": delta}),)

    def describe(self) -> str:
        return f"{self.axle} unsprung mass {self.unsprung_kg:.2f} kg per corner"


@dataclass(frozen=True)
class TyreRate(AxleSetting):
    """The axle's tyres have vertical rate ``tyre_k_n_per_m`` (e.g. another pressure), not the YAML's."""

    kind: ClassVar[str] = "tyre_rate"
    sets: ClassVar[dict[str, str]] = {"tyre_k_n_per_m": "tyre_k_n_per_m"}
    axle: str
    tyre_k_n_per_m: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        delta = self.tyre_k_n_per_m - (_ax(nominal, self.axle).tyre_k_n_per_m or 0.0)
        return (RigTerm(f"tyre_rate_{self.axle}", {"rate_n_per_m": delta}),)

    def describe(self) -> str:
        return f"{self.axle} tyre rate {self.tyre_k_n_per_m / 1e3:.1f} N/mm"


@dataclass(frozen=True)
class Friction(AxleSetting):
    """Coulomb friction ``force_n`` at each damper of the axle (seals, bushes): ``-F sgn(v)``,
    regularised as ``F v / sqrt(v^2 + v_eps^2)`` with ``v_eps`` = :data:`truthsim.model.FRICTION_EPS`."""

    kind: ClassVar[str] = "friction"
    sets: ClassVar[dict[str, str]] = {"force_n": "friction_n"}
    axle: str
    force_n: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm(f"friction_{self.axle}", {"force_n": self.force_n}),)

    def describe(self) -> str:
        return f"{self.axle} damper friction {self.force_n:.0f} N (Coulomb, at the damper)"


@dataclass(frozen=True)
class Digressive(AxleSetting):
    """The axle's dampers blow off at ``knee_m_per_s`` (damper velocity): above it the slope is
    ``high_slope_ratio`` x the low-speed coefficient (force continuous at the knee)."""

    kind: ClassVar[str] = "digressive"
    sets: ClassVar[dict[str, str]] = {
        "knee_m_per_s": "damper_knee_m_per_s",
        "high_slope_ratio": "damper_high_ratio",
    }
    axle: str
    knee_m_per_s: float
    high_slope_ratio: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        values = {"knee_m_per_s": self.knee_m_per_s, "high_slope_ratio": self.high_slope_ratio}
        return (RigTerm(f"digressive_damper_{self.axle}", values),)

    def describe(self) -> str:
        return (
            f"{self.axle} dampers digressive: knee {self.knee_m_per_s * 1e3:.0f} mm/s, "
            f"high-speed slope {self.high_slope_ratio:.2f} x"
        )


@dataclass(frozen=True)
class DamperAsymmetry(AxleSetting):
    """The axle's dampers have ``bump_n_s_per_m`` in compression and ``rebound_n_s_per_m`` in extension
    (at the damper) instead of the YAML's one coefficient."""

    kind: ClassVar[str] = "damper_asymmetry"
    sets: ClassVar[dict[str, str]] = {
        "bump_n_s_per_m": "damper_bump_n_s_per_m",
        "rebound_n_s_per_m": "damper_rebound_n_s_per_m",
    }
    axle: str
    bump_n_s_per_m: float
    rebound_n_s_per_m: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        c0 = _ax(nominal, self.axle).damper_bump_n_s_per_m
        values = {
            "bump_n_s_per_m": self.bump_n_s_per_m - c0,
            "rebound_n_s_per_m": self.rebound_n_s_per_m - c0,
        }
        return (RigTerm(f"damper_asymmetry_{self.axle}", values),)

    def describe(self) -> str:
        return (
            f"{self.axle} dampers bump {self.bump_n_s_per_m:.0f} / rebound {self.rebound_n_s_per_m:.0f} N s/m"
        )


@dataclass(frozen=True)
class BumpStop(AxleSetting):
    """A bump stop (packer) on each damper of the axle: ``rate_n_per_m`` at the damper once its travel
    from the static ride height passes ``gap_m``."""

    kind: ClassVar[str] = "bump_stop"
    sets: ClassVar[dict[str, str]] = {"gap_m": "bump_gap_m", "rate_n_per_m": "bump_rate_n_per_m"}
    axle: str
    gap_m: float
    rate_n_per_m: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        values = {"gap_m": self.gap_m, "rate_n_per_m": self.rate_n_per_m}
        return (RigTerm(f"bump_stop_{self.axle}", values),)

    def describe(self) -> str:
        return f"{self.axle} bump stops: {self.gap_m * 1e3:.1f} mm gap, {self.rate_n_per_m / 1e3:.0f} N/mm"


@dataclass(frozen=True)
class PitchInertia(Effect):
    """The sprung pitch inertia about the CG is ``pitch_kg_m2``, not the YAML's."""

    kind: ClassVar[str] = "pitch_inertia"
    pitch_kg_m2: float

    def apply(self, car: CarTruth) -> CarTruth:
        return dataclasses.replace(car, pitch_kg_m2=self.pitch_kg_m2)

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm("pitch_inertia", {"scale": self.pitch_kg_m2 / nominal.pitch_kg_m2}),)

    def describe(self) -> str:
        return f"pitch inertia {self.pitch_kg_m2:.1f} kg m^2"


@dataclass(frozen=True)
class RollInertia(Effect):
    """The sprung roll inertia about the CG is ``roll_kg_m2``, not the YAML's."""

    kind: ClassVar[str] = "roll_inertia"
    roll_kg_m2: float

    def apply(self, car: CarTruth) -> CarTruth:
        return dataclasses.replace(car, roll_kg_m2=self.roll_kg_m2)

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm("roll_inertia", {"scale": self.roll_kg_m2 / nominal.roll_kg_m2}),)

    def describe(self) -> str:
        return f"roll inertia {self.roll_kg_m2:.1f} kg m^2"


@dataclass(frozen=True)
class AeroSensitivity(AxleSetting):
    """The downforce on the axle's aero actuators grows as the axle's ride height falls:
    ``F = F_cmd (1 - s h)``, ``h`` the body's height on the axle's centre line above the mean of the
    axle's wheelpans, from the static car (m); ``s = per_m`` (1/m; 20 /m is 2 % per mm lower)."""

    kind: ClassVar[str] = "aero_sensitivity"
    sets: ClassVar[dict[str, str]] = {"per_m": "aero_per_m"}
    axle: str
    per_m: float

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm(f"aero_ride_height_{self.axle}", {"sensitivity_per_m": self.per_m}),)

    def describe(self) -> str:
        return f"{self.axle} downforce +{self.per_m / 10:.1f} % per mm lower ride height"


@dataclass(frozen=True)
class TyreLiftoff(Effect):
    """The axle's tyres leave the wheelpan when their load reaches zero (the nominal model's tyre can
    pull); what the YAML cannot say. Needs a large input."""

    kind: ClassVar[str] = "tyre_liftoff"
    axle: str

    def apply(self, car: CarTruth) -> CarTruth:
        return _with_axle(car, self.axle, tyre_lifts=True)

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm(f"tyre_liftoff_{self.axle}", {"preload_fraction": 1.0}),)

    def describe(self) -> str:
        return f"{self.axle} tyres lift off at zero load"


@dataclass(frozen=True)
class ChassisTorsion(Effect):
    """The chassis twists: a front and a rear body half (roll inertia split by the static weight,
    ``b / (a + b)`` front) joined by a torsion spring ``k_n_m_per_rad`` (damping ``c_n_m_s_per_rad``)."""

    kind: ClassVar[str] = "chassis_torsion"
    k_n_m_per_rad: float
    c_n_m_s_per_rad: float = 0.0

    def apply(self, car: CarTruth) -> CarTruth:
        return dataclasses.replace(
            car, torsion_n_m_per_rad=self.k_n_m_per_rad, torsion_c_n_m_s_per_rad=self.c_n_m_s_per_rad
        )

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm("chassis_torsion", {"compliance_rad_per_n_m": 1.0 / self.k_n_m_per_rad}),)

    def describe(self) -> str:
        return f"chassis torsional stiffness {self.k_n_m_per_rad * math.pi / 180:.0f} N m/deg"


@dataclass(frozen=True)
class SensorLatency(Effect):
    """Each channel family reaches the log late: accelerometers (body and hub), damper pots, load cells
    and gyros by their own delay (s); the wheelpan LVDTs are the rig's and on time."""

    kind: ClassVar[str] = "sensor_latency"
    acc_s: float = 0.0
    damper_s: float = 0.0
    load_s: float = 0.0
    gyro_s: float = 0.0

    def apply_daq(self, daq: DaqTruth) -> DaqTruth:
        latency = {"acc": self.acc_s, "damper": self.damper_s, "load": self.load_s, "gyro": self.gyro_s}
        return dataclasses.replace(daq, latency_s={**daq.latency_s, **latency})

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        values = {"latency_s": self.acc_s}
        for family, tau in (("damper", self.damper_s), ("load", self.load_s), ("gyro", self.gyro_s)):
            if tau:
                values[f"{family}_latency_s"] = tau
        return (RigTerm("sensor_latency", values),)

    def describe(self) -> str:
        parts = [
            f"{n} {t * 1e3:.1f} ms"
            for n, t in (
                ("acc", self.acc_s),
                ("damper", self.damper_s),
                ("load", self.load_s),
                ("gyro", self.gyro_s),
            )
            if t
        ]
        return "latency " + ", ".join(parts)


@dataclass(frozen=True)
class AccGain(Effect):
    """The body accelerometers' sensitivity is off: they read ``gain`` x the specific force."""

    kind: ClassVar[str] = "acc_gain"
    gain: float

    def apply_daq(self, daq: DaqTruth) -> DaqTruth:
        return dataclasses.replace(daq, body_acc_gain=self.gain)

    def rig_terms(self, nominal: CarTruth) -> tuple[RigTerm, ...]:
        return (RigTerm("acc_sprung_scale", {"gain": self.gain}),)

    def describe(self) -> str:
        return f"body accelerometer gain {self.gain:.3f}"


def real_car(nominal: CarTruth, effects: tuple[Effect, ...]) -> CarTruth:
    """The nominal car with every hidden effect applied, in order."""
    car = nominal
    for e in effects:
        car = e.apply(car)
    return car


def real_daq(daq: DaqTruth, effects: tuple[Effect, ...]) -> DaqTruth:
    """The DAQ with every hidden sensor effect applied."""
    for e in effects:
        daq = e.apply_daq(daq)
    return daq
