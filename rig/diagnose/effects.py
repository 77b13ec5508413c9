"""Effect library of the discrepancy workflow: candidate missing effects, each with physical parameters,
bounds, a data signature, how to hide it in a car's ``truth`` section and how to add it to a car.

Every model effect acts through the model's element interface (:mod:`rig.model.elements`): the hidden
(truth) form is a list of element specs (``truth.elements``) of the optional element types of
:mod:`rig.model.library` (all in :data:`rig.model.elements.ELEMENTS`, so any car YAML may hold them), and
the corrected model is the nominal car with the fitted change (an element spec, or the car parameter the
element perturbs, so the corrected YAML reads like a set-up sheet). A non-linear effect adds its non-linear
element and nothing else: how a non-linear element enters the model of a session (its force from the
recorded signals, or its linear form at the session's static aero load) is decided per element by
:mod:`rig.diagnose.fit`, the same for the effects being fitted and for the elements the nominal car
already holds. Sensor effects act on the recorded channels (``truth.sensors``, the sensor chain's
:class:`rig.core.sensors.Imperfection` per role family) and are applied to the model's predicted FRFs.
``tests/test_diagnose_effects.py`` checks that both forms give the same FRFs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.core.corners import AXLE_CORNERS
from rig.core.registry import Registry
from rig.model.config import CarConfig
from rig.model.library import (
    AeroRideHeight,
    BilinearDamper,
    BodyInertia,
    BumpStop,
    ChassisTorsion,
    DigressiveDamper,
    Friction,
    HeaveSpring,
    RollStiffness,
    SuspensionDamping,
    TyreDamping,
    TyreLiftoff,
    TyreRate,
    UnsprungMassDelta,
    WheelRate,
    axle_actuators,
)


@dataclass(frozen=True)
class ParamSpec:
    """One effect parameter: SI name, bounds, starting value (no effect, where there is one) and unit.

    ``lo_is_limit``: the lower bound is a limit of the library's search range, so a fit that ends on it
    wants more than the library can express (as the upper bound always is); False where ``lo`` is a
    physical zero (no spring, no friction, a stop touching at static)."""

    name: str
    lo: float
    hi: float
    start: float
    unit: str
    lo_is_limit: bool = True


Applies = Callable[[CarConfig, str, tuple[str, ...]], str | None]
"""``applies(car, kind, corners)``: None when the effect applies to a model of ``kind`` holding ``corners``
of ``car``, else why not (one phrase)."""


def applies_to(
    *, kinds: tuple[str, ...] | None = None, axle: str | None = None, wheel: bool = False
) -> Applies:
    """An :data:`Applies` for effects that need one of ``kinds``, a corner of ``axle`` in the model, or
    tyres and unsprung masses (``wheel``)."""

    def check(car: CarConfig, kind: str, corners: tuple[str, ...]) -> str | None:
        if kinds is not None and kind not in kinds:
            return f"not part of a {kind} model (only {', '.join(kinds)})"
        if axle is not None and not set(AXLE_CORNERS[axle]) & set(corners):
            return f"the {kind} model holds no {axle} corner (only {', '.join(corners)})"
        if wheel and not car.front.has_wheel:
            return "the car has no tyres or unsprung masses"
        return None

    return check


EVERYWHERE = applies_to()
"""The :data:`Applies` of an effect that exists in every model kind."""


@dataclass(frozen=True)
class Effect:
    """A candidate missing effect (module docstring). ``kind``: ``linear``, ``nonlinear`` or ``sensor``.

    ``bounds(car)`` gives the parameters for a car; ``truth(car, values)`` the ``truth`` section entries
    that hide the effect (``{"elements": [...], "sensors": {...}}``); ``apply(car, values)`` the corrected
    nominal car; ``sensor(values)`` for sensor effects: role family -> (gain, latency_s) applied to the
    model's predicted channels of that family.
    """

    name: str
    title: str
    kind: str
    signature: str
    bounds: Callable[[CarConfig], tuple[ParamSpec, ...]]
    truth: Callable[[CarConfig, Sequence[float]], dict[str, Any]]
    apply: Callable[[CarConfig, Sequence[float]], CarConfig]
    sensor: Callable[[Sequence[float]], dict[str, tuple[float, float]]] | None = None
    signatures: tuple[str, ...] | None = None
    """Data signatures a non-linear or plan-dependent effect needs to be a candidate (any of
    ``amplitude``: FRFs change between amplitudes, ``jacking``: mean damper travel off the model's,
    ``clipping``: a contact load clipped at a floor, ``aero``: a session with static aero load); None:
    always a candidate (linear and sensor effects)."""
    applies: Applies = EVERYWHERE
    """Whether the effect exists in a model kind (:data:`Applies`)."""
    scan: Callable[[CarConfig], list[list[float]]] | None = None
    """The points of the hypothesis scan, when the default grid over the bounds does not suit (several
    parameters that move together); None: :func:`rig.diagnose.fit.grid_scan`."""

    def params(self, car: CarConfig) -> tuple[ParamSpec, ...]:
        return self.bounds(car)


def _corner_spec(type_name: str, corner: Any, **params: float) -> dict[str, Any]:
    return {"type": type_name, "name": f"truth_{type_name}", "corner": corner, **params}


def _add(car: CarConfig, *specs: dict[str, Any]) -> CarConfig:
    return dataclasses.replace(car, elements=(*car.elements, *specs))


def _arb(axle: str) -> Effect:
    attr = f"arb_{axle}_n_m_per_rad"

    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        nominal = getattr(car, attr)
        wheel = car.corner(axle).wheel_rate_n_per_m * (car.track_m(axle) or 0.0) ** 2 / 2  # springs' roll
        span = max(nominal, wheel)
        return (ParamSpec("delta_roll_n_m_per_rad", -nominal, 3.0 * span, 0.0, "N m/rad", lo_is_limit=False),)

    def truth(car: CarConfig, v: Sequence[float]) -> dict[str, Any]:
        spec = {
            "type": RollStiffness.type_name,
            "name": f"truth_arb_{axle}",
            "axle": axle,
            "roll_n_m_per_rad": v[0],
        }
        return {"elements": [spec]}

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        return dataclasses.replace(car, **{attr: max(getattr(car, attr) + float(v[0]), 0.0)})

    return Effect(
        name=f"arb_{axle}",
        title=f"{axle} anti-roll bar roll stiffness error",
        kind="linear",
        signature=(
            "roll FRF only: roll natural frequency (and that axle's roll-input loads and damper travels) "
            "shifted; heave and pitch FRFs unchanged"
        ),
        bounds=bounds,
        truth=truth,
        apply=apply,
        applies=applies_to(kinds=("full7", "roll4"), axle=axle),
    )


def _heave_spring(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        rate = car.corner(axle).wheel_rate_n_per_m
        return (ParamSpec("rate_n_per_m", 0.0, 4.0 * rate, 0.5 * rate, "N/m", lo_is_limit=False),)

    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": HeaveSpring.type_name,
            "name": name,
            "axle": axle,
            "rate_n_per_m": max(float(v[0]), 1e-9),
        }

    return Effect(
        name=f"heave_spring_{axle}",
        title=f"{axle} heave (third) spring",
        kind="linear",
        signature=(
            "heave and pitch stiffer (the axle's bounce frequency up), roll and warp FRFs unchanged; "
            "the axle's loads and damper travels in heave/pitch change, not in roll"
        ),
        bounds=bounds,
        truth=lambda car, v: {"elements": [spec(v, f"truth_heave_spring_{axle}")]},
        apply=lambda car, v: _add(car, spec(v, f"heave_spring_{axle}_{len(car.elements)}")),
        # one corner cannot tell a spring on the axle's mean travel from one on its own travel
        applies=applies_to(kinds=("full7", "bounce_pitch", "roll4"), axle=axle),
    )


def _wheel_rate(axle: str) -> Effect:
    def truth(car: CarConfig, v: Sequence[float]) -> dict[str, Any]:
        delta = (float(v[0]) - 1.0) * car.corner(axle).wheel_rate_n_per_m
        return {"elements": [_corner_spec(WheelRate.type_name, axle, rate_n_per_m=delta)]}

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        return car.with_corner(axle, spring_n_per_m=car.corner(axle).spring_n_per_m * float(v[0]))

    return Effect(
        name=f"wheel_rate_{axle}",
        title=f"{axle} wheel rate error (spring rate or motion ratio)",
        kind="linear",
        signature=(
            "the axle's ride (heave, pitch) and roll stiffness scale together: heave, pitch and roll "
            "frequencies move, the wheel-hop frequency barely"
        ),
        bounds=lambda car: (ParamSpec("rate_scale", 0.5, 1.8, 1.0, "1"),),
        truth=truth,
        apply=apply,
        applies=applies_to(axle=axle),
    )


def _damper_rate(axle: str) -> Effect:
    def truth(car: CarConfig, v: Sequence[float]) -> dict[str, Any]:
        delta = (float(v[0]) - 1.0) * car.corner(axle).damper_n_s_per_m
        return {"elements": [_corner_spec(SuspensionDamping.type_name, axle, c_n_s_per_m=delta)]}

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        return car.with_corner(axle, damper_n_s_per_m=car.corner(axle).damper_n_s_per_m * float(v[0]))

    return Effect(
        name=f"damper_rate_{axle}",
        title=f"{axle} damper rate error (worn, set softer or stiffer)",
        kind="linear",
        signature=(
            "the axle's damping scales, signed: body-mode peaks (heave, pitch, that axle's roll share) lower "
            "and wider with more damping, higher and narrower with less; frequencies barely move"
        ),
        bounds=lambda car: (ParamSpec("damper_scale", 0.3, 5.0, 1.0, "1"),),  # measured: often 2-4x
        truth=truth,
        apply=apply,
        applies=applies_to(axle=axle),
    )


def _unsprung(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        m = car.corner(axle).unsprung_kg or 1.0
        return (ParamSpec("delta_mass_kg", -0.5 * m, 1.5 * m, 0.0, "kg"),)

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        return car.with_corner(axle, unsprung_kg=car.corner(axle).unsprung_kg + float(v[0]))

    return Effect(
        name=f"unsprung_mass_{axle}",
        title=f"{axle} unsprung mass error",
        kind="linear",
        signature=(
            "the axle's wheel-hop frequency moves (unsprung FRF peak, contact-patch load); body modes barely"
        ),
        bounds=bounds,
        truth=lambda car, v: {
            "elements": [_corner_spec(UnsprungMassDelta.type_name, axle, mass_kg=float(v[0]))]
        },
        apply=apply,
        applies=applies_to(axle=axle, wheel=True),
    )


def _tyre_damping(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        cc = car.corner(axle)
        crit = 2 * math.sqrt((cc.tyre_k_n_per_m or 1.0) * (cc.unsprung_kg or 1.0))
        return (ParamSpec("delta_c_n_s_per_m", -cc.tyre_c_n_s_per_m, 0.5 * crit, 0.0, "N s/m", False),)

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        return car.with_corner(axle, tyre_c_n_s_per_m=car.corner(axle).tyre_c_n_s_per_m + float(v[0]))

    return Effect(
        name=f"tyre_damping_{axle}",
        title=f"{axle} tyre vertical damping",
        kind="linear",
        signature=(
            "the axle's wheel-hop peak lower and wider (unsprung FRF, contact-patch load), and the load FRF "
            "phase leads at high frequency; body modes unchanged"
        ),
        bounds=bounds,
        truth=lambda car, v: {
            "elements": [_corner_spec(TyreDamping.type_name, axle, c_n_s_per_m=float(v[0]))]
        },
        apply=apply,
        applies=applies_to(axle=axle, wheel=True),
    )


def _tyre_rate(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        k = car.corner(axle).tyre_k_n_per_m or 1.0
        return (ParamSpec("rate_n_per_m", -0.5 * k, 0.5 * k, 0.0, "N/m"),)

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        return car.with_corner(axle, tyre_k_n_per_m=car.corner(axle).tyre_k_n_per_m + float(v[0]))

    return Effect(
        name=f"tyre_rate_{axle}",
        title=f"{axle} tyre vertical rate error (pressure, construction)",
        kind="linear",
        signature=(
            "the axle's wheel-hop frequency moves as sqrt(k_t + k_w) and its contact-load FRF above the body "
            "modes scales with the tyre rate; the body modes move a little (tyre in series with the spring)"
        ),
        bounds=bounds,
        truth=lambda car, v: {"elements": [_corner_spec(TyreRate.type_name, axle, rate_n_per_m=float(v[0]))]},
        apply=apply,
        applies=applies_to(axle=axle, wheel=True),
    )


FRICTION_SMOOTHING_M_PER_S = 0.005
"""The friction effect's smoothing velocity ``v0`` (``F tanh(v / v0)``): below what a damper pot resolves."""


