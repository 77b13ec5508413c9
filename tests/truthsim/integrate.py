"""Fixed-step classical Runge-Kutta (RK4) integration of :class:`truthsim.model.Model`, batched.

``x' = f(x, t) = A x + B u(t) + [0; M^-1 N(x, u(t))]`` with ``x = [q, q']`` (:meth:`Model.matrices`,
:meth:`Model.nonlinear_forces`). One step of length ``h`` (Kutta 1901)::

    k1 = f(x_n, t_n),             k2 = f(x_n + h k1 / 2, t_n + h / 2),
    k3 = f(x_n + h k2 / 2, t_n + h / 2),   k4 = f(x_n + h k3, t_n + h),
    x_{n+1} = x_n + h (k1 + 2 k2 + 2 k3 + k4) / 6.

The inputs are given on the half-step grid ``t_j = j h / 2`` (shape ``(2 n + 1, n_u, batch)``), so every
stage reads an exact input sample. Several sessions of one car run as the columns of one batch (same
grid, one matrix product per stage for all). Local error O(h^5) for smooth forces; at the kinks of the
non-linear laws (bump stop contact, lift-off) O(h^2) per crossing; :func:`simulate`'s ``h`` is checked
by halving it (tests/test_truthsim.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from truthsim.model import Layout, Model


@dataclass(frozen=True)
class Trajectory:
    """States ``x`` (steps + 1, 2 n_q, batch) at ``t = k h``, their derivatives ``xd`` (same shape), the
    inputs ``u`` at the same instants (steps + 1, n_u, batch), their layout and the corners whose tyre
    contact was unilateral."""

    h_s: float
    x: np.ndarray
    xd: np.ndarray
    u: np.ndarray
    layout: Layout
    lifts: np.ndarray


def simulate(
    model: Model,
    u_half: np.ndarray,
    layout: Layout,
    *,
    h_s: float,
    x0: np.ndarray | None = None,
    unilateral: np.ndarray | None = None,
) -> Trajectory:
    """Integrate from ``x0`` (2 n_q, batch; default the static equilibrium, zeros) over the inputs
    ``u_half`` on the half-step grid (module docstring). ``unilateral``: corners whose tyre contact is
    unilateral in this run besides those whose tyres lift off (a drop onto the wheels)."""
    n_half, _, batch = u_half.shape
    if n_half % 2 != 1:
        raise ValueError(f"inputs on the half-step grid need an odd sample count, got {n_half}")
    n = (n_half - 1) // 2
    nq = model.n_q
    a, b = model.matrices(layout)
    lifts = model.lifts | (unilateral if unilateral is not None else np.zeros_like(model.lifts))
    nonlinear = model.nonlinear_forces(layout, model.static_loads(), lifts)
    minv = 1.0 / model.mass[:, None]

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        dx = a @ x + b @ u
        if nonlinear is not None:
            dx[nq:] += minv * nonlinear(x[:nq], x[nq:], u)
        return dx

    x = np.zeros((2 * nq, batch)) if x0 is None else np.array(x0, float)
    out = np.empty((n + 1, 2 * nq, batch))
    out[0] = x
    half = 0.5 * h_s
    sixth = h_s / 6.0
    for i in range(n):
        j = 2 * i
        k1 = f(x, u_half[j])
        k2 = f(x + half * k1, u_half[j + 1])
        k3 = f(x + half * k2, u_half[j + 1])
        k4 = f(x + h_s * k3, u_half[j + 2])
        x = x + sixth * (k1 + 2.0 * (k2 + k3) + k4)
        out[i + 1] = x
    u = u_half[::2]
    # derivatives at every step, vectorised over steps and batch (for the accelerometers)
    xs = out.transpose(1, 0, 2).reshape(2 * nq, -1)
    us = u.transpose(1, 0, 2).reshape(u.shape[1], -1)
    xd = a @ xs + b @ us
    if nonlinear is not None:
        xd[nq:] += minv * nonlinear(xs[:nq], xs[nq:], us)
    xd = xd.reshape(2 * nq, n + 1, batch).transpose(1, 0, 2)
    return Trajectory(h_s, out, xd, u, layout, lifts)
