"""Named force elements the ride models are assembled from (seed 002 eqs 8-10 term by term).

Every element is a small class with a ``name``. A *linear* element ``stamp``\\ s its contribution into the
assembly (mass, stiffness, damping and input matrices, and named outputs) through a *connection*: a relative
displacement ``delta = d . q - e . u`` of the generalised coordinates ``q`` and the model inputs ``u``. A
spring of rate ``k`` on that connection stores ``U = k delta^2 / 2``, so (Lagrange)

    K += k d d^T,    B += k d e^T        (M q'' + C q' + K q = B u)

and a damper ``c`` on the velocity connection ``delta' = d . q' - e_v . u`` (``e_v`` picks the wheelpan
velocity inputs) gives ``C += c d d^T``, ``B += c d e_v^T``. Corner connections are *compression positive*:
``delta = MR x (z_wheel - z_body_point)`` at the damper, ``z_road - z_wheel`` at the tyre.

A *non-linear* element implements ``force(q, qd, u, t) -> generalised force`` (shape ``(n_dof,)``) and may
``linearise`` itself for modal analysis and FRFs. Most are :class:`ConnectionElement`: a scalar force law
``law(delta, delta_d, t)`` on one connection; the integrator evaluates all their connections in one matrix
product. Adding an effect (bump stop, friction, digressive damper, ...) is adding ONE class here
decorated with :func:`register_element`; car YAML files then list it under ``elements:`` by its ``type_name``.

An element may also bring its own generalised coordinates: ``extra_dofs`` names them (appended after the
wheels, in element order; elements naming the same DoF share it), and its ``kinematics(asm)`` hook, called
before anything stamps, may add terms to how body points move (``asm.add_point_term``). M, C, K, B, the
outputs (``<dof>``, ``_d``, ``_dd``), the Stepper, modes and FRFs then follow from the larger assembly; a
model without such elements is unchanged. :class:`ChassisTorsion` is the example.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rig.core.corners import AXLE_CORNERS, CORNERS
from rig.errors import ConfigError

if TYPE_CHECKING:
    from rig.model.config import CarConfig, CornerConfig, Point, _Checker
    from rig.model.model import Assembly

Connection = tuple[np.ndarray, np.ndarray, np.ndarray]  # (d over q, e over zr inputs, e_v over vr inputs)


class Element:
    """Base class of every model element; ``stamp(asm)`` adds a linear element to the assembly."""

    type_name: ClassVar[str] = ""
    #: YAML parameters of a registered element: name -> rule ("pos" > 0, "nonneg" >= 0, "any").
    params: ClassVar[dict[str, str]] = {}
    #: Parameters that may be omitted, with their defaults.
    defaults: ClassVar[dict[str, float]] = {}
    #: The element attaches to corners (YAML key ``corner``: a corner, a list, ``front``/``rear``/``all``).
    per_corner: ClassVar[bool] = True
    #: Not per corner: the element attaches to one axle (YAML key ``axle``), else to the whole car (no key).
    per_axle: ClassVar[bool] = True
    linear: ClassVar[bool] = True
    #: Generalised coordinates the element adds to the model (module docstring).
    extra_dofs: ClassVar[tuple[str, ...]] = ()
    #: Model kinds the element belongs to (None: all); :func:`rig.model.build_model` leaves it out of others.
    kinds: ClassVar[tuple[str, ...] | None] = None

    def __init__(self, name: str):
        self.name = name

    def kinematics(self, asm: Assembly) -> None:
        """Called before any element stamps: add the element's DoFs to the body kinematics (default none)."""

    def stamp(self, asm: Assembly) -> None:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


