"""The iteration loop shared by both modes: limit check, run, metrics, best drive, stopping.

Grid: the target window (N samples at the rig's sensor rate) sits between two quiet pads of
``pad_s``; every drive and response lives on this extended grid (plan time 0 = its first sample), the
target is zero in the pads. Per iteration k = 1, 2, ...: the next drive is written as a drive file +
plan and checked by the controller's own limit check BEFORE it runs; if it would break a limit the
loop stops and says which limit, actuator, time and values (when nothing has run yet the drive is
first scaled to 95 % of the tightest limit and run once, so there is a best drive to keep). After a
run: converged when the error is within ``tol``; stalled when the error has not fallen by
``min_improvement`` (relative) for ``patience`` runs; else the next drive comes from the mode's
update. The best run's drive is kept whatever the stop.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rig.controller.plans import Limits, peaks
from rig.core.rigspec import load_rig_file
from rig.errors import PlanError, RigError
from rig.iterate import psd as psd_mode
from rig.iterate import twr
from rig.iterate.report import (
    FrfRunInfo,
    IterateOptions,
    IterateResult,
    IterationRecord,
    TargetInfo,
    band_psd,
    metrics,
    write_outputs,
)
from rig.iterate.runner import (
    DRIVE_FILE,
    PLAN_FILE,
    Drive,
    InProcessRunner,
    Response,
    SessionRunner,
    write_drive,
)
from rig.iterate.target import Target, load_target, parse_channels

RUNNERS = {"session": SessionRunner, "inprocess": InProcessRunner}
LIMIT_MARGIN = 0.95


def run_iterate(
    target_path: str | Path,
    *,
    car: str,
    outdir: str | Path,
    options: IterateOptions | None = None,
    channels: str | list[str] | tuple[str, ...] | None = None,
    rig: str | None = None,
    runner: str = "session",
    window_s: tuple[float, float] | None = None,
    log: Callable[[str], None] = lambda line: None,
) -> IterateResult:
    """``rig iterate``: reproduce the target's responses on the virtual rig (module docstring)."""
    opts = options or IterateOptions()
    if opts.mode not in ("time", "psd"):
        raise RigError(f"--mode: expected time or psd, got {opts.mode!r}")
    if opts.max_iter < 1:
        raise RigError(f"--max-iter: expected >= 1, got {opts.max_iter}")
    if opts.tolerance <= 0:
        raise RigError(f"--tol: expected > 0, got {opts.tolerance:g}")
    if runner not in RUNNERS:
        raise RigError(f"runner: expected one of {', '.join(RUNNERS)}, got {runner!r}")
    roles = parse_channels(channels)
    rig = buffered_rig(rig, Path(outdir), opts.command_buffer_s, log)
    run = RUNNERS[runner](car=car, rig=rig, channels=roles)
    target = load_target(
        target_path, roles, fs_hz=run.fs_hz, window_s=window_s, min_duration_s=2 * opts.pad_s + 1.0
    )
    return _Loop(target, run, Path(outdir), opts=opts, log=log).run()


def buffered_rig(rig: str | None, outdir: Path, buffer_s: float, log: Callable[[str], None]) -> str | None:
    """The rig file the drives are played on: ``rig`` itself when it has a command buffer (or
    ``buffer_s`` is 0), else a copy with ``rig.command_buffer_s = buffer_s`` written to
    ``OUTDIR/rig_iterate.yaml`` (IterateOptions.command_buffer_s says why)."""
    if buffer_s <= 0 or load_rig_file(rig).rig.command_buffer_s > 0:
        return rig
    raw: dict[str, Any] = {}
    if rig is not None:
        raw = yaml.safe_load(Path(rig).read_text()) or {}
    raw["rig"] = {**(raw.get("rig") or {}), "command_buffer_s": buffer_s}
    outdir.mkdir(parents=True, exist_ok=True)
    path = outdir / "rig_iterate.yaml"
    path.write_text(
        f"# {rig or 'the default rig'} with a {buffer_s:g} s command jitter buffer (written by rig iterate)\n"
        + yaml.safe_dump(raw, sort_keys=False)
    )
    log(f"drives play through a {buffer_s:g} s command buffer: {path}")
    return str(path)


