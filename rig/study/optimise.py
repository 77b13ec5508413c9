"""Setup optimisation on top of the sweep evaluators (scipy.optimize), within parameter bounds.

Weighted objective: minimise ``J(x) = sum_i w_i m_i(x) / m_i(x_start)`` (metrics normalised by the start
setup, so weights are dimensionless) with ``scipy.optimize.differential_evolution`` (seeded; population
evaluated in one batch, ``vectorized=True``: peak metrics are only piecewise smooth, so a global,
derivative-free search), then polished by bounded Nelder-Mead.

Front between two metrics (epsilon-constraint, which also finds non-convex parts of the front): the two
anchors (each metric minimised alone), then for ``n`` levels ``eps`` of the second metric between the
anchors, minimise the first subject to ``m2 <= eps`` (a quadratic penalty).

Results report the change against the start in seed 002's terms (``"pitch -43 %, heave +11 %"``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.optimize

from rig.core.results import jsonable
from rig.errors import ConfigError
from rig.model import CarConfig
from rig.study.params import Param
from rig.study.report import improvement_text, percent_changes
from rig.study.sweep import SweepOptions, SweepTask, _current, evaluate_chunk, resolve_method

if TYPE_CHECKING:
    from rig.study.rigcheck import RigCheck

OPTIMUM_FILE = "optimum.json"


@dataclass(frozen=True)
class OptimumPoint:
    """One optimised setup: parameter values (SI, in the order of the parameters), metrics, change vs
    start (text and percent per metric)."""

    values: np.ndarray
    metrics: np.ndarray
    change: str
    percent: Mapping[str, float]


@dataclass(frozen=True)
class OptimResult:
    """Result of :func:`optimise`: the car, parameters and options, the start setup, the best setup, the
    front (empty unless asked for), the number of setups evaluated and the method (frf | time). Its JSON
    summary is :func:`optimum_summary`."""

    car: CarConfig
    params: tuple[Param, ...]
    options: SweepOptions
    metric_names: tuple[str, ...]
    start_values: np.ndarray
    start_metrics: np.ndarray
    best: OptimumPoint
    front: tuple[OptimumPoint, ...] = ()
    n_evaluations: int = 0
    method: str = "frf"


@dataclass(frozen=True)
class SetupPoint:
    """A setup in display units (``name (unit)`` -> value) with its metrics; ``change`` and ``percent``
    against the start (None for the start itself, and ``percent`` on the best setup only). JSON: the
    fields that are not None."""

    params: Mapping[str, float]
    metrics: Mapping[str, float]
    change: str | None = None
    percent: Mapping[str, float] | None = None

    def to_json(self) -> dict[str, Any]:
        out = {"params": self.params, "metrics": self.metrics, "change": self.change, "percent": self.percent}
        return jsonable({k: v for k, v in out.items() if v is not None})


@dataclass(frozen=True)
class OptimumSummary:
    """What ``rig optimise`` reports (optimum.json, ``--json``): the car, input, method, display units,
    the start, best and front setups, the number of evaluations and the rig check when run (JSON: only
    then)."""

    car: str
    input: str
    method: str
    units: str
    start: SetupPoint
    best: SetupPoint
    front: tuple[SetupPoint, ...]
    n_evaluations: int
    rig_check: RigCheck | None = None

    def to_json(self) -> dict[str, Any]:
        out = {
            "car": self.car,
            "input": self.input,
            "method": self.method,
            "units": self.units,
            "start": self.start,
            "best": self.best,
            "front": self.front,
            "n_evaluations": self.n_evaluations,
        }
        return jsonable(out if self.rig_check is None else {**out, "rig_check": self.rig_check})


def optimum_summary(res: OptimResult, *, units: str = "si") -> OptimumSummary:
    """The summary of ``res``, parameters in ``units`` (rig.study.params.UNIT_SYSTEMS)."""
    factors = [p.unit(units) for p in res.params]

    def point(vals: np.ndarray, metrics: np.ndarray, **change: Any) -> SetupPoint:
        disp = {
            (f"{p.name} ({u})" if u else p.name): float(v / f)
            for p, (u, f), v in zip(res.params, factors, vals, strict=True)
        }
        return SetupPoint(disp, dict(zip(res.metric_names, metrics.tolist(), strict=True)), **change)

    return OptimumSummary(
        car=res.car.name,
        input=res.options.input.label,
        method=res.method,
        units=units,
        start=point(res.start_values, res.start_metrics),
        best=point(res.best.values, res.best.metrics, change=res.best.change, percent=res.best.percent),
        front=tuple(point(p.values, p.metrics, change=p.change) for p in res.front),
        n_evaluations=res.n_evaluations,
    )


class _Evaluator:
    """Batched metric evaluation with a count of setups evaluated."""

    def __init__(self, car: CarConfig, params: Sequence[Param], options: SweepOptions):
        self.task = SweepTask(car, tuple(p.path for p in params), options, resolve_method(car, options))
        self.count = 0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        vals = np.atleast_2d(x)
        self.count += len(vals)
        return evaluate_chunk(self.task, vals, 0)[0]


def _point(names, start_m, vals, m) -> OptimumPoint:
    return OptimumPoint(vals, m, improvement_text(names, start_m, m), percent_changes(names, start_m, m))


def _minimise(fun, bounds: list[tuple[float, float]], seed: int, maxiter: int) -> np.ndarray:
    """Global search (differential evolution, batched) then a bounded Nelder-Mead polish."""
    lo, hi = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])

    def unit_fun(z: np.ndarray) -> np.ndarray:  # search in [0, 1]^P (parameters of different scales)
        z = np.asarray(z)
        return fun((lo + z.T * (hi - lo)) if z.ndim == 2 else (lo + z * (hi - lo))[None])

    res = scipy.optimize.differential_evolution(
        unit_fun,
        [(0.0, 1.0)] * len(bounds),
        seed=seed,
        maxiter=maxiter,
        popsize=12,
        tol=1e-6,
        polish=False,
        vectorized=True,
        updating="deferred",
    )
    pol = scipy.optimize.minimize(
        lambda z: float(unit_fun(z)[0]),
        res.x,
        method="Nelder-Mead",
        bounds=[(0.0, 1.0)] * len(bounds),
        options={"xatol": 1e-4, "fatol": 1e-7, "maxfev": 150},
    )
    z = pol.x if pol.fun <= res.fun else res.x
    return lo + z * (hi - lo)


def optimise(
    car: CarConfig,
    params: Sequence[Param],
    options: SweepOptions,
    *,
    weights: dict[str, float] | None = None,
    front: tuple[str, str] | None = None,
    n_front: int = 7,
    seed: int = 0,
    maxiter: int = 60,
) -> OptimResult:
    """Minimise the weighted objective (default weights 1 on every metric) or, with ``front=(m1, m2)``,
    trace the front between two metrics; bounds are each parameter's (min, max)."""
    options.check()
    if not params:
        raise ConfigError("optimise: nothing to vary (give --vary NAME=LO:HI)")
    if front is not None:
        missing = [m for m in front if m not in options.metrics]
        if len(set(front)) != 2 or missing:
            raise ConfigError(f"--front: expected two different metrics of --metrics, got {','.join(front)}")
    names = options.metrics
    ev = _Evaluator(car, params, options)
    bounds = [p.bounds for p in params]
    start_v = np.array([_current(car, p.path) for p in params])
    start_m = ev(start_v)[0]
    w = np.array([float((weights or {}).get(n, 0.0 if weights else 1.0)) for n in names])
    if not np.any(w > 0):
        raise ConfigError(f"--weights: at least one weight must be > 0 (metrics: {', '.join(names)})")

    def weighted(x: np.ndarray) -> np.ndarray:
        return (ev(x) / start_m) @ w

    xb = _minimise(weighted, bounds, seed, maxiter)
    best = _point(names, start_m, xb, ev(xb)[0])
    pts: list[OptimumPoint] = []
    if front is not None:
        i1, i2 = names.index(front[0]), names.index(front[1])
        a1 = _minimise(lambda x: ev(x)[:, i1], bounds, seed, maxiter)
        a2 = _minimise(lambda x: ev(x)[:, i2], bounds, seed, maxiter)
        m_a1, m_a2 = ev(a1)[0], ev(a2)[0]
        pts.append(_point(names, start_m, a2, m_a2))
        for eps in np.linspace(m_a2[i2], m_a1[i2], n_front)[1:-1]:

            def constrained(x: np.ndarray, eps: float = eps) -> np.ndarray:
                m = ev(x)
                over = np.maximum(m[:, i2] / eps - 1.0, 0.0)
                return m[:, i1] / start_m[i1] + 1e4 * over**2

            xe = _minimise(constrained, bounds, seed, maxiter)
            pts.append(_point(names, start_m, xe, ev(xe)[0]))
        pts.append(_point(names, start_m, a1, m_a1))
    return OptimResult(
        car=car,
        params=tuple(params),
        options=options,
        metric_names=names,
        start_values=start_v,
        start_metrics=start_m,
        best=best,
        front=tuple(pts),
        n_evaluations=ev.count,
        method=ev.task.method,
    )
