"""Signals evaluated block by block, so a long session is never held whole in memory.

A :class:`Signal` is a 1-D float signal of ``n`` samples read as ``x[a:b]`` (an ndarray of that block):
a channel stored on disk (:class:`FloatFile`, rig.analysis.reader), a view of one on an analysis grid,
arithmetic of signals (``b * front + a * rear``, evaluated per block: the same operations on the same
values as on whole arrays, so the same numbers), or a block-local filter (:class:`Filtered`, e.g. the
Savitzky-Golay differentiator, evaluated per block with the samples its window needs on either side).
``np.asarray(x)`` gives the whole signal (for what needs the whole record, one channel at a time);
``np.std``, ``mean``, ``ptp`` are computed block by block. Numpy ufuncs on a Signal are refused
(``__array_ufunc__ = None``), so a scalar times a signal stays a signal instead of reading it whole.
"""

from __future__ import annotations

import operator
import tempfile
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

BLOCK = 1 << 15
"""Samples per block of the passes over a signal (mean, std, range)."""


class FloatFile:
    """float64 values in an anonymous temporary file (deleted when closed), written and read at any
    position: the values live in the page cache, not in the process."""

    def __init__(self) -> None:
        self.fh = tempfile.TemporaryFile()  # noqa: SIM115 (open as long as the values are used)
        self.size = 0

    def write(self, pos: int, values: np.ndarray) -> None:
        """Write ``values`` (any shape, C order) from value ``pos`` on."""
        data = np.ascontiguousarray(values, dtype=np.float64)
        self.fh.seek(pos * 8)
        self.fh.write(memoryview(data).cast("B"))
        self.size = max(self.size, pos + data.size)

    def read(self, pos: int, count: int) -> np.ndarray:
        """``count`` values from value ``pos`` on (a new array)."""
        out = np.empty(count)
        self.fh.seek(pos * 8)
        if self.fh.readinto(memoryview(out).cast("B")) != out.nbytes:
            raise EOFError(f"float file: {count} values at {pos}, only {self.size} written")
        return out

    def view(self, pos: int, count: int) -> np.ndarray:
        """A read-only memory map of ``count`` values from ``pos`` (pages read when touched)."""
        if count == 0:
            return np.empty(0)
        self.fh.flush()
        return np.memmap(self.fh, dtype=np.float64, mode="r", offset=pos * 8, shape=(count,))


class Signal:
    """A 1-D float signal of ``n`` samples evaluated block by block (module docstring)."""

    __array_ufunc__ = None
    ndim = 1
    dtype = np.dtype(np.float64)

    def __init__(self, n: int):
        self.n = int(n)

    def block(self, start: int, stop: int) -> np.ndarray:
        """Samples ``start`` to ``stop`` (0 <= start <= stop <= n)."""
        raise NotImplementedError

    @property
    def shape(self) -> tuple[int]:
        return (self.n,)

    @property
    def size(self) -> int:
        return self.n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, key: slice) -> np.ndarray:
        if not isinstance(key, slice) or key.step not in (None, 1):
            raise TypeError(f"a Signal is read by contiguous slices, not {key!r}")
        start, stop, _ = key.indices(self.n)
        return self.block(start, max(start, stop))

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        return np.asarray(self.block(0, self.n), dtype=dtype)

    def blocks(self, size: int = BLOCK) -> Iterator[np.ndarray]:
        """The signal in consecutive blocks of ``size`` samples."""
        for start in range(0, self.n, size):
            yield self.block(start, min(start + size, self.n))

    def mean(self, *args: Any, **kwargs: Any) -> float:
        """Mean over the whole signal (block sums)."""
        return float(np.float64(sum(float(np.sum(b)) for b in self.blocks())) / self.n)

    def std(self, *args: Any, ddof: int = 0, **kwargs: Any) -> float:
        """Standard deviation as ``np.std`` (mean first, then the squared deviations), block by block."""
        mean = self.mean()
        ssd = sum(float(np.sum((b - mean) ** 2)) for b in self.blocks())
        return float(np.sqrt(np.float64(ssd) / (self.n - ddof)))

    def ptp(self) -> float:
        """Range (max - min) over the whole signal."""
        lo, hi = np.inf, -np.inf
        for b in self.blocks():
            lo, hi = min(lo, float(b.min())), max(hi, float(b.max()))
        return hi - lo

    def _op(self, other: Any, fn: Callable[[Any, Any], Any], *, reflect: bool = False) -> Signal:
        operands = (other, self) if reflect else (self, other)
        return Combined(fn, operands)

    def __add__(self, other: Any) -> Signal:
        return self._op(other, operator.add)

    def __radd__(self, other: Any) -> Signal:
        return self._op(other, operator.add, reflect=True)

    def __sub__(self, other: Any) -> Signal:
        return self._op(other, operator.sub)

    def __rsub__(self, other: Any) -> Signal:
        return self._op(other, operator.sub, reflect=True)

    def __mul__(self, other: Any) -> Signal:
        return self._op(other, operator.mul)

    def __rmul__(self, other: Any) -> Signal:
        return self._op(other, operator.mul, reflect=True)

    def __truediv__(self, other: Any) -> Signal:
        return self._op(other, operator.truediv)

    def __rtruediv__(self, other: Any) -> Signal:
        return self._op(other, operator.truediv, reflect=True)

    def __neg__(self) -> Signal:
        return Combined(operator.neg, (self,))


