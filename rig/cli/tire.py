"""``rig tire fit|plot`` and ``rig diff plot``: thin commands over :mod:`rig.track` (issue 9)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rig.cli import add_json_flag, finite, print_json
from rig.errors import ConfigError


def register(subparsers: argparse._SubParsersAction) -> None:
    tire = subparsers.add_parser("tire", help="Magic Formula tyre: fit coefficients to test data, plot")
    sub = tire.add_subparsers(dest="tire_command", metavar="SUBCOMMAND")
    sub.required = True

    p = sub.add_parser("fit", help="least-squares fit of MF-5.2 coefficients to a tyre-data CSV")
    p.add_argument(
        "data", metavar="DATA.csv", help="columns slip_angle_rad, fz_n, fy_n [, camber_rad, slip_ratio, fx_n]"
    )
    p.add_argument("-o", "--output", required=True, metavar="TIRE.yaml", help="coefficient file to write")
    p.add_argument("--report", metavar="DIR", help="write fit_report.md and fy_surface.png here")
    p.add_argument(
        "--initial",
        metavar="TIRE.yaml",
        help="starting coefficients; its longitudinal/combined sections are kept for lateral-only data",
    )
    p.add_argument("--fz0", type=finite, default=None, help="nominal load fz0_n, N (default: median load)")
    p.add_argument("--name", default=None, help="tyre name in the YAML (default: output file stem)")
    add_json_flag(p, "what was written")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("plot", help="lateral-force surface of a coefficient file (seed 000 Fig 1)")
    p.add_argument("tire", metavar="TIRE.yaml")
    p.add_argument("-o", "--output", required=True, metavar="PNG")
    p.add_argument("--data", metavar="DATA.csv", help="overlay these test points")
    add_json_flag(p, "what was written")
    p.set_defaults(func=cmd_plot)

    diff = subparsers.add_parser("diff", help="differential tools")
    sub = diff.add_subparsers(dest="diff_command", metavar="SUBCOMMAND")
    sub.required = True
    p = sub.add_parser("plot", help="bias diagram of a differential (seed 000 Fig 2)")
    p.add_argument("--kind", default="lsd", help="differential kind: open, locked or lsd (default lsd)")
    p.add_argument(
        "--bias-ratio", type=finite, default=2.0, help="lsd: torque bias ratio TBR >= 1 (default 2)"
    )
    p.add_argument("--preload", type=finite, default=0.0, help="lsd: clutch preload, N m (default 0)")
    p.add_argument("--max-torque", type=finite, default=1000.0, help="drive-torque axis limit, N m")
    p.add_argument("-o", "--output", required=True, metavar="PNG")
    add_json_flag(p, "what was written")
    p.set_defaults(func=cmd_diff_plot)


def cmd_fit(args: argparse.Namespace) -> int:
    from rig.track.tire import load_tire, save_tire
    from rig.track.tirefit import fit_tire, read_tire_csv, write_fit_report

    out = Path(args.output)
    if not out.parent.is_dir():
        raise ConfigError(f"{out}: cannot write tyre file: directory {out.parent} does not exist")
    data = read_tire_csv(args.data)
    initial = load_tire(args.initial) if args.initial else None
    result = fit_tire(data, initial=initial, fz0_n=args.fz0, name=args.name or out.stem)
    try:
        save_tire(
            result.tire,
            out,
            header=f"Fitted by `rig tire fit` to {args.data} ({result.n_points} points), "
            f"RMS Fy {result.rms_fy_n:.3f} N, R^2 {result.r2_fy:.6f}\n"
            f"Coefficients: MF-5.2 (Pacejka 2006, Section 4.3.2); conventions in rig/track/tire.py.",
        )
    except OSError as err:
        raise ConfigError(f"{out}: cannot write tyre file: {err.strerror or err}") from err
    reports = write_fit_report(result, data, args.report) if args.report else ()
    written = [str(out), *(str(path) for path in reports)]
    if args.json:
        fit = {"n_points": result.n_points, "rms_fy_n": result.rms_fy_n, "r2_fy": result.r2_fy}
        print_json({"output": str(out), **fit, "files": written})
        return 0
    print(result.report_markdown(), end="")
    for path in written:
        print(f"wrote {path}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from rig.track.tire import load_tire
    from rig.track.tirefit import plot_tire_surface, read_tire_csv

    tire = load_tire(args.tire)
    data = read_tire_csv(args.data) if args.data else None
    path = plot_tire_surface(tire, args.output, data=data)
    if args.json:
        print_json({"output": str(path)})
    else:
        print(f"wrote {path}")
    return 0


def cmd_diff_plot(args: argparse.Namespace) -> int:
    from rig.track.diff import DIFFERENTIALS, plot_bias_diagram

    if args.max_torque <= 0:
        raise ConfigError(f"--max-torque: must be > 0 N m, got {args.max_torque!r}")
    cls = DIFFERENTIALS.get(args.kind, where="--kind")
    options = {"bias_ratio": args.bias_ratio, "preload_n_m": args.preload}
    diff = cls(**{name: value for name, value in options.items() if name in cls.PARAMS})
    capacity = diff.capacity_n_m(args.max_torque)
    path = plot_bias_diagram(diff, args.output, max_drive_torque_n_m=args.max_torque)
    if args.json:
        print_json({
            "kind": diff.kind, "bias_ratio": diff.bias_ratio, "preload_n_m": diff.preload_n_m,
            "locked_capacity_n_m": capacity, "max_drive_torque_n_m": args.max_torque, "output": str(path),
        })  # fmt: skip
        return 0
    print(
        f"{diff.kind}: TBR {diff.bias_ratio:g}, preload {diff.preload_n_m:g} N m; locked while "
        f"|T_left - T_right| <= {capacity:.4g} N m at {args.max_torque:g} N m drive"
    )
    print(f"wrote {path}")
    return 0
