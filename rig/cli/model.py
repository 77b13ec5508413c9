"""``rig modes``, ``rig frf``, ``rig rootlocus``: thin commands over :mod:`rig.model`."""

from __future__ import annotations

import argparse
import csv

import numpy as np

from rig.cli import finite
from rig.core.corners import CORNERS
from rig.core.results import dumps
from rig.errors import ConfigError
from rig.model import build_model, load_car
from rig.model.config import KINDS, number_bounds
from rig.model.frf import NAMED_INPUTS, frf, plot_frf


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("car", metavar="CAR.yaml", help="car configuration file")
    p.add_argument(
        "--kind",
        choices=KINDS,
        default=None,
        help="model type (default: full7 if the car supports it, else its first kind)",
    )
    p.add_argument(
        "--quarter-corner", choices=CORNERS, default="fl", help="corner of the quarter-car model (default fl)"
    )


def _model(args: argparse.Namespace):
    car = load_car(args.car)
    kind = args.kind or ("full7" if "full7" in car.kinds else car.kinds[0])
    return car, build_model(car, kind, corner=args.quarter_corner)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("modes", help="natural frequencies, damping ratios and mode shapes of a car")
    _add_model_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_modes)

    p = subparsers.add_parser("frf", help="analytic frequency response function of a car")
    _add_model_args(p)
    p.add_argument(
        "--input",
        required=True,
        help=f"{'|'.join(NAMED_INPUTS)} (wheelpan inputs) or a model input such as f_aero_front",
    )
    p.add_argument("--output", required=True, help="model output name, e.g. z_s, theta_p, acc_front, f_cp_fl")
    p.add_argument("--fmin", type=finite, default=0.5, help="lowest frequency, Hz (default 0.5)")
    p.add_argument("--fmax", type=finite, default=20.0, help="highest frequency, Hz (default 20)")
    p.add_argument("--n", type=int, default=400, help="number of frequencies (default 400)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print one JSON object")
    out.add_argument("--csv", metavar="FILE", help="write f_hz, re, im, mag, phase_deg columns")
    out.add_argument("--plot", metavar="FILE.png", help="write a magnitude/phase plot")
    p.set_defaults(func=cmd_frf)

    p = subparsers.add_parser(
        "rootlocus", help="poles as one axle's damper coefficient varies (seed 002 Figs 2-3)"
    )
    _add_model_args(p)
    p.add_argument("--corner", required=True, choices=("front", "rear"), help="axle whose dampers vary")
    p.add_argument("--c-min", type=finite, default=0.0, help="lowest damper coefficient, N s/m (default 0)")
    p.add_argument("--c-max", type=finite, default=None, help="highest, N s/m (default 3 x nominal)")
    p.add_argument("--n", type=int, default=60, help="number of damping values (default 60)")
    p.add_argument("--plot", metavar="FILE.png", help="write the root-locus plot")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_rootlocus)


def cmd_modes(args: argparse.Namespace) -> int:
    from rig.model.modal import modes  # scipy: only when the command runs

    car, model = _model(args)
    result = modes(model)
    if args.json:
        print(dumps({"car": car.name, "kind": model.kind, "modes": [m.to_json() for m in result]}))
        return 0
    print(f"{car.name} ({model.kind}): {len(result)} modes")
    print("fn_hz: the pole's |lambda|/2pi (rig modal's fn); fn_undamped_hz: K phi = w^2 M phi; fd_hz: Im/2pi")
    print(f"{'mode':<28}{'fn_hz':>9}{'fn_undamped_hz':>16}{'fd_hz':>9}{'zeta':>12}  shape")
    for m in result:
        shape = " ".join(f"{d}={v:+.2f}" for d, v in m.shape.items() if abs(v) >= 0.05)
        zeta = "overdamped" if m.overdamped else f"{m.zeta:.3f}"
        fd = "-" if m.overdamped else f"{m.fd_hz:.3f}"
        print(f"{m.name:<28}{m.wn_hz:9.3f}{m.fn_hz:16.3f}{fd:>9}{zeta:>12}  {shape}")
    return 0


MAX_FRF_HZ = 1e5
"""Highest frequency ``rig frf`` evaluates (a ride model's modes are below 100 Hz; past this the response
underflows and overflows)."""


