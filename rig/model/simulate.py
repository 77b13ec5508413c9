"""Time-domain simulation: exact first-order-hold discretisation, the real-time :class:`Stepper`, and
:func:`simulate` for whole input records.

Linear part, inputs linear between samples (first-order hold, as ``scipy.signal.lsim`` with ``interp=True``):
with ``u(t_k + s) = u_k + (s/dt)(u_{k+1} - u_k)``,

    x_{k+1} = Ad x_k + Phi0 u_k + Phi1 (u_{k+1} - u_k),
    Ad = e^{A dt},  Phi0 = int_0^dt e^{A(dt-s)} ds B,  Phi1 = int_0^dt e^{A(dt-s)} (s/dt) ds B,

and all three are blocks of one exponential (``tau = t/dt``, z = [x, u, du]: x' = A dt x + B dt u, u' = du):

    expm([[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]) = [[Ad, Phi0, Phi1], [0, I, I], [0, 0, I]].

Non-linear elements: their forces ``f`` enter as one more input through ``B_f``; the linear part stays exact
and ``f`` is extrapolated linearly from the last two steps (exponential Adams-Bashforth 2, second order):

    x_{k+1} = Ad x_k + ... + Psi0 f_k + Psi1 (f_k - f_{k-1})   (Psi0, Psi1 as Phi0, Phi1 with B_f).

One force evaluation per step; ``tests/test_model_simulate.py`` checks it against a fine-tolerance
``solve_ivp`` reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from rig.errors import ConfigError
from rig.model.elements import ConnectionElement
from rig.model.model import Model
from rig.model.statespace import StateSpace


def discretise_foh(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Ad, Phi0, Phi1)`` of the first-order-hold discretisation (module docstring)."""
    n, m = b.shape
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = a * dt_s
    big[:n, n : n + m] = b * dt_s
    big[n : n + m, n + m :] = np.eye(m)
    e = scipy.linalg.expm(big)
    return e[:n, :n], e[:n, n : n + m], e[:n, n + m :]


def _initial_state(nx: int, x0: np.ndarray | None) -> np.ndarray:
    """``x0`` checked to have ``nx`` states (None: zeros)."""
    if x0 is None:
        return np.zeros(nx)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (nx,):
        raise ConfigError(f"x0: expected shape ({nx},), got {x0.shape}")
    return x0


def _check_dt(dt_s: float) -> float:
    if not (dt_s > 0 and np.isfinite(dt_s)):
        raise ConfigError(f"dt_s: must be a finite number > 0, got {dt_s!r}")
    return float(dt_s)


class _Nonlinear:
    """Matrices of the non-linear elements: forces f -> generalised forces (n x nf) and -> outputs."""

    def __init__(self, model: Model):
        n = model.n_dof
        self.connection = [e for e in model.nonlinear if isinstance(e, ConnectionElement)]
        self.generic = [e for e in model.nonlinear if not isinstance(e, ConnectionElement)]
        nc = len(self.connection)
        self.nf = nc + n * len(self.generic)
        gen = np.zeros((n, self.nf))
        m = len(model.input_names)
        self.delta_rows = np.zeros((2 * nc, 2 * n + m))  # [delta; delta_d] = rows @ [q, qd, u]
        for i, e in enumerate(self.connection):
            d, ez, ev = e.connection
            gen[:, i] = -d
            self.delta_rows[i, :n], self.delta_rows[i, 2 * n :] = d, -ez
            self.delta_rows[nc + i, n : 2 * n], self.delta_rows[nc + i, 2 * n :] = d, -ev
        for j in range(len(self.generic)):
            gen[:, nc + j * n : nc + (j + 1) * n] = np.eye(n)
        self.gen = gen
        self.b = np.vstack([np.zeros((n, self.nf)), np.linalg.solve(model.M, gen)])
        self.d = model.Oa @ np.linalg.solve(model.M, gen)
        for i, e in enumerate(self.connection):
            if e.name in model.contact_outputs:
                self.d[model.contact_outputs[e.name], i] += 1.0
        self.laws = [e.law for e in self.connection]


