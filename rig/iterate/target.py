"""The responses to reproduce: target channels read by role from a session MCAP or an imported car log.

A rig session and a ``rig import``-ed car log are both sessions (rig/daq/format.py), so one reader
serves both: :func:`rig.analysis.reader.read_session` then :meth:`Session.aligned` on the channel
roles (TEAM.md "Signal roles"). Channels are response roles (``damper_<c>``, ``acc_sprung_<p>``,
``acc_unsprung_<c>``, ``load_<c>``, ``gyro_<axis>``); names are case-insensitive (``damper_FL``).

The record is cut to a window: ``window_s = (start, end)`` in seconds from the first common sample,
else the active part (quiet ends, where every channel stays below ``QUIET_FRACTION`` of its peak
deviation from its median, trimmed with ``margin_s`` kept). Each channel's mean over the window is
removed (damper pots and load cells carry static offsets the wheelpans cannot change).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.analysis.reader import read_session
from rig.core.corners import CORNERS
from rig.core.protocol import SIGNAL_ROLES
from rig.core.resample import polyphase
from rig.errors import RigError

DEFAULT_CHANNELS = tuple(f"damper_{c}" for c in CORNERS)
RESPONSE_FAMILIES = ("damper_", "acc_sprung_", "acc_unsprung_", "load_", "gyro_")
RESPONSE_ROLES = tuple(sorted(r for r in set(SIGNAL_ROLES.values()) if r.startswith(RESPONSE_FAMILIES)))
WHEELPAN_ROLES = tuple(f"wheelpan_{c}" for c in CORNERS)
QUIET_FRACTION = 0.02


@dataclass(frozen=True)
class Target:
    """Target responses on a uniform grid: ``values`` (channels, n) at ``fs_hz``, window mean removed.

    ``t0_s``: time of sample 0 on the source session's time base; ``wheelpan_m`` (4, n): the target
    session's wheelpan position feedback when it has one (a rig session), else None.
    """

    source: str
    channels: tuple[str, ...]
    fs_hz: float
    t0_s: float
    values: np.ndarray
    wheelpan_m: np.ndarray | None

    @property
    def n(self) -> int:
        return int(self.values.shape[-1])

    @property
    def duration_s(self) -> float:
        return self.n / self.fs_hz


def parse_channels(names: Sequence[str] | str | None) -> tuple[str, ...]:
    """Channel roles from names (comma-separated string or sequence; case-insensitive).

    An unknown name raises one-line :class:`RigError` listing the valid roles."""
    if names is None:
        return DEFAULT_CHANNELS
    items = names.split(",") if isinstance(names, str) else list(names)
    out: list[str] = []
    for raw in items:
        name = raw.strip().lower()
        if not name:
            continue
        if name not in RESPONSE_ROLES:
            raise RigError(
                f"--channels: unknown channel {raw.strip()!r} (valid: {', '.join(RESPONSE_ROLES)})"
            )
        if name not in out:
            out.append(name)
    if not out:
        raise RigError("--channels: no channel given")
    return tuple(out)


def load_target(
    path: str | Path,
    channels: Sequence[str] | str | None = None,
    *,
    fs_hz: float | None = None,
    window_s: tuple[float, float] | None = None,
    margin_s: float = 0.5,
    min_duration_s: float = 2.0,
) -> Target:
    """Read the target channels of a session (module docstring); resampled to ``fs_hz`` if given.

    One-line :class:`RigError` for an unknown channel, a channel the target lacks, or a window
    shorter than ``min_duration_s``."""
    roles = parse_channels(channels)
    session = read_session(path, allow_truncated=True)
    missing = [r for r in roles if r not in session.channels]
    if missing:
        have = sorted(r for r in session.channels if r in RESPONSE_ROLES)
        raise RigError(
            f"{path}: target has no channel {missing[0]} (has: {', '.join(have) or 'no response channels'})"
        )
    with_wheelpan = all(r in session.channels for r in WHEELPAN_ROLES)
    wanted = [*roles, *WHEELPAN_ROLES] if with_wheelpan else list(roles)
    t, values = session.aligned(wanted)
    src_fs = 1.0 / float(t[1] - t[0]) if t.size > 1 else 0.0
    if t.size < 2:
        raise RigError(f"{path}: target too short: {t.size} common samples of {', '.join(roles)}")
    if fs_hz is not None and abs(src_fs - fs_hz) > 1e-6 * fs_hz:
        values = polyphase(values, src_fs, fs_hz)[0]
        t = t[0] + np.arange(values.shape[-1]) / fs_hz
        src_fs = fs_hz
    k0, k1 = _window(values[: len(roles)], src_fs, window_s=window_s, margin_s=margin_s, path=path)
    values = values[:, k0:k1]
    duration = values.shape[-1] / src_fs
    if duration < min_duration_s:
        raise RigError(
            f"{path}: target too short: {duration:.2f} s of {', '.join(roles)} (need >= {min_duration_s:g} s)"
        )
    values = values - values.mean(axis=-1, keepdims=True)
    return Target(
        source=str(path),
        channels=roles,
        fs_hz=src_fs,
        t0_s=float(t[k0]),
        values=values[: len(roles)],
        wheelpan_m=values[len(roles) :] if with_wheelpan else None,
    )


def _window(
    values: np.ndarray,
    fs_hz: float,
    *,
    window_s: tuple[float, float] | None,
    margin_s: float,
    path: str | Path,
) -> tuple[int, int]:
    n = values.shape[-1]
    if window_s is not None:
        start, end = window_s
        if not 0 <= start < end:
            raise RigError(f"--window: expected 0 <= START < END, got {start:g}:{end:g}")
        k0, k1 = round(start * fs_hz), min(n, round(end * fs_hz))
        if k0 >= n:
            raise RigError(
                f"{path}: --window starts at {start:g} s, after the target's end ({n / fs_hz:.2f} s)"
            )
        return k0, k1
    dev = np.abs(values - np.median(values, axis=-1, keepdims=True))
    peak = dev.max(axis=-1, keepdims=True)
    active = np.any(dev > QUIET_FRACTION * np.where(peak > 0, peak, np.inf), axis=0)
    if not active.any():
        return 0, n
    idx = np.flatnonzero(active)
    margin = round(margin_s * fs_hz)
    return max(0, int(idx[0]) - margin), min(n, int(idx[-1]) + 1 + margin)
