"""The band a session's input drove, and whether an FRF has coherent content in it.

Summary peaks (rig.analysis.pipeline) are searched only inside the driven band, and the FRF plots
(rig.analysis.report) shade what lies outside it: outside it the FRF is the ratio of two noise floors.

Driven band, in order of preference:

* ``plan``: the session's ``plan.yaml`` attachment, when every signal driving the reference's
  target (wheelpan or aero) has a frequency range: ``swept_sine`` from ``f_start_hz`` to
  ``f_stop_hz``, ``sine_dwell`` at ``frequency_hz``; the union over those signals.
* ``input_psd``: otherwise (roads, steps, drive-file replays, imported logs without a plan), the lines
  where the reference input's PSD is at least :data:`DRIVEN_PSD_FRACTION` of its largest value in the
  analysis band, first to last. A displacement input is weighted by ``(2 pi f)^2`` first (its velocity
  PSD): rig sweeps and roads have a flat velocity spectrum (seed 002, N = 1), so the threshold does
  not cut the top of a sweep whose displacement falls by 32 dB over 0.5-20 Hz.

Either band is widened by :data:`LEAKAGE_LINES` lines on each side (the Hann main lobe's half-width)
and clipped to the analysis band.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

DRIVEN_PSD_FRACTION = 0.01
LEAKAGE_LINES = 2
COHERENT_FRACTION = 0.5
"""An FRF has coherent content when at least this fraction of its driven-band lines reach the
coherence threshold (FrfOptions.coherence_min); otherwise the summary reports no peak."""


@dataclass(frozen=True)
class DrivenBand:
    """The driven band ``lo_hz``..``hi_hz`` (Hz) and where it came from (``plan`` or ``input_psd``)."""

    lo_hz: float
    hi_hz: float
    source: str

    def mask(self, f_hz: np.ndarray) -> np.ndarray:
        """True on the lines inside the band."""
        return (f_hz >= self.lo_hz) & (f_hz <= self.hi_hz)


def plan_range_hz(plan_yaml: bytes | None, target: str) -> tuple[float, float] | None:
    """The frequency range the plan's ``target`` signals (``wheelpan`` or ``aero``) sweep or dwell
    over; None without a plan, when it does not parse, has no such signal, or one of them has no
    frequency (a road, a step, a replay)."""
    if plan_yaml is None:
        return None
    try:
        raw: Any = yaml.safe_load(plan_yaml.decode())
    except (yaml.YAMLError, UnicodeDecodeError):
        return None
    specs = raw.get(target) if isinstance(raw, dict) else None
    if not isinstance(specs, list) or not specs:
        return None
    lo, hi = np.inf, -np.inf
    for spec in specs:
        if not isinstance(spec, dict):
            return None
        kind = spec.get("type")
        if kind == "swept_sine":
            fs = (spec.get("f_start_hz"), spec.get("f_stop_hz"))
        elif kind == "sine_dwell":
            fs = (spec.get("frequency_hz"),) * 2
        else:
            return None
        if not all(isinstance(f, int | float) and f > 0 for f in fs):
            return None
        lo, hi = min(lo, *fs), max(hi, *fs)
    return float(lo), float(hi)


def psd_range_hz(
    f_hz: np.ndarray, g_xx: np.ndarray, band_hz: tuple[float, float], *, displacement: bool
) -> tuple[float, float] | None:
    """First and last line of the analysis band where the input PSD (velocity PSD for a displacement
    input) is >= DRIVEN_PSD_FRACTION of its peak there; None when the input has no power in band."""
    in_band = (f_hz >= band_hz[0]) & (f_hz <= band_hz[1])
    g = np.where(in_band, g_xx * ((2 * np.pi * f_hz) ** 2 if displacement else 1.0), 0.0)
    g = np.nan_to_num(g, nan=0.0, posinf=0.0)
    peak = float(g.max()) if g.size else 0.0
    if peak <= 0:
        return None
    lines = np.flatnonzero(g >= DRIVEN_PSD_FRACTION * peak)
    return float(f_hz[lines[0]]), float(f_hz[lines[-1]])


def driven_band(
    f_hz: np.ndarray,
    g_xx: np.ndarray,
    band_hz: tuple[float, float],
    *,
    plan_yaml: bytes | None,
    reference: str,
    displacement: bool,
) -> DrivenBand:
    """The driven band of a session (module docstring): from the plan when it gives one for the
    reference's target, else from the reference input's PSD ``g_xx`` on ``f_hz``; the analysis band
    when neither does."""
    target = "aero" if reference.startswith("cmd_aero_") else "wheelpan"
    rng, source = plan_range_hz(plan_yaml, target), "plan"
    if rng is None:
        rng, source = psd_range_hz(f_hz, g_xx, band_hz, displacement=displacement), "input_psd"
    if rng is None:
        return DrivenBand(band_hz[0], band_hz[1], "analysis_band")
    df = float(f_hz[1] - f_hz[0]) if f_hz.size > 1 else 0.0
    return DrivenBand(
        max(band_hz[0], rng[0] - LEAKAGE_LINES * df), min(band_hz[1], rng[1] + LEAKAGE_LINES * df), source
    )


def is_coherent(coherence: np.ndarray, driven: np.ndarray, coherence_min: float) -> bool:
    """True when at least COHERENT_FRACTION of the ``driven`` lines reach ``coherence_min``."""
    n = int(driven.sum())
    return n > 0 and int((coherence[driven] >= coherence_min).sum()) >= COHERENT_FRACTION * n