def _friction(axle: str) -> Effect:
    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": Friction.type_name,
            "name": name,
            "corner": axle,
            "force_n": max(float(v[0]), 0.0),
            "smoothing_m_per_s": FRICTION_SMOOTHING_M_PER_S,
        }

    return Effect(
        name=f"friction_{axle}",
        title=f"{axle} suspension Coulomb friction (smoothed, at the damper)",
        kind="nonlinear",
        signature=(
            "extra damping that falls with amplitude (equivalent c ~ F sqrt(2/pi) / sigma_v): the axle's "
            "body-mode peaks lower at small inputs, close to nominal at large ones"
        ),
        bounds=lambda car: (ParamSpec("force_n", 0.0, 300.0, 20.0, "N", lo_is_limit=False),),
        truth=lambda car, v: {"elements": [spec(v, f"truth_friction_{axle}")]},
        apply=lambda car, v: _add(car, spec(v, f"friction_{axle}_{len(car.elements)}")),
        signatures=("amplitude",),
        applies=applies_to(axle=axle),
    )


def _digressive(axle: str) -> Effect:
    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": DigressiveDamper.type_name,
            "name": name,
            "corner": axle,
            "knee_m_per_s": max(float(v[0]), 1e-6),
            "high_slope_ratio": max(float(v[1]), 0.0),
        }

    return Effect(
        name=f"digressive_damper_{axle}",
        title=f"{axle} digressive damper (knee velocity, high-speed slope ratio)",
        kind="nonlinear",
        signature=(
            "damping that falls with amplitude once damper velocities pass the knee (equivalent c = c0 (1 - "
            "(1 - r) P(|v| > knee))): body-mode peaks higher at large inputs, nominal at small ones"
        ),
        bounds=lambda car: (
            ParamSpec("knee_m_per_s", 0.002, 0.1, 0.02, "m/s"),
            ParamSpec("high_slope_ratio", 0.0, 1.0, 0.5, "1"),
        ),
        truth=lambda car, v: {"elements": [spec(v, f"truth_digressive_{axle}")]},
        apply=lambda car, v: _add(car, spec(v, f"digressive_damper_{axle}_{len(car.elements)}")),
        signatures=("amplitude",),
        applies=applies_to(axle=axle),
    )


