"""Outputs of ``rig process``: PNG plots, a Markdown report and the same as one self-contained HTML file
(rig.core.html), ``summary.json``, FRF CSV and UFF58.

Plots (matplotlib, Agg backend, no global state changed): per FRF group magnitude / unwrapped phase /
coherence over the analysis band with the nominal model's overlay, lines below the coherence threshold
grey and the band the input did not drive shaded (rig.analysis.band); Nyquist plots of the modal FRFs
(mobility or receptance form, as fitted, axes in its unit) with the fitted circles and their natural
frequencies.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rig.analysis.export import DIRECTIONS, ExportFrf, uff_axis, write_csv, write_uff58
from rig.analysis.frf import COHERENCE_MIN
from rig.analysis.modal_id import to_form
from rig.analysis.pipeline import MIN_AVERAGES, Analysis, ProcessOptions, analyse_session, modal_form_unit
from rig.analysis.reader import read_session
from rig.analysis.results import AnalysisSummary, FrfSummary, OutputFiles
from rig.core.html import write_html_report
from rig.core.results import dumps

GROUPS = {
    "body": ("heave", "pitch", "roll"),
    "sprung": ("sprung_fl", "sprung_fr", "sprung_rl", "sprung_rr"),
    "unsprung": ("unsprung_fl", "unsprung_fr", "unsprung_rl", "unsprung_rr"),
    "contact_patch_load": ("cp_load_fl", "cp_load_fr", "cp_load_rl", "cp_load_rr"),
    "damper_velocity": ("damper_vel_fl", "damper_vel_fr", "damper_vel_rl", "damper_vel_rr"),
}


# Fixed margins (figure fractions) instead of tight_layout, which lays every tick label out once more
# before the figure is drawn: it was about a third of the plotting time.
GROUP_MARGINS = {"left": 0.09, "right": 0.98, "bottom": 0.07, "top": 0.95, "hspace": 0.12}
NYQUIST_MARGINS = {"left": 0.14, "right": 0.97, "bottom": 0.1, "top": 0.9}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


UNTRUSTED_GREY = "0.6"
"""Colour of the lines below the coherence threshold in the FRF plots."""


def unwrapped_phase_deg(h: np.ndarray, trusted: np.ndarray) -> np.ndarray:
    """Phase of ``h`` (deg), unwrapped over the ``trusted`` lines (np.unwrap along them); every other
    line on the branch (+-360 k) nearest the trusted phase interpolated there. Wrapped when no line is
    trusted."""
    wrapped = np.angle(h)
    idx = np.flatnonzero(trusted & np.isfinite(wrapped))
    if idx.size == 0:
        return np.degrees(wrapped)
    ref = np.interp(np.arange(h.size), idx, np.unwrap(wrapped[idx]))
    return np.degrees(wrapped + 2 * np.pi * np.round((ref - wrapped) / (2 * np.pi)))


def _split(y: np.ndarray, trusted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``y`` on the trusted lines and on the others, NaN elsewhere (two lines, gaps where the other is)."""
    return np.where(trusted, y, np.nan), np.where(trusted, np.nan, y)


def _shade_undriven(axes: list[Any], band: tuple[float, float], driven: tuple[float, float] | None) -> None:
    """Grey spans over the parts of the analysis band the input did not drive."""
    if driven is None:
        return
    for ax in axes:
        for lo, hi in ((band[0], driven[0]), (driven[1], band[1])):
            if hi > lo:
                ax.axvspan(lo, hi, color="0.92", zorder=0, gid="undriven")


