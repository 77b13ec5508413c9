"""rig.study.report.pareto_mask against the O(S^2) definition written out here (row i is dominated when
some row j is no worse in every metric and better in one): random, tied (few distinct values, repeated
rows), NaN and infinite data, two metrics (the sort-and-one-pass path) and one, three and four (the
general path), several sizes and block sizes."""

from __future__ import annotations

import numpy as np
import pytest

from rig.study.report import pareto_mask


def dominated_brute(m: np.ndarray) -> np.ndarray:
    out = np.zeros(len(m), dtype=bool)
    for i in range(len(m)):
        for j in range(len(m)):
            if all(m[j] <= m[i]) and any(m[j] < m[i]):
                out[i] = True
                break
    return out


def sample(kind: str, s: int, k: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "random":
        return rng.random((s, k))
    m = rng.integers(0, 4, (s, k)).astype(float)
    if kind == "nan":
        m[rng.random((s, k)) < 0.1] = np.nan
    if kind == "inf":
        m[rng.random((s, k)) < 0.15] = np.inf
        m[rng.random((s, k)) < 0.1] = -np.inf
    if kind == "repeated" and s:
        m[s // 2 :] = m[: s - s // 2]
    return m


@pytest.mark.parametrize("k", [1, 2, 3, 4])
@pytest.mark.parametrize("kind", ["random", "tied", "repeated", "nan", "inf"])
def test_pareto_mask_equals_the_definition(k: int, kind: str) -> None:
    rng = np.random.default_rng(1000 * k + len(kind))
    for s in (0, 1, 2, 3, 8, 61, 300):
        m = sample(kind, s, k, rng)
        expected = ~dominated_brute(m)
        for block in (1, 7, 256):
            got = pareto_mask(m, block=block)
            assert got.dtype == bool and got.shape == (s,)
            assert np.array_equal(got, expected), (s, block, m[got != expected])


def test_two_metric_front_of_a_known_staircase() -> None:
    # the front is the staircase (i, 9 - i); every point above it is dominated; a duplicate of a front point
    # stays, a point equal in one metric and worse in the other goes
    front = np.array([[i, 9 - i] for i in range(10)], dtype=float)
    behind = front + np.array([[0.0, 0.5]])
    beside = front + np.array([[0.5, 0.0]])
    m = np.concatenate([behind, front, beside, front[:3]])
    mask = pareto_mask(m)
    assert not mask[:10].any() and mask[10:20].all() and not mask[20:30].any() and mask[30:].all()
