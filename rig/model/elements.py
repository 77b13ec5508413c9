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
product. The optional elements a car YAML lists under ``elements:`` (bump stop, friction, the diagnosis'
corrections, ...) live in :mod:`rig.model.library`; :data:`ELEMENTS` names each by its ``type_name`` and
imports the library on first use. Adding an effect is adding its class there and its line to
:data:`ELEMENTS`.

An element may also bring its own generalised coordinates: ``extra_dofs`` names them (appended after the
wheels, in element order; elements naming the same DoF share it), and its ``kinematics(asm)`` hook, called
before anything stamps, may add terms to how body points move (``asm.add_point_term``). M, C, K, B, the
outputs (``<dof>``, ``_d``, ``_dd``), the Stepper, modes and FRFs then follow from the larger assembly; a
model without such elements is unchanged. :class:`rig.model.library.ChassisTorsion` is the example.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rig.core.corners import AXLE_CORNERS, CORNERS
from rig.core.registry import Registry

if TYPE_CHECKING:
    from rig.model.config import CarConfig, CornerConfig, Point, _Checker
    from rig.model.model import Assembly

Connection = tuple[np.ndarray, np.ndarray, np.ndarray]  # (d over q, e over zr inputs, e_v over vr inputs)


class Element:
    """Base class of every model element; ``stamp(asm)`` adds a linear element to the assembly."""

    type_name: ClassVar[str] = ""
    #: YAML parameters of an element in :data:`ELEMENTS`: name -> rule ("pos" > 0, "nonneg" >= 0, "any").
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

ELEMENTS: Registry[type[Element]] = Registry("element type", plural="types", key="type_name")
"""Every element type a car YAML may list under ``elements:`` (its ``type_name`` -> the class in
:mod:`rig.model.library`, imported on first use), in alphabetical order."""
ELEMENTS.add_lazy("aero_ride_height", "rig.model.library", "AeroRideHeight")
ELEMENTS.add_lazy("bilinear_damper", "rig.model.library", "BilinearDamper")
ELEMENTS.add_lazy("body_inertia", "rig.model.library", "BodyInertia")
ELEMENTS.add_lazy("bump_stop", "rig.model.library", "BumpStop")
ELEMENTS.add_lazy("chassis_torsion", "rig.model.library", "ChassisTorsion")
ELEMENTS.add_lazy("digressive_damper", "rig.model.library", "DigressiveDamper")
ELEMENTS.add_lazy("friction", "rig.model.library", "Friction")
ELEMENTS.add_lazy("heave_spring", "rig.model.library", "HeaveSpring")
ELEMENTS.add_lazy("roll_stiffness", "rig.model.library", "RollStiffness")
ELEMENTS.add_lazy("suspension_damping", "rig.model.library", "SuspensionDamping")
ELEMENTS.add_lazy("tyre_damping", "rig.model.library", "TyreDamping")
ELEMENTS.add_lazy("tyre_liftoff", "rig.model.library", "TyreLiftoff")
ELEMENTS.add_lazy("tyre_rate", "rig.model.library", "TyreRate")
ELEMENTS.add_lazy("unsprung_mass", "rig.model.library", "UnsprungMassDelta")
ELEMENTS.add_lazy("wheel_rate", "rig.model.library", "WheelRate")

_CORNER_SETS = {**AXLE_CORNERS, "all": CORNERS}


def validate_element_spec(spec: Mapping[str, Any], key: str, car: CarConfig, chk: _Checker) -> dict[str, Any]:
    """Check one YAML element mapping against :data:`ELEMENTS`; returns a normalised copy."""
    if "type" not in spec:
        raise chk.fail(f"{key}.type", f"missing required key; valid types: {', '.join(ELEMENTS)}")
    type_name = spec["type"]
    if not isinstance(type_name, str) or type_name not in ELEMENTS:
        raise chk.fail(f"{key}.type", ELEMENTS.unknown(type_name))
    cls = ELEMENTS[type_name]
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
    cls = ELEMENTS.get(spec["type"], where="elements")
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