class Stepper:
    """Advance a model one sample at a time: the object the real-time car daemon calls every ``dt_s``.

    ``step(u_k)`` takes the inputs at sample k (1-D, ``model.input_names`` order) and returns the outputs at
    sample k (``model.output_names`` order): it first advances the state from k-1 to k (first-order hold
    between ``u_{k-1}`` and ``u_k``, exactly as ``scipy.signal.lsim``), then evaluates the outputs. The first
    call returns the outputs of the initial state. All work is done in preallocated buffers; pass ``out=`` to
    avoid even the result allocation.
    """

    def __init__(self, model: Model, dt_s: float):
        self.model, self.dt_s = model, _check_dt(dt_s)
        ss = model.state_space()
        self.nx, self.m = ss.A.shape[0], ss.B.shape[1]
        self.nl = _Nonlinear(model)
        nf, nx, m = self.nl.nf, self.nx, self.m
        b_all = np.hstack([ss.B, self.nl.b])
        ad, phi0, phi1 = discretise_foh(ss.A, b_all, self.dt_s)
        self.ad, self.phi0, self.phi1 = ad, phi0, phi1
        # Work vector w = [x, u_k, f_(k-1), u_(k-1), f_(k-2)] once u_k is written; x_k = transition @ w
        # uses the inputs u_(k-1) -> u_k (FOH) and the forces f_(k-2), f_(k-1) (Adams-Bashforth 2).
        pu0, pu1 = phi0[:, :m], phi1[:, :m]
        pf0, pf1 = phi0[:, m:], phi1[:, m:]
        transition = np.hstack([ad, pu1, pf0 + pf1, pu0 - pu1, -pf1])
        # One product gives both x_k and the connection deltas at (x_k, u_k):
        # delta = Dx x_k + Du u_k = (Dx T) w + Du w[u].
        nc = len(self.nl.connection)
        fused_delta = self.nl.delta_rows[:, :nx] @ transition
        fused_delta[:, nx : nx + m] += self.nl.delta_rows[:, nx:]
        self._fused = np.vstack([transition, fused_delta])
        self._outputs = np.hstack([ss.C, ss.D, self.nl.d])
        self._w = np.zeros(nx + 2 * (m + nf))
        self._buf = np.zeros(nx + 2 * nc)
        w, buf = self._w, self._buf
        self._w_x, self._w_u, self._w_xu, self._w_xuf = w[:nx], w[nx : nx + m], w[: nx + m], w[: nx + m + nf]
        self._w_f, self._w_up, self._w_fp = (
            w[nx + m : nx + m + nf],
            w[nx + m + nf : nx + 2 * m + nf],
            w[nx + 2 * m + nf :],
        )
        self._w_fc = w[nx + m : nx + m + nc]
        self._buf_x, self._buf_d = buf[:nx], buf[nx:]
        self._w_shift_src, self._w_shift_dst = w[nx : nx + m + nf], w[nx + m + nf :]
        self._law_args = [(law, i, nc + i) for i, law in enumerate(self.nl.laws)]
        self._nc, self._has_nl, self._has_generic = nc, nf > 0, bool(self.nl.generic)
        self._k = [0]  # sample counter, shared with the advance closure
        self._advance = self._make_advance()
        self.reset()

    @property
    def output_names(self) -> tuple[str, ...]:
        return self.model.output_names

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.model.input_names

    @property
    def x(self) -> np.ndarray:
        """The current state ``[q, q']`` (a copy)."""
        return self._w[: self.nx].copy()

    @property
    def t_s(self) -> float:
        """Time of the last returned sample (s)."""
        return (self._k[0] - 1) * self.dt_s

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Back to the initial state ``x0`` (default: static equilibrium, zeros) at t = 0."""
        self._w[:] = 0.0
        self._w[: self.nx] = _initial_state(self.nx, x0)
        self._k[0] = 0

    def step(self, u: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Inputs at this sample -> outputs at this sample (see class docstring)."""
        self._advance(u)
        if out is None:
            return self._outputs @ self._w_xuf
        np.dot(self._outputs, self._w_xuf, out=out)
        return out

    def advance(self, u: np.ndarray) -> np.ndarray:
        """Like :meth:`step` without the outputs: returns the internal ``[x_k, u_k, f_k]`` view
        (overwritten by the next call); the outputs are ``output_matrix @`` that vector."""
        return self._advance(u)

    def _make_advance(self):
        """The per-sample update as a closure over the preallocated buffers (no attribute look-ups)."""
        w, w_u, w_x, w_xu, w_xuf, w_fc = self._w, self._w_u, self._w_x, self._w_xu, self._w_xuf, self._w_fc
        dst, src = self._w_shift_dst, self._w_shift_src
        fused, buf, buf_x, buf_d, delta_rows = (
            self._fused,
            self._buf,
            self._buf_x,
            self._buf_d,
            self.nl.delta_rows,
        )
        law_args, nc, has_nl, dt, kref = self._law_args, self._nc, self._has_nl, self.dt_s, self._k
        generic = self._generic_forces if self._has_generic else None
        dot = np.dot

        def advance(u: np.ndarray) -> np.ndarray:
            k = kref[0]
            w_u[:] = u
            if k:
                dot(fused, w, buf)
                w_x[:] = buf_x
                dst[:] = src  # [u_(k-1), f_(k-2)] <- [u_k, f_(k-1)]
            elif nc:
                dot(delta_rows, w_xu, buf_d)
            if has_nl:
                t = k * dt
                if nc:
                    vals = buf_d.tolist()
                    w_fc[:] = [law(vals[i], vals[j], t) for law, i, j in law_args]
                if generic is not None:
                    generic(t)
            if not k:
                dst[:] = src
            kref[0] = k + 1
            return w_xuf

        return advance

    @property
    def output_matrix(self) -> np.ndarray:
        """``[C, D, D_f]``: outputs = output_matrix @ [x, u, f] (the vector :meth:`advance` returns)."""
        return self._outputs

    def _generic_forces(self, t: float) -> None:
        n = self.nx // 2
        q, qd, u = self._w[:n], self._w[n : self.nx], self._w_u
        j = self._nc
        for e in self.nl.generic:
            self._w_f[j : j + n] = e.force(q, qd, u, t)
            j += n


