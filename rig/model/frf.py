"""Analytic frequency response functions H(jw), shape (outputs, inputs, freq), vectorised over frequency
and over many setups.

Direct solve, per frequency: ``(-w^2 M + jw C + K) Q = B u(w)``, ``Y = (Oq + jw Ov - w^2 Oa) Q + Ou u(w)``.
Modal superposition: with ``A = V diag(lambda) V^-1``,
``H = C V diag(1 / (jw - lambda)) V^-1 B u(w) + D u(w)``.

Named FRF inputs (wheelpan displacement inputs carry their velocity ``vr = jw zr`` for tyre damping):
``heave`` all four wheelpans in phase (1 m); ``pitch`` a road pitch of 1 rad about the CG: front wheelpans
``+a``, rear ``-b`` (nose up positive); ``roll`` a road roll of 1 rad: left ``+t/2``, right ``-t/2``
(left up positive); ``FL FR RL RR`` one wheelpan; ``f_<actuator>`` one actuator force (N); or any model input
name. Output names are the model's; ``heave``, ``pitch``, ``roll`` alias ``z_s``, ``theta_p``, ``theta_r``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rig.core.corners import CORNERS
from rig.errors import ConfigError
from rig.model.model import Model
from rig.model.statespace import state_space

NAMED_INPUTS = ("heave", "pitch", "roll", "FL", "FR", "RL", "RR")
OUTPUT_ALIASES = {"heave": "z_s", "pitch": "theta_p", "roll": "theta_r"}


def input_vectors(model: Model, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(u0, u1)`` (model inputs x named inputs): the input vector is ``u0 + jw u1`` at frequency w."""
    m = len(model.input_names)
    u0 = np.zeros((m, len(names)))
    u1 = np.zeros((m, len(names)))
    car = model.car
    for j, name in enumerate(names):
        weights = _wheel_weights(model, name)
        if weights is None:
            u0[model.input_index(name), j] = 1.0
            continue
        for corner, w in weights.items():
            if corner not in model.corners:
                continue
            group = _group_of(model, corner)
            u0[model.input_index(f"zr_{group}"), j] += w / _group_size(model, group)
            u1[model.input_index(f"vr_{group}"), j] += w / _group_size(model, group)
        if not u0[:, j].any():
            raise ConfigError(
                f"{car.path}: FRF input {name!r}: the {model.kind} model has no matching wheelpan"
            )
    return u0, u1


def _group_of(model: Model, corner: str) -> str:
    for g in (corner, "front" if corner[0] == "f" else "rear", "left" if corner[1] == "l" else "right"):
        if f"zr_{g}" in model.input_names:
            return g
    raise ConfigError(f"FRF input: no wheelpan input for corner {corner!r} in the {model.kind} model")


def _group_size(model: Model, group: str) -> int:
    return sum(1 for c in model.corners if _group_of(model, c) == group)


def _wheel_weights(model: Model, name: str) -> dict[str, float] | None:
    car = model.car
    if name == "heave":
        return {c: 1.0 for c in CORNERS}
    if name.upper() in ("FL", "FR", "RL", "RR") and name not in model.input_names:
        return {name.lower(): float(_group_size(model, _group_of(model, name.lower())))}
    if name == "pitch":
        if car.a_m is None:
            raise ConfigError(f"{car.path}: FRF input 'pitch' needs the CG-to-axle geometry")
        return {"fl": car.a_m, "fr": car.a_m, "rl": -car.b_m, "rr": -car.b_m}
    if name == "roll":
        if car.track_front_m is None:
            raise ConfigError(f"{car.path}: FRF input 'roll' needs track widths")
        tf, tr = car.track_front_m / 2, car.track_rear_m / 2
        return {"fl": tf, "fr": -tf, "rl": tr, "rr": -tr}
    if name in model.input_names:
        return None
    raise ConfigError(
        f"FRF input {name!r}: unknown; valid: {', '.join(NAMED_INPUTS)} or a model input "
        f"({', '.join(model.input_names)})"
    )


def output_rows(model: Model, names: Sequence[str]) -> list[int]:
    return [model.output_index(OUTPUT_ALIASES.get(n, n) if n not in model.output_names else n) for n in names]


