"""Study outputs: Pareto front, best setups, steepest-improvement directions, results.csv, summary.json and
the plots (seed 002 Figs 5 and 8: contours over two parameters, the current setup marked, the direction of
steepest improvement drawn).

Steepest improvement: the gradient of a metric over the two plotted parameters, each axis normalised by its
range (parameters have different units), evaluated at the current setup by bilinear interpolation of
``np.gradient`` of the grid; the arrow points along ``-grad``. Improvements are reported in seed 002's terms:
``"pitch -43 %, heave +11 %"`` (change of each metric against the starting setup).
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.interpolate
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rig.core.results import JsonFields, dumps
from rig.study.metrics import SHORT, metric_unit
from rig.study.sweep import SweepResult

if TYPE_CHECKING:
    from rig.study.rigcheck import RigCheck

SUMMARY_FILE = "summary.json"


@dataclass(frozen=True)
class ParamSummary(JsonFields):
    """A swept parameter: its name and car path, its display unit column (``name (unit)``), the number of
    values and the start value (display units)."""

    name: str
    path: str
    unit: str
    n: int
    start: float


@dataclass(frozen=True)
class BestSetup(JsonFields):
    """The best setup by one criterion (``rank``: ``min <metric>`` or ``best objective``): its index,
    parameters (display units, by column), metrics and the change against the start."""

    rank: str
    setup: int
    params: Mapping[str, float]
    metrics: Mapping[str, float]
    change: str


@dataclass(frozen=True)
class RankedSetup(JsonFields):
    """A setup of the weighted objective's top list: index, objective, parameters, change vs start."""

    setup: int
    objective: float
    params: Mapping[str, float]
    change: str


@dataclass(frozen=True)
class SweepSummary(JsonFields):
    """The summary of a sweep (summary.json, ``rig sweep --json``): the car, the input and band, how it was
    computed, the parameters, the metrics' units, start/min/max, the weights, the best setups, the top
    of the objective, the Pareto count, the steepest-improvement directions and the chunking; ``files``
    (when written) and ``rig_check`` (when run) only when present. Parameters in ``units``."""

    car: str
    car_path: str | None
    input: str
    v_peak_m_per_s: float | None
    band_hz: tuple[float, float]
    n_freq: int
    method: str
    assembly: str
    scheduler: str
    duration_s: float | None
    dt_s: float | None
    units: str
    params: tuple[ParamSummary, ...]
    n_setups: int
    wall_s: float
    metrics: Mapping[str, str]
    start: Mapping[str, float]
    min: Mapping[str, float]
    max: Mapping[str, float]
    weights: Mapping[str, float]
    best: tuple[BestSetup, ...]
    top_objective: tuple[RankedSetup, ...]
    pareto_count: int | None
    steepest_improvement: Mapping[str, Mapping[str, float]]
    chunks: int
    chunk_size: int
    files: tuple[str, ...] | None = None
    rig_check: RigCheck | None = None

    def to_json(self) -> dict[str, Any]:
        out = super().to_json()
        return {k: v for k, v in out.items() if k not in ("files", "rig_check") or v is not None}