class NonlinearElement(Element):
    """An element whose force is a function of state and time: ``force(q, qd, u, t)``.

    ``bind(asm)`` is called once when the model is built (store what ``force`` needs); ``linearise(asm)``
    stamps a linear approximation about the static equilibrium (used by modal analysis and FRFs; default
    none, i.e. the element is inactive at equilibrium).
    """

    linear: ClassVar[bool] = False
    #: The element's force adds to the contact-patch load output ``f_cp_<corner>`` (a tyre-type element).
    contact_corner: str | None = None

    def bind(self, asm: Assembly) -> None:
        """Called once at build time."""

    def force(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        raise NotImplementedError

    def linearise(self, asm: Assembly) -> None:
        """Stamp the linearisation about static equilibrium (default: nothing)."""


class ConnectionElement(NonlinearElement):
    """A scalar non-linear force ``law(delta, delta_d, t)`` along one connection (compression positive).

    The force pushes the connection apart: generalised force ``-law(...) * d``. Subclasses set
    ``self.connection = (d, e, e_v)`` in ``bind`` (default: the corner's suspension at the damper) and
    give ``lin_k``/``lin_c`` for the linearisation.
    """

    lin_k: float = 0.0
    lin_c: float = 0.0

    def __init__(self, name: str, corner: str):
        super().__init__(name)
        self.corner = corner
        self.connection: Connection | None = None

    def bind(self, asm: Assembly) -> None:
        self.connection = asm.suspension(self.corner, asm.car.corner(self.corner).motion_ratio)

    def law(self, delta: float, delta_d: float, t: float) -> float:
        raise NotImplementedError

    def force(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        d, e, ev = self.connection
        return -self.law(float(d @ q - e @ u), float(d @ qd - ev @ u), t) * d

    def linearise(self, asm: Assembly) -> None:
        d, e, ev = self.connection
        if self.lin_k:
            asm.add_stiffness(d, e, self.lin_k)
        if self.lin_c:
            asm.add_damping(d, ev, self.lin_c)


# ---------------------------------------------------------------------------------------------- built-ins


class SprungMass(Element):
    """Sprung mass and its pitch and roll inertias about principal axes through the CG (seed 002 eq 8)."""

    per_corner = False

    def __init__(
        self, mass_kg: float, pitch_inertia_kg_m2: float, roll_inertia_kg_m2: float, name: str = "sprung_mass"
    ):
        super().__init__(name)
        self.mass_kg, self.ip, self.ir = mass_kg, pitch_inertia_kg_m2, roll_inertia_kg_m2

    def stamp(self, asm: Assembly) -> None:
        asm.add_mass(asm.body_row("z_s"), self.mass_kg)
        asm.add_mass(asm.body_row("theta_p"), self.ip)
        asm.add_mass(asm.body_row("theta_r"), self.ir)
        asm.add_gravity(asm.body_row("z_s"), self.mass_kg)


class UnsprungMass(Element):
    """Unsprung (wheel) mass of one corner."""

    def __init__(self, corner: str, mass_kg: float):
        super().__init__(f"unsprung_{corner}")
        self.corner, self.mass_kg = corner, mass_kg

    def stamp(self, asm: Assembly) -> None:
        row = asm.wheel_row(self.corner)
        asm.add_mass(row, self.mass_kg)
        asm.add_gravity(row, self.mass_kg)


class CornerSpring(Element):
    """Corner spring at the damper: rate k, motion ratio MR, so wheel rate k MR^2 (seed 002 eq 9)."""

    def __init__(self, corner: str, rate_n_per_m: float, motion_ratio: float):
        super().__init__(f"spring_{corner}")
        self.corner, self.k, self.mr = corner, rate_n_per_m, motion_ratio

    def stamp(self, asm: Assembly) -> None:
        d, e, _ = asm.suspension(self.corner, self.mr)
        asm.add_stiffness(d, e, self.k)
        if not asm.has_wheel:
            asm.add_output(f"f_cp_{self.corner}", oq=self.k * d, ou=-self.k * e)


class CornerDamper(Element):
    """Linear corner damper at the damper (wheel damping c MR^2, seed 002 eq 10); defines damper outputs."""

    def __init__(self, corner: str, c_n_s_per_m: float, motion_ratio: float):
        super().__init__(f"damper_{corner}")
        self.corner, self.c, self.mr = corner, c_n_s_per_m, motion_ratio

    def stamp(self, asm: Assembly) -> None:
        d, e, ev = asm.suspension(self.corner, self.mr)
        asm.add_damping(d, ev, self.c)
        asm.add_output(f"damper_x_{self.corner}", oq=d, ou=-e)
        asm.add_output(f"damper_v_{self.corner}", ov=d, ou=-ev)
        if not asm.has_wheel:
            asm.add_output(f"f_cp_{self.corner}", ov=self.c * d, ou=-self.c * ev)


class TyreSpring(Element):
    """Tyre vertical stiffness between wheelpan and wheel; its force is the contact-patch load."""

    def __init__(self, corner: str, rate_n_per_m: float):
        super().__init__(f"tyre_spring_{corner}")
        self.corner, self.k = corner, rate_n_per_m

    def stamp(self, asm: Assembly) -> None:
        d, e, _ = asm.tyre(self.corner)
        asm.add_stiffness(d, e, self.k)
        asm.add_output(f"f_cp_{self.corner}", oq=self.k * d, ou=-self.k * e)


class TyreDamper(Element):
    """Tyre damping on the wheelpan velocity input ``vr_<c>`` minus the wheel velocity."""

    def __init__(self, corner: str, c_n_s_per_m: float):
        super().__init__(f"tyre_damper_{corner}")
        self.corner, self.c = corner, c_n_s_per_m

    def stamp(self, asm: Assembly) -> None:
        d, _, ev = asm.tyre(self.corner)
        asm.add_damping(d, ev, self.c)
        asm.add_output(f"f_cp_{self.corner}", ov=self.c * d, ou=-self.c * ev)


class AntiRollBar(Element):
    """Anti-roll bar of one axle: roll stiffness K_roll (N m/rad, body to axle) between left and right.

    Connection ``delta = x_left - x_right`` (wheel travels, compression positive); a pure body roll theta with
    the wheels held gives ``delta = -t theta``, so the bar rate is ``K_roll / t^2`` on that connection.
    """

    per_corner = False

    def __init__(self, axle: str, roll_n_m_per_rad: float, track_m: float):
        super().__init__(f"arb_{axle}")
        self.axle, self.k_roll, self.track_m = axle, roll_n_m_per_rad, track_m

    def stamp(self, asm: Assembly) -> None:
        left, right = AXLE_CORNERS[self.axle]
        if left not in asm.corners or right not in asm.corners or self.k_roll == 0:
            return
        dl, el, _ = asm.suspension(left, 1.0)
        dr, er, _ = asm.suspension(right, 1.0)
        asm.add_stiffness(dl - dr, el - er, self.k_roll / self.track_m**2)


class Actuator(Element):
    """Aero/inertial actuator on the sprung mass at ``point``: force input ``f_<name>`` (N, positive DOWN)."""

    per_corner = False

    def __init__(self, name: str, point: Point):
        super().__init__(name)
        self.point = point

    def stamp(self, asm: Assembly) -> None:
        asm.add_force_input(f"f_{self.name}", -asm.point_row(self.point.x_m, self.point.y_m))


# ------------------------------------------------------------------------------------------ registry

ELEMENT_TYPES: dict[str, type[Element]] = {}


def register_element(cls: type[Element]) -> type[Element]:
    """Class decorator: make ``cls`` available to car YAML ``elements:`` lists under ``cls.type_name``."""
    if not cls.type_name:
        raise TypeError(f"{cls.__name__} needs a type_name to be registered")
    ELEMENT_TYPES[cls.type_name] = cls
    return cls


@register_element
class BumpStop(ConnectionElement):
    """Bump stop at the damper: no force until compression passes ``gap_m``, then ``rate_n_per_m``.

    Gap and rate are at the damper (the wheel sees gap/MR and rate MR^2), measured from static ride height.
    """

    type_name = "bump_stop"
    params: ClassVar[dict[str, str]] = {"gap_m": "nonneg", "rate_n_per_m": "pos"}

    def __init__(self, name: str, corner: str, gap_m: float, rate_n_per_m: float):
        super().__init__(name, corner)
        self.gap_m, self.rate = gap_m, rate_n_per_m
        self.lin_k = rate_n_per_m if gap_m == 0 else 0.0

    def law(self, delta: float, delta_d: float, t: float) -> float:
        over = delta - self.gap_m
        return self.rate * over if over > 0.0 else 0.0


@register_element
class BilinearDamper(ConnectionElement):
    """Extra damper in parallel at the damper with different bump (compression) and rebound coefficients.

    Linearised as the mean of the two coefficients.
    """

    type_name = "bilinear_damper"
    params: ClassVar[dict[str, str]] = {"bump_n_s_per_m": "nonneg", "rebound_n_s_per_m": "nonneg"}

    def __init__(self, name: str, corner: str, bump_n_s_per_m: float, rebound_n_s_per_m: float):
        super().__init__(name, corner)
        self.c_bump, self.c_rebound = bump_n_s_per_m, rebound_n_s_per_m
        self.lin_c = 0.5 * (bump_n_s_per_m + rebound_n_s_per_m)

    def law(self, delta: float, delta_d: float, t: float) -> float:
        return (self.c_bump if delta_d > 0.0 else self.c_rebound) * delta_d


@register_element
class Friction(ConnectionElement):
    """Coulomb friction at the damper, smoothed: ``force_n * tanh(v / smoothing_m_per_s)``.

    Not linearised (a stuck joint is not a small-signal property): modal analysis ignores it.
    """

    type_name = "friction"
    params: ClassVar[dict[str, str]] = {"force_n": "nonneg", "smoothing_m_per_s": "pos"}
    defaults: ClassVar[dict[str, float]] = {"smoothing_m_per_s": 0.005}

    def __init__(self, name: str, corner: str, force_n: float, smoothing_m_per_s: float = 0.005):
        super().__init__(name, corner)
        self.force_n, self.v0 = force_n, smoothing_m_per_s

    def law(self, delta: float, delta_d: float, t: float) -> float:
        return self.force_n * math.tanh(delta_d / self.v0)


@register_element
class HeaveSpring(Element):
    """Linear third (heave) spring on one axle: rate at the wheel on the mean wheel travel of the axle.

    Resists heave and pitch, not roll (``delta = (x_left + x_right) / 2``).
    """

    type_name = "heave_spring"
    params: ClassVar[dict[str, str]] = {"rate_n_per_m": "pos"}
    per_corner = False

    def __init__(self, name: str, axle: str, rate_n_per_m: float):
        super().__init__(name)
        self.axle, self.k = axle, rate_n_per_m

    def stamp(self, asm: Assembly) -> None:
        corners = [c for c in AXLE_CORNERS[self.axle] if c in asm.corners]
        if not corners:
            return
        parts = [asm.suspension(c, 1.0) for c in corners]
        d = sum(p[0] for p in parts) / len(parts)
        e = sum(p[1] for p in parts) / len(parts)
        # a quarter car holds one corner of the axle, so it carries half of the spring
        asm.add_stiffness(d, e, self.k * len(parts) / 2)


@register_element
class ChassisTorsion(Element):
    """Chassis torsional compliance: the sprung mass as a front and a rear half joined by a torsion spring
    (the twin-roll-inertia chassis model of Deakin, Crolla, Ramirez & Hanley, "The effect of chassis
    stiffness on race car handling balance", SAE 2000-01-3554).

    The halves carry ``s I`` and ``(1 - s) I`` of the roll inertia ``I`` (``s`` = ``front_share``; 0 means
    the static front weight fraction ``b / (a + b)``) and roll by ``phi_f``, ``phi_r``. Coordinates: the
    inertia-weighted roll ``theta_r = s phi_f + (1 - s) phi_r`` (the model's roll DoF, so the sprung mass
    element is unchanged) and the twist ``theta_t = phi_f - phi_r`` (extra DoF), so

        phi_f = theta_r + (1 - s) theta_t,   phi_r = theta_r - s theta_t,
        T = I theta_r'^2 / 2 + s (1 - s) I theta_t'^2 / 2,   U = k_t theta_t^2 / 2 (+ c_t on theta_t').

    Between the axles the roll varies linearly with x (a uniform torsion tube; points ahead of the front
    axle roll with the front half, behind the rear axle with the rear): a body point (x, y) moves by
    ``y (theta_r + (w(x) - s) theta_t)``, ``w = clip((x + b) / (a + b), 0, 1)``. Heave and pitch are those
    of the rigid body. As ``k_t -> inf``, ``theta_t -> 0`` and the modes tend to the rigid car's
    (tests/test_model_torsion.py). Full car only.
    """

    type_name = "chassis_torsion"
    params: ClassVar[dict[str, str]] = {
        "k_t_n_m_per_rad": "pos",
        "c_t_n_m_s_per_rad": "nonneg",
        "front_share": "nonneg",
    }
    defaults: ClassVar[dict[str, float]] = {"c_t_n_m_s_per_rad": 0.0, "front_share": 0.0}
    per_corner = False
    per_axle = False
    extra_dofs: ClassVar[tuple[str, ...]] = ("theta_t",)
    kinds: ClassVar[tuple[str, ...] | None] = ("full7",)

    def __init__(
        self, name: str, k_t_n_m_per_rad: float, c_t_n_m_s_per_rad: float = 0.0, front_share: float = 0.0
    ):
        super().__init__(name)
        self.k_t, self.c_t, self.front_share = k_t_n_m_per_rad, c_t_n_m_s_per_rad, front_share

    def share(self, car: CarConfig) -> float:
        s = self.front_share or car.b_m / car.wheelbase_m
        if not 0.0 < s < 1.0:
            raise ConfigError(f"{car.path}: elements.{self.name}.front_share: expected 0 < s < 1, got {s!r}")
        return s

    def kinematics(self, asm: Assembly) -> None:
        car, s = asm.car, self.share(asm.car)
        twist = asm.body_row("theta_t")

        def term(x_m: float, y_m: float) -> np.ndarray:
            w = min(max((x_m + car.b_m) / car.wheelbase_m, 0.0), 1.0)
            return (y_m * (w - s)) * twist

        asm.add_point_term(term)

    def stamp(self, asm: Assembly) -> None:
        s, inertia = self.share(asm.car), asm.car.roll_inertia_kg_m2 or 0.0
        if inertia <= 0:
            raise ConfigError(
                f"{asm.car.path}: mass.roll_inertia_kg_m2: chassis torsion needs a roll inertia > 0"
            )
        row = asm.body_row("theta_t")
        asm.add_mass(row, s * (1.0 - s) * inertia)
        zero = np.zeros(len(asm.input_names))
        asm.add_stiffness(row, zero, self.k_t)
        if self.c_t:
            asm.add_damping(row, zero, self.c_t)


_CORNER_SETS = {**AXLE_CORNERS, "all": CORNERS}


def validate_element_spec(spec: Mapping[str, Any], key: str, car: CarConfig, chk: _Checker) -> dict[str, Any]:
    """Check one YAML element mapping against the registry; returns a normalised copy."""
    if "type" not in spec:
        raise chk.fail(
            f"{key}.type", f"missing required key; valid types: {', '.join(sorted(ELEMENT_TYPES))}"
        )
    type_name = spec["type"]
    cls = ELEMENT_TYPES.get(type_name) if isinstance(type_name, str) else None
    if cls is None:
        guess = difflib.get_close_matches(str(type_name), list(ELEMENT_TYPES), n=1)
        hint = f" (did you mean {guess[0]!r}?)" if guess else ""
        raise chk.fail(
            f"{key}.type",
            f"unknown element type {type_name!r}{hint}; valid types: {', '.join(sorted(ELEMENT_TYPES))}",
        )
    where = ("corner",) if cls.per_corner else ("axle",) if cls.per_axle else ()
    required = tuple(p for p in cls.params if p not in cls.defaults)
    chk.keys(spec, key, ("type", *where, *required), ("name", *cls.defaults))
    out: dict[str, Any] = {"type": type_name}
    if "name" in spec:
        if not isinstance(spec["name"], str) or not spec["name"]:
            raise chk.fail(f"{key}.name", f"expected a non-empty string, got {spec['name']!r}")
        out["name"] = spec["name"]
    if cls.per_corner:
        raw = spec["corner"]
        items = _CORNER_SETS.get(raw, [raw]) if isinstance(raw, str) else raw
        if (
            not isinstance(items, list | tuple)
            or not items
            or any(c not in _CORNER_SETS["all"] for c in items)
        ):
            raise chk.fail(
                f"{key}.corner",
                f"expected fl, fr, rl, rr, front, rear, all or a list of corners, got {raw!r}",
            )
        out["corner"] = raw if isinstance(raw, str) else list(raw)
    elif cls.per_axle:
        if spec["axle"] not in ("front", "rear"):
            raise chk.fail(f"{key}.axle", f"expected 'front' or 'rear', got {spec['axle']!r}")
        out["axle"] = spec["axle"]
    for p, rule in cls.params.items():
        if p in spec:
            out[p] = chk.number(spec[p], f"{key}.{p}", rule)
    return out


def elements_from_spec(spec: Mapping[str, Any]) -> list[Element]:
    """Instantiate a validated YAML element spec (one element per corner it names)."""
    cls = ELEMENT_TYPES.get(spec["type"])
    if cls is None:
        raise ConfigError(
            f"element type: unknown {spec['type']!r}; valid types: {', '.join(sorted(ELEMENT_TYPES))}"
        )
    kwargs = {**cls.defaults, **{p: spec[p] for p in cls.params if p in spec}}
    base = spec.get("name", spec["type"])
    if not cls.per_corner and not cls.per_axle:
        return [cls(name=base, **kwargs)]
    if not cls.per_corner:
        return [cls(name=spec.get("name", f"{base}_{spec['axle']}"), axle=spec["axle"], **kwargs)]
    raw = spec["corner"]
    corners = _CORNER_SETS.get(raw, [raw]) if isinstance(raw, str) else list(raw)
    return [cls(name=f"{base}_{c}", corner=c, **kwargs) for c in corners]


def standard_elements(car: CarConfig, corners: tuple[str, ...]) -> list[Element]:
    """The elements every car has: masses, springs, dampers, tyres, anti-roll bars and actuators."""
    out: list[Element] = [
        SprungMass(car.sprung_kg, car.pitch_inertia_kg_m2 or 0.0, car.roll_inertia_kg_m2 or 0.0)
    ]
    for c in corners:
        cc: CornerConfig = car.corner(c)
        if cc.has_wheel:
            out.append(UnsprungMass(c, cc.unsprung_kg))
        out.append(CornerSpring(c, cc.spring_n_per_m, cc.motion_ratio))
        out.append(CornerDamper(c, cc.damper_n_s_per_m, cc.motion_ratio))
        if cc.has_wheel:
            out.append(TyreSpring(c, cc.tyre_k_n_per_m))
            out.append(TyreDamper(c, cc.tyre_c_n_s_per_m))
    if car.track_front_m:
        out.append(AntiRollBar("front", car.arb_front_n_m_per_rad, car.track_front_m))
    if car.track_rear_m:
        out.append(AntiRollBar("rear", car.arb_rear_n_m_per_rad, car.track_rear_m))
    out.extend(Actuator(name, p) for name, p in car.actuators.items())
    return out