def make_inputs(
    model: Model,
    zr_m: np.ndarray,
    dt_s: float,
    *,
    vr_m_per_s: np.ndarray | None = None,
    forces_n: np.ndarray | None = None,
) -> np.ndarray:
    """Model input array (inputs x time) from wheelpan displacements ``zr_m`` (wheelpan inputs x time, in
    ``zr_*`` order), optional velocities (default: ``np.gradient`` of ``zr_m``, second-order central
    differences) and optional actuator forces (actuators x time, N, downforce positive)."""
    zr = np.atleast_2d(np.asarray(zr_m, dtype=float))
    groups = [n for n in model.input_names if n.startswith("zr_")]
    if zr.shape[0] != len(groups):
        raise ConfigError(f"zr_m: expected {len(groups)} rows ({', '.join(groups)}), got shape {zr.shape}")
    n_t = zr.shape[1]
    vr = np.gradient(zr, dt_s, axis=-1) if vr_m_per_s is None else np.asarray(vr_m_per_s, dtype=float)
    n_f = len(model.input_names) - 2 * len(groups)
    f = np.zeros((n_f, n_t)) if forces_n is None else np.asarray(forces_n, dtype=float)
    if vr.shape != zr.shape or f.shape != (n_f, n_t):
        raise ConfigError(
            f"inputs: expected vr {zr.shape} and forces ({n_f}, {n_t}), got {vr.shape} and {f.shape}"
        )
    return np.vstack([zr, vr, f])


