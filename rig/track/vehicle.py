"""Double-track (four-wheel) planar vehicle model coupled to the 7-DoF ride model (issue 9; seed 000).

Planar model (body axes at the whole-vehicle CG: x forward, y left, yaw rate r counter-clockwise positive):

    m (vx' - r vy) = sum Fx_i - F_drag - C_rr sum Fz_i
    m (vy' + r vx) = sum Fy_i
    Iz r'          = sum (x_i Fy_i - y_i Fx_i)

with the tyre forces ``Fx_i, Fy_i`` rotated from the wheel frames into body axes (both fronts steered by the
same road-wheel angle delta: parallel steer, no Ackermann, no camber). Wheel ``i`` at ``(x_i, y_i)`` moves at
``(vx - r y_i, vy + r x_i)``; in its own frame the slip angle is ``alpha = atan2(v_y, |v_x|)`` and the slip
ratio ``kappa = (omega R - v_x) / |v_x|`` (conventions of :mod:`rig.track.tire`). Every wheel spins
(``J omega' = T_drive - T_brake - R Fx``), integrated linearly implicitly
(``omega+ = omega + dt (T - R Fx) / (J + dt R dFx/domega)``, ``dFx/domega = K_kappa R / |v_x|``), which is
stable at any speed. The driven axle's two torques come from the :class:`rig.track.diff.Differential`:
the locking torque passed to it is the ``T_left - T_right`` that makes both implicit wheel updates end at the
same speed, ``dT = 2 (base_r - base_l) / (dt/J_l + dt/J_r)``. A PI speed controller (on vx, with an
acceleration feed-forward) sets the wheel torque (limited by torque and power) or the brake torque (split
front/rear by ``brake_front_fraction``). Aero: downforce ``q CL A`` split front/rear by ``front_fraction``
(aero balance), drag ``q CD A`` at ``cp_height_m``, ``q = rho V^2 / 2``.

Coupling to the 7-DoF (:mod:`rig.model`; signs of its docstring: pitch nose UP, roll LEFT side up, actuator
force DOWN positive). The planar accelerations and the aero loads become a heave force and two moments on
the sprung body, taken about the ground plane:

    F_heave = downforce
    M_pitch = m a_x h + F_drag h_cp - downforce x_cp  (nose-up positive: braking a_x < 0 pitches nose down)
    M_roll  = m a_y h                                 (left-up positive: a left turn a_y > 0 loads the right)

(``m`` the whole car, ``h`` its CG height, ``x_cp = beta a - (1 - beta) b`` from the sprung CG), and are
applied through the car's three aero actuator inputs by inverting ``[sum F_i, -sum F_i x_i, -sum F_i y_i] =
[F_heave, M_pitch, M_roll]`` (a 3x3 map of the actuator positions). The SAME three force histories are the
rig's drive file, so the rig reproduces the manoeuvre's loads. Tyre load per corner
``Fz = static corner load + f_cp`` (the 7-DoF's dynamic contact-patch load), limited at 0 (lift-off).

What the 7-DoF lacks (stated, not modelled): no roll or pitch centres, so all load transfer is elastic,
through springs, anti-roll bars and tyres (no geometric/jacking part, no anti-dive/squat); the unsprung
masses' own inertial load transfer (about ``2 m_u a_y r_wheel / t`` per axle) is applied through the body,
hence split by roll stiffness rather than kept on its own axle; the horizontal inertial force itself is
not applied (the 7-DoF has no horizontal DoF), only its moment about the ground. Steady-state lateral load
transfer is therefore exactly ``m a_y h K_axle / (K_f + K_r) / t_axle`` with each axle's roll stiffness
``K = K_s K_t / (K_s + K_t)``, ``K_s = k_wheel t^2 / 2 + K_arb`` and ``K_t = k_tyre t^2 / 2``.

Speed: the loop runs on Python floats with precomputed constants; Magic Formula tyres are tabulated once
(:class:`TabulatedTire`, trilinear in slip angle, slip ratio and load) because a direct call costs tens of
microseconds, while :class:`rig.track.tire.LinearTire` is evaluated exactly.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from rig.core.corners import CORNERS
from rig.core.schema import Param, check_mapping
from rig.errors import ConfigError
from rig.model import CarConfig, build_model, car_from_dict
from rig.model.model import G_M_PER_S2
from rig.model.simulate import Stepper
from rig.track.diff import Differential, differential_from_mapping
from rig.track.tire import LinearTire, Tire, load_tire, read_yaml, tire_from_mapping

V_MIN_M_PER_S = 1.0  # floor of |v_x| in slip and wheel-spin terms (the manoeuvres never stop)

_AERO_PARAMS = {
    "cl_area_m2": Param(default=0.0, min=0.0, doc="downforce coefficient x area"),
    "cd_area_m2": Param(default=0.0, min=0.0),
    "front_fraction": Param(
        default=0.5, min=0.0, max=1.0, doc="aero balance: share of downforce at the front"
    ),
    "cp_height_m": Param(default=None, min=0.0, doc="height of the drag force; default the CG height"),
    "rho_kg_per_m3": Param(default=1.225, positive=True),
}
_VEHICLE_PARAMS = {
    "yaw_inertia_kg_m2": Param(positive=True),
    "wheel_radius_m": Param(positive=True),
    "wheel_inertia_kg_m2": Param(positive=True, doc="spin inertia per wheel (with its share of driveline)"),
    "rolling_resistance": Param(default=0.0, min=0.0, max=0.1),
    "aero": Param(dict, default=None),
}
_DRIVELINE_PARAMS = {
    "driven_axle": Param(str, default="rear", choices=("front", "rear")),
    "differential": Param(dict, default=None),
    "max_drive_torque_n_m": Param(positive=True, doc="at the wheels, both driven wheels together"),
    "max_power_w": Param(default=None, positive=True),
    "max_brake_torque_n_m": Param(positive=True, doc="all four wheels together"),
    "brake_front_fraction": Param(default=0.6, min=0.0, max=1.0),
}
_TIRE_KEYS = ("front", "rear")


@dataclass(frozen=True)
class AeroConfig:
    """Aero map at constant coefficients: downforce ``q CL A``, drag ``q CD A`` (``q = rho V^2 / 2``)."""

    cl_area_m2: float = 0.0
    cd_area_m2: float = 0.0
    front_fraction: float = 0.5
    cp_height_m: float | None = None
    rho_kg_per_m3: float = 1.225


@dataclass(frozen=True)
class VehicleConfig:
    """The ride car plus the car YAML's ``vehicle``, ``driveline`` and ``tires`` sections."""

    car: CarConfig
    yaw_inertia_kg_m2: float
    wheel_radius_m: float
    wheel_inertia_kg_m2: float
    differential: Differential
    max_drive_torque_n_m: float
    max_brake_torque_n_m: float
    tire_front: Tire
    tire_rear: Tire
    aero: AeroConfig = field(default_factory=AeroConfig)
    rolling_resistance: float = 0.0
    driven_axle: str = "rear"
    max_power_w: float | None = None
    brake_front_fraction: float = 0.6
    source: str = "<memory>"

    @property
    def cg_height_m(self) -> float:
        if self.car.cg_height_m is None:
            raise _no_cg_height(self.source)
        return self.car.cg_height_m