def _asymmetry(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        c0 = car.corner(axle).damper_n_s_per_m
        # either coefficient may take the corner's damper down to zero in its direction
        return (
            ParamSpec("bump_n_s_per_m", -c0, 1.5 * c0, 0.0, "N s/m"),
            ParamSpec("rebound_n_s_per_m", -c0, 1.5 * c0, 0.0, "N s/m"),
        )

    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": BilinearDamper.type_name,
            "name": name,
            "corner": axle,
            "bump_n_s_per_m": float(v[0]),
            "rebound_n_s_per_m": float(v[1]),
        }

    return Effect(
        name=f"damper_asymmetry_{axle}",
        title=f"{axle} damper bump/rebound asymmetry (bump and rebound coefficients added at the damper)",
        kind="nonlinear",
        signature=(
            "the FRFs see the mean of the bump and rebound changes; their difference jacks the car: the "
            "axle's mean damper travel moves off static (down with more rebound than bump), with even "
            "harmonics"
        ),
        bounds=bounds,
        truth=lambda car, v: {"elements": [spec(v, f"truth_asymmetry_{axle}")]},
        apply=lambda car, v: _add(car, spec(v, f"damper_asymmetry_{axle}_{len(car.elements)}")),
        signatures=("jacking",),
        applies=applies_to(axle=axle),
    )


