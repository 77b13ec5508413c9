"""Setup studies on the ride model (seed 002 damping study and case study, Figs 5 and 8): sweeps of any
numeric car parameter, metrics from analytic FRFs or simulation, contour maps, trade-off fronts,
optimisation, and the check of the best setup on the virtual rig.

Main API: :func:`rig.study.sweep.run_sweep` (:class:`SweepOptions`, :class:`SweepResult`),
:func:`rig.study.params.parse_vary`, :mod:`rig.study.metrics`, :mod:`rig.study.report`
(results.csv, summary.json, plots), :mod:`rig.study.optimise`, :mod:`rig.study.rigcheck`.
"""

from rig.study.metrics import METRICS, InputSpec, parse_input, parse_metrics
from rig.study.params import ALIASES, Param, apply, grid, parse_vary, resolve
from rig.study.sweep import SweepOptions, SweepResult, evaluate_frf, evaluate_time, run_sweep

__all__ = [
    "ALIASES",
    "METRICS",
    "InputSpec",
    "Param",
    "SweepOptions",
    "SweepResult",
    "apply",
    "evaluate_frf",
    "evaluate_time",
    "grid",
    "parse_input",
    "parse_metrics",
    "parse_vary",
    "resolve",
    "run_sweep",
]