def _no_cg_height(source: str) -> ConfigError:
    return ConfigError(f"{source}: geometry.cg_height_m: needed by the track model (load transfer)")


def load_vehicle(path: str | Path) -> VehicleConfig:
    """Read a car YAML with ``vehicle:``, ``driveline:`` and ``tires:`` sections (one-line ConfigErrors)."""
    return vehicle_from_mapping(read_yaml(path, what="car file"), source=str(path))


def vehicle_from_mapping(raw: Any, *, source: str = "<memory>") -> VehicleConfig:
    """Validate a whole car mapping: ride sections by :func:`rig.model.car_from_dict`, track sections here."""
    car = car_from_dict(raw, source)
    if "full7" not in car.kinds:
        raise ConfigError(f"{source}: kind: the track model needs the full7 ride model, car has {car.kinds}")
    for key in ("vehicle", "driveline", "tires"):
        if key not in raw:
            raise ConfigError(f"{source}: {key}: missing section (needed by rig track)")
    veh = check_mapping(raw["vehicle"], _VEHICLE_PARAMS, source=source, where="vehicle", error=ConfigError)
    aero = check_mapping(
        veh.pop("aero") or {}, _AERO_PARAMS, source=source, where="vehicle.aero", error=ConfigError
    )
    drv = check_mapping(
        raw["driveline"], _DRIVELINE_PARAMS, source=source, where="driveline", error=ConfigError
    )
    diff_raw = drv.pop("differential")
    diff = differential_from_mapping(diff_raw or {"kind": "open"}, source)
    tires = raw["tires"]
    if not isinstance(tires, Mapping):
        raise ConfigError(f"{source}: tires: expected a mapping with front and rear, got {tires!r}")
    for key in tires:
        if key not in _TIRE_KEYS:
            raise ConfigError(f"{source}: tires.{key}: unknown key; valid keys: front, rear")
    tire = {k: _tire(tires.get(k), source=source, key=f"tires.{k}") for k in _TIRE_KEYS}
    if car.cg_height_m is None:
        raise _no_cg_height(source)
    return VehicleConfig(
        car=car,
        aero=AeroConfig(**aero),
        differential=diff,
        tire_front=tire["front"],
        tire_rear=tire["rear"],
        source=source,
        **veh,
        **drv,
    )