def pareto_mask(metrics: np.ndarray, *, block: int = 256) -> np.ndarray:
    """True for the non-dominated rows of ``metrics`` (setups, metrics), all minimised: row ``i`` is
    dominated when some row ``j`` has ``m_j <= m_i`` in every metric and ``m_j < m_i`` in one. Equal rows
    do not dominate each other; a row holding a NaN is never dominated and dominates none.

    Two metrics (:func:`_pareto2`): O(S log S), a sort and one pass. Otherwise the rows in lexicographic
    order are checked in blocks of ``block`` against the front found so far (a dominator of a row comes
    before it in that order, and a dominated dominator is dominated by a front row): O(S F) for a front
    of F rows."""
    m = np.asarray(metrics, dtype=float)
    keep = np.ones(len(m), dtype=bool)
    rows = np.flatnonzero(~np.isnan(m).any(axis=1))
    if len(rows) < 2 or m.shape[1] == 0:
        return keep
    if m.shape[1] == 2:
        keep[rows] = _pareto2(m[rows, 0], m[rows, 1])
        return keep
    sub = m[rows]
    order = np.lexsort(sub.T[::-1])
    front = np.empty((0, m.shape[1]))
    for s0 in range(0, len(order), block):
        idx = order[s0 : s0 + block]
        blk = sub[idx]
        cand = np.concatenate([front, blk])
        le = np.all(cand[None] <= blk[:, None], axis=2)
        lt = np.any(cand[None] < blk[:, None], axis=2)
        ok = ~np.any(le & lt, axis=1)
        keep[rows[idx]] = ok
        front = np.concatenate([front, blk[ok]])
    return keep


def _pareto2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`pareto_mask` of two metrics without NaN. Sorted by ``(a, b)``, a row with ``a`` equal to
    that of its group is dominated by a row of an earlier group (smaller ``a``) with ``b`` no larger (the
    running minimum of ``b`` up to the group) or by a row of its own group with ``b`` smaller (the group's
    first ``b``)."""
    order = np.lexsort((b, a))
    sa, sb = a[order], b[order]
    new_group = np.concatenate([[True], sa[1:] != sa[:-1]])
    starts = np.flatnonzero(new_group)
    group = np.cumsum(new_group) - 1
    running = np.minimum.accumulate(sb)
    prev_min = np.concatenate([[np.nan], running[starts[1:] - 1]])[group]
    dominated = ((group > 0) & (prev_min <= sb)) | (sb[starts][group] < sb)
    out = np.empty(len(a), dtype=bool)
    out[order] = ~dominated
    return out


def pareto_front(result: SweepResult) -> np.ndarray | None:
    """:func:`pareto_mask` of the sweep's metrics; None for a single metric."""
    return pareto_mask(result.metrics) if len(result.metric_names) > 1 else None


def objective(result: SweepResult, weights: dict[str, float] | None = None) -> np.ndarray:
    """Weighted sum of the metrics, each normalised by its start value: ``sum w_i m_i / m_i,start``."""
    w = _weights(result.metric_names, weights)
    return (result.metrics / result.start_metrics[None]) @ w


def _weights(names: Sequence[str], weights: dict[str, float] | None) -> np.ndarray:
    return np.array([float((weights or {}).get(n, 0.0 if weights else 1.0)) for n in names])


def improvement_text(names: Sequence[str], start: np.ndarray, new: np.ndarray) -> str:
    """``"pitch -43 %, heave +11 %"``: percentage change of each metric against the start."""
    parts = []
    for n, a, b in zip(names, start, new, strict=True):
        pct = 100.0 * (b - a) / a if a else float("nan")
        parts.append(f"{SHORT.get(n, n)} {pct:+.0f} %")
    return ", ".join(parts)


def percent_changes(names: Sequence[str], start: np.ndarray, new: np.ndarray) -> dict[str, float]:
    return {n: float(100.0 * (b - a) / a) for n, a, b in zip(names, start, new, strict=True)}


