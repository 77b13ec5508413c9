"""``rig diagnose SESSION.mcap [MORE.mcap ...] --model CAR.yaml -o OUTDIR [--json]``.

Thin CLI over rig.diagnose."""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "diagnose",
        help="find where measurement and model disagree, name the missing effect, write the corrected car",
    )
    p.add_argument("sessions", nargs="+", help="session files (MCAP)")
    p.add_argument("--model", required=True, help="nominal car YAML")
    p.add_argument("-o", "--outdir", required=True, help="output directory")
    p.add_argument("--max-effects", type=int, default=3, help="at most this many effects (default 3)")
    p.add_argument("--no-plots", action="store_true", help="skip the overlay plots")
    p.add_argument("--json", action="store_true", help="print the JSON summary")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from rig.diagnose.report import _jsonable, run

    result = run(
        args.sessions, args.model, args.outdir, max_effects=args.max_effects, plots=not args.no_plots
    )
    if args.json:
        json.dump(_jsonable(result), sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print(result["verdict"])
    for step in result["steps"]:
        w = step["winner"]
        if w:
            vals = ", ".join(
                f"{p}={v:.4g}+-{e:.2g} {u}"
                for p, v, e, u in zip(w["params"], w["values"], w["std"], w["units"], strict=True)
            )
            print(f"  {w['effect']}: {vals} (delta BIC {w['delta_bic']:.0f})")
    g0, g1 = result["gap_before"], result["gap_after"]
    print(
        f"gap {g0['gap_db']:.3f} -> {g1['gap_db']:.3f} dB, excess over noise floor {g0['excess_db']:.3f} -> "
        f"{g1['excess_db']:.3f} dB; outputs in {args.outdir}"
    )
    return 0