def _tire(raw: Any, *, source: str, key: str) -> Tire:
    """``{file: TIRE.yaml}`` (relative to the car file), ``{model: linear, ...}`` or ``{model: pacejka}``."""
    if not isinstance(raw, Mapping):
        raise ConfigError(
            f"{source}: {key}: expected a mapping (file: ..., or model: linear|pacejka), got {raw!r}"
        )
    if "file" in raw:
        if len(raw) != 1:
            raise ConfigError(f"{source}: {key}: 'file' takes no other keys, got {sorted(raw)}")
        path = Path(str(raw["file"]))
        return load_tire(path if path.is_absolute() else Path(source).parent / path)
    model = raw.get("model")
    rest = {k: v for k, v in raw.items() if k != "model"}
    if model == "linear":
        p = check_mapping(
            rest,
            {
                "c_alpha_n_per_rad_per_n": Param(positive=True),
                "c_kappa_per_n": Param(positive=True),
                "mu": Param(default=None, positive=True),
            },
            source=source,
            where=key,
            error=ConfigError,
        )
        return LinearTire(**p)
    if model == "pacejka":
        return tire_from_mapping(rest, f"{source}: {key}")
    raise ConfigError(f"{source}: {key}.model: expected linear or pacejka (or give file:), got {model!r}")


class ForceFn(Protocol):
    def __call__(self, alpha: float, kappa: float, fz: float) -> tuple[float, float]: ...


@dataclass(frozen=True)
class TabulatedTire:
    """A tyre's forces per unit load ``F / Fz`` sampled on a uniform (slip angle, slip ratio, load) grid and
    interpolated trilinearly, times ``Fz``.

    Exact at the grid nodes and wherever ``F / Fz`` is linear in each argument separately (a Magic Formula
    friction ``mu = pdy1 + pdy2 dfz`` is); outside the grid the slips are clamped to its edges (the forces are
    saturated there). Built once from any :class:`rig.track.tire.Tire` with its numpy path.
    """

    alpha_max_rad: float
    kappa_max: float
    fz_max_n: float
    n_alpha: int
    n_kappa: int
    n_fz: int
    fx: list[float]
    fy: list[float]

    @classmethod
    def from_tire(
        cls,
        tire: Tire,
        *,
        fz_max_n: float,
        alpha_max_rad: float = 0.6,
        kappa_max: float = 0.5,
        d_alpha_rad: float = 0.005,
        d_kappa: float = 0.005,
        n_fz: int = 13,
    ) -> TabulatedTire:
        n_a = 2 * round(alpha_max_rad / d_alpha_rad) + 1
        n_k = 2 * round(kappa_max / d_kappa) + 1
        a = np.linspace(-alpha_max_rad, alpha_max_rad, n_a)
        k = np.linspace(-kappa_max, kappa_max, n_k)
        z = np.linspace(0.0, fz_max_n, n_fz)
        z[0] = 1e-3 * z[1]  # the per-unit-load forces at vanishing load
        aa, kk, zz = np.meshgrid(a, k, z, indexing="ij")
        fx, fy = tire.forces(aa, kk, zz)
        fx = np.broadcast_to(np.asarray(fx, float), aa.shape) / zz
        fy = np.broadcast_to(np.asarray(fy, float), aa.shape) / zz
        return cls(
            alpha_max_rad, kappa_max, fz_max_n, n_a, n_k, n_fz, fx.ravel().tolist(), fy.ravel().tolist()
        )

    def force_fn(self) -> ForceFn:
        """A closure ``(alpha, kappa, fz) -> (fx, fy)`` on Python floats."""
        fx_t, fy_t = self.fx, self.fy
        a0, k0 = -self.alpha_max_rad, -self.kappa_max
        ia_s = (self.n_alpha - 1) / (2 * self.alpha_max_rad)
        ik_s = (self.n_kappa - 1) / (2 * self.kappa_max)
        iz_s = (self.n_fz - 1) / self.fz_max_n
        na2, nk2, nz2 = self.n_alpha - 2, self.n_kappa - 2, self.n_fz - 2
        na1, nk1 = na2 + 1, nk2 + 1
        nz, nkz = self.n_fz, self.n_kappa * self.n_fz

        def forces(alpha: float, kappa: float, fz: float) -> tuple[float, float]:
            if fz <= 0.0:
                return 0.0, 0.0
            x = (alpha - a0) * ia_s
            if 0.0 <= x < na1:
                i = int(x)
                u = x - i
            else:  # beyond the table: clamp the slip to its edge
                i, u = (0, 0.0) if x < 0.0 else (na2, 1.0)
            x = (kappa - k0) * ik_s
            if 0.0 <= x < nk1:
                j = int(x)
                v = x - j
            else:
                j, v = (0, 0.0) if x < 0.0 else (nk2, 1.0)
            x = fz * iz_s
            m = int(x)
            if m > nz2:
                m = nz2
            w = x - m
            b = i * nkz + j * nz + m
            b1, bn, c = b + 1, b + nz, b + nkz
            bn1, c1, cn = bn + 1, c + 1, c + nz
            cn1 = cn + 1
            u1, v1, w1 = 1.0 - u, 1.0 - v, 1.0 - w
            p00, p01, p10, p11 = u1 * v1, u1 * v, u * v1, u * v
            fx = (
                p00 * (fx_t[b] * w1 + fx_t[b1] * w)
                + p01 * (fx_t[bn] * w1 + fx_t[bn1] * w)
                + p10 * (fx_t[c] * w1 + fx_t[c1] * w)
                + p11 * (fx_t[cn] * w1 + fx_t[cn1] * w)
            )
            fy = (
                p00 * (fy_t[b] * w1 + fy_t[b1] * w)
                + p01 * (fy_t[bn] * w1 + fy_t[bn1] * w)
                + p10 * (fy_t[c] * w1 + fy_t[c1] * w)
                + p11 * (fy_t[cn] * w1 + fy_t[cn1] * w)
            )
            return fx * fz, fy * fz

        return forces


