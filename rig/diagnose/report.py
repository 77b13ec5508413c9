"""``rig diagnose`` outputs: read the sessions, run the loop, write the corrected car(s), the JSON summary,
the before/after tables (report.md, and report.html with the plots embedded, rig.core.html) and overlay
plots of each step (matplotlib, Agg)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from rig.analysis.reader import Session, read_session
from rig.core.html import write_html_report
from rig.core.results import dumps
from rig.diagnose.fit import Diagnosis, FinalEffect, State, diagnose, predictions, realise, sensor_table
from rig.diagnose.measure import frfs_from_session
from rig.diagnose.result import DiagnosisResult
from rig.model import CarConfig, load_car, save_car

if TYPE_CHECKING:
    from rig.diagnose.modal_only import FittedEffect

PLOT_FRFS = ("heave", "pitch", "roll", "unsprung_fl", "unsprung_rl", "cp_load_fl", "cp_load_rl")


@dataclass(frozen=True, kw_only=True)
class FrfDiagnosisResult(DiagnosisResult):
    """The FRF route's result (rig sessions, :func:`run`): the :class:`rig.diagnose.fit.Diagnosis`, the
    files written and ``timing_s`` (read, frf, diagnose, outputs, total)."""

    route: ClassVar[str] = "frf"
    diagnosis: Diagnosis


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}g}" if np.isfinite(x) else "-"
    if isinstance(x, list | tuple):
        return "/".join(_fmt(v, digits) for v in x) or "-"
    return str(x)


def values_text(fit: FinalEffect | FittedEffect, sep: str = " ") -> str:
    """``name = value +- std unit, ...`` of a fitted effect, of either route (``sep`` around ``=`` and
    ``+-``)."""
    rows = zip(fit.params, fit.values, fit.std, fit.units, strict=True)
    return ", ".join(f"{p}{sep}={sep}{v:.4g}{sep}+-{sep}{_fmt(e, 2)} {u}" for p, v, e, u in rows)


def markdown(d: Diagnosis, images: Sequence[str]) -> str:
    lines = [f"# Diagnosis: {d.verdict}", ""]
    g0, g1 = d.gap_before, d.gap_after
    lines += [
        f"Pooled complex gap (magnitude and phase) {g0.gap_db:.3f} -> {g1.gap_db:.3f} dB (noise floor "
        f"{g0.floor_db:.3f} dB); excess over the floor {g0.excess_db:.3f} -> {g1.excess_db:.3f} dB "
        f"({100 * d.excess_reduction:.0f} % removed). Model kind per session: {', '.join(d.model_kinds)}.",
        "",
    ]
    if d.final_effects:
        lines += [
            "## Final joint re-fit (car_corrected.yaml)",
            "",
            "| effect | values | joint delta BIC | held-out gain |",
            "| --- | --- | --- | --- |",
        ]
        checks = {c.effect: c for c in d.checks}
        for e in d.final_effects:
            c = checks.get(e.effect)
            lines.append(
                f"| {e.effect} | {values_text(e)} | {_fmt(c.delta_bic if c else None, 4)} | "
                f"{_fmt(c.heldout_gain if c else None, 4)} |"
            )
        lines.append("")
    dropped = [c for c in d.checks if not c.named]
    if dropped:
        lines += [
            "Added by the loop but not named (the joint re-fit or the held-out bands do not keep them, or "
            "their change of the FRFs stays below the noise floor):",
            "",
        ]
        lines += [
            f"- {c.effect}: joint delta BIC {c.delta_bic:.0f}, held-out gain {_fmt(c.heldout_gain, 4)}"
            for c in dropped
        ]
        lines.append("")
    if d.unexplained:
        lines += ["## Residual left above the noise floor", ""]
        lines += [
            f"- {u.text} (sessions {', '.join(Path(x).name for x in u.sessions)}; {u.sigmas:.0f} sigma)"
            for u in d.unexplained
        ]
        lines.append("")
    for i, s in enumerate(d.steps, 1):
        if s.winner is None:
            continue
        w = s.winner
        vals = ", ".join(
            f"{p} = {v:.4g} +- {e:.2g} {u}"
            for p, v, e, u in zip(w.params, w.values, w.std, w.units, strict=True)
        )
        lines += [
            f"## Step {i}: {w.title} ({w.effect})",
            "",
            f"Fitted in this step: {vals}; delta BIC {w.delta_bic:.0f}.",
            "",
        ]
        lines += ["| candidate | values | delta BIC | gap after (dB) |", "| --- | --- | --- | --- |"]
        for c in s.candidates:
            lines.append(f"| {c.effect} | {_fmt(c.values, 4)} | {c.delta_bic:.0f} | {c.gap.gap_db:.3f} |")
        lines.append("")
    lines += [
        "## FRF gaps before / after",
        "",
        "| session | FRF | before dB | after dB | floor dB |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in d.frf_table:
        lines.append(
            f"| {Path(r.session).name} | {r.frf} | {r.gap_before_db:.3f} | {r.gap_after_db:.3f} | "
            f"{r.floor_db:.3f} |"
        )
    if d.resimulated:
        lines += [
            "",
            "## Time-domain re-simulation of the recorded inputs",
            "",
            "| session | nominal gap dB | corrected gap dB | floor dB |",
            "| --- | --- | --- | --- |",
        ]
        for a, b in zip(d.resimulated.nominal, d.resimulated.corrected, strict=True):
            lines.append(
                f"| {Path(a.session).name} | {a.gap.gap_db:.3f} | {b.gap.gap_db:.3f} | {a.gap.floor_db:.3f} |"
            )
    lines += [
        "",
        "## Modes (model poles; circle fits of the model's and the measured FRFs)",
        "",
        "| mode | nominal pole fn Hz | corrected pole fn Hz | nominal fit fn Hz | corrected fit fn Hz | "
        "measured fit fn Hz | measured zeta |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for a, b in zip(d.modal.nominal, d.modal.corrected, strict=False):
        lines.append(
            f"| {a.mode} | {_fmt(a.fn_theory_hz)} | {_fmt(b.fn_theory_hz)} | "
            f"{_fmt(a.fn_model_fit_hz)} | {_fmt(b.fn_model_fit_hz)} | "
            f"{_fmt(a.fn_measured_hz)} | {_fmt(a.zeta)} |"
        )
    if d.not_tested:
        lines += ["", "## Effects not tested (the sessions lack the data their signature needs)", ""]
        lines += [f"- {name}: {why}" for name, why in d.not_tested.items()]
    lines += ["", *(f"![]({p})" for p in images), ""]
    return "\n".join(lines)


def plot_overlays(d: Diagnosis, outdir: Path) -> list[str]:
    """Measured vs the model at each step (nominal, after each added effect as in ``car_step<i>.yaml``,
    corrected) magnitude for the main FRFs of every session."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    added = d.final.added
    steps = [("nominal", realise(d.base, []))]
    steps += [(f"step {i}: + {added[i - 1][0]}", realise(d.base, added[:i])) for i in range(1, len(added))]
    steps.append(("corrected" + (f" (step {len(added)}: + {added[-1][0]})" if added else ""), d.final))
    styles = ["r--", *(":" for _ in steps[1:-1]), "b-"]
    curves = [predictions(state, d.meas) for _, state in steps]
    out = []
    for k, m in enumerate(d.meas):
        rows = [i for i, n in enumerate(m.names) if n.split("/")[0] in PLOT_FRFS and m.mask[i].any()]
        if not rows:
            continue
        fig, axes = plt.subplots(len(rows), 1, figsize=(7, 2.2 * len(rows)), squeeze=False)
        for ax, i in zip(axes[:, 0], rows, strict=True):
            ax.semilogy(m.f_hz, np.abs(m.h[i]), "k.", ms=3, label="measured")
            for (label, _), style, pred in zip(steps, styles, curves, strict=True):
                ax.semilogy(m.f_hz, np.abs(pred[k][i]), style, label=label)
            ax.set_ylabel(f"{m.names[i]} [{m.specs[i].unit}]")
        axes[0, 0].legend(fontsize=7)
        axes[0, 0].set_title(Path(m.name).name)
        axes[-1, 0].set_xlabel("frequency (Hz)")
        fig.tight_layout()
        name = f"overlay_{k}.png"
        fig.savefig(outdir / name, dpi=80)
        plt.close(fig)
        out.append(name)
    return out


