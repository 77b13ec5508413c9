"""``rig road PROFILE.csv``: IRI and ISO 8608 class of a measured road profile (:mod:`rig.analysis.road`)."""

from __future__ import annotations

import argparse

from rig.controller.profile import DISTANCE_UNITS_M, ELEVATION_UNITS_M
from rig.core.results import dumps


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("road", help="IRI and ISO 8608 class of a measured road profile (CSV)")
    p.add_argument("profile", metavar="PROFILE.csv", help="distance and left/right elevation columns")
    p.add_argument("--distance-column", default="distance", help="distance column (default distance)")
    p.add_argument("--left-column", default="left", help="left-track elevation column (default left)")
    p.add_argument("--right-column", default="right", help="right-track elevation column (default right)")
    p.add_argument("--distance-units", default="m", choices=tuple(DISTANCE_UNITS_M))
    p.add_argument("--elevation-units", default="m", choices=tuple(ELEVATION_UNITS_M))
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_road)


def cmd_road(args: argparse.Namespace) -> int:
    from rig.analysis.road import road_report
    from rig.controller.profile import read_profile

    profile = read_profile(
        args.profile,
        distance=args.distance_column,
        left=args.left_column,
        right=args.right_column,
        distance_units=args.distance_units,
        elevation_units=args.elevation_units,
    )
    report = road_report(profile)
    if args.json:
        print(dumps(report.to_json(), indent=2))
        return 0
    print(f"{report.source}: {report.length_m:.1f} m at {1000 * report.spacing_m:.0f} mm spacing")
    print(f"{'track':<6} {'IRI m/km':>9} {'Gd(n0) 1e-6 m^3':>16} {'class':>5} {'free w':>7}  band cycles/m")
    for name, track in (("left", report.left), ("right", report.right)):
        fit = track.iso8608
        print(
            f"{name:<6} {track.iri_m_per_km:9.2f} {1e6 * fit.gd_n0_m3:16.1f} {fit.road_class:>5} "
            f"{fit.waviness_free:7.2f}  {fit.n_min_per_m:.3g}-{fit.n_max_per_m:.3g}"
        )
    print(
        f"mean IRI {report.mean_iri_m_per_km:.2f} m/km; ISO 8608 class {report.road_class} "
        f"(Gd(n0) = {1e6 * report.gd_n0_m3:.1f}e-6 m^3, w = 2)"
    )
    return 0