def _omega(f_hz: np.ndarray) -> np.ndarray:
    f = np.asarray(f_hz, dtype=float)
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ConfigError(f"f_hz: expected a 1-D array of finite frequencies >= 0, got shape {f.shape}")
    return 2 * np.pi * f


def frf(
    model: Model,
    f_hz: np.ndarray,
    *,
    inputs: Sequence[str] = ("heave",),
    outputs: Sequence[str] = ("z_s",),
    method: str = "direct",
) -> np.ndarray:
    """H (outputs, inputs, freq), complex, of the (linearised) model; ``method`` direct | modal."""
    lin = model.linearised()
    w = _omega(f_hz)
    u0, u1 = input_vectors(lin, inputs)
    rows = output_rows(lin, outputs)
    if method == "direct":
        return _frf_direct(lin, w, u0, u1, rows)
    if method == "modal":
        ss = lin.state_space()
        h = frf_batch_modal(ss.A[None], ss.B[None], ss.C[None][:, rows], ss.D[None][:, rows], u0, u1, w)
        return h[0]
    raise ConfigError(f"FRF method {method!r}: unknown; valid: direct, modal")


def _frf_direct(lin: Model, w: np.ndarray, u0: np.ndarray, u1: np.ndarray, rows: list[int]) -> np.ndarray:
    jw = 1j * w[:, None, None]
    z = -(w[:, None, None] ** 2) * lin.M + jw * lin.C + lin.K  # (F, n, n)
    uw = u0[None] + jw * u1[None]  # (F, m, k)
    q = np.linalg.solve(z, lin.B[None] @ uw)  # (F, n, k)
    o = lin.Oq[rows][None] + jw * lin.Ov[rows][None] - (w[:, None, None] ** 2) * lin.Oa[rows][None]
    y = o @ q + lin.Ou[rows][None] @ uw  # (F, p, k)
    return np.moveaxis(y, 0, -1)


def _chebyshev_basis(t: np.ndarray, degrees: Sequence[int]) -> np.ndarray:
    """Tensor Chebyshev basis ``prod_i T_(a_i)(t_i)``, ``a_i <= degrees[i]``, at ``t`` (S, P): (S, nb)."""
    out = np.ones((t.shape[0], 1))
    for i, d in enumerate(degrees):
        v = np.polynomial.chebyshev.chebvander(t[:, i], d)
        out = (out[:, :, None] * v[:, None, :]).reshape(t.shape[0], -1)
    return out