def simulate(model: Model, u: np.ndarray, dt_s: float, *, x0: np.ndarray | None = None) -> np.ndarray:
    """Outputs (outputs x time) for inputs ``u`` (inputs x time) sampled every ``dt_s``, from ``x0``.

    Same discretisation as :class:`Stepper`. A linear model goes through :func:`simulate_linear` (modal
    recursions, or the FOH step loop when A is defective); a model with non-linear elements is stepped.
    """
    u = np.asarray(u, dtype=float)
    m = len(model.input_names)
    if u.ndim != 2 or u.shape[0] != m:
        raise ConfigError(
            f"u: expected shape ({m}, n_samples) in order {', '.join(model.input_names)}, got {u.shape}"
        )
    if model.is_linear:
        return simulate_linear(model.state_space(), u, dt_s, x0=x0).y
    stepper = Stepper(model, dt_s)
    stepper.reset(x0)
    ut = np.ascontiguousarray(u.T)
    work = np.empty((u.shape[1], stepper.output_matrix.shape[1]))
    advance = stepper._advance
    for k in range(u.shape[1]):
        work[k] = advance(ut[k])
    return stepper.output_matrix @ work.T


@dataclass(frozen=True)
class LinearRun:
    """Outputs ``y`` (outputs x time) of :func:`simulate_linear`, the ``method`` that computed them
    (``modal`` | ``step``) and, for ``step``, the ``reason`` the modal form could not be used."""

    y: np.ndarray
    method: str
    reason: str = ""


def foh_step_loop(ss: StateSpace, u: np.ndarray, dt_s: float, *, x0: np.ndarray | None = None) -> np.ndarray:
    """Outputs (outputs x time) by the plain FOH recursion (module docstring): the exponential once, the
    input drive ``(Phi0 - Phi1) u_k + Phi1 u_{k+1}`` in one product, then ``x_{k+1} = Ad x_k + r_k`` one
    numpy step per sample and ``y = C x + D u``. The reference of :func:`simulate_linear` and its fallback."""
    u = np.asarray(u, dtype=float)
    ad, phi0, phi1 = discretise_foh(ss.A, ss.B, dt_s)
    n_t = u.shape[1]
    x = np.empty((n_t, ss.A.shape[0]))
    x[0] = _initial_state(ss.A.shape[0], x0)
    r = ((phi0 - phi1) @ u[:, :-1] + phi1 @ u[:, 1:]).T
    adt = np.ascontiguousarray(ad.T)
    dot = np.dot
    for k in range(n_t - 1):
        dot(x[k], adt, x[k + 1])
        x[k + 1] += r[k]
    return ss.C @ x.T + ss.D @ u