SENSOR_LATENCY_FAMILIES = {
    "latency_s": ("acc_sprung", "acc_unsprung"),
    "damper_latency_s": ("damper",),
    "load_latency_s": ("load",),
    "gyro_latency_s": ("gyro",),
}
"""The latency effect's parameters (the accelerometers' first, as before the other families had theirs)
and the role families (rig.core.sensors.ROLE_FAMILIES) each delays."""
LATENCY_MAX_S = 0.03


def _latency() -> Effect:
    def families(v: Sequence[float]) -> dict[str, float]:
        return {
            fam: float(t) for t, fams in zip(v, SENSOR_LATENCY_FAMILIES.values(), strict=True) for fam in fams
        }

    return Effect(
        name="sensor_latency",
        title="sensor latency per channel family (accelerometers, damper pots, load cells, gyros)",
        kind="sensor",
        signature=(
            "each family's FRFs lag by a phase growing linearly with frequency (2 pi f tau, its own tau), "
            "magnitudes unchanged; the wheelpan reference is the time base"
        ),
        bounds=lambda car: tuple(
            ParamSpec(name, 0.0, LATENCY_MAX_S, 0.0, "s", lo_is_limit=False)
            for name in SENSOR_LATENCY_FAMILIES
        ),
        truth=lambda car, v: {"sensors": {fam: {"latency_s": t} for fam, t in families(v).items() if t > 0}},
        apply=lambda car, v: car,
        sensor=lambda v: {fam: (1.0, t) for fam, t in families(v).items()},
        # one delay for all families first; the fit then frees each
        scan=lambda car: [[t] * len(SENSOR_LATENCY_FAMILIES) for t in np.arange(0.0, LATENCY_MAX_S, 0.0025)],
    )


