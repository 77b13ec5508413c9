"""Signals read block by block (rig.analysis.streams) give the values of the whole-array operations: the
Savitzky-Golay derivative per block with its margin (scipy's savgol_filter on the whole record is the
reference), arithmetic, statistics, stored channels and channels interpolated onto another grid
(np.interp over the whole channel is the reference), whatever the block length."""

import numpy as np
import pytest
from scipy import signal

from rig.analysis.frf import SAVGOL_ORDER, SAVGOL_WINDOW, differentiate
from rig.analysis.reader import Channel1D, Session
from rig.analysis.streams import ArraySignal, FloatFile, Stored


def _blocks(sig, size: int) -> np.ndarray:
    return np.concatenate([sig[a : a + size] for a in range(0, sig.n, size)])


@pytest.mark.parametrize("n", [12, 13, 40, 1001])
@pytest.mark.parametrize("size", [1, 4, 11, 64, 5000])
@pytest.mark.parametrize("order", [1, 2])
def test_differentiated_blocks_equal_savgol_of_the_whole_record(n: int, size: int, order: int) -> None:
    x = np.random.default_rng(n).standard_normal(n).cumsum()
    want = signal.savgol_filter(x, SAVGOL_WINDOW, SAVGOL_ORDER, deriv=order, delta=1 / 200.0)
    got = _blocks(differentiate(ArraySignal(x), 200.0, order), size)
    np.testing.assert_array_equal(got, want)


def test_arithmetic_and_statistics_of_signals() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal(3001) * 5 + 2, rng.standard_normal(3001)
    sa, sb = ArraySignal(a), ArraySignal(b)
    np.testing.assert_array_equal(_blocks((0.3 * sa + sb / 1.7 - 2.0) * sb, 7), (0.3 * a + b / 1.7 - 2.0) * b)
    np.testing.assert_array_equal(np.asarray(2.0 - sa), 2.0 - a)
    np.testing.assert_array_equal(np.asarray(-sa), -a)
    assert np.std(sa) == pytest.approx(np.std(a), rel=1e-12)
    assert sa.mean() == pytest.approx(np.mean(a), rel=1e-12)
    assert sa.ptp() == np.ptp(a)
    with pytest.raises(TypeError):
        np.add(sa, 1.0)  # a ufunc never reads a signal whole behind the caller's back


def _stored(values: np.ndarray) -> tuple[np.ndarray, Stored]:
    store = FloatFile()
    store.write(3, np.zeros(3))  # another channel's values before it
    store.write(6, values)
    stored = Stored(store, 6, values.size)
    return stored.view, stored


def test_grid_signals_equal_the_whole_grid() -> None:
    """Channels at 200 Hz (stored and in memory, exact views) and at 333 Hz with another phase
    (interpolated) on the grid of the first: block reads equal Session.on_grid's whole arrays."""
    rng = np.random.default_rng(2)
    slow, fast, other = rng.standard_normal(2000), rng.standard_normal(3400), rng.standard_normal(2100)
    view, stored = _stored(slow)
    channels = {
        "a": Channel1D("a", "A", 0.01, 0.005, view, np.zeros(slow.size, bool), stored),
        "b": Channel1D("b", "B", 0.0123, 1 / 333.0, fast, np.zeros(fast.size, bool)),
        "c": Channel1D("c", "C", 0.0, 0.005, other, np.zeros(other.size, bool)),
    }
    session = Session("s.mcap", channels, {}, {}, {}, {}, 0, 0, False)
    t, whole = session.on_grid(["a", "b", "c"])
    grid = session.grid(["a", "b", "c"])
    assert grid.offsets == [1, None, 3]  # the grid starts at 15 ms, where all three have begun
    np.testing.assert_array_equal(grid.t(0, grid.n), t)
    for sig, want in zip(grid.signals(), whole, strict=True):
        for size in (1, 3, 250, 4096):
            np.testing.assert_array_equal(_blocks(sig, size), want)
    assert channels["a"].signal() is stored
    np.testing.assert_array_equal(channels["a"].values, slow)