def fast_force_fn(tire: Tire, *, fz_max_n: float) -> ForceFn:
    """The per-wheel force function the loop calls: exact for :class:`LinearTire`, tabulated otherwise."""
    if isinstance(tire, LinearTire):
        return tire.forces
    return TabulatedTire.from_tire(tire, fz_max_n=fz_max_n).force_fn()


def peak_friction(tire: Tire, fz_n: float) -> float:
    """Peak ``|Fy| / Fz`` over pure side slip up to 0.6 rad at load ``fz_n`` (inf for an unbounded tyre)."""
    if isinstance(tire, LinearTire) and tire.mu is None:
        return math.inf
    alpha = np.linspace(0.0, 0.6, 241)
    _, fy = tire.forces(alpha, np.zeros_like(alpha), np.full_like(alpha, fz_n))
    return float(np.max(np.abs(fy)) / fz_n)


class Driver(Protocol):
    """What the loop asks every step: ``(steer_rad, v_target_m_per_s, a_feedforward_m_per_s2, done)``."""

    def command(
        self, t_s: float, x_m: float, y_m: float, psi_rad: float, vx: float, vy: float, r: float
    ) -> tuple[float, float, float, bool]: ...


@dataclass(frozen=True)
class InitialState:
    """Planar start: speed, yaw rate and steer (the 7-DoF starts at the matching static deflection)."""

    vx_m_per_s: float
    vy_m_per_s: float = 0.0
    r_rad_per_s: float = 0.0
    ay_m_per_s2: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    psi_rad: float = 0.0


CHANNELS: dict[str, int] = {
    "x_m": 1,
    "y_m": 1,
    "psi_rad": 1,
    "vx_m_per_s": 1,
    "vy_m_per_s": 1,
    "yaw_rate_rad_per_s": 1,
    "ax_m_per_s2": 1,
    "ay_m_per_s2": 1,
    "steer_rad": 1,
    "speed_target_m_per_s": 1,
    "drive_torque_n_m": 1,
    "brake_torque_n_m": 1,
    "diff_t_left_n_m": 1,
    "diff_t_right_n_m": 1,
    "diff_locked": 1,
    "downforce_n": 1,
    "drag_n": 1,
    "theta_p_rad": 1,
    "theta_r_rad": 1,
    "fz_n": 4,
    "fx_n": 4,
    "fy_n": 4,
    "slip_angle_rad": 4,
    "slip_ratio": 4,
    "wheel_speed_rad_per_s": 4,
    "actuator_force_n": 3,
    "zr_m": 4,
}
"""Recorded channels -> rows (corners fl fr rl rr; actuators in the car's order)."""


@dataclass
class TrackResult:
    """Time histories of a coupled run: ``t_s`` (n,), ``channels[name]`` (rows, n), never squeezed."""

    t_s: np.ndarray
    channels: dict[str, np.ndarray]
    actuator_names: tuple[str, ...]
    static_loads_n: dict[str, float]
    mass_kg: float
    dt_s: float
    info: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]


