"""Equations of motion of the real car, written per body by Newton's laws (z up, x forward, y left;
SI; displacements from the static equilibrium under gravity).

Kinds: ``full7`` (body heave ``z``, pitch ``th`` (nose up), roll ``ph`` (left up) and four wheels, seed
002 Appendix B; with chassis torsion the roll splits into a front ``ph_f`` and a rear ``ph_r`` body half),
``half`` (one side of a left-right symmetric car on two wheelpans: half the sprung mass and pitch
inertia, ``z``, ``th``, a front and a rear wheel; the lab rig's half car) and ``quarter`` (one corner's
static share of the sprung mass, ``z``, over one wheel).

Kinematics. A body point ``(x, y)`` rises by ``z + x th + y ph(x)``; with torsion the roll varies
linearly between the axles, ``ph(x) = ph_r + w(x) (ph_f - ph_r)``, ``w = clip((x + b) / L, 0, 1)``.
Wheel travel at corner ``c`` (compression positive) ``w_c = z_c - z_body(c)`` (rigid wheels: the
wheelpan ``r_c`` instead of ``z_c``); damper travel ``s_c = MR w_c``; tyre compression
``d_c = r_c - z_c``.

Forces. Suspension force ``P_c`` (compression positive: pushes the body up at the corner and the wheel
down), referred to the wheel: spring ``k MR^2 w``, damper ``MR D(MR w')`` (:func:`damper_force`),
friction and bump stop at the damper times MR, the anti-roll bar ``K_roll / t^2 (w_l - w_r)`` (+ on the
left, - on the right corner), the heave spring ``k_h (w_l + w_r) / 4`` on each corner (its force
``k_h (w_l + w_r) / 2`` shared). Tyre force on the wheel ``T_c = k_t d + c_t d'`` (unilateral when the
axle's tyres lift: :func:`tyre_force`). Aero actuator ``a`` pushes the body down at its point with
``F_a (1 - s h)`` (ride-height sensitivity ``s`` of its axle, ``h`` the axle's centre-line ride height
above the mean of its wheelpans).

Newton, per body (``F_a`` down positive, ``Q`` an external generalised force of the drop and hammer
tests)::

    body heave   m z''    = sum_c P_c - sum_a F_a                        + Q_z
    body pitch   I_p th'' = sum_c x_c P_c - sum_a x_a F_a                + Q_th
    body roll    I_r ph'' = sum_c y_c P_c - sum_a y_a F_a                + Q_ph
      (torsion:  I_f ph_f'' = sum w(x) y P - ... - k_t (ph_f - ph_r) - c_t (ph_f' - ph_r'),
                 I_r ph_r'' = sum (1 - w(x)) y P - ... + k_t (ph_f - ph_r) + c_t (...),
                 I_f = I_r_total b / L, I_r = I_r_total a / L)
    wheel c      m_u z_c''  = T_c - P_c                                  + Q_c

The linear part is assembled once into ``x' = A x + B u`` (``x = [q, q']``, ``u = [r, r', F_a, Q]``) by
evaluating these equations' maps; the non-linear forces (damper law beyond its linear coefficient,
friction, bump stop, tyre lift-off, aero sensitivity) are added at every evaluation
(:meth:`Model.nonlinear_forces`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from truthsim.car import CarTruth

G0 = 9.80665
FRICTION_EPS = 0.002
"""Regularisation velocity of the Coulomb friction law ``F v / sqrt(v^2 + eps^2)`` (m/s at the damper)."""
KINDS = ("full7", "half", "quarter")


def damper_force(
    v: np.ndarray, bump: np.ndarray, rebound: np.ndarray, knee: np.ndarray, ratio: np.ndarray
) -> np.ndarray:
    """Damper force at the damper (N, compression positive) at velocity ``v`` (m/s, compression
    positive): ``c v`` below the knee, ``sgn(v) c (knee + ratio (|v| - knee))`` above it, i.e.
    ``sgn(v) c (min(|v|, knee) + ratio max(|v| - knee, 0))``; ``c = bump`` for ``v > 0`` else
    ``rebound``."""
    c = np.where(v > 0.0, bump, rebound)
    speed = np.abs(v)
    return np.sign(v) * c * (np.minimum(speed, knee) + ratio * np.maximum(speed - knee, 0.0))


def friction_force(v: np.ndarray, force_n: np.ndarray) -> np.ndarray:
    """Coulomb friction opposing the damper's motion (N, compression positive), regularised by
    :data:`FRICTION_EPS`: ``F v / sqrt(v^2 + eps^2)``."""
    return force_n * v / np.sqrt(v * v + FRICTION_EPS**2)


def tyre_force(
    static_n: np.ndarray, k: np.ndarray, c: np.ndarray, d: np.ndarray, dd: np.ndarray
) -> np.ndarray:
    """Unilateral tyre contact force (N, total, upward on the wheel) at compression ``d`` from static
    (m) and rate ``dd``: zero once the tyre is no longer compressed (``static + k d <= 0``), never
    negative (a tyre cannot pull)."""
    spring = static_n + k * d
    return np.maximum(spring + c * dd, 0.0) * (spring > 0.0)


@dataclass(frozen=True)
class Layout:
    """Input layout of one simulation: corners, aero actuators and whether external generalised forces
    (drop and hammer tests) are applied."""

    n_corners: int
    n_aero: int
    external: bool

    def slices(self, n_q: int) -> dict[str, slice]:
        c, a = self.n_corners, self.n_aero
        out = {"r": slice(0, c), "rd": slice(c, 2 * c), "fa": slice(2 * c, 2 * c + a)}
        if self.external:
            out["q"] = slice(2 * c + a, 2 * c + a + n_q)
        return out


def _column(values: list[float]) -> np.ndarray:
    """Per-corner values as a column (corners, 1), broadcast over a batch."""
    return np.array(values, float)[:, None]


class Model:
    """The real car of one kind (module docstring): DoFs, the kinematic and Newton maps, the static
    equilibrium and the right-hand side ``x' = A x + B u + N(x, u)``."""

    def __init__(self, car: CarTruth, kind: str = "full7", *, corner: str = "fl"):
        if kind not in KINDS:
            raise ValueError(f"model kind {kind!r}: expected one of {', '.join(KINDS)}")
        self.car, self.kind = car, kind
        self.corners = {"full7": ("fl", "fr", "rl", "rr"), "half": ("fl", "rl"), "quarter": (corner,)}[kind]
        self.rigid = car.front.rigid_wheel
        torsion = kind == "full7" and car.torsion_n_m_per_rad is not None
        body = {
            "full7": ("z", "th", "ph_f", "ph_r") if torsion else ("z", "th", "ph"),
            "half": ("z", "th"),
            "quarter": ("z",),
        }[kind]
        wheels = () if self.rigid else tuple(f"z_{c}" for c in self.corners)
        self.dofs = body + wheels
        self.torsion = torsion
        self.n_q = len(self.dofs)
        self.index = {d: i for i, d in enumerate(self.dofs)}
        self.actuators = car.actuators if kind == "full7" else ()
        self._masses()
        self._maps()

    # ---- bodies -------------------------------------------------------------------------------------

    def _masses(self) -> None:
        car, m = self.car, np.zeros(self.n_q)
        if self.kind == "full7":
            m[0], m[1] = car.sprung_kg, car.pitch_kg_m2
            if self.torsion:
                share = car.b_m / (car.a_m + car.b_m)
                m[2], m[3] = share * car.roll_kg_m2, (1.0 - share) * car.roll_kg_m2
            else:
                m[2] = car.roll_kg_m2
        elif self.kind == "half":
            m[0], m[1] = car.sprung_kg / 2, car.pitch_kg_m2 / 2
        else:
            m[0] = self.quarter_mass()
        for c in self.corners if not self.rigid else ():
            m[self.index[f"z_{c}"]] = car.axle(c).unsprung_kg
        self.mass = m

    def quarter_mass(self) -> float:
        """The quarter car's sprung mass: the file's (quarter-only car) or the corner's static share."""
        car = self.car
        if car.quarter_only:
            return car.sprung_kg
        c = self.corners[0]
        share = (car.b_m if c[0] == "f" else car.a_m) / (car.a_m + car.b_m) / 2
        return car.sprung_kg * share

    def point(self, x: float, y: float) -> np.ndarray:
        """Row over q: the rise of the body point (x, y) (module docstring kinematics). By virtual work
        (``dW = F dz_point``) it is also the generalised force of a unit upward force there, i.e. the
        right-hand sides of the body's Newton equations: heave 1, pitch moment ``x``, roll moment ``y``
        (with torsion shared ``w(x)`` to the front half and ``1 - w`` to the rear)."""
        row = np.zeros(self.n_q)
        row[0] = 1.0
        if self.kind == "quarter":
            return row
        row[1] = x
        if self.kind == "full7":
            if self.torsion:
                w = self.twist_weight(x)
                row[2], row[3] = y * w, y * (1.0 - w)
            else:
                row[2] = y
        return row

    def twist_weight(self, x: float) -> float:
        car = self.car
        return min(max((x + car.b_m) / (car.a_m + car.b_m), 0.0), 1.0)

    def corner_point(self, c: str) -> tuple[float, float]:
        if self.kind == "quarter":
            return 0.0, 0.0
        x, y = self.car.corner_point(c)
        return (x, 0.0) if self.kind == "half" else (x, y)

    # ---- maps ---------------------------------------------------------------------------------------

    def _maps(self) -> None:
        nq, nc = self.n_q, len(self.corners)
        car = self.car
        self.W = np.zeros((nc, nq))  # wheel travel w = W q + Wr r
        self.Wr = np.zeros((nc, nc))
        self.Tq = np.zeros((nc, nq))  # tyre compression d = Tq q + r
        self.EP = np.zeros((nq, nc))  # Newton: generalised force of the corner forces P
        self.ET = np.zeros((nq, nc))  # ... of the tyre forces T
        for i, c in enumerate(self.corners):
            x, y = self.corner_point(c)
            self.W[i] -= self.point(x, y)
            self.EP[:, i] += self.point(x, y)
            if self.rigid:
                self.Wr[i, i] = 1.0
            else:
                j = self.index[f"z_{c}"]
                self.W[i, j] += 1.0
                self.EP[j, i] -= 1.0
                self.ET[j, i] += 1.0
                self.Tq[i, j] = -1.0
        self.EA = (
            np.stack([-self.point(x, y) for _, x, y in self.actuators], axis=1)
            if self.actuators
            else np.zeros((nq, 0))
        )
        # corner-force laws: P = Kc w + Cc w' (linear part) at the wheel
        kc, cc = np.zeros((nc, nc)), np.zeros((nc, nc))
        for i, c in enumerate(self.corners):
            ax = car.axle(c)
            kc[i, i] += ax.spring_n_per_m * ax.motion_ratio**2
            cc[i, i] += 0.5 * (ax.damper_bump_n_s_per_m + ax.damper_rebound_n_s_per_m) * ax.motion_ratio**2
            # the heave spring: k_h / 4 on each corner of a full axle; a half or quarter car holds one
            # corner with both wheels' travels equal, k_h / 2
            kc[i, i] += ax.heave_n_per_m * (0.25 if self.kind == "full7" else 0.5)
        if self.kind == "full7":
            for left, right in (("fl", "fr"), ("rl", "rr")):
                i, j = self.corners.index(left), self.corners.index(right)
                ax = car.axle(left)
                kc[i, j] += ax.heave_n_per_m / 4
                kc[j, i] += ax.heave_n_per_m / 4
                if ax.arb_n_m_per_rad:
                    bar = ax.arb_n_m_per_rad / ax.track_m**2
                    kc[i, i] += bar
                    kc[j, j] += bar
                    kc[i, j] -= bar
                    kc[j, i] -= bar
        self.Kc, self.Cc = kc, cc
        self.kt = np.array([car.axle(c).tyre_k_n_per_m or 0.0 for c in self.corners])
        self.ct = np.array([car.axle(c).tyre_c_n_s_per_m for c in self.corners])
        # internal torques of the torsion spring on (ph_f, ph_r)
        self.Ktw, self.Ctw = np.zeros((nq, nq)), np.zeros((nq, nq))
        if self.torsion:
            k, cdamp = car.torsion_n_m_per_rad, car.torsion_c_n_m_s_per_rad
            pair = np.array([[1.0, -1.0], [-1.0, 1.0]])
            self.Ktw[2:4, 2:4] = -k * pair
            self.Ctw[2:4, 2:4] = -cdamp * pair
        self._laws()

    def _laws(self) -> None:
        car = self.car
        ax = [car.axle(c) for c in self.corners]
        self.mr = _column([a.motion_ratio for a in ax])
        self.c_bump = _column([a.damper_bump_n_s_per_m for a in ax])
        self.c_rebound = _column([a.damper_rebound_n_s_per_m for a in ax])
        self.c_lin = 0.5 * (self.c_bump + self.c_rebound)
        self.knee = _column([a.damper_knee_m_per_s for a in ax])
        self.ratio = _column([a.damper_high_ratio for a in ax])
        self.friction = _column([a.friction_n for a in ax])
        self.gap = _column([a.bump_gap_m for a in ax])
        self.bump_rate = _column([a.bump_rate_n_per_m for a in ax])
        self.lifts = np.array([a.tyre_lifts for a in ax]) & (not self.rigid)
        self.aero_rows, self.aero_s, self.aero_e = [], [], []
        for _, x, _y in self.actuators:
            axle = "front" if x > 0 else "rear"
            xa = car.a_m if axle == "front" else -car.b_m
            self.aero_rows.append(self.point(xa, 0.0))
            self.aero_s.append(car.axle(axle).aero_per_m)
            e = np.array([1.0 if c[0] == axle[0] else 0.0 for c in self.corners])
            self.aero_e.append(e / max(e.sum(), 1.0))

    # ---- static equilibrium -------------------------------------------------------------------------

    def stiffness(self) -> np.ndarray:
        """Linear stiffness over q (``M q'' = -K q + ...``)."""
        return -(self.EP @ self.Kc @ self.W + self.ET @ np.diag(self.kt) @ self.Tq + self.Ktw)

    def gravity(self) -> np.ndarray:
        """Generalised gravity force from the unloaded state (N, N m)."""
        g = -self.mass[0] * G0 * self.point(0.0, 0.0)
        for c in self.corners if not self.rigid else ():
            j = self.index[f"z_{c}"]
            g[j] -= self.mass[j] * G0
        return g

    def static_loads(self, aero_n: dict[str, float] | None = None) -> np.ndarray:
        """Static contact loads per corner (N) of the linear car under gravity (and a static aero load,
        actuator -> N downforce): the tyre forces, or the suspension forces of rigid wheels."""
        f = self.gravity()
        for i, (name, _x, _y) in enumerate(self.actuators):
            f = f + self.EA[:, i] * (aero_n or {}).get(name, 0.0)
        q = np.linalg.solve(self.stiffness(), f)
        if self.rigid:
            return self.Kc @ (self.W @ q)
        return self.kt * (self.Tq @ q)

    # ---- state space --------------------------------------------------------------------------------

    def matrices(self, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` of the linear part, ``x = [q, q']``, ``u`` as :meth:`Layout.slices`."""
        nq = self.n_q
        minv = 1.0 / self.mass[:, None]
        sl = layout.slices(nq)
        a = np.zeros((2 * nq, 2 * nq))
        a[:nq, nq:] = np.eye(nq)
        a[nq:, :nq] = minv * (self.EP @ self.Kc @ self.W + self.ET @ np.diag(self.kt) @ self.Tq + self.Ktw)
        a[nq:, nq:] = minv * (self.EP @ self.Cc @ self.W + self.ET @ np.diag(self.ct) @ self.Tq + self.Ctw)
        n_u = max(s.stop for s in sl.values())
        b = np.zeros((2 * nq, n_u))
        b[nq:, sl["r"]] = minv * (self.EP @ self.Kc @ self.Wr + self.ET @ np.diag(self.kt))
        b[nq:, sl["rd"]] = minv * (self.EP @ self.Cc @ self.Wr + self.ET @ np.diag(self.ct))
        b[nq:, sl["fa"]] = minv * self.EA
        if "q" in sl:
            b[nq:, sl["q"]] = minv * np.eye(nq)
        return a, b

    def nonlinear_forces(
        self, layout: Layout, static: np.ndarray, lifts: np.ndarray
    ) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None:
        """The generalised non-linear forces as a function ``(q, qd, u) -> (n_q, N)`` of positions and
        velocities (n_q, N) and inputs (n_u, N), everything the linear part leaves out (module
        docstring), for one layout, the static loads and the corners whose tyres are unilateral
        (``lifts``); None when there are none. The per-corner laws, index sets and sub-matrices are
        prepared once here: the integrator calls the function at every stage."""
        sl = layout.slices(self.n_q)
        r_sl, rd_sl, fa_sl = sl["r"], sl["rd"], sl["fa"]
        terms: list[Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]] = []
        nonlinear_corner = (
            (self.c_bump != self.c_rebound)
            | np.isfinite(self.knee)
            | (self.friction > 0)
            | (self.bump_rate > 0)
        )[:, 0]
        if nonlinear_corner.any():
            i = np.flatnonzero(nonlinear_corner)
            w_q, w_r, mr = self.W[i], self.Wr[i][:, i] if self.rigid else None, self.mr[i]
            gen_map = self.EP[:, i] * mr[:, 0]
            cb, cr, c_lin, knee, ratio = (
                self.c_bump[i],
                self.c_rebound[i],
                self.c_lin[i],
                self.knee[i],
                self.ratio[i],
            )
            damper = bool(np.any(cb != cr) or np.any(np.isfinite(knee)))
            fric = self.friction[i] if np.any(self.friction[i] > 0) else None
            bump = (self.bump_rate[i], self.gap[i]) if np.any(self.bump_rate[i] > 0) else None
            road = i if self.rigid else None

            def corner(q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
                w, wd = w_q @ q, w_q @ qd
                if road is not None:
                    w = w + w_r @ u[r_sl][road]
                    wd = wd + w_r @ u[rd_sl][road]
                v = mr * wd
                extra = damper_force(v, cb, cr, knee, ratio) - c_lin * v if damper else 0.0 * v
                if fric is not None:
                    extra = extra + friction_force(v, fric)
                if bump is not None:
                    extra = extra + bump[0] * np.maximum(mr * w - bump[1], 0.0)
                return gen_map @ extra

            terms.append(corner)
        if np.any(lifts) and not self.rigid:
            i = np.flatnonzero(lifts)
            t_q, gen_t = self.Tq[i], self.ET[:, i]
            k, c, f0 = self.kt[i, None], self.ct[i, None], static[i, None]
            r_i = np.arange(r_sl.start, r_sl.stop)[i]
            rd_i = np.arange(rd_sl.start, rd_sl.stop)[i]

            def tyres(q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
                d, dd = t_q @ q + u[r_i], t_q @ qd + u[rd_i]
                return gen_t @ (tyre_force(f0, k, c, d, dd) - f0 - k * d - c * dd)

            terms.append(tyres)
        sens = np.array(self.aero_s)
        if layout.n_aero and np.any(sens != 0):
            a = np.flatnonzero(sens)
            rows, e = np.stack(self.aero_rows)[a], np.stack(self.aero_e)[a]
            gen_a = self.EA[:, a] * -sens[a]
            fa_i = np.arange(fa_sl.start, fa_sl.stop)[a]

            def aero(q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
                h = rows @ q - e @ u[r_sl]
                return gen_a @ (u[fa_i] * h)

            terms.append(aero)
        if not terms:
            return None
        if len(terms) == 1:
            return terms[0]
        return lambda q, qd, u: sum(term(q, qd, u) for term in terms)

    # ---- outputs ------------------------------------------------------------------------------------

    def tyre_loads(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        u: np.ndarray,
        layout: Layout,
        static: np.ndarray,
        lifts: np.ndarray,
    ) -> np.ndarray:
        """Total contact loads (n_c, N) in N: static + dynamic tyre force (clipped where the tyre lifts),
        or static + dynamic suspension force for rigid wheels."""
        sl = layout.slices(self.n_q)
        r, rd = u[sl["r"]], u[sl["rd"]]
        if self.rigid:
            w, wd = self.W @ q + self.Wr @ r, self.W @ qd + self.Wr @ rd
            s, v = self.mr * w, self.mr * wd
            f = self.Kc @ w + self.mr * (
                damper_force(v, self.c_bump, self.c_rebound, self.knee, self.ratio)
                + friction_force(v, self.friction)
                + self.bump_rate * np.maximum(s - self.gap, 0.0)
            )
            return static[:, None] + f
        d, dd = self.Tq @ q + r, self.Tq @ qd + rd
        k, c, f0 = self.kt[:, None], self.ct[:, None], static[:, None]
        linear = f0 + k * d + c * dd
        return np.where(lifts[:, None], tyre_force(f0, k, c, d, dd), linear)


def natural_frequencies_hz(model: Model) -> np.ndarray:
    """Undamped natural frequencies of the linear car (Hz, ascending): ``eig(M^-1 K)``."""
    lam = np.linalg.eigvals(model.stiffness() / model.mass[:, None])
    return np.sort(np.sqrt(np.abs(lam.real))) / (2 * math.pi)
