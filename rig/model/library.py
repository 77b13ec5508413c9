"""The optional model elements: what a car YAML may list under ``elements:`` (and a ``truth`` section may
hide), each by its ``type_name``. The standard elements every car has, the base classes and the spec
validation are in :mod:`rig.model.elements`, whose :data:`rig.model.elements.ELEMENTS` names every class
here lazily: this module is imported the first time a car uses one of them.

Set-up elements:

- ``bump_stop`` (corner; ``gap_m``, ``rate_n_per_m``): a bump stop or packer at the damper (non-linear).
- ``bilinear_damper`` (corner; ``bump_n_s_per_m``, ``rebound_n_s_per_m``, any sign): extra damping with
  different bump and rebound coefficients (non-linear; negative: less than the corner's damper).
- ``friction`` (corner; ``force_n``, ``smoothing_m_per_s``): smoothed Coulomb friction (non-linear).
- ``heave_spring`` (axle; ``rate_n_per_m``): a third spring on the axle's mean wheel travel.
- ``chassis_torsion`` (car; ``k_t_n_m_per_rad``, ``c_t_n_m_s_per_rad``, ``front_share``): the chassis as
  two halves joined by a torsion spring (an extra DoF, full car only).

Corrections (the discrepancy workflow's effects, :mod:`rig.diagnose.effects`, write them into a
``car_corrected.yaml`` or hide them in a ``truth`` section):

- ``roll_stiffness`` (axle; ``roll_n_m_per_rad``, any sign): an anti-roll bar's roll stiffness, body to
  axle, added to the car's bar (negative: the real bar is softer).
- ``wheel_rate`` (corner; ``rate_n_per_m``, any sign): a spring at the wheel in parallel with the corner
  spring (a spring-rate or motion-ratio error: wheel rate = k MR^2).
- ``unsprung_mass`` (corner; ``mass_kg``, any sign): extra unsprung mass.
- ``tyre_damping`` (corner; ``c_n_s_per_m``, any sign): extra tyre vertical damping.
- ``suspension_damping`` (corner; ``c_n_s_per_m``, any sign): a linear damper in parallel at the damper.
- ``digressive_damper`` (corner; ``knee_m_per_s``, ``high_slope_ratio``): the corner's damper made
  digressive above a knee velocity (non-linear).
- ``body_inertia`` (car; ``pitch_kg_m2``, ``roll_kg_m2``, any sign): extra sprung pitch/roll inertia.
- ``aero_ride_height`` (axle; ``sensitivity_per_m``): downforce that changes with the axle's ride height
  (bilinear in the actuator force and the body motion; non-linear element).
- ``tyre_rate`` (corner; ``rate_n_per_m``, any sign): extra tyre vertical rate.
- ``tyre_liftoff`` (corner; ``preload_n``): the tyre cannot pull below its static load (non-linear).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from rig.core.corners import AXLE_CORNERS
from rig.errors import ConfigError
from rig.model.elements import AntiRollBar, ConnectionElement, Element, NonlinearElement

if TYPE_CHECKING:
    from rig.model.config import CarConfig
    from rig.model.model import Assembly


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


class BilinearDamper(ConnectionElement):
    """Extra damper in parallel at the damper with different bump (compression) and rebound coefficients,
    either sign (a negative coefficient takes damping off the corner's damper in that direction: a damper
    with less bump than rebound damping is ``c0`` plus ``bump < 0 < rebound``).

    Linearised as the mean of the two coefficients.
    """

    type_name = "bilinear_damper"
    params: ClassVar[dict[str, str]] = {"bump_n_s_per_m": "any", "rebound_n_s_per_m": "any"}

    def __init__(self, name: str, corner: str, bump_n_s_per_m: float, rebound_n_s_per_m: float):
        super().__init__(name, corner)
        self.c_bump, self.c_rebound = bump_n_s_per_m, rebound_n_s_per_m
        self.lin_c = 0.5 * (bump_n_s_per_m + rebound_n_s_per_m)

    def law(self, delta: float, delta_d: float, t: float) -> float:
        return (self.c_bump if delta_d > 0.0 else self.c_rebound) * delta_d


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


class RollStiffness(Element):
    """Extra anti-roll-bar roll stiffness of one axle (N m/rad; same connection as the car's bar)."""

    type_name = "roll_stiffness"
    params: ClassVar[dict[str, str]] = {"roll_n_m_per_rad": "any"}
    per_corner = False

    def __init__(self, name: str, axle: str, roll_n_m_per_rad: float):
        super().__init__(name)
        self.axle, self.k_roll = axle, roll_n_m_per_rad

    def stamp(self, asm: Assembly) -> None:
        track = asm.car.track_m(AXLE_CORNERS[self.axle][0])
        if track:
            AntiRollBar(self.axle, self.k_roll, track).stamp(asm)


class WheelRate(Element):
    """A spring of ``rate_n_per_m`` at the wheel (motion ratio 1) in parallel with the corner spring."""

    type_name = "wheel_rate"
    params: ClassVar[dict[str, str]] = {"rate_n_per_m": "any"}

    def __init__(self, name: str, corner: str, rate_n_per_m: float):
        super().__init__(name)
        self.corner, self.k = corner, rate_n_per_m

    def stamp(self, asm: Assembly) -> None:
        d, e, _ = asm.suspension(self.corner, 1.0)
        asm.add_stiffness(d, e, self.k)


class UnsprungMassDelta(Element):
    """Extra unsprung mass ``mass_kg`` on the corner's wheel (with its weight)."""

    type_name = "unsprung_mass"
    params: ClassVar[dict[str, str]] = {"mass_kg": "any"}

    def __init__(self, name: str, corner: str, mass_kg: float):
        super().__init__(name)
        self.corner, self.mass_kg = corner, mass_kg

    def stamp(self, asm: Assembly) -> None:
        if asm.has_wheel:
            row = asm.wheel_row(self.corner)
            asm.add_mass(row, self.mass_kg)
            asm.add_gravity(row, self.mass_kg)


class TyreDamping(Element):
    """Extra tyre vertical damping ``c_n_s_per_m`` (adds to the contact-patch load like the tyre damper)."""

    type_name = "tyre_damping"
    params: ClassVar[dict[str, str]] = {"c_n_s_per_m": "any"}

    def __init__(self, name: str, corner: str, c_n_s_per_m: float):
        super().__init__(name)
        self.corner, self.c = corner, c_n_s_per_m

    def stamp(self, asm: Assembly) -> None:
        if asm.has_wheel:
            d, _, ev = asm.tyre(self.corner)
            asm.add_damping(d, ev, self.c)
            asm.add_output(f"f_cp_{self.corner}", ov=self.c * d, ou=-self.c * ev)


class SuspensionDamping(Element):
    """A linear damper ``c_n_s_per_m`` at the damper (car's motion ratio), parallel to the corner's."""

    type_name = "suspension_damping"
    params: ClassVar[dict[str, str]] = {"c_n_s_per_m": "any"}

    def __init__(self, name: str, corner: str, c_n_s_per_m: float):
        super().__init__(name)
        self.corner, self.c = corner, c_n_s_per_m

    def stamp(self, asm: Assembly) -> None:
        d, _, ev = asm.suspension(self.corner, asm.car.corner(self.corner).motion_ratio)
        asm.add_damping(d, ev, self.c)


class DigressiveDamper(ConnectionElement):
    """Makes the corner's linear damper digressive: above ``knee_m_per_s`` (at the damper) the slope drops to
    ``high_slope_ratio`` x the nominal coefficient (force continuous at the knee). Not linearised: below the
    knee the damper is the nominal one."""

    type_name = "digressive_damper"
    params: ClassVar[dict[str, str]] = {"knee_m_per_s": "pos", "high_slope_ratio": "nonneg"}

    def __init__(self, name: str, corner: str, knee_m_per_s: float, high_slope_ratio: float):
        super().__init__(name, corner)
        self.knee, self.ratio, self.c = knee_m_per_s, high_slope_ratio, 0.0

    def bind(self, asm: Assembly) -> None:
        super().bind(asm)
        self.c = asm.car.corner(self.corner).damper_n_s_per_m

    def law(self, delta: float, delta_d: float, t: float) -> float:
        over = abs(delta_d) - self.knee
        return -math.copysign((1.0 - self.ratio) * self.c * over, delta_d) if over > 0.0 else 0.0


class BodyInertia(Element):
    """Extra sprung pitch and roll inertia (kg m^2, any sign) about the CG: a car-file inertia error."""

    type_name = "body_inertia"
    params: ClassVar[dict[str, str]] = {"pitch_kg_m2": "any", "roll_kg_m2": "any"}
    defaults: ClassVar[dict[str, float]] = {"pitch_kg_m2": 0.0, "roll_kg_m2": 0.0}
    per_corner = False
    per_axle = False

    def __init__(self, name: str, pitch_kg_m2: float = 0.0, roll_kg_m2: float = 0.0):
        super().__init__(name)
        self.pitch, self.roll = pitch_kg_m2, roll_kg_m2

    def stamp(self, asm: Assembly) -> None:
        asm.add_mass(asm.body_row("theta_p"), self.pitch)
        asm.add_mass(asm.body_row("theta_r"), self.roll)


def axle_actuators(car: CarConfig, axle: str) -> list[str]:
    """The car's aero actuators on ``axle`` (ahead of the CG: front)."""
    return [a for a, p in car.actuators.items() if (p.x_m > 0) == (axle == "front")]


class AeroRideHeight(NonlinearElement):
    """Aero ride-height sensitivity of one axle: the axle's downforce ``F`` (the sum of its actuators' forces
    ``f_<actuator>``, N, downforce positive) changes with the axle's ride height ``h`` (body point on the
    axle's centre line minus the mean of the axle's wheelpans, m) as ``dF = -s F h`` (``s`` =
    ``sensitivity_per_m``, the relative change per metre; ``s > 0``: more downforce lower down), applied on
    the axle's centre line. Bilinear in force and state (exact in the time domain for any force history);
    at a static downforce ``F0`` it is a spring ``-s F0`` on ``h``: the linearisation stamps that spring for
    ``linear_downforce_n`` (default 0: a modal analysis without aero load)."""

    type_name = "aero_ride_height"
    params: ClassVar[dict[str, str]] = {"sensitivity_per_m": "any", "linear_downforce_n": "any"}
    defaults: ClassVar[dict[str, float]] = {"linear_downforce_n": 0.0}
    per_corner = False

    def __init__(self, name: str, axle: str, sensitivity_per_m: float, linear_downforce_n: float = 0.0):
        super().__init__(name)
        self.axle, self.s, self.f_lin = axle, sensitivity_per_m, linear_downforce_n
        self.d = self.e = np.zeros(0)
        self.forces: list[int] = []

    def _connection(self, asm: Assembly) -> None:
        car = asm.car
        x = car.a_m if self.axle == "front" else -car.b_m
        corners = [c for c in AXLE_CORNERS[self.axle] if c in asm.corners]
        self.d = asm.point_row(x, 0.0)
        m = len(asm.input_names)
        self.e = sum((asm.zr(c) for c in corners), np.zeros(m)) / max(len(corners), 1)
        names = list(asm.input_names)
        self.forces = [names.index(f"f_{a}") for a in axle_actuators(car, self.axle) if a in asm.actuators]

    def bind(self, asm: Assembly) -> None:
        self._connection(asm)

    def force(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        if not self.forces:
            return np.zeros(q.size)
        f = float(sum(u[i] for i in self.forces))
        return (self.s * f * float(self.d @ q - self.e @ u)) * self.d

    def linearise(self, asm: Assembly) -> None:
        """The spring ``-s F0`` on the ride height for ``F0 = linear_downforce_n`` (on the connection
        ``bind`` found; a diagnosis sets ``f_lin`` to a session's static downforce and stamps again)."""
        if self.f_lin and self.forces:
            asm.add_stiffness(self.d, self.e, -self.s * self.f_lin)


class TyreRate(Element):
    """Extra tyre vertical rate ``rate_n_per_m`` (any sign) in parallel with the corner's tyre spring."""

    type_name = "tyre_rate"
    params: ClassVar[dict[str, str]] = {"rate_n_per_m": "any"}

    def __init__(self, name: str, corner: str, rate_n_per_m: float):
        super().__init__(name)
        self.corner, self.k = corner, rate_n_per_m

    def stamp(self, asm: Assembly) -> None:
        if asm.has_wheel:
            d, e, _ = asm.tyre(self.corner)
            asm.add_stiffness(d, e, self.k)
            asm.add_output(f"f_cp_{self.corner}", oq=self.k * d, ou=-self.k * e)


class TyreLiftoff(ConnectionElement):
    """Loss of contact: the corner's tyre (its linear spring and damper) cannot pull, so its dynamic force
    ``k delta + c delta'`` cannot go below ``-preload_n`` (the static contact load): this element adds
    ``max(-(preload + k delta + c delta'), 0)`` on the tyre connection (and to ``f_cp_<corner>``), zero in
    contact. Not linearised (inactive at equilibrium)."""

    type_name = "tyre_liftoff"
    params: ClassVar[dict[str, str]] = {"preload_n": "pos"}

    def __init__(self, name: str, corner: str, preload_n: float):
        super().__init__(name, corner)
        self.preload, self.k, self.c = preload_n, 0.0, 0.0
        self.contact_corner = corner

    def bind(self, asm: Assembly) -> None:
        self.connection = asm.tyre(self.corner)
        cc = asm.car.corner(self.corner)
        self.k, self.c = cc.tyre_k_n_per_m, cc.tyre_c_n_s_per_m

    def law(self, delta: float, delta_d: float, t: float) -> float:
        total = self.preload + self.k * delta + self.c * delta_d
        return -total if total < 0.0 else 0.0