def _display(result: SweepResult, units: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Column names with units, values and start values in the display unit system."""
    cols, factors = [], []
    for p in result.params:
        unit, f = p.unit(units)
        cols.append(f"{p.name} ({unit})" if unit else p.name)
        factors.append(f)
    fac = np.array(factors)
    return cols, result.values / fac, result.start_values / fac


def best_setups(
    result: SweepResult, *, weights: dict[str, float] | None = None, units: str = "si"
) -> list[BestSetup]:
    """The best setup for each metric and for the weighted objective, with changes vs the start."""
    cols, disp, _ = _display(result, units)
    rows = []
    picks = [(f"min {n}", int(np.argmin(result.metrics[:, j]))) for j, n in enumerate(result.metric_names)]
    picks.append(("best objective", int(np.argmin(objective(result, weights)))))
    for label, s in picks:
        rows.append(
            BestSetup(
                rank=label,
                setup=s,
                params=dict(zip(cols, (float(v) for v in disp[s]), strict=True)),
                metrics=dict(zip(result.metric_names, (float(v) for v in result.metrics[s]), strict=True)),
                change=improvement_text(result.metric_names, result.start_metrics, result.metrics[s]),
            )
        )
    return rows


def steepest_direction(result: SweepResult, metric: str, axes: tuple[int, int] = (0, 1)) -> dict[str, float]:
    """Unit direction (normalised parameter units) of steepest improvement of ``metric`` at the start setup
    over parameters ``axes``, the other parameters at the grid values nearest the start; {} if the start
    lies outside the grid or the grid is not a full factorial."""
    grid2 = _slice2d(result, metric, axes)
    if grid2 is None:
        return {}
    x, y, z = grid2
    sx, sy = result.start_values[axes[0]], result.start_values[axes[1]]
    if not (x[0] <= sx <= x[-1] and y[0] <= sy <= y[-1]):
        return {}
    xn, yn = (x - x[0]) / (x[-1] - x[0]), (y - y[0]) / (y[-1] - y[0])
    gx, gy = np.gradient(z, xn, yn)
    pt = [(sx - x[0]) / (x[-1] - x[0]), (sy - y[0]) / (y[-1] - y[0])]
    dx = float(scipy.interpolate.RegularGridInterpolator((xn, yn), gx)(pt)[0])
    dy = float(scipy.interpolate.RegularGridInterpolator((xn, yn), gy)(pt)[0])
    norm = np.hypot(dx, dy)
    if norm == 0:
        return {}
    return {result.params[axes[0]].name: -dx / norm, result.params[axes[1]].name: -dy / norm}


def _slice2d(result: SweepResult, metric: str, axes: tuple[int, int]):
    shape = result.grid_shape
    if len(result.params) < 2 or int(np.prod(shape)) != len(result.values):
        return None
    z = result.metrics[:, result.metric_names.index(metric)].reshape(shape)
    index: list[Any] = []
    for i, p in enumerate(result.params):
        if i in axes:
            index.append(slice(None))
        else:
            index.append(int(np.argmin(np.abs(np.asarray(p.values) - result.start_values[i]))))
    z2 = z[tuple(index)]
    if axes[0] > axes[1]:
        z2 = z2.T
    return np.asarray(result.params[axes[0]].values), np.asarray(result.params[axes[1]].values), z2


def summary(
    result: SweepResult,
    *,
    weights: dict[str, float] | None = None,
    units: str = "si",
    top: int = 5,
    front: np.ndarray | None = None,
) -> SweepSummary:
    """The summary of ``result`` (summary.json), parameters in ``units``, the ``top`` setups of the
    weighted objective; ``front``: the :func:`pareto_front` when already computed."""
    cols, disp, start_disp = _display(result, units)
    names = result.metric_names
    if front is None:
        front = pareto_front(result)
    obj = objective(result, weights)
    opts = result.options
    timed = result.method == "time"
    return SweepSummary(
        car=result.car.name,
        car_path=result.car.path,
        input=opts.input.label,
        v_peak_m_per_s=opts.input.v_peak_m_per_s if opts.input.kind != "iso8608" else None,
        band_hz=(opts.f_min_hz, opts.f_max_hz),
        n_freq=opts.n_freq,
        method=result.method,
        assembly=result.assembly,
        scheduler=result.scheduler,
        duration_s=opts.duration_s if timed else None,
        dt_s=opts.dt_s if timed else None,
        units=units,
        params=tuple(
            ParamSummary(name=p.name, path=p.path, unit=c, n=len(p.values), start=float(s))
            for p, c, s in zip(result.params, cols, start_disp, strict=True)
        ),
        n_setups=len(result.values),
        wall_s=result.wall_s,
        metrics={m: metric_unit(m, opts.input) for m in names},
        start=dict(zip(names, result.start_metrics.tolist(), strict=True)),
        min=dict(zip(names, result.metrics.min(axis=0).tolist(), strict=True)),
        max=dict(zip(names, result.metrics.max(axis=0).tolist(), strict=True)),
        weights=dict(zip(names, _weights(names, weights).tolist(), strict=True)),
        best=tuple(best_setups(result, weights=weights, units=units)),
        top_objective=tuple(
            RankedSetup(
                setup=int(s),
                objective=float(obj[s]),
                params=dict(zip(cols, disp[s].tolist(), strict=True)),
                change=improvement_text(names, result.start_metrics, result.metrics[s]),
            )
            for s in np.argsort(obj)[:top]
        ),
        pareto_count=int(front.sum()) if front is not None else None,
        steepest_improvement={m: steepest_direction(result, m) for m in names},
        chunks=result.chunks,
        chunk_size=result.chunk_size,
    )


def write_summary(summ: SweepSummary, outdir: Path) -> Path:
    """``summary.json`` in ``outdir``."""
    path = outdir / SUMMARY_FILE
    path.write_text(dumps(summ.to_json(), indent=1))
    return path


def write_csv(result: SweepResult, path: Path, *, units: str = "si", front: np.ndarray | None = None) -> None:
    """results.csv: each setup's parameters (``units``), metrics and whether it is on the ``front``
    (:func:`pareto_front`, computed when None; all 0 for a single metric)."""
    cols, disp, _ = _display(result, units)
    if front is None:
        front = pareto_front(result)
    if front is None:
        front = np.zeros(len(disp), bool)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["setup", *cols, *result.metric_names, "pareto"])
        for s in range(len(disp)):
            w.writerow(
                [s, *(f"{v:.10g}" for v in disp[s]), *(f"{v:.10g}" for v in result.metrics[s]), int(front[s])]
            )


def write_outputs(
    result: SweepResult,
    outdir: Path,
    *,
    weights: dict[str, float] | None = None,
    units: str = "si",
    plots: bool = True,
    top: int = 5,
) -> SweepSummary:
    """results.csv, summary.json, and (``plots``) contour_<metric>.png, contour_overlay.png, pareto.png;
    returns the summary with ``files`` (names in ``outdir``)."""
    outdir.mkdir(parents=True, exist_ok=True)
    front = pareto_front(result)
    write_csv(result, outdir / "results.csv", units=units, front=front)
    files = ["results.csv", SUMMARY_FILE]
    if plots:
        files += plot_all(result, outdir, units=units, front=front)
    summ = summary(result, weights=weights, units=units, top=top, front=front)
    summ = dataclasses.replace(summ, files=tuple(files))
    write_summary(summ, outdir)
    return summ


def plot_all(
    result: SweepResult, outdir: Path, *, units: str = "si", front: np.ndarray | None = None
) -> list[str]:
    """The contour plots and (two or more metrics) pareto.png of the ``front`` (:func:`pareto_front`,
    computed when None); returns the file names."""
    files = []
    if _slice2d(result, result.metric_names[0], (0, 1)) is not None:
        for m in result.metric_names:
            name = f"contour_{m}.png"
            _save(contour_figure(result, m, units), outdir / name)
            files.append(name)
        if len(result.metric_names) > 1:
            _save(overlay_figure(result, units), outdir / "contour_overlay.png")
            files.append("contour_overlay.png")
    if len(result.metric_names) > 1:
        fig = Figure(figsize=(6.5, 5.2))
        ax = fig.subplots()
        m0, m1 = result.metrics[:, 0], result.metrics[:, 1]
        if front is None:
            front = pareto_mask(result.metrics)
        ax.scatter(m0, m1, s=4, c="0.7", label="setups")
        order = np.argsort(m0[front])
        ax.plot(m0[front][order], m1[front][order], "o-", color="tab:red", ms=3, label="Pareto front")
        ax.plot(*result.start_metrics[:2], "k*", ms=12, label="current setup")
        ax.set_xlabel(
            f"{result.metric_names[0]} ({metric_unit(result.metric_names[0], result.options.input)})"
        )
        ax.set_ylabel(
            f"{result.metric_names[1]} ({metric_unit(result.metric_names[1], result.options.input)})"
        )
        ax.grid(True, alpha=0.3)
        ax.legend()
        _save(fig, outdir / "pareto.png")
        files.append("pareto.png")
    return files


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def contour_figure(result: SweepResult, metric: str, units: str) -> Figure:
    """Filled contours of ``metric`` over the first two parameters, its unit on the colour bar and the
    parameters' on the axes (seed 002 Fig 5 layout: :func:`_contour`)."""
    fig = Figure(figsize=(6.5, 5.2))
    _contour(fig.subplots(), result, metric, units, filled=True)
    return fig


def overlay_figure(result: SweepResult, units: str) -> Figure:
    """Contour lines of the first two metrics over the first two parameters, each metric's unit in the
    legend (seed 002 Fig 8)."""
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(6.5, 5.2))
    ax = fig.subplots()
    handles = []
    for i, (m, colour) in enumerate(zip(result.metric_names[:2], ("tab:blue", "tab:red"), strict=False)):
        _contour(ax, result, m, units, filled=False, colour=colour, mark=i == 0)
        unit = metric_unit(m, result.options.input)
        handles.append(Line2D([], [], color=colour, label=f"{m} ({unit}; arrow: steepest improvement)"))
    handles.append(Line2D([], [], color="k", marker="*", ls="", ms=12, label="current setup"))
    ax.legend(handles=handles, loc="upper right", fontsize=8)
    ax.set_title(f"{' and '.join(result.metric_names[:2])} ({result.options.input.label})")
    return fig


