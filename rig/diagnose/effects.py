"""Effect library of the discrepancy workflow: candidate missing effects, each with physical parameters,
bounds, a data signature, how to hide it in a car's ``truth`` section and how to add it to a car.

Every effect acts through the model's element interface (:mod:`rig.model.elements`): the hidden (truth)
form is a list of element specs (``truth.elements``) of the optional element types of
:mod:`rig.model.library` (all in :data:`rig.model.elements.ELEMENTS`, so any car YAML may hold them), and
the corrected
model is the nominal car with the fitted change (an element spec, or the car parameter the element
perturbs, so the corrected YAML reads like a set-up sheet). Sensor effects act on the recorded channels
(``truth.sensors``, the daemon's :class:`rig.car.daemon.Imperfection`) and are applied to the model's
predicted FRFs. ``tests/test_diagnose_effects.py`` checks that both forms give the same FRFs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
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
    """One effect parameter: SI name, bounds, starting value and the typical scale of the fit."""

    name: str
    lo: float
    hi: float
    start: float
    unit: str


DcForce = Callable[[CarConfig, Sequence[float], Any], dict[str, float]]


@dataclass(frozen=True)
class Effect:
    """A candidate missing effect (module docstring). ``kind``: ``linear`` (fitted on FRFs) or ``sensor``.

    ``kind`` ``nonlinear``: fitted on FRFs through its statistical linearisation per session (``linearise``).
    ``bounds(car)`` gives the parameters for a car; ``truth(car, values)`` the ``truth`` section entries
    that hide the effect (``{"elements": [...], "sensors": {...}}``); ``apply(car, values)`` the corrected
    nominal car; ``sensor(values)`` for sensor effects: role prefix -> (gain, latency_s) applied to the
    model's predicted channels.
    """

    name: str
    title: str
    kind: str
    signature: str
    bounds: Callable[[CarConfig], tuple[ParamSpec, ...]]
    truth: Callable[[CarConfig, Sequence[float]], dict[str, Any]]
    apply: Callable[[CarConfig, Sequence[float]], CarConfig]
    sensor: Callable[[Sequence[float]], dict[str, tuple[float, float]]] | None = None
    linearise: Callable[[CarConfig, Sequence[float], Mapping[str, tuple[float, float]]], CarConfig] | None = (
        None
    )
    """Non-linear effects: the car with the effect's statistical linearisation for a session whose damper
    travel and velocity standard deviations (at the damper) are ``stats[corner] = (sigma_x, sigma_v)``."""
    dc_force: DcForce | None = None
    """Effects with an even (asymmetric) force law: the mean force ``E[law]`` (N, at the damper, the element's
    sign) per corner for a session (:class:`rig.diagnose.measure.SessionFrfs`: its damper statistics or
    recorded travels); it jacks the car off its static ride height."""
    session: Callable[[CarConfig, Sequence[float], Any], CarConfig] | None = None
    """Effects whose linear form depends on the session's plan (static aero load): the car for one
    :class:`rig.diagnose.measure.SessionFrfs` (used instead of ``linearise``)."""
    feedback: Callable[[CarConfig, Sequence[float], Any], dict[str, np.ndarray]] | None = None
    """Non-linear effects whose force is a function of recorded signals (a bump stop of the damper travel):
    ``damper_<c>`` (force at the damper, the element's sign) or ``tyre_<c>`` (force on the tyre connection,
    adds to the contact load) -> N on the session's samples. The fit treats
    it as one more measured input of the linear model (internal feedback of the outputs, Adams & Allemang
    2000, "NIFO"): exact at any amplitude, where a statistical linearisation is not."""
    signatures: tuple[str, ...] | None = None
    """Data signatures that make a non-linear or plan-dependent effect a candidate (any of ``amplitude``:
    FRFs change between amplitudes, ``jacking``: mean damper travel off the model's, ``clipping``: a
    contact load clipped at zero, ``aero``: a session with static aero load); None: linear effects always,
    non-linear ones by ``dc_force`` (jacking) or else amplitude dependence."""

    def params(self, car: CarConfig) -> tuple[ParamSpec, ...]:
        return self.bounds(car)


def _corner_spec(type_name: str, corner: Any, **params: float) -> dict[str, Any]:
    return {"type": type_name, "name": f"truth_{type_name}", "corner": corner, **params}


def _arb(axle: str) -> Effect:
    attr = f"arb_{axle}_n_m_per_rad"

    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        nominal = getattr(car, attr)
        wheel = car.corner(axle).wheel_rate_n_per_m * car.track_m(axle) ** 2 / 2  # springs' roll stiffness
        span = max(nominal, wheel)
        return (ParamSpec("delta_roll_n_m_per_rad", -nominal, 3.0 * span, 0.0, "N m/rad"),)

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
    )


def _heave_spring(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        rate = car.corner(axle).wheel_rate_n_per_m
        return (ParamSpec("rate_n_per_m", 0.0, 4.0 * rate, 0.5 * rate, "N/m"),)

    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": HeaveSpring.type_name,
            "name": name,
            "axle": axle,
            "rate_n_per_m": max(float(v[0]), 1e-9),
        }

    def apply(car: CarConfig, v: Sequence[float]) -> CarConfig:
        name = f"heave_spring_{axle}_{len(car.elements)}"
        return dataclasses.replace(car, elements=(*car.elements, spec(v, name)))

    return Effect(
        name=f"heave_spring_{axle}",
        title=f"{axle} heave (third) spring",
        kind="linear",
        signature=(
            "heave and pitch stiffer (the axle's bounce frequency up), roll FRF unchanged; "
            "the axle's loads and damper travels in heave/pitch change, not in roll"
        ),
        bounds=bounds,
        truth=lambda car, v: {"elements": [spec(v, f"truth_heave_spring_{axle}")]},
        apply=apply,
    )


def _wheel_rate(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        return (ParamSpec("rate_scale", 0.5, 1.8, 1.0, "1"),)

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
        bounds=bounds,
        truth=truth,
        apply=apply,
    )


def _damper_rate(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        return (ParamSpec("damper_scale", 0.3, 5.0, 1.0, "1"),)  # measured damping is often 2-4x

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
        bounds=bounds,
        truth=truth,
        apply=apply,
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
    )


def _tyre_damping(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        cc = car.corner(axle)
        crit = 2 * math.sqrt((cc.tyre_k_n_per_m or 1.0) * (cc.unsprung_kg or 1.0))
        return (ParamSpec("delta_c_n_s_per_m", -cc.tyre_c_n_s_per_m, 0.5 * crit, 0.0, "N s/m"),)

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
    )


def friction_c_eq(force_n: float, smoothing_m_per_s: float, sigma_v: float) -> float:
    """Statistical (Booton) linearisation of ``F tanh(v / v0)`` under Gaussian velocity: ``E[dF/dv]``."""
    v0 = smoothing_m_per_s
    u = np.linspace(-25.0, 25.0, 2001)  # the derivative lives within a few v0 of zero
    dens = np.exp(-0.5 * (u * v0 / sigma_v) ** 2) / (math.sqrt(2 * math.pi) * sigma_v)
    return float(force_n * np.trapezoid(np.cosh(u) ** -2 * dens, u))


def _q(x: float) -> float:
    return 0.5 * math.erfc(x / math.sqrt(2))


def _per_corner(
    car: CarConfig,
    axle: str,
    stats: Mapping[str, tuple[float, float]],
    fn: Callable[[str, float, float], dict],
) -> CarConfig:
    specs = []
    for c in AXLE_CORNERS[axle]:
        sx, sv = stats.get(c, (0.0, 0.0))
        if sx > 0 and sv > 0:
            specs.append({"name": f"lin_{c}_{len(car.elements)}_{len(specs)}", "corner": c, **fn(c, sx, sv)})
    return dataclasses.replace(car, elements=(*car.elements, *specs))


def _friction(axle: str) -> Effect:
    v0 = 0.005

    def linearise(car: CarConfig, v: Sequence[float], stats: Mapping[str, tuple[float, float]]) -> CarConfig:
        return _per_corner(
            car,
            axle,
            stats,
            lambda c, sx, sv: {
                "type": SuspensionDamping.type_name,
                "c_n_s_per_m": friction_c_eq(v[0], v0, sv),
            },
        )

    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": Friction.type_name,
            "name": name,
            "corner": axle,
            "force_n": float(v[0]),
            "smoothing_m_per_s": v0,
        }

    return Effect(
        name=f"friction_{axle}",
        title=f"{axle} suspension Coulomb friction (smoothed, at the damper)",
        kind="nonlinear",
        signature=(
            "extra damping that falls with amplitude (equivalent c = E[dF/dv] ~ F sqrt(2/pi) / sigma_v): the "
            "axle's body-mode peaks lower at small inputs, close to nominal at large ones"
        ),
        bounds=lambda car: (ParamSpec("force_n", 0.0, 300.0, 20.0, "N"),),
        truth=lambda car, v: {"elements": [spec(v, f"truth_friction_{axle}")]},
        apply=lambda car, v: dataclasses.replace(
            car, elements=(*car.elements, spec(v, f"friction_{axle}_{len(car.elements)}"))
        ),
        linearise=linearise,
    )


def _digressive(axle: str) -> Effect:
    def linearise(car: CarConfig, v: Sequence[float], stats: Mapping[str, tuple[float, float]]) -> CarConfig:
        c0 = car.corner(axle).damper_n_s_per_m
        return _per_corner(
            car,
            axle,
            stats,
            lambda c, sx, sv: {
                "type": SuspensionDamping.type_name,
                "c_n_s_per_m": -(1 - v[1]) * c0 * 2 * _q(v[0] / sv),
            },
        )

    def spec(v: Sequence[float], name: str) -> dict[str, Any]:
        return {
            "type": DigressiveDamper.type_name,
            "name": name,
            "corner": axle,
            "knee_m_per_s": max(float(v[0]), 1e-6),
            "high_slope_ratio": float(v[1]),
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
        apply=lambda car, v: dataclasses.replace(
            car, elements=(*car.elements, spec(v, f"digressive_damper_{axle}_{len(car.elements)}"))
        ),
        linearise=linearise,
    )


def _asymmetry(axle: str) -> Effect:
    def linearise(car: CarConfig, v: Sequence[float], stats: Mapping[str, tuple[float, float]]) -> CarConfig:
        return _per_corner(
            car,
            axle,
            stats,
            lambda c, sx, sv: {"type": SuspensionDamping.type_name, "c_n_s_per_m": 0.5 * (v[0] + v[1])},
        )

    def dc_force(car: CarConfig, v: Sequence[float], meas: Any) -> dict[str, float]:
        # E[c_b v+ + c_r v-] for v ~ N(0, sigma_v^2): (c_b - c_r) sigma_v / sqrt(2 pi)
        stats = meas.stats
        return {
            c: (v[0] - v[1]) * stats[c][1] / math.sqrt(2 * math.pi) for c in AXLE_CORNERS[axle] if c in stats
        }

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
        title=f"{axle} damper bump/rebound asymmetry (extra bump and rebound coefficients at the damper)",
        kind="nonlinear",
        signature=(
            "the FRFs see the mean of the extra bump and rebound damping; the difference jacks the car: the "
            "axle's mean damper travel moves off static (down with more rebound), with even harmonics"
        ),
        bounds=lambda car: (
            ParamSpec("bump_n_s_per_m", 0.0, 1.5 * car.corner(axle).damper_n_s_per_m, 0.0, "N s/m"),
            ParamSpec("rebound_n_s_per_m", 0.0, 1.5 * car.corner(axle).damper_n_s_per_m, 0.0, "N s/m"),
        ),
        truth=lambda car, v: {"elements": [spec(v, f"truth_asymmetry_{axle}")]},
        apply=lambda car, v: dataclasses.replace(
            car, elements=(*car.elements, spec(v, f"damper_asymmetry_{axle}_{len(car.elements)}"))
        ),
        linearise=linearise,
        dc_force=dc_force,
    )


ACC_FAMILIES = ("acc_sprung", "acc_unsprung")


def _latency() -> Effect:
    return Effect(
        name="sensor_latency",
        title="accelerometer latency (sprung and unsprung)",
        kind="sensor",
        signature=(
            "accelerometer FRFs lag by a phase growing linearly with frequency (2 pi f tau), magnitudes "
            "unchanged; load cell and damper channels unaffected"
        ),
        bounds=lambda car: (ParamSpec("latency_s", 0.0, 0.05, 0.002, "s"),),
        truth=lambda car, v: {"sensors": {fam: {"latency_s": float(v[0])} for fam in ACC_FAMILIES}},
        apply=lambda car, v: car,
        sensor=lambda v: {fam: (1.0, float(v[0])) for fam in ACC_FAMILIES},
    )


def _acc_gain() -> Effect:
    return Effect(
        name="acc_sprung_scale",
        title="sprung accelerometer scale error",
        kind="sensor",
        signature=(
            "every sprung-acceleration FRF (heave, pitch, roll, corners) off by one constant factor at all "
            "frequencies, phase unchanged; loads, dampers and unsprung accelerometers agree"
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
        return dataclasses.replace(
            car, elements=(*car.elements, spec(v, f"chassis_torsion_{len(car.elements)}"))
        )

    return Effect(
        name="chassis_torsion",
        title="chassis torsional compliance (front and rear body halves joined by a torsion spring k_t)",
        kind="linear",
        signature=(
            "the roll mode splits in two: an extra chassis-twist mode between roll and wheel hop (roll FRF "
            "second peak, roll frequency slightly down); front and rear body roll differ, so the warp "
            "(diagonal) response grows; heave and pitch unchanged"
        ),
        bounds=lambda car: (ParamSpec("compliance_rad_per_n_m", 0.0, 1.0 / k_min, 0.0, "rad/(N m)"),),
        truth=lambda car, v: {"elements": [spec(v, "truth_chassis_torsion")]} if float(v[0]) > 1e-9 else {},
        apply=apply,
    )


# ------------------------------------------------------------------ bump stop, inertia, aero, tyre lift-off


def _phi(x: float) -> float:
    return math.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)


def bump_stop_k_eq(gap_m: float, rate_n_per_m: float, sigma_x: float) -> float:
    """Closed form of :func:`bump_stop_equivalent` for Gaussian travel ``x ~ N(0, s^2)``:
    ``E[dF/dx] = k Q(g / s)`` (the fraction of time on the stop)."""
    return rate_n_per_m * _q(gap_m / sigma_x) if sigma_x > 0 else 0.0


def bump_stop_mean_force(gap_m: float, rate_n_per_m: float, sigma_x: float) -> float:
    """``E[k max(x - g, 0)] = k (s phi(g / s) - g Q(g / s))`` for ``x ~ N(0, s^2)`` (N, pushes the car up)."""
    if sigma_x <= 0:
        return 0.0
    z = gap_m / sigma_x
    return rate_n_per_m * (sigma_x * _phi(z) - gap_m * _q(z))


def bump_stop_equivalent(gap_m: float, rate_n_per_m: float, travel_m: np.ndarray) -> tuple[float, float]:
    """Equivalent linearisation of a bump stop ``F = k max(x - g, 0)`` over a recorded damper travel ``x``
    (m about static, compression positive): the least-squares rate ``E[F x'] / E[x'^2]`` (``x'`` = x minus
    its mean; Caughey's criterion, = ``E[dF/dx]`` for Gaussian travel) and the mean force ``E[F]``. The
    recorded travel, not a Gaussian of its RMS: the stop itself narrows the compression side."""
    x = np.asarray(travel_m, float)
    f = rate_n_per_m * np.maximum(x - gap_m, 0.0)
    xc = x - np.mean(x)
    return float(np.mean(f * xc) / max(float(np.mean(xc * xc)), 1e-30)), float(np.mean(f))


def _bump_stop(axle: str) -> Effect:
    def bounds(car: CarConfig) -> tuple[ParamSpec, ...]:
        k = car.corner(axle).spring_n_per_m
        return (
            ParamSpec("gap_m", 0.0, 0.008, 0.002, "m"),
            ParamSpec("rate_n_per_m", 0.0, 6.0 * k, 1.5 * k, "N/m"),
        )

    def travels(meas: Any) -> dict[str, np.ndarray]:
        return {c: meas.signals[f"damper_{c}"] for c in AXLE_CORNERS[axle] if f"damper_{c}" in meas.signals}

    def feedback(car: CarConfig, v: Sequence[float], meas: Any) -> dict[str, np.ndarray]:
        return {f"damper_{c}": v[1] * np.maximum(x - v[0], 0.0) for c, x in travels(meas).items()}

    def dc_force(car: CarConfig, v: Sequence[float], meas: Any) -> dict[str, float]:
        return {c: bump_stop_equivalent(v[0], v[1], x)[1] for c, x in travels(meas).items()}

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
            "stiffening only in high-amplitude sessions (equivalent rate k Q(gap / sigma_x): the axle's "
            "bounce frequency up and the FRFs differ between amplitudes), the axle's mean damper travel "
            "pushed into rebound (E[F] = k (s phi - g Q)) with even harmonics; small-amplitude sessions "
            "nominal"
        ),
        bounds=bounds,
        truth=lambda car, v: {"elements": [spec(v, f"truth_bump_stop_{axle}")]},
        apply=lambda car, v: dataclasses.replace(
            car, elements=(*car.elements, spec(v, f"bump_stop_{axle}_{len(car.elements)}"))
        ),
        session=lambda car, v, meas: car,  # all of the stop's force is in ``feedback``
        dc_force=dc_force,
        feedback=feedback,
        signatures=("amplitude", "jacking"),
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
    )


def _aero(axle: str) -> Effect:
    def spec(v: Sequence[float], name: str, f_lin: float = 0.0) -> dict[str, Any]:
        return {
            "type": AeroRideHeight.type_name,
            "name": name,
            "axle": axle,
            "sensitivity_per_m": float(v[0]),
            "linear_downforce_n": float(f_lin),
        }

    def session(car: CarConfig, v: Sequence[float], meas: Any) -> CarConfig:
        f0 = sum(float(meas.aero_n.get(a, 0.0)) for a in axle_actuators(car, axle))
        return dataclasses.replace(
            car, elements=(*car.elements, spec(v, f"lin_aero_{len(car.elements)}", f0))
        )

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
        apply=lambda car, v: dataclasses.replace(
            car, elements=(*car.elements, spec(v, f"aero_ride_height_{axle}_{len(car.elements)}"))
        ),
        session=session,
        signatures=("aero",),
    )


UNLOADED_BAND = 0.03
"""Load-cell samples within this fraction of the static load above the record's floor count as in the air."""
CLIPPED_FRACTION = 0.005
"""A contact load piled up at its floor this often (rig.diagnose.measure.unloaded_fraction) is clipped."""


def car_to_key(car: CarConfig) -> tuple:
    """A hashable identity of the car's masses and geometry (what its static corner loads depend on)."""
    return (car.name, car.sprung_kg, car.a_m, car.b_m, *(car.corner(c).unsprung_kg for c in AXLE_CORNERS))


def _static_loads(car: CarConfig) -> dict[str, float]:
    from rig.model import build_model

    return build_model(car, "full7").static_corner_loads_n()


def _liftoff(axle: str) -> Effect:
    """Tyre lift-off, parametrised by the contact preload as a fraction of the model's static corner load
    (1: contact is lost when the total load reaches zero; less: the tyre unloads earlier, e.g. a static load
    below the model's). What the data identify: the preload, from the level of the floor the load cell sits
    on while the tyre is in the air (the fit compares the hypothesised floor with the recorded one through
    the FRFs). What they cannot: the tyre's law while in the air (no contact), and, in sessions where the
    tyre leaves the ground, a tyre rate or damping error of that corner (its contact force is taken from
    the load cell there); a preload at which no session lifts off is not identifiable at all (the effect
    is then not a candidate: no clipped load)."""

    def preloads(car: CarConfig, v: Sequence[float]) -> dict[str, float]:
        static = _static_loads(car)
        return {c: max(float(v[0]), 1e-3) * static[c] for c in AXLE_CORNERS[axle] if c in static}

    def spec(car: CarConfig, v: Sequence[float], name: str) -> list[dict[str, Any]]:
        return [
            {"type": TyreLiftoff.type_name, "name": f"{name}_{c}", "corner": c, "preload_n": f0}
            for c, f0 in preloads(car, v).items()
        ]

    def in_air(car: CarConfig, v: Sequence[float], meas: Any) -> dict[str, tuple[np.ndarray, float, float]]:
        """Per corner of the axle whose load record sits on a floor in this session (rig.diagnose.measure
        ``unloaded``): (samples on the floor, static load, hypothesised preload)."""
        key = ("static_loads", car_to_key(car))
        if key not in meas.cache:
            meas.cache[key] = _static_loads(car)
        static = meas.cache[key]
        out = {}
        for c in AXLE_CORNERS[axle]:
            if meas.unloaded.get(c, 0.0) > CLIPPED_FRACTION and c in static:
                load = np.asarray(meas.signals[f"load_{c}"], float)
                air = load <= float(np.min(load)) + UNLOADED_BAND * static[c]
                out[c] = (air, static[c], max(float(v[0]), 1e-3) * static[c])
        return out

    def session(car: CarConfig, v: Sequence[float], meas: Any) -> CarConfig:
        specs: list[dict[str, Any]] = []
        for c in in_air(car, v, meas):
            cc, name = car.corner(c), f"lin_liftoff_{c}_{len(car.elements)}"
            specs += [
                {
                    "type": TyreRate.type_name,
                    "name": f"{name}_k",
                    "corner": c,
                    "rate_n_per_m": -cc.tyre_k_n_per_m,
                },
                {
                    "type": TyreDamping.type_name,
                    "name": f"{name}_c",
                    "corner": c,
                    "c_n_s_per_m": -cc.tyre_c_n_s_per_m,
                },
            ]
        return dataclasses.replace(car, elements=(*car.elements, *specs))

    def feedback(car: CarConfig, v: Sequence[float], meas: Any) -> dict[str, np.ndarray]:
        out = {}
        for c, (air, static, f0) in in_air(car, v, meas).items():
            out[f"tyre_{c}"] = np.where(air, -f0, np.asarray(meas.signals[f"load_{c}"], float) - static)
        return out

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
        apply=lambda car, v: dataclasses.replace(
            car, elements=(*car.elements, *spec(car, v, f"tyre_liftoff_{axle}_{len(car.elements)}"))
        ),
        session=session,
        feedback=feedback,
        signatures=("clipping",),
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


def sensor_factor(
    corrections: Mapping[str, tuple[float, float]], channel: str, f_hz: np.ndarray
) -> np.ndarray | float:
    """Gain x exp(-j w tau) of the sensor corrections that apply to a derived channel (1 if none)."""
    fam = "acc_sprung" if channel in ("heave_acc", "pitch_acc", "roll_acc") else channel.rsplit("_", 1)[0]
    factor: np.ndarray | float = 1.0
    for prefix, (gain, tau) in corrections.items():
        if fam == prefix:
            factor = factor * gain * np.exp(-2j * np.pi * np.asarray(f_hz) * tau)
    return factor
