"""``rig process SESSION.mcap -o OUTDIR`` and ``rig modal SESSION.mcap [--json]``: thin CLI over rig.analysis.

The analysis (scipy, matplotlib) is imported inside the commands so that other ``rig`` commands start fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rig.analysis.pipeline import ProcessOptions


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", help="session file (MCAP, rig/daq/format.py)")
    p.add_argument(
        "--car", dest="car_path", default=None, help="nominal car YAML (default: the session's car.yaml)"
    )
    p.add_argument("--nperseg", type=int, default=None, help="Welch block length in samples (default: ~8 s)")
    p.add_argument("--overlap", type=float, default=0.75, help="block overlap fraction (default 0.75)")
    p.add_argument(
        "--band",
        type=float,
        nargs=2,
        default=(0.5, 20.0),
        metavar=("F_MIN", "F_MAX"),
        help="analysis band in Hz (default 0.5 20)",
    )
    p.add_argument("--coherence-min", type=float, default=0.8, help="trust lines above this coherence")
    p.add_argument("--reference", default="auto", help="reference input role (default: most driven input)")
    p.add_argument(
        "--damping",
        choices=("viscous", "hysteretic"),
        default="viscous",
        help="circle-fit form: viscous (mobility) or hysteretic (receptance)",
    )
    p.add_argument("--allow-truncated", action="store_true", help="analyse what a truncated file holds")


def _options(args: argparse.Namespace, **extra: Any) -> ProcessOptions:
    from rig.analysis.frf import FrfOptions
    from rig.analysis.pipeline import ProcessOptions

    frf = FrfOptions(
        nperseg=args.nperseg,
        overlap=args.overlap,
        f_min_hz=args.band[0],
        f_max_hz=args.band[1],
        coherence_min=args.coherence_min,
    )
    return ProcessOptions(
        frf=frf,
        damping_form=args.damping,
        reference=args.reference,
        car_path=args.car_path,
        allow_truncated=args.allow_truncated,
        **extra,
    )


def _warn_truncated(summary: dict[str, Any]) -> None:
    ses = summary["session"]
    if ses["truncated"]:
        print(
            f"rig: warning: {ses['path']}: truncated ({ses['read_error'] or 'no footer'}); analysed "
            f"{ses['bytes_read']} of {ses['file_bytes']} bytes, {ses['duration_s']:.1f} s",
            file=sys.stderr,
        )


def _read(args: argparse.Namespace) -> Any:
    """Read the session first (light imports), so a bad file fails fast with its one-line error."""
    from rig.analysis.reader import read_session

    return read_session(args.session, allow_truncated=args.allow_truncated)


def cmd_process(args: argparse.Namespace) -> int:
    session = _read(args)
    from rig.analysis.pipeline import analyse_session
    from rig.analysis.report import write_outputs

    opts = _options(args, plots=not args.no_plots)
    analysis = analyse_session(session, opts)
    if not analysis.specs:
        opts = dataclasses.replace(opts, exports=False)
    summary = write_outputs(analysis, args.outdir, opts)
    _warn_truncated(summary)
    n_plots = len(summary["files"]["plots"])
    exported = ", frf.csv, frf.uff" if opts.exports else " (no FRFs: output-only)"
    print(f"wrote {args.outdir}/report.md, summary.json, {n_plots} plots{exported}")
    nan = float("nan")
    for name, v in summary["frfs"].items():
        peak_f, peak, gap = (nan if v[k] is None else v[k] for k in ("peak_f_hz", "peak_magnitude", "gap_db"))
        print(f"  {name:16s} peak {peak_f:6.2f} Hz  |H| {peak:.4g} {v['unit']:12s} gap {gap:5.2f} dB")
    return 0


def _cell(values: list[float] | None, digits: int) -> str:
    if not values:
        return "-"
    return "/".join(f"{v:.{digits}f}" for v in values if v is not None and math.isfinite(v)) or "-"


def cmd_modal(args: argparse.Namespace) -> int:
    session = _read(args)
    from rig.analysis.pipeline import analyse_session
    from rig.core.results import jsonable

    analysis = analyse_session(session, _options(args, plots=False, exports=False))
    table = jsonable(analysis.modal_table)
    _warn_truncated(analysis.summary)
    if args.json:
        print(
            json.dumps(
                {"modal_table": table, "theory_modes": jsonable(analysis.summary["theory_modes"])}, indent=2
            )
        )
        return 0
    print(
        f"{'mode':40s} {'theory fn Hz':>12s} {'measured fn Hz':>15s} {'model zeta':>10s} {'zeta':>12s}"
        "  method"
    )
    for r in table:
        theory = f"{r['fn_theory_hz']:.2f}" if r["fn_theory_hz"] is not None else "-"
        model_zeta = f"{r['zeta_theory']:.3f}" if r["zeta_theory"] is not None else "-"
        print(
            f"{r['mode']:40s} {theory:>12s} {_cell(r['fn_measured_hz'], 2):>15s} {model_zeta:>10s} "
            f"{_zeta_cell(r):>12s}  {r['method']} ({r['source']})"
        )
    for note in analysis.notes:
        print(f"note: {note}")
    return 0


def _zeta_cell(r: dict[str, Any]) -> str:
    """Measured damping ratio(s), with the +- uncertainty where the fit gives one."""
    std = r.get("zeta_std") or []
    if not r["zeta"] or len(std) != len(r["zeta"]) or any(s is None for s in std):
        return _cell(r["zeta"], 3)
    return "/".join(f"{z:.3f}+-{s:.3f}" for z, s in zip(r["zeta"], std, strict=True))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("process", help="FRFs, model comparison, modal fits and a report of a session")
    _add_common(p)
    p.add_argument("-o", "--outdir", required=True, help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=cmd_process)
    p = subparsers.add_parser("modal", help="modal table of a session (seed 000 form)")
    _add_common(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_modal)