def _contour(
    ax, result: SweepResult, metric: str, units: str, *, filled: bool, colour: str = "k", mark: bool = True
) -> None:
    """Seed 002 layout: the second parameter on x (rear damping), the first on y (front damping)."""
    x, y, z = _slice2d(result, metric, (1, 0))
    px, py = result.params[1], result.params[0]
    (ux, fx), (uy, fy) = px.unit(units), py.unit(units)
    xx, yy = np.meshgrid(x / fx, y / fy)
    zz = z.T
    if filled:
        cs = ax.contourf(xx, yy, zz, levels=14, cmap="viridis")
        ax.figure.colorbar(cs, ax=ax, label=f"{metric} ({metric_unit(metric, result.options.input)})")
        lines = ax.contour(xx, yy, zz, levels=14, colors="k", linewidths=0.4)
    else:
        lines = ax.contour(xx, yy, zz, levels=8, colors=colour, linewidths=1.0)
    ax.clabel(lines, fontsize=7, fmt="%.3g")
    sx, sy = result.start_values[1] / fx, result.start_values[0] / fy
    if mark:
        ax.plot(sx, sy, "r*" if filled else "k*", ms=14, label="current setup")
    d = steepest_direction(result, metric, (1, 0))
    if d:
        dx = d[px.name] * 0.18 * (xx.max() - xx.min())
        dy = d[py.name] * 0.18 * (yy.max() - yy.min())
        ax.annotate(
            "",
            xy=(sx + dx, sy + dy),
            xytext=(sx, sy),
            arrowprops={"arrowstyle": "-|>", "color": "r" if filled else colour, "lw": 2},
        )
    ax.set_xlabel(f"{px.name} ({ux})" if ux else px.name)
    ax.set_ylabel(f"{py.name} ({uy})" if uy else py.name)
    if filled:
        ax.set_title(f"{metric}: {result.options.input.label}; arrow: steepest improvement")
        ax.legend(loc="upper right", fontsize=8)
