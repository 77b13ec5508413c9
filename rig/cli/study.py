"""``rig sweep`` and ``rig optimise``: thin commands over :mod:`rig.study` (seed 002 damping study)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rig.cli import finite
from rig.core.results import dumps
from rig.errors import ConfigError
from rig.model import load_car
from rig.study import metrics as mx
from rig.study.params import ALIASES, UNIT_SYSTEMS, parse_vary
from rig.study.sweep import SweepOptions, run_sweep

if TYPE_CHECKING:
    from collections.abc import Mapping

    from rig.model import CarConfig
    from rig.study.report import SweepSummary
    from rig.study.rigcheck import RigCheck
    from rig.study.sweep import SweepResult

# --parallel auto goes to a local Dask cluster for an FRF sweep of this many setups, or a time-domain sweep of
# this many simulated steps in all (setups x duration / dt). On 2 cores Dask's gain over the one-BLAS-thread
# serial run is at most 2x, less its start (0.8-1.9 s) and each worker's first-task imports (about 1 s):
# 50 time-domain setups of 2 s took 8.6-11.3 s on Dask against 2.0-3.0 s serially (issue 18).
_AUTO_DASK_FRF, _AUTO_DASK_TIME_STEPS = 200_000, 4_000_000


def _common(p: argparse.ArgumentParser, *, bounds: bool) -> None:
    p.add_argument("car", metavar="CAR.yaml", help="car configuration file")
    form = "NAME=LO:HI" if bounds else "NAME=LO:HI:N"
    p.add_argument(
        "--vary",
        action="append",
        default=[],
        required=True,
        metavar=form,
        help=f"parameter to vary (repeat{'' if bounds else '; also NAME=LO:HI:N:log or NAME=V1,V2,...'}): "
        f"an alias ({', '.join(ALIASES)}) or a dotted car path such as corners.front.spring_n_per_m, "
        "elements.0.rebound_n_s_per_m",
    )
    p.add_argument(
        "--input",
        default="heave",
        help="heave | pitch | roll (swept sine, seed 002) or ISO8608:CLASS:SPEED (e.g. ISO8608:B:20)",
    )
    p.add_argument(
        "--metrics",
        default="peak_heave,peak_pitch",
        help=f"comma-separated, minimised: {', '.join(mx.METRICS)} (default peak_heave,peak_pitch)",
    )
    p.add_argument(
        "--units", choices=UNIT_SYSTEMS, default="si", help="parameter units (imperial: lb/in/s ...)"
    )
    p.add_argument("--fmin", type=finite, default=0.5, help="band low end, Hz (default 0.5)")
    p.add_argument("--fmax", type=finite, default=20.0, help="band high end, Hz (default 20)")
    p.add_argument("--n-freq", type=int, default=500, help="log-spaced frequencies (default 500)")
    p.add_argument("--v-peak", type=finite, default=0.1, help="swept-sine peak wheelpan velocity, m/s (0.1)")
    p.add_argument(
        "--method", choices=("auto", "frf", "time"), default="auto", help="auto: time domain if non-linear"
    )
    p.add_argument("--duration-s", type=finite, default=2.0, help="time-domain record length, s (default 2)")
    p.add_argument("--dt-s", type=finite, default=1e-3, help="time-domain step, s (default 0.001)")
    p.add_argument("--seed", type=int, default=0, help="ISO road realisation seed (time domain)")
    p.add_argument("--weights", default=None, help="objective weights, e.g. peak_pitch=1,peak_heave=0.5")
    p.add_argument("-o", "--outdir", default=None, help="output directory")
    p.add_argument("--json", action="store_true", help="print one JSON object (the summary)")
    p.add_argument("--check-on-rig", metavar="PLAN.yaml", default=None, help="run the best setup on the rig")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sweep", help="setup sweep: contour maps, Pareto front, best setups (seed 002)")
    _common(p, bounds=False)
    p.add_argument("--parallel", choices=("auto", "serial", "dask"), default="auto", help="where to run")
    p.add_argument("--scheduler", default=None, help="Dask scheduler tcp://HOST:PORT (implies dask)")
    p.add_argument("--workers", type=int, default=2, help="local Dask cluster workers (default 2)")
    p.add_argument("--chunk", type=int, default=None, help="setups per task")
    p.add_argument("--top", type=int, default=5, help="rows of the best-setups table (default 5)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = subparsers.add_parser("optimise", help="optimise a weighted objective or a two-metric front")
    _common(p, bounds=True)
    p.add_argument("--front", default=None, metavar="M1,M2", help="trace the front between two metrics")
    p.add_argument("--n-front", type=int, default=7, help="points on the front (default 7)")
    p.add_argument("--maxiter", type=int, default=60, help="differential-evolution generations (60)")
    p.set_defaults(func=cmd_optimise)


def _options(args: argparse.Namespace, **extra: Any) -> SweepOptions:
    return SweepOptions(
        input=mx.parse_input(args.input, v_peak_m_per_s=args.v_peak),
        metrics=mx.parse_metrics(args.metrics),
        f_min_hz=args.fmin,
        f_max_hz=args.fmax,
        n_freq=args.n_freq,
        method=args.method,
        duration_s=args.duration_s,
        dt_s=args.dt_s,
        seed=args.seed,
        **extra,
    )


def _weights(text: str | None, metrics: tuple[str, ...]) -> dict[str, float] | None:
    if not text:
        return None
    out = {}
    for item in text.split(","):
        name, _, val = item.partition("=")
        name = name.strip()
        if name not in metrics:
            raise ConfigError(f"--weights: {name!r} is not one of --metrics ({', '.join(metrics)})")
        try:
            out[name] = float(val)
        except ValueError:
            raise ConfigError(f"--weights: {item!r}: expected METRIC=NUMBER") from None
        if not (out[name] >= 0 and np.isfinite(out[name])):
            raise ConfigError(f"--weights: {item!r}: weight must be >= 0")
    return out


class _Bar:
    """A text progress bar on stderr."""

    def __init__(self, enabled: bool):
        self.enabled = enabled

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        frac = done / total if total else 1.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\rsweep [{bar:<30}] {100 * frac:5.1f} % {done}/{total} setups")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def cmd_sweep(args: argparse.Namespace) -> int:
    from rig.study import distributed, report
    from rig.study.params import grid

    car = load_car(args.car)
    opts = _options(args, chunk=args.chunk)
    params = [parse_vary(car, v, units=args.units) for v in args.vary]
    names = [p.path for p in params]
    if len(set(names)) != len(names):
        raise ConfigError(f"--vary: a parameter is given twice ({', '.join(names)})")
    weights = _weights(args.weights, opts.metrics)
    n_setups = len(grid(params))
    scheduler = args.scheduler
    if scheduler is None and args.parallel == "dask":
        scheduler = "local"
    if scheduler is None and args.parallel == "auto" and distributed.available():
        from rig.study.sweep import resolve_method

        if resolve_method(car, opts) == "frf":
            big = n_setups >= _AUTO_DASK_FRF
        else:
            big = n_setups * round(opts.duration_s / opts.dt_s) >= _AUTO_DASK_TIME_STEPS
        scheduler = "local" if big else None
    result = run_sweep(
        car,
        params,
        opts,
        scheduler=scheduler,
        workers=args.workers,
        progress=_Bar(not args.quiet and not args.json),
    )
    outdir = Path(args.outdir) if args.outdir else None
    if outdir is not None:
        summ = report.write_outputs(
            result, outdir, weights=weights, units=args.units, plots=not args.no_plots, top=args.top
        )
    else:
        summ = report.summary(result, weights=weights, units=args.units, top=args.top)
    if args.check_on_rig:
        summ = dataclasses.replace(summ, rig_check=_rig_check(args, car, result))
        if outdir is not None:
            report.write_summary(summ, outdir)
    if args.json:
        print(dumps(summ.to_json()))
        return 0
    _print_summary(summ)
    return 0


def _rig_check(args: argparse.Namespace, car: CarConfig, result: SweepResult) -> RigCheck:
    from rig.study import report, rigcheck

    best = int(np.argmin(report.objective(result, _weights(args.weights, result.metric_names))))
    outdir = Path(args.outdir or "sweep_rig_check")
    return rigcheck.check_on_rig(
        car,
        result.paths,
        result.values[best],
        plan=args.check_on_rig,
        outdir=outdir / "rig_check",
        metric_names=result.metric_names,
        predicted_start=result.start_metrics,
        predicted_best=result.metrics[best],
        log=lambda line: print(line, file=sys.stderr),
    )


def _print_summary(summ: SweepSummary) -> None:
    print(
        f"{summ.car}: {summ.n_setups} setups, input {summ.input}, method {summ.method} "
        f"({summ.assembly}, {summ.scheduler}), {summ.wall_s:.2f} s"
    )
    print("start: " + ", ".join(f"{m} {v:.4g} {summ.metrics[m]}" for m, v in summ.start.items()))
    print("range: " + ", ".join(f"{m} {summ.min[m]:.4g}..{summ.max[m]:.4g}" for m in summ.min))
    print("best setups:")
    for row in summ.best:
        print(f"  {row.rank:<22} {_values(row.params)}  ->  {row.change}")
    for m, d in summ.steepest_improvement.items():
        if d:
            words = ", ".join(f"{'more' if v > 0 else 'less'} {k} ({v:+.2f})" for k, v in d.items())
            print(f"steepest improvement of {m}: {words}")
    if summ.pareto_count is not None:
        print(f"Pareto front: {summ.pareto_count} setups")
    if summ.rig_check is not None:
        _print_rig_check(summ.rig_check)
        for p in summ.rig_check.problems:
            print(f"  problem: {p}")
    if summ.files is not None:
        print("wrote: " + ", ".join(summ.files))


def _values(params: Mapping[str, float]) -> str:
    """``name (unit) value, ...`` of a setup's parameters."""
    return ", ".join(f"{k} {v:.4g}" for k, v in params.items())