def _check_range(fmin: float, fmax: float, n: int) -> None:
    if not (np.isfinite(fmin) and np.isfinite(fmax) and 0 <= fmin < fmax <= MAX_FRF_HZ):
        raise ConfigError(
            f"--fmin/--fmax: expected 0 <= fmin < fmax <= {MAX_FRF_HZ:g} Hz, got fmin={fmin} fmax={fmax}"
        )
    if n < 2:
        raise ConfigError(f"--n: expected at least 2 frequencies, got {n}")


def cmd_frf(args: argparse.Namespace) -> int:
    _check_range(args.fmin, args.fmax, args.n)
    car, model = _model(args)
    f = np.linspace(args.fmin, args.fmax, args.n)
    h = frf(model, f, inputs=[args.input], outputs=[args.output])[0, 0]
    bad = np.flatnonzero(~np.isfinite(h))
    if bad.size:
        raise ConfigError(
            f"{args.car}: {args.output}/{args.input} is not finite at {f[bad[0]]:g} Hz "
            f"({bad.size} of {f.size} frequencies); check the car's values"
        )
    mag = np.abs(h)
    k = int(np.argmax(mag))
    if args.json:
        print(
            dumps(
                {
                    "car": car.name,
                    "kind": model.kind,
                    "input": args.input,
                    "output": args.output,
                    "f_hz": f.tolist(),
                    "re": h.real.tolist(),
                    "im": h.imag.tolist(),
                    "mag": mag.tolist(),
                    "peak": {"f_hz": float(f[k]), "mag": float(mag[k])},
                }
            )
        )
        return 0
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["f_hz", "re", "im", "mag", "phase_deg"])
            for row in zip(f, h.real, h.imag, mag, np.degrees(np.angle(h)), strict=True):
                w.writerow([f"{v:.10g}" for v in row])
        print(f"wrote {args.csv} ({len(f)} frequencies)")
        return 0
    if args.plot:
        plot_frf(f, h, args.plot, title=f"{car.name}: {args.output} / {args.input}", label=model.kind)
        print(f"wrote {args.plot}")
        return 0
    print(f"{car.name} ({model.kind}): {args.output} / {args.input}, {args.fmin:g}-{args.fmax:g} Hz")
    print(f"|H| at {f[0]:g} Hz: {mag[0]:.4g}; peak |H| {mag[k]:.4g} at {f[k]:.3f} Hz")
    return 0


def cmd_rootlocus(args: argparse.Namespace) -> int:
    from rig.model.modal import plot_root_locus, root_locus

    car = load_car(args.car)
    kind = args.kind or ("full7" if "full7" in car.kinds else car.kinds[0])
    nominal = car.corner(args.corner).damper_n_s_per_m
    c_max = args.c_max if args.c_max is not None else (3 * nominal if nominal > 0 else 20000.0)
    c_top = number_bounds("damper_n_s_per_m")[1]
    if not (np.isfinite(args.c_min) and np.isfinite(c_max) and 0 <= args.c_min < c_max <= c_top):
        raise ConfigError(
            f"--c-min/--c-max: expected 0 <= c-min < c-max <= {c_top:g} N s/m, got {args.c_min} and {c_max}"
        )
    if args.n < 2:
        raise ConfigError(f"--n: expected at least 2 damping values, got {args.n}")
    locus = root_locus(
        car, args.corner, np.linspace(args.c_min, c_max, args.n), kind=kind, corner=args.quarter_corner
    )
    if args.plot:
        plot_root_locus(locus, args.plot, title=f"{car.name} ({kind}): {args.corner} damping")
    if args.json:
        print(dumps({"car": car.name, "kind": kind, **locus.to_json()}))
        return 0
    if args.plot:
        print(f"wrote {args.plot}")
    names = [m.name for m in locus.modes[0]]
    print(f"{car.name} ({kind}): damping ratio vs {args.corner} damper coefficient")
    print(f"{'c_n_s_per_m':>12}  " + "  ".join(f"{n[:14]:>14}" for n in names))
    step = max(1, len(locus.c_n_s_per_m) // 10)
    for c, ms in list(zip(locus.c_n_s_per_m, locus.modes, strict=True))[::step]:
        by = {m.name: m.zeta for m in ms}
        print(f"{c:12.0f}  " + "  ".join(f"{by.get(n, float('nan')):14.3f}" for n in names))
    return 0
