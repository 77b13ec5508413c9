"""Options, per-iteration records, error metrics and the outputs of ``rig iterate``.

Metrics (per channel, over the target window, never the pads):

* ``rms_error``: time mode, ``rms(B(target - response)) / rms(B(target))`` with ``B`` the zero-phase
  band limit of the iteration band (``band_hz``; a Fourier mask with half-octave cosine skirts);
  psd mode, ``|rms(B response) / rms(B target) - 1|`` (random phases: only levels compare);
* ``rms_error_broadband``: the same without ``B`` (includes the sensor noise of both records);
* ``psd_error_db``: largest ``|10 log10(P_response / P_target)|`` over the third-octave bands of
  :data:`PSD_BANDS_HZ` (band-mean one-sided PSD, both records by the same estimator: one window over
  the whole target window, so the lowest band, 0.45-0.56 Hz, holds a few lines even for a 10 s
  target; Hann in time mode, boxcar in psd mode, where the response is one period of a periodic
  signal and the boxcar is exact).

Outputs in OUTDIR: ``drive.csv`` + ``drive_plan.yaml`` (the best drive; ``rig controller
drive_plan.yaml`` plays it), ``convergence.md`` / ``convergence.json`` (the table),
``overlay_time.png`` / ``overlay_psd.png`` (target vs best achieved), ``summary.json``, and
``runs/<label>/`` with each run's session files.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from rig.core.results import JsonFields, dumps, jsonable

PSD_BANDS_HZ = (0.5, 20.0)


@dataclass(frozen=True, kw_only=True)
class IterateOptions:
    """Settings of one ``rig iterate`` (keyword-only).

    ``tol``: time mode, the largest in-band RMS error allowed (fraction, default 0.05); psd mode,
    the largest band error (dB, default 1.0). ``gain``: the update gain. ``band_hz``: the iteration
    band. ``pad_s``: quiet lead and tail around the target (room for the inverse's non-causal part).
    ``frf_s``/``frf_v_rms_m_per_s``/``frf_block_s``: the broadband FRF run (time mode).
    ``frf_block_s`` is also the block of the psd mode's share estimate.
    ``reg``: Tikhonov factor relative to the largest singular value per line (time mode; rig
    iterate scales each channel by 1 / RMS of its target first, so mixed units weigh alike).
    ``patience``/``min_improvement``: stop when the best error has not fallen by this fraction
    for this many iterations. ``baseline``: first run a plain replay of the target's wheelpan
    feedback (when the target has it) to show what iteration buys. ``seed``: the random phases of
    the FRF drive and the psd multisine. ``psd_v_rms_m_per_s``: the psd mode's first drive level.
    ``command_buffer_s``: a drive file is known in advance, so it is played through the car's command
    jitter buffer (``rig.command_buffer_s`` of the rig file) of this length when the rig file has none
    (0: as the rig file says); without one, bus and scheduling jitter on a loaded machine is played
    back as drive error that differs in every run (6-8 % RMS measured on a loaded 2-core machine).
    The band 0.8-30 Hz: below about 0.8 Hz every response of a car to wheelpan displacement falls
    as f^2 (the body follows the wheelpans), so a target's content there is mostly noise and its
    inverse mostly drive; the time-mode drive is not controlled (nor recovered) below the band.
    """

    mode: str = "time"
    max_iter: int = 8
    tol: float | None = None
    gain: float = 1.0
    band_hz: tuple[float, float] = (0.8, 30.0)
    pad_s: float = 1.5
    frf_s: float = 16.0
    frf_v_rms_m_per_s: float = 0.05
    frf_block_s: float = 4.0
    reg: float = 0.01
    patience: int = 2
    min_improvement: float = 0.02
    baseline: bool = True
    seed: int = 0
    psd_v_rms_m_per_s: float = 0.05
    command_buffer_s: float = 0.25

    @property
    def tolerance(self) -> float:
        return self.tol if self.tol is not None else (0.05 if self.mode == "time" else 1.0)


@dataclass(frozen=True)
class IterationRecord(JsonFields):
    """One run: its iteration (0: the plain replay) and label, error metrics per channel (module
    docstring), drive peak and RMS (m), wall time, the response's alignment offset (s) and ``extra``: the
    runner's information and ``psd_band_db`` (signed dB per channel and third-octave band). JSON: the
    fields."""

    iteration: int
    label: str
    rms_error: Mapping[str, float]
    rms_error_broadband: Mapping[str, float]
    psd_error_db: Mapping[str, float]
    drive_peak_m: float
    drive_rms_m: float
    wall_s: float
    offset_s: float
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def max_rms_error(self) -> float:
        return max(self.rms_error.values())

    @property
    def max_psd_error_db(self) -> float:
        return max(self.psd_error_db.values())


@dataclass(frozen=True)
class TargetInfo(JsonFields):
    """The target: its source file, the window's length and start in it (s) and the sample rate (Hz)."""

    source: str
    duration_s: float
    fs_hz: float
    t0_s: float


@dataclass(frozen=True)
class FrfRunInfo(JsonFields):
    """The broadband FRF run: its length and wall time (s), the Tikhonov factor, and over the band the
    median condition number of the inputs and per channel the median multiple coherence."""

    duration_s: float
    wall_s: float
    reg: float
    condition_median: float
    multiple_coherence_median: Mapping[str, float]


@dataclass(frozen=True)
class IterateResult:
    """The outcome: converged or why it stopped, every run, the best one, the target, the grid (pads and
    where the drive starts in the target, s), the options, the wall time, the baseline note (when a
    plain replay was tried), the FRF run and the files (name -> path).

    JSON (summary.json, ``rig iterate --json``): ``mode``, ``converged``, ``stop``, ``reason``,
    ``tolerance``, ``channels``, ``iterations``, ``best_iteration``, ``best`` (the record), ``records``,
    ``files``, ``target``, ``drive_t0_in_target_s``, ``pad_s``, ``options``, ``wall_s``, and
    ``baseline`` and ``frf`` when present."""

    mode: str
    converged: bool
    stop: str
    reason: str
    records: tuple[IterationRecord, ...]
    best: int | None
    outdir: Path
    channels: tuple[str, ...]
    tolerance: float
    target: TargetInfo
    drive_t0_in_target_s: float
    pad_s: float
    options: IterateOptions
    wall_s: float
    baseline: str | None = None
    frf: FrfRunInfo | None = None
    files: Mapping[str, str] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return 0 if self.converged else 1

    def best_record(self) -> IterationRecord | None:
        return next((r for r in self.records if r.iteration == self.best), None)

    def to_json(self) -> dict[str, Any]:
        out = {
            "mode": self.mode,
            "converged": self.converged,
            "stop": self.stop,
            "reason": self.reason,
            "tolerance": self.tolerance,
            "channels": self.channels,
            "iterations": len([r for r in self.records if r.iteration > 0]),
            "best_iteration": self.best,
            "best": self.best_record(),
            "records": self.records,
            "files": self.files,
            "target": self.target,
            "drive_t0_in_target_s": self.drive_t0_in_target_s,
            "pad_s": self.pad_s,
            "options": dataclasses.asdict(self.options),
            "wall_s": self.wall_s,
            "baseline": self.baseline,
            "frf": self.frf,
        }
        return jsonable({k: v for k, v in out.items() if v is not None or k not in ("baseline", "frf")})


def band_weight(f_hz: np.ndarray, band_hz: tuple[float, float]) -> np.ndarray:
    """1 on ``band_hz``, half-octave cosine skirts either side, 0 beyond (zero-phase mask)."""
    lo, hi = band_hz
    f = np.asarray(f_hz, dtype=float)
    w = ((f >= lo) & (f <= hi)).astype(float)
    low = (f > lo / np.sqrt(2)) & (f < lo)
    w[low] = 0.5 * (1 - np.cos(np.pi * np.log2(f[low] * np.sqrt(2) / lo) * 2))
    high = (f > hi) & (f < hi * np.sqrt(2))
    w[high] = 0.5 * (1 + np.cos(np.pi * np.log2(f[high] / hi) * 2))
    return w


def band_limit(x: np.ndarray, fs_hz: float, band_hz: tuple[float, float]) -> np.ndarray:
    """Zero-phase band limit along the last axis (Fourier mask :func:`band_weight`)."""
    n = x.shape[-1]
    w = band_weight(np.fft.rfftfreq(n, 1.0 / fs_hz), band_hz)
    return np.fft.irfft(np.fft.rfft(x, axis=-1) * w, n=n, axis=-1)


def third_octave_bands(lo_hz: float = PSD_BANDS_HZ[0], hi_hz: float = PSD_BANDS_HZ[1]) -> np.ndarray:
    """Base-10 third-octave bands (IEC 61260: f_c = 10^(k/10), edges f_c 10^(+-1/20)) whose centres lie
    in ``[lo_hz, hi_hz]``: array (3, bands) of lower edge, centre, upper edge."""
    k = np.arange(np.ceil(10 * np.log10(lo_hz) - 1e-9), np.floor(10 * np.log10(hi_hz) + 1e-9) + 1)
    fc = 10.0 ** (k / 10)
    return np.stack([fc * 10 ** (-1 / 20), fc, fc * 10 ** (1 / 20)])


def band_psd(
    x: np.ndarray, fs_hz: float, *, nperseg: int, bands: np.ndarray | None = None, window: str = "hann"
) -> np.ndarray:
    """Band-mean one-sided PSD (unit^2/Hz) per channel and band: (channels, bands).

    Welch, ``window`` (Hann; ``boxcar`` for one period of a periodic signal, where it is exact and
    leaks nothing into neighbouring bands), 50 % overlap, ``nperseg`` samples; a band with no line
    takes the PSD interpolated at its centre."""
    bands = third_octave_bands() if bands is None else bands
    f, pxx = signal.welch(x, fs=fs_hz, window=window, nperseg=min(nperseg, x.shape[-1]), detrend="constant")
    return band_mean(f, pxx, bands)


def band_mean(f_hz: np.ndarray, x: np.ndarray, bands: np.ndarray) -> np.ndarray:
    """Mean of ``x`` (..., freq) over the lines of each band (``bands`` (3, bands), lower edge
    inclusive); a band with no line takes ``x`` interpolated at its centre: (..., bands)."""
    out = np.empty((*x.shape[:-1], bands.shape[1]))
    for b in range(bands.shape[1]):
        sel = (f_hz >= bands[0, b]) & (f_hz < bands[2, b])
        if sel.any():
            out[..., b] = x[..., sel].mean(axis=-1)
        else:
            rows = x.reshape(-1, x.shape[-1])
            out[..., b] = np.array([np.interp(bands[1, b], f_hz, r) for r in rows]).reshape(x.shape[:-1])
    return out


def metrics(
    target: np.ndarray,
    response: np.ndarray,
    fs_hz: float,
    *,
    window: slice,
    band_hz: tuple[float, float],
    nperseg: int,
    levels_only: bool = False,
    window_name: str = "hann",
) -> tuple[dict[int, float], dict[int, float], dict[int, float]]:
    """(rms_error, rms_error_broadband, psd_error_db) per channel index (module docstring)."""
    t_b = band_limit(target, fs_hz, band_hz)[:, window]
    y_b = band_limit(response, fs_hz, band_hz)[:, window]
    t_w, y_w = target[:, window], response[:, window]
    t_w = t_w - t_w.mean(axis=-1, keepdims=True)
    y_w = y_w - y_w.mean(axis=-1, keepdims=True)

    def rms(a: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean(a**2, axis=-1))

    if levels_only:
        err = np.abs(rms(y_b) / rms(t_b) - 1)
        broad = np.abs(rms(y_w) / rms(t_w) - 1)
    else:
        err = rms(t_b - y_b) / rms(t_b)
        broad = rms(t_w - y_w) / rms(t_w)
    p_t = band_psd(t_w, fs_hz, nperseg=nperseg, window=window_name)
    p_y = band_psd(y_w, fs_hz, nperseg=nperseg, window=window_name)
    with np.errstate(divide="ignore", invalid="ignore"):
        db = np.nan_to_num(np.abs(10 * np.log10(p_y / p_t)), nan=np.inf, posinf=np.inf)
    n = target.shape[0]
    return (
        {i: float(err[i]) for i in range(n)},
        {i: float(broad[i]) for i in range(n)},
        {i: float(db[i].max()) for i in range(n)},
    )


def convergence_markdown(result: IterateResult) -> str:
    """The convergence table: one row per run, RMS error (%) and PSD error (dB) per channel."""
    chans = result.channels
    head = "| iter | run | " + " | ".join(f"{c} RMS %" for c in chans) + " | "
    head += " | ".join(f"{c} PSD dB" for c in chans) + " | peak drive mm |"
    lines = [
        f"# rig iterate ({result.mode} mode): {'converged' if result.converged else 'not converged'}",
        "",
        f"Stop: {result.stop}. {result.reason}",
        "",
        "RMS error: "
        + (
            "in-band RMS of (target - achieved) / RMS target"
            if result.mode == "time"
            else "|RMS achieved / RMS target - 1| in band"
        )
        + " over the target window; PSD error: largest |dB| over the third-octave bands "
        f"{PSD_BANDS_HZ[0]:g}-{PSD_BANDS_HZ[1]:g} Hz. Tolerance {result.tolerance:g}"
        f"{'' if result.mode == 'time' else ' dB'}.",
        "",
        head,
        "|" + "---|" * (3 + 2 * len(chans)),
    ]
    for r in result.records:
        mark = " *" if r.iteration == result.best else ""
        cells = [f"{100 * r.rms_error[c]:.2f}" for c in chans] + [f"{r.psd_error_db[c]:.2f}" for c in chans]
        lines.append(
            f"| {r.iteration}{mark} | {r.label} | " + " | ".join(cells) + f" | {1e3 * r.drive_peak_m:.2f} |"
        )
    lines += ["", "`*` best run (its drive is drive.csv)."]
    return "\n".join(lines) + "\n"


def write_outputs(
    result: IterateResult,
    *,
    fs_hz: float,
    target: np.ndarray,
    achieved: np.ndarray | None,
    window: slice,
    nperseg: int,
) -> IterateResult:
    """convergence.md/.json, overlay plots (Agg) and summary.json into ``result.outdir``; returns the
    result with these files (summary.json lists the others)."""
    out = result.outdir
    (out / "convergence.md").write_text(convergence_markdown(result))
    table = {
        "channels": list(result.channels),
        "rows": [
            {
                "iteration": r.iteration,
                "label": r.label,
                "rms_error": r.rms_error,
                "rms_error_broadband": r.rms_error_broadband,
                "psd_error_db": r.psd_error_db,
                "drive_peak_m": r.drive_peak_m,
            }
            for r in result.records
        ],
    }
    (out / "convergence.json").write_text(dumps(table, indent=1))
    files = {
        **result.files,
        "convergence_md": str(out / "convergence.md"),
        "convergence_json": str(out / "convergence.json"),
    }
    if achieved is not None:
        plots = _plots(
            out,
            result.channels,
            fs_hz=fs_hz,
            target=target,
            achieved=achieved,
            window=window,
            nperseg=nperseg,
        )
        files.update(plots)
    result = dataclasses.replace(result, files=files)
    (out / "summary.json").write_text(dumps(result.to_json(), indent=1))
    return dataclasses.replace(result, files={**files, "summary": str(out / "summary.json")})


def _plots(
    out: Path,
    channels: tuple[str, ...],
    *,
    fs_hz: float,
    target: np.ndarray,
    achieved: np.ndarray,
    window: slice,
    nperseg: int,
) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_w, y_w = target[:, window], achieved[:, window]
    t = np.arange(t_w.shape[-1]) / fs_hz
    n = len(channels)
    fig, axes = plt.subplots(n, 1, figsize=(9, 1.9 * n + 0.6), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(t, t_w[i], lw=1.0, label="target")
        ax.plot(t, y_w[i], lw=0.8, label="achieved")
        ax.set_ylabel(channels[i])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("time in target window (s)")
    fig.tight_layout()
    fig.savefig(out / "overlay_time.png", dpi=90)
    plt.close(fig)
    f, p_t = signal.welch(t_w, fs=fs_hz, nperseg=min(nperseg, t_w.shape[-1]))
    _, p_y = signal.welch(y_w, fs=fs_hz, nperseg=min(nperseg, y_w.shape[-1]))
    fig, axes = plt.subplots(n, 1, figsize=(9, 1.9 * n + 0.6), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.loglog(f[1:], p_t[i, 1:], lw=1.0, label="target")
        ax.loglog(f[1:], p_y[i, 1:], lw=0.8, label="achieved")
        ax.set_ylabel(f"{channels[i]} PSD")
        ax.set_xlim(0.3, 40)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("frequency (Hz)")
    fig.tight_layout()
    fig.savefig(out / "overlay_psd.png", dpi=90)
    plt.close(fig)
    return {"overlay_time": str(out / "overlay_time.png"), "overlay_psd": str(out / "overlay_psd.png")}