class _Loop:
    def __init__(
        self, target: Target, runner: Any, outdir: Path, *, opts: IterateOptions, log: Callable[[str], None]
    ) -> None:
        self.target, self.runner, self.outdir, self.opts, self.log = target, runner, outdir, opts, log
        self.fs = target.fs_hz
        # psd mode: a longer lead, so the periodic drive runs >= 1.5 s before the window (steady state)
        self.pad = round((opts.pad_s if opts.mode == "time" else max(opts.pad_s, 2.0)) * self.fs)
        self.n_ext = target.n + 2 * self.pad
        self.window = slice(self.pad, self.pad + target.n)
        self.t_ext = np.zeros((len(target.channels), self.n_ext))
        self.t_ext[:, self.window] = target.values
        self.nperseg = target.n
        self.ramp = min(self.pad // 2, round(0.5 * self.fs))
        self.psd_window = "hann" if opts.mode == "time" else psd_mode.WINDOW
        self.records: list[IterationRecord] = []
        self.drives: dict[int, Drive] = {}
        self.responses: dict[int, Response] = {}
        self.baseline: str | None = None  # what became of the plain replay, when the target has wheelpans
        self.frf: FrfRunInfo | None = None
        self.limits = Limits.from_rig(runner.rig)
        self.replay: Drive | None = None  # the plain replay (iteration 0), when the target has wheelpans

    # -- one run ---------------------------------------------------------------------------------
    def _run(self, k: int, label: str, drive: Drive) -> IterationRecord:
        resp = self.runner.run(drive, self.outdir / "runs" / label, label=label)
        rec = self._record(k, label, drive, resp)
        self.drives[k], self.responses[k] = drive, resp
        self.records.append(rec)
        self.log(
            f"{label}: RMS error {self._fmt(rec.rms_error)}; PSD error {self._fmt(rec.psd_error_db, db=True)}"
            f" ({rec.wall_s:.1f} s)"
        )
        return rec

    def _record(self, k: int, label: str, drive: Drive, resp: Response) -> IterationRecord:
        err, broad, db = metrics(
            self.t_ext,
            resp.values,
            self.fs,
            window=self.window,
            band_hz=self.opts.band_hz,
            nperseg=self.nperseg,
            levels_only=self.opts.mode == "psd",
            window_name=self.psd_window,
        )
        names = self.target.channels
        extra = dict(resp.info)
        extra["psd_band_db"] = {
            names[i]: [round(float(v), 3) for v in row] for i, row in enumerate(self._band_db(resp.values))
        }
        return IterationRecord(
            iteration=k,
            label=label,
            rms_error={names[i]: v for i, v in err.items()},
            rms_error_broadband={names[i]: v for i, v in broad.items()},
            psd_error_db={names[i]: v for i, v in db.items()},
            drive_peak_m=float(np.abs(drive.position_m).max()),
            drive_rms_m=float(np.sqrt(np.mean(drive.position_m**2))),
            wall_s=resp.wall_s,
            offset_s=resp.offset_s,
            extra=extra,
        )

    def _band_db(self, response: np.ndarray) -> np.ndarray:
        """10 log10(P_response / P_target) per channel and third-octave band (signed)."""
        y = response[:, self.window]
        p_y = band_psd(
            y - y.mean(axis=-1, keepdims=True), self.fs, nperseg=self.nperseg, window=self.psd_window
        )
        p_t = band_psd(self.target.values, self.fs, nperseg=self.nperseg, window=self.psd_window)
        return 10 * np.log10(p_y / p_t)

    def _fmt(self, values: dict[str, float], *, db: bool = False) -> str:
        return ", ".join(f"{c} {v:.2f} dB" if db else f"{c} {100 * v:.1f} %" for c, v in values.items())

    def _score(self, rec: IterationRecord) -> float:
        return rec.max_rms_error if self.opts.mode == "time" else rec.max_psd_error_db

    def _check(self, drive: Drive, label: str) -> None:
        """The controller's limit check on the drive's plan (PlanError names the limit)."""
        self.runner.check(write_drive(drive, self.outdir / "runs" / label, name=f"iterate_{label}"))

    def _scaled_to_limits(self, drive: Drive, label: str) -> tuple[Drive, float, str]:
        """The drive scaled to LIMIT_MARGIN of its tightest limit; (drive, scale, which limit)."""
        traj = self.runner.check_unlimited(write_drive(drive, self.outdir / "runs" / label))
        p = peaks(traj)
        ratios = {
            "stroke": self.limits.stroke_m / p["stroke_m"],
            "velocity": self.limits.velocity_m_per_s / p["velocity_m_per_s"],
            "acceleration": self.limits.acceleration_m_per_s2 / p["acceleration_m_per_s2"],
        }
        binding = min(ratios, key=ratios.__getitem__)
        scale = LIMIT_MARGIN * min(1.0, ratios[binding])
        return Drive(drive.fs_hz, drive.position_m * scale), scale, binding

    # -- the loop --------------------------------------------------------------------------------
    def run(self) -> IterateResult:
        t_start = time.monotonic()
        self.outdir.mkdir(parents=True, exist_ok=True)
        opts = self.opts
        if opts.baseline and self.target.wheelpan_m is not None:
            replay = np.zeros((4, self.n_ext))
            replay[:, self.window] = self.target.wheelpan_m - self.target.wheelpan_m[:, :1]
            replay *= twr.rest_taper(self.n_ext, self.ramp)
            try:
                self._check(Drive(self.fs, replay), "replay")
            except PlanError as err:
                self.baseline = f"plain replay not run: {err}"
            else:
                self.replay = Drive(self.fs, replay)
                self._run(0, "replay", self.replay)
                self.baseline = "plain replay of the target's wheelpan feedback (iteration 0)"
        strategy = _TimeStrategy(self) if opts.mode == "time" else _PsdStrategy(self)
        drive = strategy.first()
        stop, reason = "max_iter", f"reached --max-iter {opts.max_iter} without converging"
        converged = False
        progress_ref, last_progress = np.inf, 0
        for k in range(1, opts.max_iter + 1):
            label = f"iter_{k:02d}"
            try:
                self._check(drive, label)
            except PlanError as err:
                ran = [r for r in self.records if r.iteration > 0]
                stop = "limit"
                if ran:
                    reason = f"iteration {k}'s drive would break an actuator limit: {err}"
                    break
                drive, scale, binding = self._scaled_to_limits(drive, label)
                self._run(k, label + "_scaled", drive)
                reason = (
                    f"iteration {k}'s drive would break an actuator limit: {err}; ran it scaled by "
                    f"{scale:.3f} (to {100 * LIMIT_MARGIN:g} % of the {binding} limit, the tightest) instead"
                )
                break
            rec = self._run(k, label, drive)
            score = self._score(rec)
            if score <= opts.tolerance:
                converged, stop = True, "converged"
                reason = (
                    f"converged at iteration {k}: largest error {self._score_text(score)} "
                    f"<= {self._score_text(opts.tolerance)}"
                )
                break
            if score < progress_ref * (1 - opts.min_improvement):
                progress_ref, last_progress = score, k
            elif k - last_progress >= opts.patience:
                stop = "stalled"
                reason = (
                    f"error stopped falling: no improvement of {100 * opts.min_improvement:g} % over "
                    f"{opts.patience} iterations (best {self._score_text(progress_ref)})"
                )
                break
            drive = strategy.next(k, drive, self.responses[k])
        return self._finish(converged, stop, reason, t_start)

    def _score_text(self, value: float) -> str:
        return f"{100 * value:.2f} %" if self.opts.mode == "time" else f"{value:.2f} dB"

    def _finish(self, converged: bool, stop: str, reason: str, t_start: float) -> IterateResult:
        best = min(self.records, key=self._score, default=None)
        files = {}
        if best is not None:
            write_drive(
                self.drives[best.iteration],
                self.outdir,
                name="iterate_best",
                description=f"rig iterate best drive ({best.label})",
            )
            files = {"drive": str(self.outdir / DRIVE_FILE), "plan": str(self.outdir / PLAN_FILE)}
            largest = self._score_text(self._score(best))
            reason += f"; kept the best drive ({best.label}, largest error {largest})"
        else:
            reason += "; no drive ran, so there is no drive file"
        result = IterateResult(
            mode=self.opts.mode,
            converged=converged,
            stop=stop,
            reason=reason,
            records=tuple(self.records),
            best=None if best is None else best.iteration,
            outdir=self.outdir,
            channels=self.target.channels,
            tolerance=self.opts.tolerance,
            target=TargetInfo(
                source=self.target.source,
                duration_s=self.target.duration_s,
                fs_hz=self.fs,
                t0_s=self.target.t0_s,
            ),
            drive_t0_in_target_s=self.target.t0_s - self.pad / self.fs,
            pad_s=self.pad / self.fs,
            options=self.opts,
            wall_s=time.monotonic() - t_start,
            baseline=self.baseline,
            frf=self.frf,
            files=files,
        )
        achieved = self.responses[best.iteration].values if best is not None else None
        return write_outputs(
            result,
            fs_hz=self.fs,
            target=self.t_ext,
            achieved=achieved,
            window=self.window,
            nperseg=self.nperseg,
        )


def _frf_run(loop: _Loop, band_hz: tuple[float, float]) -> tuple[Drive, Response, float]:
    """The broadband run both modes learn the rig-plus-car FRF from: an independent random drive per
    wheelpan over ``band_hz`` (rig.iterate.twr.broadband_drive), within 40 % of the stroke and
    acceleration limits, through the same runner as every iteration; (drive, response, wall time s)."""
    opts = loop.opts
    n_frf = max(round(opts.frf_s * loop.fs), loop.n_ext)
    drive = twr.broadband_drive(
        n_frf, loop.fs, band_hz=band_hz, v_rms_m_per_s=opts.frf_v_rms_m_per_s, ramp_s=0.5, seed=opts.seed
    )
    lim = loop.limits
    x = np.abs(drive.position_m).max()
    a = np.abs(
        np.gradient(np.gradient(drive.position_m, 1 / drive.fs_hz, axis=-1), 1 / drive.fs_hz, axis=-1)
    ).max()
    scale = min(1.0, 0.4 * lim.stroke_m / x, 0.4 * lim.acceleration_m_per_s2 / a)
    drive = replace(drive, position_m=drive.position_m * scale)
    loop._check(drive, "frf")
    t0 = time.monotonic()
    resp = loop.runner.run(drive, loop.outdir / "runs" / "frf", label="frf")
    return drive, resp, time.monotonic() - t0


def _frf_model(
    loop: _Loop, drive: Drive, resp: Response, *, wall_s: float, n_grid: int, band_hz: tuple[float, float]
) -> Any:
    """:func:`rig.iterate.twr.estimate_model` of the FRF run (``wall_s`` long) on an ``n_grid`` Fourier
    grid, its conditioning logged and kept (``loop.frf``)."""
    target = loop.target.values
    model = twr.estimate_model(
        drive,
        resp,
        n_grid=n_grid,
        band_hz=band_hz,
        block_s=loop.opts.frf_block_s,
        reg=loop.opts.reg,
        channel_scale=1.0 / np.sqrt(np.mean(target**2, axis=-1)),
    )
    band = model.weight >= 1.0
    loop.frf = FrfRunInfo(
        duration_s=drive.n / loop.fs,
        wall_s=wall_s,
        reg=loop.opts.reg,
        condition_median=float(np.median(model.condition[band])),
        multiple_coherence_median={
            c: float(np.median(model.coherence[i, band])) for i, c in enumerate(loop.target.channels)
        },
    )
    loop.log(
        f"frf: {loop.frf.duration_s:.1f} s broadband run, "
        f"input condition median {loop.frf.condition_median:.2f}"
    )
    return model


class _TimeStrategy:
    """FRF run, then D_1 = gain W H^+ T and D_{k+1} = D_k + gain W H^+ (T - Y_k) (rig.iterate.twr)."""

    def __init__(self, loop: _Loop) -> None:
        self.loop = loop
        drive, resp, wall_s = _frf_run(loop, loop.opts.band_hz)
        band_hz = loop.opts.band_hz
        self.model = _frf_model(loop, drive, resp, wall_s=wall_s, n_grid=loop.n_ext, band_hz=band_hz)
        self.taper = twr.rest_taper(loop.n_ext, loop.ramp)

    def first(self) -> Drive:
        """``D_1 = gain W H^+ T``, plus, outside the band (where H^+ is not trusted and the updates
        do not reach), the plain replay's content ``(1 - W) D_replay`` when there is one."""
        d = twr.drive_update(self.model, self.loop.t_ext, gain=self.loop.opts.gain, fs_hz=self.loop.fs)
        if self.loop.replay is not None:
            replay = self.loop.replay.position_m
            outside = np.fft.rfft(replay, axis=-1) * (1.0 - self.model.weight)
            d = d + np.fft.irfft(outside, n=replay.shape[-1], axis=-1)
        return Drive(self.loop.fs, d * self.taper)

    def next(self, k: int, drive: Drive, resp: Response) -> Drive:
        error = self.loop.t_ext - resp.values
        d = drive.position_m + twr.drive_update(
            self.model, error, gain=self.loop.opts.gain, fs_hz=self.loop.fs
        )
        return Drive(self.loop.fs, d * self.taper)


class _PsdStrategy:
    """FRF run over the psd bands; the first drive is the inverse-filtered target with unit band
    gains, then multiplicative band updates (rig.iterate.psd)."""

    def __init__(self, loop: _Loop) -> None:
        opts = loop.opts
        self.loop = loop
        self.shaper = psd_mode.PsdShaper(
            loop.n_ext,
            loop.fs,
            n_period=loop.target.n,
            start=loop.pad,
            v_rms_m_per_s=opts.psd_v_rms_m_per_s,
            ramp=loop.ramp,
            seed=opts.seed,
        )
        self.target_bands = psd_mode.band_psd(
            loop.target.values, loop.fs, nperseg=loop.nperseg, bands=self.shaper.bands, window=psd_mode.WINDOW
        )
        bands = self.shaper.bands
        band_hz = (float(bands[0, 0]), float(bands[2, -1]))
        drive, resp, wall_s = _frf_run(loop, band_hz)
        self.shaper.learn(drive, resp.values, nperseg=min(drive.n, round(opts.frf_block_s * loop.fs)))
        model = _frf_model(loop, drive, resp, wall_s=wall_s, n_grid=self.shaper.n_period, band_hz=band_hz)
        target = loop.target.values - loop.target.values.mean(axis=-1, keepdims=True)
        self.shaper.set_shape(np.einsum("icf,cf->if", model.h_inv, np.fft.rfft(target, axis=-1)))

    def first(self) -> Drive:
        return self.shaper.drive()

    def next(self, k: int, drive: Drive, resp: Response) -> Drive:
        loop = self.loop
        y = resp.values[:, loop.window]
        measured = psd_mode.band_psd(
            y - y.mean(axis=-1, keepdims=True),
            loop.fs,
            nperseg=loop.nperseg,
            bands=self.shaper.bands,
            window=psd_mode.WINDOW,
        )
        self.shaper.update(drive, measured, self.target_bands, gain=loop.opts.gain, nperseg=loop.nperseg)
        return self.shaper.drive()