def _frf_state_space(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, u0: np.ndarray, u1: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """H (S, p, k, F) of state spaces (S, ...) by a direct solve per frequency:
    ``C (jw I - A)^-1 B u + D u``, ``u = u0 + jw u1``."""
    jw = 1j * w[:, None, None]
    uw = u0[None] + jw * u1[None]  # (F, m, k)
    z = jw * np.eye(a.shape[-1]) - a[:, None]  # (S, F, N, N)
    y = c[:, None] @ np.linalg.solve(z, b[:, None] @ uw) + d[:, None] @ uw  # (S, F, p, k)
    return np.moveaxis(y, 1, -1)


def frf_affine_family(
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    u0: np.ndarray,
    u1: np.ndarray,
    values: np.ndarray,
    w: np.ndarray,
    *,
    max_nodes: int = 64,
    rtol: float = 1e-9,
) -> np.ndarray | None:
    """H (S, p, k, F) of state spaces ``a, b, c, d`` (as :func:`frf_batch_modal`) that are affine in their
    parameter ``values`` (S, P), e.g. a damper sweep; None when that does not hold or the check fails.

    By Cramer's rule ``H = P / D`` with ``D = det(jw I - A)`` and ``P = C adj(jw I - A) B u + D u det``.
    With ``t_i`` parameter i scaled to [-1, 1] and ``A = A_0 + sum_i t_i A_i``: if ``A_i`` has rank ``r_i``
    (a damper pair on an axle in the states a heave input reaches: 1), ``D`` and every minor are
    polynomials of degree ``<= r_i`` in ``t_i``; a parameter that also moves B, or C and D, adds one degree
    each. So ``D`` and ``P`` (per frequency) are fixed by their values on a tensor grid of ``d_i + 1``
    Chebyshev points: there by eigendecomposition (``D = prod_r (jw - lambda_r)``, ``H`` by
    :func:`frf_batch_modal`), then the tensor Chebyshev coefficients, evaluated at every setup with one
    real matrix product, ``H = P / D`` (a few rank-one changes of C: the Sherman-Morrison-Woodbury update
    in closed form). Verified by a direct solve at three setups to ``rtol`` relative to each FRF's peak.
    """
    s_count = values.shape[0]
    lo, hi = values.min(axis=0), values.max(axis=0)
    act = np.flatnonzero(hi > lo)
    t = (2 * values[:, act] - (lo + hi)[act]) / (hi - lo)[act]
    design = np.hstack([np.ones((s_count, 1)), t])
    q, r = np.linalg.qr(design)  # least squares by one thin QR of the design, shared by the four arrays
    if len(act) and np.min(np.abs(np.diag(r))) <= 1e-10 * np.max(np.abs(np.diag(r))):
        return None
    fit = []
    for arr in (a, b, c, d):
        flat = arr.reshape(s_count, -1)
        coef = np.linalg.solve(r, q.T @ flat)
        scale = max(float(np.max(np.abs(flat), initial=0.0)), 1e-300)
        if np.max(np.abs(design @ coef - flat), initial=0.0) > 1e-12 * scale:
            return None
        coef[np.abs(coef) <= 1e-14 * scale] = 0.0
        fit.append(coef.reshape(len(act) + 1, *arr.shape[1:]))
    degrees = []
    for i in range(1, len(act) + 1):
        sv = np.linalg.svd(fit[0][i], compute_uv=False)
        deg = int(np.sum(sv > 1e-10 * sv[0])) if sv[0] > 0 else 0
        degrees.append(deg + bool(np.any(fit[1][i])) + bool(np.any(fit[2][i]) or np.any(fit[3][i])))
    if int(np.prod([g + 1 for g in degrees])) > max_nodes:
        return None
    pts = [np.cos(np.pi * np.arange(g + 1) / g) if g else np.zeros(1) for g in degrees]
    grid = np.zeros((1, 0))
    if len(act):
        grid = np.stack(np.meshgrid(*pts, indexing="ij"), axis=-1).reshape(-1, len(act))
    n_nodes = grid.shape[0]
    g1 = np.hstack([np.ones((n_nodes, 1)), grid])
    an, bn, cn, dn = (np.tensordot(g1, f, axes=1) for f in fit)
    h = frf_batch_modal(an, bn, cn, dn, u0, u1, w)  # (nodes, p, k, F)
    p, k, nf = h.shape[1:]
    lg = np.log(1j * w[None, None, :] - np.linalg.eigvals(an)[:, :, None]).sum(axis=1)  # log det, (nodes, F)
    det = np.exp(lg - lg.real.max(axis=0))  # one scale per frequency: still a polynomial
    vals = np.concatenate([det[:, None], (h * det[:, None, None]).reshape(n_nodes, p * k, nf)], axis=1)
    cf = np.linalg.solve(_chebyshev_basis(grid, degrees), vals.reshape(n_nodes, -1))
    basis = _chebyshev_basis(t, degrees)
    ev = np.empty((s_count, (1 + p * k) * nf), dtype=complex)
    ev.real = basis @ np.ascontiguousarray(cf.real)  # real products: numpy's complex one is slow here
    ev.imag = basis @ np.ascontiguousarray(cf.imag)
    out = ev[:, nf:].reshape(s_count, p * k, nf)
    out /= ev[:, None, :nf]
    out = out.reshape(s_count, p, k, nf)
    picks = sorted({0, s_count // 2, s_count - 1})
    ref = _frf_state_space(a[picks], b[picks], c[picks], d[picks], u0, u1, w)
    peak = np.maximum(np.max(np.abs(ref), axis=-1, keepdims=True), 1e-300)
    if not np.max(np.abs(out[picks] - ref) / peak) <= rtol:
        return None
    return out


def invariant_basis(mats: Sequence[np.ndarray], start: np.ndarray, *, tol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis (N, r) of the smallest subspace that contains ``start``'s columns and is invariant
    under every matrix in ``mats`` (the joint reachable subspace of a family ``A_s`` from ``start``)."""
    n = start.shape[0]
    u, sv, _ = np.linalg.svd(start, full_matrices=False)
    basis = u[:, sv > tol * max(sv.max(initial=0.0), 1e-300)]
    frontier = basis
    while frontier.shape[1] and basis.shape[1] < n:
        cand = np.hstack([m @ frontier for m in mats])
        scale = np.linalg.norm(cand, 2)
        for _ in range(2):  # project out the basis twice (classical Gram-Schmidt, re-orthogonalised)
            cand = cand - basis @ (basis.T @ cand)
        u, sv, _ = np.linalg.svd(cand, full_matrices=False)
        frontier = u[:, sv > tol * scale]
        if frontier.shape[1]:
            frontier = frontier - basis @ (basis.T @ frontier)
            frontier, _ = np.linalg.qr(frontier)
            basis = np.hstack([basis, frontier])
    return basis if basis.shape[1] < n else np.eye(n)


def _reduce(a: np.ndarray, b: np.ndarray, c: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
    """Exact restriction of a family of state spaces to the subspace the inputs ``u`` can reach in any setup
    (e.g. the left-right symmetric states under a heave input); verified on every setup, else unchanged."""
    s_count = a.shape[0]
    picks = sorted({0, s_count - 1, s_count // 2, s_count // 3, (2 * s_count) // 3})
    mats = [a[0]] + [a[i] - a[0] for i in picks[1:]]
    start = np.hstack([bb @ u for bb in b[picks]])
    t = invariant_basis(mats, start)
    if t.shape[1] == a.shape[1]:
        return a, b, c
    at = a @ t
    leak = at - t @ (t.T @ at)
    if np.max(np.linalg.norm(leak, axis=(1, 2)) / np.linalg.norm(a, axis=(1, 2))) > 1e-10:
        return a, b, c
    bu = b @ u
    outside = np.linalg.norm(bu - t @ (t.T @ bu), axis=(1, 2))
    if np.max(outside) > 1e-10 * np.max(np.linalg.norm(bu, axis=(1, 2))):
        return a, b, c
    return t.T @ at, t.T @ b, c @ t


def frf_batch_modal(
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    d: np.ndarray,
    u0: np.ndarray,
    u1: np.ndarray,
    w: np.ndarray,
    *,
    chunk: int = 128,
) -> np.ndarray:
    """Modal-superposition FRFs of many setups: H (setups, outputs, inputs, freq).

    ``a`` (S, N, N), ``b`` (S, N, m), ``c`` (S, p, N), ``d`` (S, p, m) state spaces; ``u0 + jw u1`` (m, k) the
    input combinations; ``w`` (F,) in rad/s. The family is first restricted (exactly, verified) to the states
    the inputs can reach in any setup (a heave input on a symmetric car reaches 8 of 14); then one batched
    eigendecomposition per chunk of setups and ``sum_r (C V)_r (V^-1 B u)_r / (jw - lambda_r)``.
    """
    a, b, c = _reduce(a, b, c, np.hstack([u0, u1]))
    s_count = a.shape[0]
    p, k, nf = c.shape[1], u0.shape[1], len(w)
    out = np.empty((s_count, p, k, nf), dtype=complex)
    # The jw u1 input term folds into the residues: jw / (jw - lam) = 1 + lam / (jw - lam), so
    # H = sum_r g_r / (jw - lam_r) + C B u1 + D (u0 + jw u1) with g_r = (C v)_r (w^T B)_r (u0 + lam_r u1).
    # Poles are sorted so that conjugate pairs (and the remaining real poles) sit side by side; each pair
    # (l1, l2) with residues (g1, g2) is one real second-order term (exact partial-fraction recombination):
    #   g1/(jw - l1) + g2/(jw - l2) = (A jw + B) / (pi - w^2 + j sigma w),
    #   sigma = -(l1 + l2), pi = l1 l2, A = g1 + g2, B = -(g1 l2 + g2 l1)   (all real),
    # evaluated in real arithmetic: with Dr = pi - w^2, Di = sigma w, P = Dr/|D|^2, Q = Di/|D|^2,
    #   Re = B P + A w Q,  Im = A w P - B Q.
    w2 = w * w
    for s0 in range(0, s_count, chunk):
        sl = slice(s0, min(s0 + chunk, s_count))
        lam, v = np.linalg.eig(a[sl])
        order = np.lexsort((lam.real, np.abs(lam.imag)))
        lam = np.take_along_axis(lam, order, axis=1)
        v = np.take_along_axis(v, order[:, None, :], axis=2)
        vinv = np.linalg.inv(v)
        cv = c[sl] @ v  # (s, p, N)
        vb0 = vinv @ (b[sl] @ u0)  # (s, N, k)
        vb1 = vinv @ (b[sl] @ u1)
        ns = lam.shape[0]
        g = cv[:, :, :, None] * (vb0 + lam[:, :, None] * vb1)[:, None, :, :]  # (s, p, N, k)
        g = np.moveaxis(g, 3, 2).reshape(ns, p * k, -1)  # (s, p*k, N)
        l1, l2 = lam[:, 0::2], lam[:, 1::2]
        g1, g2 = g[:, :, 0::2], g[:, :, 1::2]
        sigma = -(l1 + l2).real[:, :, None]
        pi = (l1 * l2).real[:, :, None]
        big_a = (g1 + g2).real
        big_b = -(g1 * l2[:, None, :] + g2 * l1[:, None, :]).real
        pm = np.subtract(pi, w2)  # Dr, then P (in place: no temporaries in this hot loop)
        qm = np.multiply(sigma, w)  # Di, then Q
        mag = np.multiply(pm, pm)
        mag += np.square(qm)
        np.reciprocal(mag, out=mag)
        pm *= mag
        qm *= mag
        const = (c[sl] @ (b[sl] @ u1) + d[sl] @ u0).reshape(ns, p * k, 1)  # real
        d1 = (d[sl] @ u1).reshape(ns, p * k, 1)
        o = out[sl].reshape(ns, p * k, nf)
        o.real = big_b @ pm + (big_a @ qm) * w + const
        o.imag = (big_a @ pm) * w - big_b @ qm + d1 * w
    return out


def stacked_state_space(models: Sequence[Model]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stack the state spaces of models with the same structure: (A, B, C, D) each (S, ...)."""
    ss = [mo.linearised().state_space() for mo in models]
    return tuple(np.stack([s[i] for s in ss]) for i in range(4))


def damping_sweep_state_space(
    model: Model,
    c_front_n_s_per_m: np.ndarray,
    c_rear_n_s_per_m: np.ndarray,
    *,
    outputs: Sequence[str] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State spaces (S, ...) of ``model`` with its front and rear damper coefficients set per setup.

    Uses the linearity of the assembly in the damper coefficients: ``C(cf, cr) = C_0 + cf C_f + cr C_r``
    (same for B and the output maps), so no per-setup model build is needed. ``outputs`` (names) limits the
    output rows of C and D (default all, in ``model.output_names`` order).
    """
    from rig.model.model import build_model

    cf = np.asarray(c_front_n_s_per_m, dtype=float)
    cr = np.asarray(c_rear_n_s_per_m, dtype=float)
    car = model.car

    def variant(front: float, rear: float) -> Model:
        v = car.with_corner("front", damper_n_s_per_m=front)
        v = v.with_corner("rear", damper_n_s_per_m=rear) if not v.quarter_only else v
        corner = model.corners[0] if model.kind == "quarter" else "fl"
        return build_model(v, model.kind, corner=corner).linearised()

    base, unit_f, unit_r = variant(0.0, 0.0), variant(1.0, 0.0), variant(0.0, 1.0)
    if car.quarter_only:
        unit_r = base

    def lin(attr: str, rows: list[int] | None = None) -> np.ndarray:
        pick = slice(None) if rows is None else rows
        a0, af, ar = (getattr(mo, attr)[pick] for mo in (base, unit_f, unit_r))
        return a0[None] + cf[:, None, None] * (af - a0)[None] + cr[:, None, None] * (ar - a0)[None]

    rows = list(range(len(base.output_names))) if outputs is None else output_rows(base, outputs)
    o = (base.Oq[rows], lin("Ov", rows), base.Oa[rows], lin("Ou", rows))
    return tuple(state_space(base.M, lin("C"), base.K, lin("B"), *o))


def plot_frf(f_hz: np.ndarray, h: np.ndarray, path: str, *, title: str = "", label: str = "") -> None:
    """Magnitude and phase of one FRF (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    ax1.plot(f_hz, np.abs(h), label=label)
    ax1.set_ylabel("|H|")
    ax1.set_title(title)
    ax1.grid(True, alpha=0.3)
    if label:
        ax1.legend()
    ax2.plot(f_hz, np.degrees(np.angle(h)))
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency (Hz)")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
