"""Servo-hydraulic actuators of the seven-post rig (seed 002: four wheelpans, three aero/inertial actuators).

Wheelpans: a position loop closed through a second-order servo,
    x'' = wn^2 (x_c - x) + 2 zeta wn (k_ff v_c - x'),   wn = 2 pi f_bw,
so with velocity feed-forward (k_ff = 1) X/X_c = (wn^2 + 2 zeta wn s) / (s^2 + 2 zeta wn s + wn^2).
Aero actuators: a force loop, first order (F' = wc (F_c - F)) or second order like the wheelpans.
Each bank is discretised exactly for a zero-order-hold command (matrix exponential of the block
[[A, B], [0, 0]] dt, as ``scipy.signal.cont2discrete`` does), then the achieved rate is clamped to
the velocity (or force-rate) limit and the value to its range, so feedback shows what the hardware
achieved, not what was commanded. The wheelpans' range ends in a cushion (an end stop with a
hydraulic cushion, not a rigid one): within ``cushion`` of either end the rate towards it is held to
sqrt(2 a d) (d the distance left, a = rate_limit^2 / (2 cushion)) and to d / dt, so a pan arriving at
full speed stops at the end with a deceleration of at most about 2 a.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from rig.core.rigspec import AeroSpec, WheelpanSpec


def _discretise(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation: expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    phi = expm(block * dt_s)
    return phi[:n, :n], phi[:n, n:]


class ServoBank:
    """``count`` identical servo loops (order 1 or 2) stepped together at ``dt_s``.

    State per channel: value and rate. Inputs per channel: command and rate command; the rate
    command (feed-forward) is used only when ``feed_forward`` is true. ``value`` is clamped to
    [lo, hi] and ``rate`` to +-``rate_limit`` after each step; at a clamp the rate is zeroed. With a
    ``cushion`` > 0 the rate towards either end is bounded as in the module docstring first.
    The update runs on Python floats: for a handful of channels that is several times faster
    than small numpy operations, and it allocates nothing per step.
    """

    def __init__(
        self,
        *,
        count: int,
        dt_s: float,
        order: int,
        bandwidth_hz: float,
        damping: float,
        lo: float,
        hi: float,
        rate_limit: float,
        feed_forward: bool = False,
        cushion: float = 0.0,
    ) -> None:
        wn = 2 * np.pi * bandwidth_hz
        if order == 1:
            a = np.array([[-wn, 0.0], [0.0, 0.0]])
            b = np.array([[wn, 0.0], [0.0, 0.0]])
        else:
            kff = 1.0 if feed_forward else 0.0
            a = np.array([[0.0, 1.0], [-(wn**2), -2 * damping * wn]])
            b = np.array([[0.0, 0.0], [wn**2, 2 * damping * wn * kff]])
        self.order = order
        self.wn = wn
        self.ad, self.bd = _discretise(a, b, dt_s)
        self._coef = [float(c) for c in (*self.ad.ravel(), *self.bd.ravel())]
        self.dt_s = dt_s
        self.lo, self.hi, self.rate_limit = lo, hi, rate_limit
        self.cushion = cushion
        self.cushion_decel = rate_limit**2 / (2 * cushion) if cushion > 0 else 0.0
        self.count = count
        self.value = [0.0] * count
        self.rate = [0.0] * count

    def reset(self, value: float = 0.0) -> None:
        self.value = [float(value)] * self.count
        self.rate = [0.0] * self.count

    def step(self, command, rate_command) -> None:
        """Advance one step with the commands (sequences of ``count`` floats) held over it (ZOH)."""
        a00, a01, a10, a11, b00, b01, b10, b11 = self._coef
        lo, hi, vmax, dt, first = self.lo, self.hi, self.rate_limit, self.dt_s, self.order == 1
        value, rate = self.value, self.rate
        for i in range(self.count):
            x, v, c, rc = value[i], rate[i], float(command[i]), float(rate_command[i])
            x_new = a00 * x + a01 * v + b00 * c + b01 * rc
            v_new = (x_new - x) / dt if first else a10 * x + a11 * v + b10 * c + b11 * rc
            if v_new > vmax or v_new < -vmax:
                v_new = vmax if v_new > 0 else -vmax
                if first:
                    x_new = x + v_new * dt
            if self.cushion_decel and (x_new > hi - self.cushion or x_new < lo + self.cushion):
                x_new, v_new = self._cushioned(x, v_new)
            if x_new > hi or x_new < lo:
                x_new = hi if x_new > hi else lo
                v_new = 0.0
            value[i] = x_new
            rate[i] = v_new


    def _cushioned(self, x: float, v: float) -> tuple[float, float]:
        """One step from ``x`` at the rate ``v``, bounded by the cushion towards the end it heads for."""
        room = (self.hi - x) if v > 0 else (x - self.lo)
        room = max(room, 0.0)
        bound = min((2 * self.cushion_decel * room) ** 0.5, room / self.dt_s)
        if abs(v) > bound:
            v = bound if v > 0 else -bound
        return x + v * self.dt_s, v


def wheelpan_bank(spec: WheelpanSpec, *, dt_s: float) -> ServoBank:
    """The four wheelpan position loops (fl fr rl rr): the stroke, then the cushion beyond it."""
    return ServoBank(
        count=4,
        dt_s=dt_s,
        order=2,
        bandwidth_hz=spec.bandwidth_hz,
        damping=spec.damping,
        lo=-spec.stroke_m - spec.cushion_m,
        hi=spec.stroke_m + spec.cushion_m,
        rate_limit=spec.velocity_m_per_s,
        feed_forward=spec.feed_forward,
        cushion=spec.cushion_m,
    )


def aero_bank(spec: AeroSpec, *, count: int, dt_s: float) -> ServoBank:
    """The aero/inertial force loops (front, rear left, rear right)."""
    return ServoBank(
        count=count,
        dt_s=dt_s,
        order=spec.order,
        bandwidth_hz=spec.bandwidth_hz,
        damping=spec.damping,
        lo=spec.force_min_n,
        hi=spec.force_max_n,
        rate_limit=spec.rate_n_per_s,
    )
