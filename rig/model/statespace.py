"""The state space of a second-order model, the one place it is built (the model, its FRFs and the setup
sweeps all call :func:`state_space`).

Equations of motion ``M q'' + C q' + K q = B u`` with outputs in second-order form
``y = Oq q + Ov q' + Oa q'' + Ou u``. State ``x = [q, q']`` (seed 000):

    A = [[0, I], [-M^-1 K, -M^-1 C]],   B_ss = [[0], [M^-1 B]],
    C_ss = [Oq - Oa M^-1 K, Ov - Oa M^-1 C],   D_ss = Ou + Oa M^-1 B,

the last two from ``q'' = M^-1 (B u - K q - C q')``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class StateSpace(NamedTuple):
    """Continuous state space ``x' = A x + B u``, ``y = C x + D u`` (x = [q, q']); arrays may carry leading
    setup axes (``A`` is ``(..., 2n, 2n)``)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def state_space(
    m: np.ndarray,
    c: np.ndarray,
    k: np.ndarray,
    b: np.ndarray,
    oq: np.ndarray,
    ov: np.ndarray,
    oa: np.ndarray,
    ou: np.ndarray,
) -> StateSpace:
    """The state space (module docstring) of ``M, C, K`` ``(..., n, n)``, ``B`` ``(..., n, m)`` and the
    output maps ``Oq, Ov, Oa`` ``(..., p, n)``, ``Ou`` ``(..., p, m)``. Leading axes broadcast (a stack of
    setups sharing one mass matrix passes ``M`` as ``(n, n)``); M is solved, never inverted."""
    n = m.shape[-1]
    n_in = b.shape[-1]
    shape = np.broadcast_shapes(m.shape[:-2], c.shape[:-2], k.shape[:-2], b.shape[:-2])
    rhs = np.concatenate(
        [np.broadcast_to(x, (*shape, n, x.shape[-1])) for x in (k, c, b)], axis=-1
    )
    sol = np.linalg.solve(np.broadcast_to(m, (*shape, n, n)), rhs)
    mk, mc, mb = sol[..., :n], sol[..., n : 2 * n], sol[..., 2 * n :]
    a = np.zeros((*shape, 2 * n, 2 * n))
    a[..., :n, n:] = np.eye(n)
    a[..., n:, :n] = -mk
    a[..., n:, n:] = -mc
    b_ss = np.zeros((*shape, 2 * n, n_in))
    b_ss[..., n:, :] = mb
    c_ss = np.concatenate([oq - oa @ mk, ov - oa @ mc], axis=-1)
    d_ss = ou + oa @ mb
    return StateSpace(a, b_ss, c_ss, d_ss)