def _print_rig_check(check: RigCheck) -> None:
    from rig.study.rigcheck import format_rows

    print("rig check (predicted vs measured):")
    for line in format_rows(check.rows):
        print("  " + line)


def cmd_optimise(args: argparse.Namespace) -> int:
    from rig.study.optimise import OPTIMUM_FILE, optimise, optimum_summary

    car = load_car(args.car)
    opts = _options(args)
    params = [parse_vary(car, v, units=args.units, bounds_only=True) for v in args.vary]
    weights = _weights(args.weights, opts.metrics)
    front = tuple(s.strip() for s in args.front.split(",")) if args.front else None
    if front is not None and len(front) != 2:
        raise ConfigError(f"--front: expected M1,M2, got {args.front!r}")
    res = optimise(
        car, params, opts, weights=weights, front=front, n_front=args.n_front, maxiter=args.maxiter
    )
    out = optimum_summary(res, units=args.units)
    if args.check_on_rig:
        from rig.study import rigcheck

        outdir = Path(args.outdir or "optimise_rig_check")
        check = rigcheck.check_on_rig(
            car,
            [p.path for p in params],
            res.best.values,
            plan=args.check_on_rig,
            outdir=outdir / "rig_check",
            metric_names=res.metric_names,
            predicted_start=res.start_metrics,
            predicted_best=res.best.metrics,
            log=lambda line: print(line, file=sys.stderr),
        )
        out = dataclasses.replace(out, rig_check=check)
    if args.outdir:
        from rig.study.rigcheck import write_car

        od = Path(args.outdir)
        od.mkdir(parents=True, exist_ok=True)
        write_car(car, [p.path for p in params], res.best.values, od / "best_car.yaml", note=res.best.change)
        (od / OPTIMUM_FILE).write_text(dumps(out.to_json(), indent=1))
    if args.json:
        print(dumps(out.to_json()))
        return 0
    print(f"{out.car}: {out.n_evaluations} evaluations, input {out.input}, method {out.method}")
    print("start: " + _values(out.start.params))
    print("best:  " + _values(out.best.params) + f"  ->  {out.best.change}")
    if out.front:
        print(f"front {','.join(front)}:")
        for p in out.front:
            print("  " + _values(p.params) + f"  ->  {p.change}")
    if out.rig_check is not None:
        _print_rig_check(out.rig_check)
    return 0