def _acc_gain() -> Effect:
    return Effect(
        name="acc_sprung_scale",
        title="sprung accelerometer scale error",
        kind="sensor",
        signature=(
            "every sprung-acceleration FRF (heave, pitch, roll, corners) off by one constant factor at all "
            "frequencies, phase unchanged; loads, dampers, gyros and unsprung accelerometers agree"
        ),
        bounds=lambda car: (ParamSpec("gain", 0.5, 1.5, 1.0, "1"),),
        truth=lambda car, v: {"sensors": {"acc_sprung": {"gain": float(v[0])}}},
        apply=lambda car, v: car,
        sensor=lambda v: {"acc_sprung": (float(v[0]), 0.0)},
    )


def _chassis_torsion() -> Effect:
    """Chassis torsional compliance (rig.model.library.ChassisTorsion), fitted as the twist compliance
    ``1 / k_t`` (0 = the rigid nominal car, so the fit starts at no effect and the response is smooth)."""
    k_min = 100.0 * 180.0 / math.pi  # N m/rad: 100 N m/deg, a very soft space frame

    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {"type": ChassisTorsion.type_name, "name": name, "k_t_n_m_per_rad": 1.0 / float(v[0])}

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        if float(v[0]) <= 1e-9:  # k_t > 1e9 N m/rad: rigid
            return car
        return _add(car, spec(v, f"chassis_torsion_{len(car.elements)}"))

    return Effect(
        name="chassis_torsion",
        title="chassis torsional compliance (front and rear body halves joined by a torsion spring k_t)",
        kind="linear",
        signature=(
            "the roll mode splits in two: an extra chassis-twist mode between roll and wheel hop (roll FRF "
            "second peak, roll frequency slightly down); front and rear body roll differ, so the warp "
            "(diagonal) response grows; heave and pitch unchanged"
        ),
        bounds=lambda car: (ParamSpec("compliance_rad_per_n_m", 0.0, 1.0 / k_min, 0.0, "rad/(N m)", False),),
        truth=lambda car, v: {"elements": [spec(v, "truth_chassis_torsion")]} if float(v[0]) > 1e-9 else {},
        apply=apply,
        applies=applies_to(kinds=("full7",)),
    )


# ------------------------------------------------------------------ bump stop, inertia, aero, tyre lift-off


