"""A fixed-step loop paced against the wall clock with absolute deadlines.

Deadline k is ``t0 + k * period`` (``next += period``, never ``sleep(period)``), so the loop has no
drift: simulated time minus wall time stays bounded by the lateness. A step that starts more than
``skip_after_s`` late skips the missed deadlines (counted as overruns) instead of bursting to catch
up. Lateness (start time minus deadline) is kept in a fixed histogram of 1 us bins up to 50 ms (no
allocation per step; 2 us bins up to 20 ms, the exact maximum kept aside), for whole-run
p50/p99/max, and in a window the status frame reads and resets.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

_BIN_S = 2e-6
_BINS = 10_000


@dataclass(frozen=True)
class LatenessStats:
    """Step lateness summary (s) and counts. JSON keys: ``steps``, ``lateness_p50_s``,
    ``lateness_p99_s``, ``lateness_max_s``, ``overruns``, ``skipped_steps``."""

    steps: int
    p50_s: float
    p99_s: float
    max_s: float
    overruns: int
    skipped_steps: int

    def to_json(self) -> dict[str, float | int]:
        """The JSON form (class docstring)."""
        return {
            "steps": self.steps,
            "lateness_p50_s": self.p50_s,
            "lateness_p99_s": self.p99_s,
            "lateness_max_s": self.max_s,
            "overruns": self.overruns,
            "skipped_steps": self.skipped_steps,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, float | int]) -> LatenessStats:
        """Back from :meth:`to_json` (e.g. a process's exit summary)."""
        return cls(
            steps=int(data["steps"]),
            p50_s=float(data["lateness_p50_s"]),
            p99_s=float(data["lateness_p99_s"]),
            max_s=float(data["lateness_max_s"]),
            overruns=int(data["overruns"]),
            skipped_steps=int(data["skipped_steps"]),
        )


class _Histogram:
    def __init__(self) -> None:
        self.counts = np.zeros(_BINS, dtype=np.int64)
        self.n = 0
        self.max_s = 0.0
        self.overruns = 0
        self.skipped = 0

    def add(self, late_s: float) -> None:
        k = int(late_s / _BIN_S)
        self.counts[k if k < _BINS else _BINS - 1] += 1
        self.n += 1
        if late_s > self.max_s:
            self.max_s = late_s

    def percentile_s(self, q: float) -> float:
        if self.n == 0:
            return 0.0
        k = int(np.searchsorted(np.cumsum(self.counts), q * self.n, side="left"))
        return (k + 0.5) * _BIN_S

    def stats(self) -> LatenessStats:
        return LatenessStats(
            steps=self.n,
            p50_s=self.percentile_s(0.5),
            p99_s=self.percentile_s(0.99),
            max_s=self.max_s,
            overruns=self.overruns,
            skipped_steps=self.skipped,
        )

    def reset(self) -> None:
        self.counts.fill(0)
        self.n = 0
        self.max_s = 0.0
        self.overruns = 0
        self.skipped = 0


class Pacer:
    """Absolute-deadline pacing: call :meth:`start` once, then :meth:`wait` before every step.

    :meth:`wait` returns the index of the deadline the step belongs to (it jumps on a skip).
    """

    def __init__(
        self, period_s: float, *, skip_after_s: float = 0.005, clock=time.monotonic, sleep=time.sleep
    ) -> None:
        self.period_s = period_s
        self.skip_after_s = skip_after_s
        self._clock = clock
        self._sleep = sleep
        self.t0 = 0.0
        self.index = -1
        self.total = _Histogram()
        self.window = _Histogram()

    def start(self, *, freeze_gc: bool = True) -> None:
        """Fix t0 = now; with ``freeze_gc``, disable the cyclic GC and freeze what set-up allocated."""
        if freeze_gc:
            gc.collect()
            gc.disable()
            gc.freeze()
        self.t0 = self._clock()
        self.index = -1

    def deadline(self, index: int) -> float:
        return self.t0 + index * self.period_s

    def wait(self) -> int:
        """Sleep until the next deadline; record lateness; skip ahead if far behind."""
        self.index += 1
        target = self.deadline(self.index)
        now = self._clock()
        if now < target:
            self._sleep(target - now)
            now = self._clock()
        late = now - target
        if late > self.skip_after_s:
            missed = int(late // self.period_s)
            self.index += missed
            for hist in (self.total, self.window):
                hist.skipped += missed
                hist.overruns += 1
        elif late > self.period_s:
            self.total.overruns += 1
            self.window.overruns += 1
        self.total.add(late)
        self.window.add(late)
        return self.index

    def sim_minus_wall_s(self) -> float:
        """Simulated time of the current step minus elapsed wall time (<= 0, bounded by the lateness)."""
        return self.index * self.period_s - (self._clock() - self.t0)

    def take_window(self) -> LatenessStats:
        """Stats since the previous call (for the 100 ms status frame), then reset the window."""
        stats = self.window.stats()
        self.window.reset()
        return stats

    def stats(self) -> LatenessStats:
        """Whole-run stats."""
        return self.total.stats()