def corrected_car(state: State) -> CarConfig:
    """The corrected car of a state, its sensor corrections (gain, latency per role family) in
    ``truth.sensors``: what the real car's DAQ does besides the rig file's, so the car daemon reproduces
    the recordings with it and a diagnosis against it starts from them (rig.diagnose.fit.known_sensors)."""
    if not state.sensors:
        return state.car
    return dataclasses.replace(
        state.car, truth={**(state.car.truth or {}), "sensors": sensor_table(state.sensors)}
    )


def write_outputs(d: Diagnosis, outdir: str | Path, *, plots: bool = True) -> tuple[str, ...]:
    """Corrected car per step (``car_step<i>.yaml``) and final (``car_corrected.yaml``), ``report.md``,
    overlay plots and ``diagnosis.json`` (the diagnosis' JSON and ``files``); returns the written paths
    (but diagnosis.json)."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for i in range(1, len(d.final.added) + 1):
        car = realise(d.base, d.final.added[:i]).car
        path = out / f"car_step{i}.yaml"
        save_car(
            car, path, header=f"rig diagnose: {d.base.name} + {', '.join(n for n, _ in d.final.added[:i])}"
        )
        files.append(str(path))
    header = f"rig diagnose: {d.verdict}"
    save_car(corrected_car(d.final), out / "car_corrected.yaml", header=header)
    files.append(str(out / "car_corrected.yaml"))
    images = plot_overlays(d, out) if plots else []
    (out / "report.md").write_text(markdown(d, images))
    html = write_html_report(out / "report.md", title=f"Diagnosis: {d.verdict}")
    written = (*files, str(out / "report.md"), str(html), *(str(out / p) for p in images))
    (out / "diagnosis.json").write_text(dumps({**d.to_json(), "files": written}, indent=1))
    return written


def run(
    sessions: Sequence[Session | str | Path],
    car: CarConfig | str | Path,
    outdir: str | Path,
    *,
    max_effects: int = 3,
    plots: bool = True,
) -> FrfDiagnosisResult:
    """Read the sessions (paths or read sessions), diagnose against the nominal ``car``, write the outputs;
    ``timing_s``: read, frf, diagnose, outputs, total."""
    t0 = time.perf_counter()
    base = car if isinstance(car, CarConfig) else load_car(car)
    read = [s if isinstance(s, Session) else read_session(s) for s in sessions]
    t1 = time.perf_counter()
    meas = [frfs_from_session(s, base) for s in read]
    t2 = time.perf_counter()
    d = diagnose(base, meas, max_effects=max_effects)
    t3 = time.perf_counter()
    files = write_outputs(d, outdir, plots=plots)
    t4 = time.perf_counter()
    timing = {"read": t1 - t0, "frf": t2 - t1, "diagnose": t3 - t2, "outputs": t4 - t3, "total": t4 - t0}
    return FrfDiagnosisResult(diagnosis=d, files=files, timing_s=timing)
