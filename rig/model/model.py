"""Model assembly: kinematics of each model kind, the :class:`Assembly` elements stamp into, and
:class:`Model`.

Equations of motion about static equilibrium (seed 002 Appendix B, seed 000): ``M q'' + C q' + K q = B u``
(+ the generalised forces of non-linear elements), outputs in second-order form
``y = Oq q + Ov q' + Oa q'' + Ou u``; the state space ``x = [q, q']`` is built by
:func:`rig.model.statespace.state_space`.

Model kinds (all assembled from the same elements, differing only in their kinematics):

- ``full7``: ``z_s, theta_p, theta_r, z_u_fl, z_u_fr, z_u_rl, z_u_rr`` (seed 002 Appendix B).
- ``bounce_pitch``: ``z_s, theta_p`` (+ ``z_u_front, z_u_rear``): the full car with roll locked and the left
  and right wheels of an axle tied (exact for equal left/right inputs); without tyres it is seed 001's 2-DoF
  model with the suspension acting on the road directly.
- ``roll4``: ``z_s, theta_r, z_u_left, z_u_right``: pitch locked, front and rear wheels of a side tied.
- ``quarter``: ``z_s, z_u_<corner>`` with the corner's static share of the sprung mass (seed 002 eqs 6-7).

Elements may add DoFs of their own (``Element.extra_dofs``, e.g. the chassis twist ``theta_t``): they come
after the wheels, so a model without such elements keeps its DoFs, matrices and outputs.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from rig.core.corners import CORNERS
from rig.errors import ConfigError
from rig.model.config import KINDS, CarConfig
from rig.model.elements import Element, NonlinearElement, elements_from_spec, standard_elements
from rig.model.statespace import StateSpace, state_space

G_M_PER_S2 = 9.80665

_GROUPS = {
    "full7": {c: c for c in CORNERS},
    "bounce_pitch": {"fl": "front", "fr": "front", "rl": "rear", "rr": "rear"},
    "roll4": {"fl": "left", "rl": "left", "fr": "right", "rr": "right"},
}
_BODY_DOFS = {
    "full7": ("z_s", "theta_p", "theta_r"),
    "bounce_pitch": ("z_s", "theta_p"),
    "roll4": ("z_s", "theta_r"),
    "quarter": ("z_s",),
}


class Assembly:
    """What elements stamp into: kinematic rows and the M, C, K, B matrices and named outputs."""

    def __init__(self, car: CarConfig, kind: str, corner: str, extra_dofs: Sequence[str] = ()):
        self.car, self.kind = car, kind
        self.has_wheel = car.front.has_wheel
        self.groups = _groups(kind, corner)
        self.corners = tuple(c for c in CORNERS if c in self.groups)
        group_names = tuple(dict.fromkeys(self.groups.values()))
        body = _BODY_DOFS[kind]
        wheels = tuple(f"z_u_{g}" for g in group_names) if self.has_wheel else ()
        self.dof_names = body + wheels + tuple(extra_dofs)
        self._point_terms: list[Callable[[float, float], np.ndarray]] = []
        n = len(self.dof_names)
        self._eye = np.eye(n)
        self.actuators = {} if kind == "quarter" else dict(car.actuators)
        self.input_names = (
            tuple(f"zr_{g}" for g in group_names)
            + tuple(f"vr_{g}" for g in group_names)
            + tuple(f"f_{a}" for a in self.actuators)
        )
        m = len(self.input_names)
        self._in = {name: i for i, name in enumerate(self.input_names)}
        self._in_eye = np.eye(m)
        self.M, self.C, self.K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
        self.B = np.zeros((n, m))
        self.G = np.zeros(n)
        self.outputs: dict[str, list[np.ndarray]] = {}

    @property
    def n(self) -> int:
        return len(self.dof_names)

    def body_row(self, dof: str) -> np.ndarray:
        """Row mapping q to a sprung-mass coordinate (zeros if the kind locks it)."""
        return self._eye[self.dof_names.index(dof)] if dof in self.dof_names else np.zeros(self.n)

    def point_row(self, x_m: float, y_m: float) -> np.ndarray:
        """Vertical displacement of the body point (x, y): ``z_s + x theta_p + y theta_r`` (Appendix B),
        plus the terms of extra DoFs (:meth:`add_point_term`)."""
        row = self.body_row("z_s") + x_m * self.body_row("theta_p") + y_m * self.body_row("theta_r")
        for term in self._point_terms:
            row = row + term(x_m, y_m)
        return row

    def add_point_term(self, term: Callable[[float, float], np.ndarray]) -> None:
        """Make body points move also by ``term(x, y) . q`` (an element's extra DoF, e.g. chassis twist)."""
        self._point_terms.append(term)

    def corner_row(self, corner: str) -> np.ndarray:
        p = self.car.corner_point(corner) if not self.car.quarter_only else None
        return self.point_row(p.x_m, p.y_m) if p is not None else self.body_row("z_s")

    def wheel_row(self, corner: str) -> np.ndarray:
        return self._eye[self.dof_names.index(f"z_u_{self.groups[corner]}")]

    def zr(self, corner: str) -> np.ndarray:
        return self._in_eye[self._in[f"zr_{self.groups[corner]}"]]

    def vr(self, corner: str) -> np.ndarray:
        return self._in_eye[self._in[f"vr_{self.groups[corner]}"]]

    def suspension(self, corner: str, motion_ratio: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Connection of the corner suspension, compression positive, at the damper: MR (z_wheel - z_body)."""
        if self.has_wheel:
            zero = np.zeros(len(self.input_names))
            return motion_ratio * (self.wheel_row(corner) - self.corner_row(corner)), zero, zero
        return (
            -motion_ratio * self.corner_row(corner),
            -motion_ratio * self.zr(corner),
            -motion_ratio * self.vr(corner),
        )

    def tyre(self, corner: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Connection of the tyre, compression positive: z_road - z_wheel."""
        return -self.wheel_row(corner), -self.zr(corner), -self.vr(corner)

    def add_mass(self, row: np.ndarray, mass: float) -> None:
        self.M += mass * np.outer(row, row)

    def add_gravity(self, row: np.ndarray, mass: float) -> None:
        self.G -= mass * G_M_PER_S2 * row

    def add_stiffness(self, d: np.ndarray, e: np.ndarray, k: float) -> None:
        """Spring ``k`` on ``delta = d.q - e.u``: ``K += k d d^T``, ``B += k d e^T``."""
        self.K += k * np.outer(d, d)
        self.B += k * np.outer(d, e)

    def add_damping(self, d: np.ndarray, e_v: np.ndarray, c: float) -> None:
        """Damper ``c`` on ``delta' = d.q' - e_v.u``: ``C += c d d^T``, ``B += c d e_v^T``."""
        self.C += c * np.outer(d, d)
        self.B += c * np.outer(d, e_v)

    def add_force_input(self, input_name: str, row: np.ndarray) -> None:
        self.B[:, self._in[input_name]] += row

    def add_output(
        self,
        name: str,
        *,
        oq: np.ndarray | None = None,
        ov: np.ndarray | None = None,
        oa: np.ndarray | None = None,
        ou: np.ndarray | None = None,
    ) -> None:
        """Add ``oq.q + ov.q' + oa.q'' + ou.u`` to the output ``name`` (created on first use)."""
        n, m = self.n, len(self.input_names)
        rows = self.outputs.setdefault(name, [np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(m)])
        for i, part in enumerate((oq, ov, oa, ou)):
            if part is not None:
                rows[i] = rows[i] + part

    def copy(self) -> Assembly:
        new = object.__new__(Assembly)
        new.__dict__.update(self.__dict__)
        new.M, new.C, new.K, new.B, new.G = (a.copy() for a in (self.M, self.C, self.K, self.B, self.G))
        new.outputs = {k: list(v) for k, v in self.outputs.items()}
        return new


@dataclasses.dataclass(eq=False)
class Model:
    """A linear(ised) ride model plus its non-linear elements. Build with :func:`build_model`.

    ``M, C, K`` (n x n), ``B`` (n x inputs) hold the linear elements; ``nonlinear`` the others (their
    generalised forces add to the right-hand side). Output maps ``Oq, Ov, Oa`` (outputs x n), ``Ou``
    (outputs x inputs), see the module docstring.
    """

    kind: str
    car: CarConfig
    corners: tuple[str, ...]
    dof_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    B: np.ndarray
    G: np.ndarray
    Oq: np.ndarray
    Ov: np.ndarray
    Oa: np.ndarray
    Ou: np.ndarray
    elements: tuple[Element, ...]
    nonlinear: tuple[NonlinearElement, ...]
    contact_outputs: Mapping[str, int]
    _linearised: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def n_dof(self) -> int:
        return len(self.dof_names)

    @property
    def is_linear(self) -> bool:
        return not self.nonlinear

    def input_index(self, name: str) -> int:
        return _index(self.input_names, name, "input")

    def output_index(self, name: str) -> int:
        return _index(self.output_names, name, "output")

    def state_space(self) -> StateSpace:
        """``(A, B, C, D)`` of the linear elements (:func:`rig.model.statespace.state_space`)."""
        return state_space(self.M, self.C, self.K, self.B, self.Oq, self.Ov, self.Oa, self.Ou)

    def linearised(self) -> Model:
        """The linear model with every non-linear element replaced by its linearisation at equilibrium."""
        if self.is_linear:
            return self
        c, k, b = self._linearised
        return dataclasses.replace(
            self,
            C=c,
            K=k,
            B=b,
            nonlinear=(),
            _linearised=None,
            elements=tuple(e for e in self.elements if e.linear),
        )

    def static_deflection(self, aero_n: Mapping[str, float] | None = None) -> np.ndarray:
        """Generalised displacement from the unloaded state under gravity and actuator forces (N)."""
        lin = self.linearised()
        rhs = self.G + lin.B @ self.static_inputs(aero_n)
        return np.linalg.solve(lin.K, rhs)

    def static_inputs(self, aero_n: Mapping[str, float] | None = None) -> np.ndarray:
        u = np.zeros(len(self.input_names))
        for name, force in (aero_n or {}).items():
            u[self.input_index(name if name.startswith("f_") else f"f_{name}")] = force
        return u

    def static_corner_loads_n(self, aero_n: Mapping[str, float] | None = None) -> dict[str, float]:
        """Static contact-patch load of each corner (N, compression positive) under gravity and actuators.

        Sums to the model's weight plus the actuator forces (the tyres carry everything).
        """
        q0 = self.static_deflection(aero_n)
        u0 = self.static_inputs(aero_n)
        return {
            c: float(
                self.Oq[self.output_index(f"f_cp_{c}")] @ q0 + self.Ou[self.output_index(f"f_cp_{c}")] @ u0
            )
            for c in self.corners
        }


def _groups(kind: str, corner: str) -> dict[str, str]:
    """Corner -> wheel DoF group of the model kind (the quarter car keeps one corner)."""
    return {corner: corner} if kind == "quarter" else dict(_GROUPS[kind])


def _index(names: Sequence[str], name: str, what: str) -> int:
    try:
        return names.index(name)
    except ValueError:
        import difflib

        guess = difflib.get_close_matches(name, names, n=1)
        hint = f" (did you mean {guess[0]!r}?)" if guess else ""
        raise ConfigError(f"{what} {name!r}: unknown{hint}; valid: {', '.join(names)}") from None


def _output_order(name: str, corners: Sequence[str]) -> tuple[int, int, str]:
    prefixes = ("damper_x_", "damper_v_", "f_cp_")
    for i, p in enumerate(prefixes):
        if name.startswith(p):
            c = name[len(p) :]
            return i, corners.index(c) if c in corners else len(corners), name
    return len(prefixes), 0, name


def build_model(
    car: CarConfig,
    kind: str = "full7",
    *,
    corner: str = "fl",
    elements: Sequence[Element] = (),
    include_truth: bool = False,
) -> Model:
    """Assemble a ride model of ``kind`` (full7 | quarter | bounce_pitch | roll4) from the car's elements.

    ``corner`` selects the quarter car's corner; ``elements`` adds extra elements; ``include_truth`` adds the
    car file's ``truth.elements`` (the car daemon's "real" car).
    """
    if kind not in KINDS:
        raise ConfigError(f"{car.path}: model kind {kind!r}: unknown; valid kinds: {', '.join(KINDS)}")
    if kind not in car.kinds:
        raise ConfigError(f"{car.path}: kind: this car supports {', '.join(car.kinds)}, not {kind!r}")
    if kind == "quarter" and corner not in CORNERS:
        raise ConfigError(f"{car.path}: corner: expected one of {', '.join(CORNERS)}, got {corner!r}")
    if kind == "quarter" and not car.front.has_wheel:
        raise ConfigError(f"{car.path}: kind: a quarter car needs tyres and unsprung masses")
    groups = _groups(kind, corner)
    corners = tuple(c for c in CORNERS if c in groups)
    std = standard_elements(_quarter_car(car, corner) if kind == "quarter" else car, corners)
    specs = list(car.elements) + (list((car.truth or {}).get("elements", [])) if include_truth else [])
    extra = [e for spec in specs for e in elements_from_spec(spec)]
    extra += [copy.copy(e) for e in elements]  # elements bind to one model: never share an instance
    extra = [e for e in extra if getattr(e, "corner", None) in (None, *corners)]
    extra = [e for e in extra if e.kinds is None or kind in e.kinds]
    all_elements = std + extra
    names = [e.name for e in all_elements]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(f"{car.path}: elements: duplicate element names {', '.join(dupes)}")
    asm = Assembly(car, kind, corner, tuple(dict.fromkeys(d for e in all_elements for d in e.extra_dofs)))
    for e in all_elements:
        e.kinematics(asm)
    nonlinear = [e for e in all_elements if not e.linear]
    for e in all_elements:
        if e.linear:
            e.stamp(asm)
    for e in nonlinear:
        e.bind(asm)
    lin = asm.copy()
    for e in nonlinear:
        e.linearise(lin)
    n = asm.n
    outputs: dict[str, list[np.ndarray]] = {}
    zero_n, zero_m = np.zeros(n), np.zeros(len(asm.input_names))
    eye = np.eye(n)
    for i, dof in enumerate(asm.dof_names):
        outputs[dof] = [eye[i], zero_n, zero_n, zero_m]
    for i, dof in enumerate(asm.dof_names):
        outputs[f"{dof}_d"] = [zero_n, eye[i], zero_n, zero_m]
    for i, dof in enumerate(asm.dof_names):
        outputs[f"{dof}_dd"] = [zero_n, zero_n, eye[i], zero_m]
    if kind != "quarter":
        for name, p in car.sensors.items():
            outputs[f"acc_{name}"] = [zero_n, zero_n, asm.point_row(p.x_m, p.y_m), zero_m]
    if asm.has_wheel:
        for g in dict.fromkeys(asm.groups.values()):
            outputs[f"acc_u_{g}"] = [zero_n, zero_n, eye[asm.dof_names.index(f"z_u_{g}")], zero_m]
    for name in sorted(asm.outputs, key=lambda s: _output_order(s, asm.corners)):
        outputs[name] = asm.outputs[name]
    names_out = tuple(outputs)
    oq, ov, oa, ou = (np.array([outputs[k][i] for k in names_out]) for i in range(4))
    contact = {
        e.name: names_out.index(f"f_cp_{e.contact_corner}") for e in nonlinear if e.contact_corner is not None
    }
    return Model(
        kind=kind,
        car=car,
        corners=asm.corners,
        dof_names=asm.dof_names,
        input_names=asm.input_names,
        output_names=names_out,
        M=asm.M,
        C=asm.C,
        K=asm.K,
        B=asm.B,
        G=asm.G,
        Oq=oq,
        Ov=ov,
        Oa=oa,
        Ou=ou,
        elements=tuple(all_elements),
        nonlinear=tuple(nonlinear),
        contact_outputs=contact,
        _linearised=(lin.C, lin.K, lin.B) if nonlinear else None,
    )


def _quarter_car(car: CarConfig, corner: str) -> CarConfig:
    """The car with the sprung mass replaced by the corner's static share (seed 002: 690 x 1.4/3.1 / 2)."""
    if car.quarter_only:
        return car
    share = (car.b_m if corner[0] == "f" else car.a_m) / car.wheelbase_m / 2
    return dataclasses.replace(car, sprung_kg=car.sprung_kg * share, actuators={})