def group_figure(a: Analysis, group: str, names: tuple[str, ...]) -> Figure | None:
    """Magnitude, phase (unwrapped over the trusted lines) and coherence of the group's FRFs over the
    analysis band, with the model overlay (dashed); lines below the coherence threshold drawn grey
    (gid ``<name>:untrusted``), the band the input did not drive shaded (rig.analysis.band); None when
    no FRF of the group has a trusted line."""
    trusted_frfs = {n for n, v in a.summary.frfs.items() if v.lines_trusted}
    present = [s for s in a.specs if s.name in names and s.name in trusted_frfs]
    if not present:
        return None
    f = a.frfs.f_hz
    settings = a.summary.frf
    lo, hi = settings.band_hz
    c_min = settings.coherence_min if settings.coherence_min is not None else COHERENCE_MIN
    band = (f >= lo) & (f <= hi)
    fb = f[band]
    fig = Figure(figsize=(9, 8))
    fig.subplots_adjust(**GROUP_MARGINS)
    ax_m, ax_p, ax_c = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2, 1]})
    for i, s in enumerate(present):
        color = f"C{i}"
        h = a.shown[s.name][band]
        coh = a.coherence[s.name][band]
        trusted = coh >= c_min
        phase = unwrapped_phase_deg(h, trusted)
        for ax, y in ((ax_m, np.abs(h)), (ax_p, phase)):
            good, bad = _split(y, trusted)
            ax.plot(fb, good, color=color, label=f"{s.name} [{s.unit}]" if ax is ax_m else None, gid=s.name)
            ax.plot(fb, bad, color=UNTRUSTED_GREY, lw=0.8, gid=f"{s.name}:untrusted")
        ax_c.plot(fb, coh, color=color)
        if s.name in a.model_shown:
            hm = a.model_shown[s.name][band]
            pm = np.degrees(np.unwrap(np.angle(hm)))
            first = np.flatnonzero(trusted & np.isfinite(phase))
            if first.size:
                pm += 360.0 * np.round((phase[first[0]] - pm[first[0]]) / 360.0)
            ax_m.plot(fb, np.abs(hm), color=color, ls="--", lw=1)
            ax_p.plot(fb, pm, color=color, ls="--", lw=1)
    ax_m.set_yscale("log")
    ax_c.axhline(c_min, color="k", ls=":", lw=0.8)
    _shade_undriven([ax_m, ax_p, ax_c], (lo, hi), settings.driven_band_hz)
    ax_m.set_ylabel("|H|")
    ax_m.legend(
        fontsize=8,
        title=f"solid: H1 measured (grey: coherence < {c_min:g}), dashed: nominal model; shaded: not driven",
        title_fontsize=8,
    )
    ax_m.set_title(
        f"{group}: multi-input H1 (body: equivalent inputs, corners: own wheelpan)"
        if a.summary.estimator == "mimo_h1"
        else f"{group}: FRF vs {a.summary.reference_input}"
    )
    ax_p.set_ylabel("phase (deg, unwrapped)")
    ax_c.set_ylabel("coherence")
    ax_c.set_ylim(0, 1.05)
    if a.frfs.n_averages < MIN_AVERAGES:
        ax_c.set_title(f"coherence from {a.frfs.n_averages} average(s): not meaningful", fontsize=9)
    ax_c.set_xlabel("frequency (Hz)")
    for ax in (ax_m, ax_p, ax_c):
        ax.grid(True, which="both", alpha=0.3)
    return fig


def plot_group(a: Analysis, group: str, names: tuple[str, ...], path: Path) -> Path | None:
    """:func:`group_figure` written to ``path`` (None when there is nothing to plot)."""
    fig = group_figure(a, group, names)
    return _save(fig, path) if fig is not None else None