def _bump_stop(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        k = car.corner(axle).spring_n_per_m
        return (
            ParamSpec("gap_m", 0.0, 0.008, 0.002, "m", lo_is_limit=False),
            ParamSpec("rate_n_per_m", 0.0, 6.0 * k, 1.5 * k, "N/m", lo_is_limit=False),
        )

    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": BumpStop.type_name,
            "name": name,
            "corner": axle,
            "gap_m": max(float(v[0]), 0.0),
            "rate_n_per_m": max(float(v[1]), 1e-9),
        }

    return Effect(
        name=f"bump_stop_{axle}",
        title=f"{axle} bump stop or packer (gap from static ride height and rate, at the damper)",
        kind="nonlinear",
        signature=(
            "stiffening only in high-amplitude sessions (the axle's bounce frequency up and the FRFs differ "
            "between amplitudes, equivalent rate k Q(gap / sigma_x) for Gaussian travel), the axle's mean "
            "damper travel pushed into rebound, with even harmonics; small-amplitude sessions nominal"
        ),
        bounds=bounds,
        truth=lambda car, v: {"elements": [spec(v, f"truth_bump_stop_{axle}")]},
        apply=lambda car, v: _add(car, spec(v, f"bump_stop_{axle}_{len(car.elements)}")),
        signatures=("amplitude", "jacking"),
        applies=applies_to(axle=axle),
    )


def _inertia(dof: str) -> Effect:
    attr = f"{dof}_inertia_kg_m2"
    other = "heave and roll" if dof == "pitch" else "heave and pitch"

    def truth(car: CarConfig, v: Sequence[float]) -> dict[str, Any]:
        delta = (float(v[0]) - 1.0) * (getattr(car, attr) or 0.0)
        return {
            "elements": [
                {"type": BodyInertia.type_name, "name": f"truth_{dof}_inertia", f"{dof}_kg_m2": delta}
            ]
        }

    return Effect(
        name=f"{dof}_inertia",
        title=f"sprung {dof} inertia error (scale on the car file's value)",
        kind="linear",
        signature=(
            f"{dof} natural frequency shifted as 1/sqrt(scale) with {other} unchanged; unlike a spring or "
            f"bar error the {dof}-input loads below resonance are unchanged and above it (the mass line) "
            "scale with the inertia"
        ),
        bounds=lambda car: (ParamSpec("scale", 0.6, 1.6, 1.0, "1"),),
        truth=truth,
        apply=lambda car, v: dataclasses.replace(car, **{attr: (getattr(car, attr) or 0.0) * float(v[0])}),
        applies=applies_to(kinds=("full7", "bounce_pitch") if dof == "pitch" else ("full7", "roll4")),
    )


def _aero(axle: str) -> Effect:
    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": AeroRideHeight.type_name,
            "name": name,
            "axle": axle,
            "sensitivity_per_m": float(v[0]),
        }

    base = applies_to(kinds=("full7", "bounce_pitch", "roll4"), axle=axle)

    def applies(car: CarConfig, kind: str, corners: tuple[str, ...]) -> str | None:
        why = base(car, kind, corners)
        return why or (None if axle_actuators(car, axle) else f"the car has no {axle} aero actuator")

    return Effect(
        name=f"aero_ride_height_{axle}",
        title=f"{axle} aero ride-height sensitivity (relative downforce change per metre of ride height)",
        kind="nonlinear",
        signature=(
            "in sessions with static aero load only: the axle's heave/pitch stiffness changed by -s F0 "
            "(F0 = the plan's static downforce on the axle), so its bounce frequency and the static "
            "compression under the aero load move in proportion to F0; roll and unloaded sessions nominal; "
            "not identifiable without aero load"
        ),
        bounds=lambda car: (ParamSpec("sensitivity_per_m", -50.0, 80.0, 0.0, "1/m"),),
        truth=lambda car, v: {"elements": [spec(v, f"truth_aero_{axle}")]},
        apply=lambda car, v: _add(car, spec(v, f"aero_ride_height_{axle}_{len(car.elements)}")),
        signatures=("aero",),
        applies=applies,
    )


def static_corner_loads(car: CarConfig) -> dict[str, float]:
    """Static contact-patch load per corner (N) of the car's richest model kind (a quarter-only car: its
    one corner, as each of fl..rr)."""
    from rig.core.corners import CORNERS
    from rig.model import build_model

    if car.quarter_only:
        return {c: build_model(car, "quarter", corner=c).static_corner_loads_n()[c] for c in CORNERS}
    kind = next(k for k in ("full7", "bounce_pitch", "roll4") if k in car.kinds)
    return build_model(car, kind).static_corner_loads_n()