class CoupledVehicle:
    """Double-track model + 7-DoF :class:`rig.model.simulate.Stepper`, stepped together at ``dt_s``."""

    def __init__(
        self, vehicle: VehicleConfig, *, dt_s: float = 1e-3, kp_per_s: float = 3.0, ki_per_s2: float = 1.0
    ) -> None:
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self.kp_per_s, self.ki_per_s2 = kp_per_s, ki_per_s2
        car = vehicle.car
        self.model = build_model(car, "full7")
        self.stepper = Stepper(self.model, self.dt_s)
        self.actuator_names = tuple(car.actuators)
        self.static_loads_n = self.model.static_corner_loads_n()
        weight = sum(self.static_loads_n.values())
        self.mass_kg = weight / G_M_PER_S2
        w_front = self.static_loads_n["fl"] + self.static_loads_n["fr"]
        self.wheelbase_m = car.wheelbase_m
        # planar axle distances from the whole-car CG, consistent with the static loads
        self.a_m = self.wheelbase_m * (weight - w_front) / weight
        self.b_m = self.wheelbase_m * w_front / weight
        self.h_m = vehicle.cg_height_m
        self.positions = {
            "fl": (self.a_m, car.track_front_m / 2),
            "fr": (self.a_m, -car.track_front_m / 2),
            "rl": (-self.b_m, car.track_rear_m / 2),
            "rr": (-self.b_m, -car.track_rear_m / 2),
        }
        aero = vehicle.aero
        self.x_cp_m = aero.front_fraction * car.a_m - (1.0 - aero.front_fraction) * car.b_m
        self.h_cp_m = self.h_m if aero.cp_height_m is None else aero.cp_height_m
        pts = [car.actuators[n] for n in self.actuator_names]
        amap = np.array([[1.0, 1.0, 1.0], [-p.x_m for p in pts], [-p.y_m for p in pts]])
        if abs(np.linalg.det(amap)) < 1e-9:
            raise ConfigError(
                f"{vehicle.source}: actuators: the three actuator positions cannot produce independent "
                "heave, "
                "pitch and roll (collinear?)"
            )
        self.body_to_actuators = np.linalg.inv(amap)  # [F_heave, M_pitch, M_roll] -> actuator forces
        names = self.model.output_names
        rows = [f"f_cp_{c}" for c in CORNERS] + ["theta_p", "theta_r"]
        self.coupling_rows = self.stepper.output_matrix[[names.index(r) for r in rows]]
        fz_max = 4.0 * max(self.static_loads_n.values())
        fn_front = fast_force_fn(vehicle.tire_front, fz_max_n=fz_max)
        same = vehicle.tire_rear == vehicle.tire_front
        fn_rear = fn_front if same else fast_force_fn(vehicle.tire_rear, fz_max_n=fz_max)
        self.force_fns = {c: fn_front if c[0] == "f" else fn_rear for c in CORNERS}
        self.kx_per_n = {
            c: float(
                (vehicle.tire_front if c[0] == "f" else vehicle.tire_rear).longitudinal_stiffness_n(
                    self.static_loads_n[c]
                )
            )
            / self.static_loads_n[c]
            for c in CORNERS
        }

    # -- closed forms used by manoeuvres and tests ------------------------------------------------------
    def axle_cornering_stiffness_n_per_rad(self) -> tuple[float, float]:
        """Front and rear axle cornering stiffness at the static loads (N/rad)."""
        v = self.vehicle
        sl = self.static_loads_n
        cf = 2 * float(v.tire_front.cornering_stiffness_n_per_rad((sl["fl"] + sl["fr"]) / 2))
        cr = 2 * float(v.tire_rear.cornering_stiffness_n_per_rad((sl["rl"] + sl["rr"]) / 2))
        return cf, cr

    def understeer_gradient_rad(self) -> float:
        """Bicycle-model ``K = W_f / C_f - W_r / C_r`` (rad per g) at the static loads."""
        sl = self.static_loads_n
        cf, cr = self.axle_cornering_stiffness_n_per_rad()
        return (sl["fl"] + sl["fr"]) / cf - (sl["rl"] + sl["rr"]) / cr

    def axle_roll_stiffness_n_m_per_rad(self) -> tuple[float, float]:
        """Front and rear roll stiffness of the 7-DoF: springs + bar in series with the tyres."""
        car = self.vehicle.car
        out = []
        for corner, track, arb in (
            (car.front, car.track_front_m, car.arb_front_n_m_per_rad),
            (car.rear, car.track_rear_m, car.arb_rear_n_m_per_rad),
        ):
            k_s = corner.wheel_rate_n_per_m * track**2 / 2 + arb
            k_t = corner.tyre_k_n_per_m * track**2 / 2
            out.append(k_s * k_t / (k_s + k_t))
        return out[0], out[1]

    def steady_initial(self, speed_m_per_s: float, curvature_per_m: float = 0.0) -> InitialState:
        """Start on a steady turn: ``r = V kappa``, ``a_y = V^2 kappa`` and the bicycle-model sideslip that
        makes the rear axle carry its share ``m a_y a / L`` at its static cornering stiffness, heading turned
        by the sideslip so that the course (velocity direction) starts along the x axis."""
        v = speed_m_per_s
        ay = v * v * curvature_per_m
        r = v * curvature_per_m
        _, c_r = self.axle_cornering_stiffness_n_per_rad()
        vy = r * self.b_m - v * self.mass_kg * ay * self.a_m / (self.wheelbase_m * c_r)
        return InitialState(v, vy_m_per_s=vy, r_rad_per_s=r, ay_m_per_s2=ay, psi_rad=-math.atan2(vy, v))

    def downforce_n(self, speed_m_per_s: float) -> float:
        aero = self.vehicle.aero
        return 0.5 * aero.rho_kg_per_m3 * aero.cl_area_m2 * speed_m_per_s**2

    @functools.cached_property
    def _peak_mu(self) -> float:
        """The lesser axle peak friction at the static loads (the tyre sweep runs once per vehicle)."""
        sl = self.static_loads_n
        return min(
            peak_friction(self.vehicle.tire_front, (sl["fl"] + sl["fr"]) / 2),
            peak_friction(self.vehicle.tire_rear, (sl["rl"] + sl["rr"]) / 2),
        )

    def lateral_capacity_m_per_s2(self, speed_m_per_s: float) -> float:
        """Rough steady lateral limit: the lesser axle peak friction x (weight + downforce) / mass."""
        weight = self.mass_kg * G_M_PER_S2
        return self._peak_mu * (weight + self.downforce_n(speed_m_per_s)) / self.mass_kg

    def actuator_forces(self, f_heave_n: float, m_pitch_n_m: float, m_roll_n_m: float) -> np.ndarray:
        """The three actuator forces (N, down positive) that apply these body loads (module docstring)."""
        return self.body_to_actuators @ np.array([f_heave_n, m_pitch_n_m, m_roll_n_m])

    # -- the coupled loop -------------------------------------------------------------------------------
    def run(
        self,
        driver: Driver,
        initial: InitialState,
        *,
        duration_s: float,
        road: Callable[[float], tuple[list[float], list[float]]] | None = None,
        check: Callable[[float, float, float, float, float], None] | None = None,
    ) -> TrackResult:
        """Step the coupled model until ``duration_s`` or the driver says done.

        ``road(distance_m) -> (zr (4), vr_per_speed (4))`` gives wheelpan heights and slopes dz/dx at the
        travelled distance; ``check(t, vx, vy, r, speed)``, called every 10 steps, may raise to abort (a spin,
        a lost path).
        """
        veh = self.vehicle
        dt = self.dt_s
        m, iz, h = self.mass_kg, veh.yaw_inertia_kg_m2, self.h_m
        rad, jw = veh.wheel_radius_m, veh.wheel_inertia_kg_m2
        aero = veh.aero
        q_cl = 0.5 * aero.rho_kg_per_m3 * aero.cl_area_m2
        q_cd = 0.5 * aero.rho_kg_per_m3 * aero.cd_area_m2
        x_cp, h_cp, crr = self.x_cp_m, self.h_cp_m, veh.rolling_resistance
        tinv = self.body_to_actuators.tolist()
        (t00, t01, t02), (t10, t11, t12), (t20, t21, t22) = tinv
        static = [self.static_loads_n[c] for c in CORNERS]
        s0, s1, s2, s3 = static
        (xf, yl_f), (_, yr_f), (xr, yl_r), (_, yr_r) = (self.positions[c] for c in CORNERS)
        fn0, fn1, fn2, fn3 = (self.force_fns[c] for c in CORNERS)
        kx = [self.kx_per_n[c] for c in CORNERS]
        kx0, kx1, kx2, kx3 = kx
        rear_driven = veh.driven_axle == "rear"
        bs_f, bs_r = veh.brake_front_fraction / 2, (1 - veh.brake_front_fraction) / 2
        g, vmin = dt * (rad * rad), V_MIN_M_PER_S  # g: dt R^2 of the implicit wheel-spin term
        t_max, p_max, tb_max = veh.max_drive_torque_n_m, veh.max_power_w, veh.max_brake_torque_n_m
        p_max_r = math.inf if p_max is None else p_max * rad
        sqrt = math.sqrt
        split = veh.differential.split_floats
        kp, ki = self.kp_per_s, self.ki_per_s2
        advance, out_rows = self.stepper.advance, self.coupling_rows
        dot = np.dot
        names_in = self.model.input_names
        idx_f = [names_in.index(f"f_{a}") for a in self.actuator_names]
        if idx_f != [8, 9, 10] or names_in[:8] != tuple(f"{k}_{c}" for k in ("zr", "vr") for c in CORNERS):
            raise ConfigError(f"{veh.source}: unexpected 7-DoF input order {names_in}")

        vx, vy, r = initial.vx_m_per_s, initial.vy_m_per_s, initial.r_rad_per_s
        x, y, psi = initial.x_m, initial.y_m, initial.psi_rad
        ax, ay = 0.0, initial.ay_m_per_s2
        speed0 = math.hypot(vx, vy)
        # driven wheels start at the slip that balances drag and rolling resistance
        resist = q_cd * speed0 * speed0 + crr * sum(static)
        k_drive = sum(kx[i] * static[i] for i in ((2, 3) if rear_driven else (0, 1)))
        drive_slip = 1.0 + resist / k_drive
        slip0 = (1.0, 1.0, drive_slip, drive_slip) if rear_driven else (drive_slip, drive_slip, 1.0, 1.0)
        omega = (vx / rad,) * 4
        down0 = q_cl * speed0 * speed0
        mp0 = m * ax * h + q_cd * speed0 * speed0 * h_cp - down0 * x_cp
        f0 = self.actuator_forces(down0, mp0, m * ay * h)
        q_dev = self.model.static_deflection(dict(zip(self.actuator_names, f0.tolist(), strict=True)))
        q_dev = q_dev - self.model.static_deflection()
        self.stepper.reset(np.concatenate([q_dev, np.zeros_like(q_dev)]))
        integ = 0.0
        distance = 0.0
        zr = [0.0] * 4
        vr = [0.0] * 4
        n_max = round(duration_s / dt) + 1
        rows: list[tuple[float, ...]] = []
        append = rows.append
        cos, sin, atan2 = math.cos, math.sin, math.atan2
        t = 0.0
        for k in range(n_max):
            t = k * dt
            delta, v_t, a_ff, done = driver.command(t, x, y, psi, vx, vy, r)
            if done:
                break
            speed2 = vx * vx + vy * vy
            speed = sqrt(speed2)
            down = q_cl * speed2
            drag = q_cd * speed2
            if check is not None and not k % 10:
                check(t, vx, vy, r, speed)
            # body loads -> actuator forces -> 7-DoF -> tyre loads
            mp = m * ax * h + drag * h_cp - down * x_cp
            mr = m * ay * h
            f1 = t00 * down + t01 * mp + t02 * mr
            f2 = t10 * down + t11 * mp + t12 * mr
            f3 = t20 * down + t21 * mp + t22 * mr
            if road is not None:
                zr, slope = road(distance)
                vr = [s * speed for s in slope]
            w = advance([*zr, *vr, f1, f2, f3])
            o0, o1, o2, o3, th_p, th_r = dot(out_rows, w).tolist()
            z0, z1, z2, z3 = s0 + o0, s1 + o1, s2 + o2, s3 + o3
            z0 = z0 if z0 > 0.0 else 0.0
            z1 = z1 if z1 > 0.0 else 0.0
            z2 = z2 if z2 > 0.0 else 0.0
            z3 = z3 if z3 > 0.0 else 0.0
            fz_sum = z0 + z1 + z2 + z3
            # speed controller -> wheel torques
            err = v_t - vx
            f_dem = m * (a_ff + kp * err + ki * integ) + drag + crr * fz_sum
            t_dem = f_dem * rad
            t_cap = p_max_r / (vx if vx > vmin else vmin)
            if t_cap > t_max:
                t_cap = t_max
            if t_dem >= 0.0:
                t_drive, t_brake = (t_dem if t_dem < t_cap else t_cap), 0.0
                saturated = t_dem >= t_cap
            else:
                t_drive, t_brake = 0.0, (-t_dem if -t_dem < tb_max else tb_max)
                saturated = -t_dem >= tb_max
            if not saturated or err * integ < 0.0:
                integ += err * dt
            # tyres (unrolled: fronts steered by delta, rears not)
            c_d, s_d = cos(delta), sin(delta)
            rxf, rxr = r * xf, r * xr
            vyf, vyr = vy + rxf, vy + rxr
            vxl, vxr_ = vx - r * yl_f, vx - r * yr_f
            vx0, vy0 = vxl * c_d + vyf * s_d, vyf * c_d - vxl * s_d
            vx1, vy1 = vxr_ * c_d + vyf * s_d, vyf * c_d - vxr_ * s_d
            vx2, vx3 = vx - r * yl_r, vx - r * yr_r
            av0 = vx0 if vx0 > vmin else (-vx0 if -vx0 > vmin else vmin)
            av1 = vx1 if vx1 > vmin else (-vx1 if -vx1 > vmin else vmin)
            av2 = vx2 if vx2 > vmin else (-vx2 if -vx2 > vmin else vmin)
            av3 = vx3 if vx3 > vmin else (-vx3 if -vx3 > vmin else vmin)
            a0, a1, a2, a3 = atan2(vy0, av0), atan2(vy1, av1), atan2(vyr, av2), atan2(vyr, av3)
            if k == 0:  # every wheel starts rolling at its own ground speed (+ the drive slip)
                omega = (
                    vx0 * slip0[0] / rad,
                    vx1 * slip0[1] / rad,
                    vx2 * slip0[2] / rad,
                    vx3 * slip0[3] / rad,
                )
            w0, w1, w2, w3 = omega
            k0 = (w0 * rad - vx0) / av0
            k1 = (w1 * rad - vx1) / av1
            k2 = (w2 * rad - vx2) / av2
            k3 = (w3 * rad - vx3) / av3
            fx0, fy0 = fn0(a0, k0, z0)
            fx1, fy1 = fn1(a1, k1, z1)
            fx2, fy2 = fn2(a2, k2, z2)
            fx3, fy3 = fn3(a3, k3, z3)
            fxb0, fyb0 = fx0 * c_d - fy0 * s_d, fx0 * s_d + fy0 * c_d
            fxb1, fyb1 = fx1 * c_d - fy1 * s_d, fx1 * s_d + fy1 * c_d
            sfx = fxb0 + fxb1 + fx2 + fx3
            sfy = fyb0 + fyb1 + fy2 + fy3
            mz = xf * (fyb0 + fyb1) + xr * (fy2 + fy3) - yl_f * fxb0 - yr_f * fxb1 - yl_r * fx2 - yr_r * fx3
            # wheel spin: linearly implicit update; the differential splits the drive torque
            j0 = jw + g * kx0 * z0 / av0
            j1 = jw + g * kx1 * z1 / av1
            j2 = jw + g * kx2 * z2 / av2
            j3 = jw + g * kx3 * z3 / av3
            tb0, tb1, tb2, tb3 = t_brake * bs_f, t_brake * bs_f, t_brake * bs_r, t_brake * bs_r
            half = 0.5 * t_drive
            if rear_driven:
                base_l = w2 + dt * (half - tb2 - rad * fx2) / j2
                base_r = w3 + dt * (half - tb3 - rad * fx3) / j3
                locking = 2.0 * (base_r - base_l) / (dt / j2 + dt / j3)
                t_l, t_r, locked = split(t_drive, locking)
                d0 = d1 = 0.0
                d2, d3 = t_l, t_r
            else:
                base_l = w0 + dt * (half - tb0 - rad * fx0) / j0
                base_r = w1 + dt * (half - tb1 - rad * fx1) / j1
                locking = 2.0 * (base_r - base_l) / (dt / j0 + dt / j1)
                t_l, t_r, locked = split(t_drive, locking)
                d0, d1 = t_l, t_r
                d2 = d3 = 0.0
            w0 += dt * (d0 - tb0 - rad * fx0) / j0
            w1 += dt * (d1 - tb1 - rad * fx1) / j1
            w2 += dt * (d2 - tb2 - rad * fx2) / j2
            w3 += dt * (d3 - tb3 - rad * fx3) / j3
            if t_brake > 0.0:  # a brake stops a wheel, it never spins it backwards
                w0, w1, w2, w3 = (
                    (w0 if w0 > 0.0 else 0.0),
                    (w1 if w1 > 0.0 else 0.0),
                    (w2 if w2 > 0.0 else 0.0),
                    (w3 if w3 > 0.0 else 0.0),
                )
            omega = (w0, w1, w2, w3)
            append(
                (
                    t,
                    x,
                    y,
                    psi,
                    vx,
                    vy,
                    r,
                    ax,
                    ay,
                    delta,
                    v_t,
                    t_drive,
                    t_brake,
                    t_l,
                    t_r,
                    1.0 if locked else 0.0,
                    down,
                    drag,
                    th_p,
                    th_r,
                    z0,
                    z1,
                    z2,
                    z3,
                    fx0,
                    fx1,
                    fx2,
                    fx3,
                    fy0,
                    fy1,
                    fy2,
                    fy3,
                    a0,
                    a1,
                    a2,
                    a3,
                    k0,
                    k1,
                    k2,
                    k3,
                    w0,
                    w1,
                    w2,
                    w3,
                    f1,
                    f2,
                    f3,
                    *zr,
                )
            )
            # planar motion (explicit Euler; body-frame CG accelerations feed the next step's loads)
            ax = (sfx - drag - crr * fz_sum) / m
            ay = sfy / m
            cpsi, spsi = cos(psi), sin(psi)
            x += dt * (vx * cpsi - vy * spsi)
            y += dt * (vx * spsi + vy * cpsi)
            distance += dt * speed
            psi += dt * r
            vx, vy = vx + dt * (ax + r * vy), vy + dt * (ay - r * vx)
            r += dt * mz / iz
        data = np.array(rows, dtype=float).T if rows else np.zeros((1 + sum(CHANNELS.values()), 0))
        channels: dict[str, np.ndarray] = {}
        row = 1
        for name, width in CHANNELS.items():
            channels[name] = data[row : row + width]
            row += width
        return TrackResult(
            t_s=data[0],
            channels=channels,
            actuator_names=self.actuator_names,
            static_loads_n=dict(self.static_loads_n),
            mass_kg=self.mass_kg,
            dt_s=dt,
            info={"distance_m": distance},
        )


__all__ = [
    "CHANNELS",
    "AeroConfig",
    "CoupledVehicle",
    "Driver",
    "InitialState",
    "TabulatedTire",
    "TrackResult",
    "VehicleConfig",
    "fast_force_fn",
    "load_vehicle",
    "peak_friction",
    "vehicle_from_mapping",
]