def nyquist_figure(a: Analysis, name: str, damping_form: str) -> Figure | None:
    """Nyquist plot of one modal FRF as fitted (pipeline.modal_form, then mobility or receptance),
    trusted lines of the analysis band only, with each fitted circle and its resonance point; axes
    Re/Im in the fitted FRF's unit (pipeline.modal_form_unit). None when ``name`` is not shown."""
    spec = next((s for s in a.specs if s.name == name), None)
    if spec is None:
        return None
    f = a.frfs.f_hz
    lo, hi = a.summary.frf.band_hz
    band = (f >= lo) & (f <= hi) & (a.coherence[name] >= a.summary.frf.coherence_min)
    h_fit, out_order, in_order = a.fit_frfs[name]
    hf = to_form(h_fit, f, output_order=out_order, input_order=in_order, damping_form=damping_form)
    unit = modal_form_unit(spec, a.summary.input_quantity, damping_form)
    fig = Figure(figsize=(6, 6))
    fig.subplots_adjust(**NYQUIST_MARGINS)
    ax = fig.subplots()
    ax.plot(hf[band].real, hf[band].imag, ".-", ms=3, lw=0.5, label="measured")
    th = np.linspace(0, 2 * np.pi, 200)
    for i, c in enumerate(a.summary.circle_fits.get(name, ())):
        ax.plot(
            c.center.real + c.radius * np.cos(th),
            c.center.imag + c.radius * np.sin(th),
            color=f"C{i + 1}",
            label=f"{c.fn_hz:.2f} Hz, zeta {c.zeta:.3f}",
        )
        res = c.center + 0.5 * c.diameter
        ax.plot([res.real], [res.imag], "o", color=f"C{i + 1}")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"Re H ({unit})")
    ax.set_ylabel(f"Im H ({unit})")
    title = f"{name} ({'mobility' if damping_form == 'viscous' else 'receptance'} form), circle fit"
    if a.frfs.n_averages < MIN_AVERAGES:
        title += f"\n{a.frfs.n_averages} average(s): fits unreliable"
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def plot_nyquist(a: Analysis, name: str, path: Path, damping_form: str) -> Path | None:
    """:func:`nyquist_figure` written to ``path`` (None when ``name`` is not shown)."""
    fig = nyquist_figure(a, name, damping_form)
    return _save(fig, path) if fig is not None else None


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, list | tuple):
        return " / ".join(_fmt(v, digits) for v in x) or "-"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def _peak_cells(v: FrfSummary) -> str:
    """The peak f and peak cells of an FRF table row: "no coherent content" when it has none."""
    if not v.coherent:
        return "no coherent content | -"
    return f"{_fmt(v.peak_f_hz, 2)} | {_fmt(v.peak_magnitude, 4)}"