class ArraySignal(Signal):
    """A signal held in memory (blocks are views)."""

    def __init__(self, values: np.ndarray):
        super().__init__(values.shape[-1])
        self.values = values

    def block(self, start: int, stop: int) -> np.ndarray:
        return np.asarray(self.values[start:stop], dtype=float)


class Stored(Signal):
    """``n`` values of a :class:`FloatFile` from ``pos`` on; ``view``: their memory map (the channel's
    ``values``), never touched by block reads."""

    def __init__(self, store: FloatFile, pos: int, n: int):
        super().__init__(n)
        self.store, self.pos = store, pos
        self.view = store.view(pos, n)

    def block(self, start: int, stop: int) -> np.ndarray:
        return self.store.read(self.pos + start, stop - start)


class Shifted(Signal):
    """Samples ``offset`` to ``offset + n`` of another signal."""

    def __init__(self, source: Signal, offset: int, n: int):
        super().__init__(n)
        self.source, self.offset = source, offset

    def block(self, start: int, stop: int) -> np.ndarray:
        return self.source.block(self.offset + start, self.offset + stop)


class Combined(Signal):
    """``fn`` of signals (and constants), evaluated per block."""

    def __init__(self, fn: Callable[..., Any], operands: tuple[Any, ...]):
        lengths = {o.n for o in operands if isinstance(o, Signal)}
        if len(lengths) != 1:
            raise ValueError(f"signals of different lengths combined: {sorted(lengths)}")
        super().__init__(lengths.pop())
        self.fn, self.operands = fn, operands

    def block(self, start: int, stop: int) -> np.ndarray:
        args = [o.block(start, stop) if isinstance(o, Signal) else o for o in self.operands]
        return np.asarray(self.fn(*args), dtype=float)


class Filtered(Signal):
    """A filter ``fn`` whose output at a sample depends on the ``halo`` samples either side only, and
    at the record ends on the first or last ``min_length`` samples (e.g. scipy's savgol_filter, mode
    ``interp``): each block is filtered with that margin of the source and cut back, so it equals
    the filter of the whole record."""

    def __init__(self, source: Signal, fn: Callable[[np.ndarray], np.ndarray], *, halo: int, min_length: int):
        super().__init__(source.n)
        self.source, self.fn, self.halo, self.min_length = source, fn, halo, min_length

    def block(self, start: int, stop: int) -> np.ndarray:
        lo = max(0, min(start - self.halo, self.n - self.min_length))
        hi = min(self.n, max(stop + self.halo, self.min_length))
        return self.fn(self.source.block(lo, hi))[start - lo : stop - lo]


def as_signal(x: Signal | np.ndarray) -> Signal:
    """``x`` as a :class:`Signal` (an array wrapped, not copied)."""
    return x if isinstance(x, Signal) else ArraySignal(np.asarray(x, dtype=float))
