"""Rate change of a uniformly sampled signal through an anti-aliasing filter: the one place for it (the
import of channels faster than the session grid, rig.io.session; the track drive files, rig.track.drive;
an iteration target at another rate than the drive, rig.iterate.target)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

POLYPHASE_WINDOW = "kaiser(5.0)"
"""The FIR design of scipy.signal.resample_poly's default window (Kaiser, beta 5)."""


def polyphase(x: np.ndarray, rate_in_hz: float, rate_out_hz: float) -> tuple[np.ndarray, int, int]:
    """``x`` (time on the last axis) from ``rate_in_hz`` to ``rate_out_hz`` by scipy.signal.resample_poly:
    up-sample by ``up``, low-pass FIR (:data:`POLYPHASE_WINDOW`, cut-off at the lower of the two Nyquist
    frequencies), down-sample by ``down`` (``up/down`` the rate ratio as a fraction, denominator <= 1000),
    the ends extended by a line through them (``padtype="line"``: a held value stays held). Returns the
    samples (the first at the first input time) and ``(up, down)``."""
    from scipy import signal  # imported here: scipy.signal takes about a second to import

    ratio = Fraction(rate_out_hz / rate_in_hz).limit_denominator(1000)
    y = signal.resample_poly(x, ratio.numerator, ratio.denominator, axis=-1, padtype="line")
    return y, ratio.numerator, ratio.denominator