def markdown(a: Analysis, images: list[str]) -> str:
    """The Markdown report: read summary, FRF table (peaks, gaps), modal table, plots."""
    s = a.summary
    ses = s.session
    estimator = (
        "multi-input H1 (Bendat & Piersol), multiple coherence"
        if s.mimo is not None
        else "H1 (seed 002 eq 12)"
    )
    lines = [
        f"# Session report: {Path(ses.path).name}",
        "",
        f"- car: {s.car or '-'}; reference input: `{s.reference_input}` ({s.input_quantity})",
        f"- read {ses.bytes_read} of {ses.file_bytes} bytes; {ses.frames} frames, "
        f"{ses.lost} lost (logger counted {_fmt(ses.logger_lost)}); "
        f"duration {ses.duration_s:.1f} s; truncated: {ses.truncated}",
        *(f"- damaged (left out): {d}" for d in ses.damage),
        f"- FRF: {estimator}, Hann, nperseg {s.frf.nperseg}, overlap {s.frf.overlap}, "
        f"{s.frf.n_averages} averages, df {s.frf.df_hz:.4f} Hz, band {list(s.frf.band_hz)} Hz",
        *(
            [
                f"- driven band {s.frf.driven_band_hz[0]:.2f}-{s.frf.driven_band_hz[1]:.2f} Hz "
                f"(from the {s.frf.driven_band_source}): peaks only there, "
                f"on lines with coherence >= {s.frf.coherence_min}"
            ]
            if s.frf.driven_band_hz
            else []
        ),
        *(f"- note: {n}" for n in s.notes),
        "",
        "## FRFs",
        "",
        "| FRF | unit | peak f (Hz) | peak | gap vs model (dB) | mean coherence |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    n_avg = s.frf.n_averages
    for name, v in s.frfs.items():
        coh = f"n/a ({n_avg} avg)" if n_avg < 2 else _fmt(v.coherence_mean_in_band, 3)
        lines.append(f"| {name} | {v.unit} | {_peak_cells(v)} | {_fmt(v.gap_db, 2)} | {coh} |")
    if s.mimo is not None:
        lines += [
            "",
            "## Partial FRFs (multi-input H1: each input with the others held still)",
            "",
            "| FRF | input | unit | peak f (Hz) | peak | gap vs model (dB) | lines trusted |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for name, per_input in s.mimo.partial_frfs.items():
            for role, v in per_input.items():
                lines.append(
                    f"| {name} | {role} | {v.unit} | {_peak_cells(v)} | {_fmt(v.gap_db, 2)} "
                    f"| {v.lines_trusted} |"
                )
    lines += [
        "",
        "## Modal table (seed 000 form)",
        "",
        "Theoretical fn: the nominal model's pole |lambda|/2pi (undamped K-M value in brackets). "
        "Measured: the fit nearest the pole within 0.6-1.6 x its fn; other fits of that FRF are extra peaks.",
        "",
        "| mode | theoretical fn (Hz) | measured fn (Hz) | model damping ratio | measured damping ratio "
        "| method | extra peaks (Hz) | reliable |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in s.modal_table:
        why = "; ".join(r.unreliable_reasons)
        verdict = "yes" if r.reliable else f"no{': ' + why if why else ''}"
        lines.append(
            f"| {r.mode} | {_fmt(r.fn_theory_hz, 2)} ({_fmt(r.fn_undamped_hz, 2)}) | "
            f"{_fmt(r.fn_measured_hz, 2)} | {'overdamped' if r.overdamped else _fmt(r.zeta_theory, 3)} | "
            f"{_fmt(r.zeta, 3)} | "
            f"{r.method} ({r.source}) | {_fmt(r.extra_peaks_hz, 2)} | {verdict} |"
        )
    lines += ["", "## Plots", ""] + [f"![{Path(p).stem}]({p})" for p in images]
    return "\n".join(lines) + "\n"


def write_outputs(a: Analysis, outdir: str | Path, options: ProcessOptions) -> AnalysisSummary:
    """Write summary.json, the report, plots and exports into ``outdir``; returns the summary with
    the files written (``files``)."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    images: list[str] = []
    if options.plots:
        for group, names in GROUPS.items():
            if plot_group(a, group, names, out / f"frf_{group}.png"):
                images.append(f"frf_{group}.png")
        for name, fits in a.summary.circle_fits.items():
            if fits and plot_nyquist(a, name, out / f"nyquist_{name}.png", options.damping_form):
                images.append(f"nyquist_{name}.png")
    exported: dict[str, str] = {}
    if options.exports:
        reference = {"displacement": "motion", "force": "input_force"}.get(a.summary.input_quantity, "")
        exports = [
            ExportFrf(
                name=s.name,
                h=a.shown[s.name],
                coherence=a.coherence[s.name],
                unit=s.unit,
                reference=a.summary.reference_input or "",
                response_node=i + 1,
                numerator=uff_axis(s.quantity, s.shown_output_order, s.dof),
                denominator=uff_axis(reference, s.shown_input_order),
                response_direction=DIRECTIONS[s.dof],
            )
            for i, s in enumerate(a.specs)
        ]
        write_csv(out / "frf.csv", a.frfs.f_hz, exports)
        write_uff58(
            out / "frf.uff", a.frfs.f_hz, exports, description=f"rig session {Path(a.session.path).name}"
        )
        exported = {"csv": "frf.csv", "uff58": "frf.uff"}
    summary = dataclasses.replace(a.summary, files=OutputFiles(**exported, plots=tuple(images)))
    (out / "report.md").write_text(markdown(a, images))
    write_html_report(out / "report.md", title=f"Session report: {Path(a.session.path).name}")
    (out / "summary.json").write_text(dumps(summary.to_json(), indent=2))
    return summary


def process_session(
    path: str | Path, outdir: str | Path, options: ProcessOptions | None = None
) -> AnalysisSummary:
    """Read a session, analyse it and write every output into ``outdir``; returns the summary
    (rig.analysis.results.AnalysisSummary, with the files written)."""
    opts = options or ProcessOptions()
    session = read_session(path, allow_truncated=opts.allow_truncated, allow_damaged=opts.allow_damaged)
    return write_outputs(analyse_session(session, opts), outdir, opts)