def _liftoff(axle: str) -> Effect:
    """Tyre lift-off, parametrised by the contact preload as a fraction of the model's static corner load
    (1: contact is lost when the total load reaches zero; less: the tyre unloads earlier, e.g. a static load
    below the model's). What the data identify: the preload, from the level of the floor the load cell sits
    on while the tyre is in the air (the fit compares the hypothesised floor with the recorded one through
    the FRFs, rig.diagnose.fit). What they cannot: the tyre's law while in the air (no contact), and, in
    sessions where the tyre leaves the ground, a tyre rate or damping error of that corner (its contact
    force is taken from the load cell there); a preload at which no session lifts off is not identifiable
    at all (the effect is then not a candidate: no clipped load)."""

    def spec(car: CarConfig, v: Sequence[float], name: str) -> list[dict[str, Any]]:
        static = static_corner_loads(car)
        return [
            {
                "type": TyreLiftoff.type_name,
                "name": f"{name}_{c}",
                "corner": c,
                "preload_n": max(float(v[0]), 1e-3) * static[c],
            }
            for c in AXLE_CORNERS[axle]
        ]

    return Effect(
        name=f"tyre_liftoff_{axle}",
        title=f"{axle} tyre lift-off (contact lost when the dynamic load reaches -preload)",
        kind="nonlinear",
        signature=(
            "in sessions whose wheelpan load cells pile up at a floor (the tyre in the air: contact load "
            "clipped, with sub-harmonics near wheel hop): the axle's tyre rate and damping fall by the time "
            "fraction in the air (Booton: k (1 - p)), wheel-hop peak lower and softer; small-amplitude "
            "sessions nominal. The floor gives the preload; the tyre law in the air is not observable"
        ),
        bounds=lambda car: (ParamSpec("preload_fraction", 0.2, 1.5, 1.0, "1"),),
        truth=lambda car, v: {"elements": spec(car, v, f"truth_liftoff_{axle}")},
        apply=lambda car, v: _add(car, *spec(car, v, f"tyre_liftoff_{axle}_{len(car.elements)}")),
        signatures=("clipping",),
        applies=applies_to(axle=axle, wheel=True),
    )


def _library() -> Registry[Effect]:
    """All effects by name, in the issue's priority order (the order the fit tries them)."""
    effects: Registry[Effect] = Registry("effect")
    for effect in (
        *(_arb(a) for a in AXLE_CORNERS),
        *(_heave_spring(a) for a in AXLE_CORNERS),
        *(_tyre_damping(a) for a in AXLE_CORNERS),
        *(_wheel_rate(a) for a in AXLE_CORNERS),
        *(_damper_rate(a) for a in AXLE_CORNERS),
        *(_unsprung(a) for a in AXLE_CORNERS),
        *(_tyre_rate(a) for a in AXLE_CORNERS),
        *(_friction(a) for a in AXLE_CORNERS),
        *(_digressive(a) for a in AXLE_CORNERS),
        *(_asymmetry(a) for a in AXLE_CORNERS),
        *(_bump_stop(a) for a in AXLE_CORNERS),
        _inertia("pitch"),
        _inertia("roll"),
        *(_aero(a) for a in AXLE_CORNERS),
        *(_liftoff(a) for a in AXLE_CORNERS),
        _chassis_torsion(),
        _latency(),
        _acc_gain(),
    ):
        effects.add(effect.name, effect)
    return effects


EFFECTS = _library()
"""The effect library (:class:`rig.core.registry.Registry`): ``EFFECTS[name]``, ``EFFECTS.items()``, ..."""


def with_truth(car: CarConfig, hidden: Sequence[tuple[str, Sequence[float]]]) -> CarConfig:
    """The car with the named effects hidden in its ``truth`` section (elements and sensor imperfections)."""
    elements: list[dict[str, Any]] = list((car.truth or {}).get("elements", []))
    sensors: dict[str, dict[str, float]] = {
        k: dict(v) for k, v in ((car.truth or {}).get("sensors") or {}).items()
    }
    for i, (name, values) in enumerate(hidden):
        part = EFFECTS[name].truth(car, values)
        for spec in part.get("elements", []):
            elements.append({**spec, "name": f"{spec['name']}_{i}"})
        for fam, imp in part.get("sensors", {}).items():
            sensors.setdefault(fam, {}).update(imp)
    truth: dict[str, Any] = {}
    if elements:
        truth["elements"] = elements
    if sensors:
        truth["sensors"] = sensors
    return dataclasses.replace(car, truth=truth or None)