def _foh_weights(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Modal FOH weights of ``x = lambda dt``: ``Phi0 / dt = (e^x - 1) / x``,
    ``Phi1 / dt = (e^x - 1 - x) / x^2`` (the module docstring's integrals for one mode); Taylor series for
    ``|x| < 1e-3``."""
    small = np.abs(x) < 1e-3
    xs = np.where(small, 1.0, x)
    e = np.expm1(xs)
    phi0 = np.where(small, 1 + x / 2 + x * x / 6 + x**3 / 24, e / xs)
    phi1 = np.where(small, 0.5 + x / 6 + x * x / 24 + x**3 / 120, (e - xs) / (xs * xs))
    return phi0, phi1


def simulate_linear(ss: StateSpace, u: np.ndarray, dt_s: float, *, x0: np.ndarray | None = None) -> LinearRun:
    """Outputs of the linear state space ``ss`` for inputs ``u`` (inputs x time, FOH between samples, as
    ``scipy.signal.lsim``) from ``x0``: in modal coordinates, one first-order recursion per mode (pair).

    With ``A = V diag(lambda) V^-1``, ``xi = V^-1 x`` and ``beta = V^-1 B u`` the FOH recursion decouples:
    ``xi_{k+1} = z xi_k + c0 beta_k + c1 beta_{k+1}``, ``z = e^{lambda dt}``, ``c1 = dt (z - 1 - lambda dt)
    / (lambda dt)^2``, ``c0 = dt (z - 1) / (lambda dt) - c1`` (:func:`_foh_weights`; no matrix exponential),
    each run by ``scipy.signal.sosfilt`` as one section with numerator ``[c1, c0]`` (a compiled loop).
    Conjugate modes carry conjugate states, so only modes with ``Im lambda > 0`` and the real ones are run
    and ``y = sum 2 Re(C v xi) (pairs) + C v xi (real) + D u``. Inputs that are zero throughout are left
    out. The result equals the FOH step loop up to rounding, which the modal transform amplifies by about
    ``cond(V)``; if ``cond(V) > 1e6`` (A defective or nearly, e.g. the double pole of a critically damped
    mode) or the poles are not in conjugate pairs, :func:`foh_step_loop` runs instead and
    ``reason`` says why.
    """
    import scipy.signal  # here, not at the top: the car daemon steps and need not load it

    u = np.asarray(u, dtype=float)
    if u.ndim != 2 or u.shape[0] != ss.B.shape[1] or u.shape[1] < 1:
        raise ConfigError(f"u: expected shape ({ss.B.shape[1]}, n_samples), got {u.shape}")
    dt_s = _check_dt(dt_s)
    xs0 = _initial_state(ss.A.shape[0], x0)
    lam, v = np.linalg.eig(ss.A)
    cond = float(np.linalg.cond(v))
    tol = 1e-12 * max(1.0, float(np.max(np.abs(lam), initial=0.0)))
    upper = np.flatnonzero(lam.imag > tol)
    real = np.flatnonzero(np.abs(lam.imag) <= tol)
    if not cond <= 1e6:
        reason = f"eigenvector matrix of A has condition number {cond:.3g} > 1e6 (A defective or nearly)"
        return LinearRun(foh_step_loop(ss, u, dt_s, x0=xs0), "step", reason)
    if 2 * len(upper) + len(real) != len(lam):
        reason = "poles of A are not in complex-conjugate pairs"
        return LinearRun(foh_step_loop(ss, u, dt_s, x0=xs0), "step", reason)
    keep = np.concatenate([upper, real])
    used = np.flatnonzero(np.any(u, axis=1))
    k, n_t = len(keep), u.shape[1]
    vinv = np.linalg.inv(v)[keep]
    lk = lam[keep]
    lk = np.where(np.abs(lk.imag) <= tol, lk.real + 0j, lk)  # real modes exactly real
    z = np.exp(lk * dt_s)
    phi0, phi1 = _foh_weights(lk * dt_s)
    c1, c0 = dt_s * phi1, dt_s * (phi0 - phi1)
    vb = vinv @ ss.B[:, used]
    xi0 = vinv @ xs0
    # Stacked [Re xi; Im xi; u] so that the outputs are one real matrix product.
    stack = np.empty((2 * k + len(used), n_t))
    np.take(u, used, axis=0, out=stack[2 * k :])
    p = np.vstack([vb.real, vb.imag]) @ stack[2 * k :]  # beta: one real product for all modes
    beta = np.empty(n_t, dtype=complex)
    sos = np.zeros((1, 6), dtype=complex)  # one first-order section: numerator [c1, c0], denominator [1, -z]
    sos[0, 3] = 1.0
    zi = np.zeros((1, 2), dtype=complex)
    for i in range(k):
        beta.real, beta.imag = p[i], p[k + i]
        sos[0, :2], sos[0, 4] = (c1[i], c0[i]), -z[i]
        zi[0, 0] = xi0[i] - c1[i] * beta[0]
        seq, _ = scipy.signal.sosfilt(sos, beta, zi=zi)
        stack[i], stack[k + i] = seq.real, seq.imag
    cv = (ss.C @ v[:, keep]) * np.where(np.arange(k) < len(upper), 2.0, 1.0)
    return LinearRun(np.hstack([cv.real, -cv.imag, ss.D[:, used]]) @ stack, "modal")
