"""``rig track MANOEUVRE.yaml --car CAR.yaml -o OUTDIR``: the coupled track model and its rig drive file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig.cli import finite
from rig.core.results import dumps


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "track",
        help="run a manoeuvre on the double-track + 7-DoF model; write histories, plots and a rig drive file",
    )
    p.add_argument("manoeuvre", metavar="MANOEUVRE.yaml", help="manoeuvre file (configs/manoeuvres)")
    p.add_argument("--car", required=True, help="car YAML with vehicle, driveline and tires sections")
    p.add_argument("-o", "--outdir", required=True, help="output directory")
    p.add_argument("--rig", default=None, help="rig file for the actuator limits (default: built-in rig)")
    p.add_argument(
        "--aero-scale", type=finite, default=1.0, help="scale the replayed actuator forces (default 1)"
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from rig.core.rigspec import load_rig_file
    from rig.errors import ConfigError
    from rig.track.drive import (
        check_drive_plan,
        plot_track,
        summarise,
        write_drive_files,
        write_history,
        write_summary,
    )
    from rig.track.manoeuvre import load_manoeuvre, run_manoeuvre
    from rig.track.vehicle import load_vehicle

    if not args.aero_scale > 0:
        raise ConfigError(f"--aero-scale: must be > 0, got {args.aero_scale!r}")
    manoeuvre = load_manoeuvre(args.manoeuvre)
    vehicle = load_vehicle(args.car)
    rig = load_rig_file(args.rig).rig
    result = run_manoeuvre(manoeuvre, vehicle)
    outdir = Path(args.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    drive = write_drive_files(result, outdir, scale=args.aero_scale, **manoeuvre.drive)
    limits = check_drive_plan(drive.plan, car=vehicle.car, rig=rig)
    summary = summarise(result).with_drive(drive, limits)
    files = [write_history(result, outdir), write_summary(summary, outdir)]
    if not args.no_plots:
        files += plot_track(result, outdir)
    if args.json:
        print(dumps(summary.to_json(), indent=1))
    else:
        (v0, v1), (ay0, ay1), (ax0, ax1) = summary.speed_m_per_s, summary.ay_m_per_s2, summary.ax_m_per_s2
        print(
            f"{manoeuvre.name}: {summary.duration_s:.2f} s, speed {v0:.2f}-{v1:.2f} m/s, "
            f"ay {ay0:.2f}..{ay1:.2f} m/s^2, ax {ax0:.2f}..{ax1:.2f} m/s^2, "
            f"diff locked {100 * summary.diff_locked_fraction:.0f} % of the time"
        )
        for f in (*files, drive.wheelpan, drive.aero, drive.plan):
            print(f"wrote {f}")
    if not limits.ok:
        print(
            f"rig track: warning: the replay plan exceeds the rig's limits: {limits.message}; rerun with "
            f"--aero-scale {limits.suggested_scale:g} to fit "
            f"(peak force {limits.peaks['force_max_n']:.0f} N, "
            f"min {limits.peaks['force_min_n']:.0f} N, range {limits.force_limits_n[0]:g}.."
            f"{limits.force_limits_n[1]:g} N)",
            file=sys.stderr,
        )
        return 1
    return 0
