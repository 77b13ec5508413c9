"""``rig process SESSION.mcap -o OUTDIR`` and ``rig modal SESSION.mcap [--json]``: thin CLI over rig.analysis.

The analysis (scipy, matplotlib) is imported inside the commands so that other ``rig`` commands start fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from rig.cli import finite

if TYPE_CHECKING:
    from rig.analysis.pipeline import ProcessOptions
    from rig.analysis.results import ModalRow


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("session", help="session file (MCAP, rig/daq/format.py)")
    p.add_argument(
        "--car", dest="car_path", default=None, help="nominal car YAML (default: the session's car.yaml)"
    )
    p.add_argument("--nperseg", type=int, default=None, help="Welch block length in samples (default: ~8 s)")
    p.add_argument("--overlap", type=finite, default=0.75, help="block overlap fraction (default 0.75)")
    p.add_argument(
        "--band",
        type=finite,
        nargs=2,
        default=(0.5, 20.0),
        metavar=("F_MIN", "F_MAX"),
        help="analysis band in Hz (default 0.5 20)",
    )
    p.add_argument("--coherence-min", type=finite, default=0.8, help="trust lines above this coherence")
    p.add_argument("--reference", default="auto", help="reference input role (default: most driven input)")
    p.add_argument(
        "--damping",
        choices=("viscous", "hysteretic"),
        default="viscous",
        help="circle-fit form: viscous (mobility) or hysteretic (receptance)",
    )
    p.add_argument(
        "--allow-damaged",
        action="store_true",
        help="analyse the intact part of a damaged file (chunks failing their CRC are left out); a file "
        "cut short (a crashed logger's) is always analysed, with a warning",
    )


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
        allow_damaged=args.allow_damaged,
        **extra,
    )


def _read(args: argparse.Namespace) -> Any:
    """Read the session first (light imports), so a bad file fails fast with its one-line error; a file
    cut short is read (one warning line), a damaged one only with ``--allow-damaged`` (one warning line
    per damaged part, its data left out)."""
    from rig.analysis.reader import read_session

    session = read_session(args.session, allow_truncated=True, allow_damaged=args.allow_damaged)
    if session.truncated:
        print(
            f"rig: warning: {session.path}: truncated, cut short ({session.read_error or 'no footer'}); "
            f"analysing what was read: {session.describe()}",
            file=sys.stderr,
        )
    for damage in session.damage:
        print(f"rig: warning: {session.path}: damaged {damage.describe()}; its data left out",
              file=sys.stderr)
    return session


def cmd_process(args: argparse.Namespace) -> int:
    session = _read(args)
    from rig.analysis.pipeline import analyse_session
    from rig.analysis.report import write_outputs

    opts = _options(args, plots=not args.no_plots)
    analysis = analyse_session(session, opts)
    if not analysis.specs:
        opts = dataclasses.replace(opts, exports=False)
    summary = write_outputs(analysis, args.outdir, opts)
    if args.json:
        from rig.cli import print_json

        print_json(summary.to_json())
        return 0
    n_plots = len(summary.files.plots) if summary.files else 0
    exported = ", frf.csv, frf.uff" if opts.exports else " (no FRFs: output-only)"
    print(f"wrote {args.outdir}/report.md, report.html, summary.json, {n_plots} plots{exported}")
    for name, v in summary.frfs.items():
        peak = (
            f"peak {v.peak_f_hz:6.2f} Hz  |H| {v.peak_magnitude:.4g} {v.unit:12s}"
            if v.coherent
            else f"no coherent content in the driven band ({v.unit})"
        )
        print(f"  {name:16s} {peak} gap {v.gap_db:5.2f} dB")
    return 0


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def _cell(values: Sequence[float], digits: int) -> str:
    return "/".join(f"{v:.{digits}f}" for v in values if _finite(v)) or "-"


MODAL_JSON = (
    "modal_table", "theory_modes", "circle_fits", "half_power", "decay_fits", "output_only", "notes"
)
"""The summary.json keys ``rig modal --json`` prints: the table, identified poles and fits, the notes."""


def cmd_modal(args: argparse.Namespace) -> int:
    from rig.core.results import dumps
    session = _read(args)
    from rig.analysis.pipeline import analyse_session

    opts = _options(args, plots=False, exports=False, event_times_s=tuple(args.event_time))
    summary = analyse_session(session, opts).summary
    if args.json:
        full = summary.to_json()
        print(dumps({k: full[k] for k in MODAL_JSON if k in full}, indent=2))
        return 0
    print("model fn_hz: the pole's |lambda|/2pi; fn_undamped_hz: K phi = w^2 M phi (as in rig modes)")
    print(
        f"{'mode':40s} {'model fn_hz':>11s} {'fn_undamped_hz':>14s} {'measured fn_hz':>14s} "
        f"{'model zeta':>10s} {'zeta':>12s}  method"
    )
    for r in summary.modal_table:
        theory_fn = f"{r.fn_theory_hz:.2f}" if _finite(r.fn_theory_hz) else "-"
        undamped = f"{r.fn_undamped_hz:.2f}" if _finite(r.fn_undamped_hz) else "-"
        model_zeta = "-" if not _finite(r.zeta_theory) else f"{r.zeta_theory:.3f}"
        model_zeta = "overdamped" if r.overdamped else model_zeta
        print(
            f"{r.mode:40s} {theory_fn:>11s} {undamped:>14s} {_cell(r.fn_measured_hz, 2):>14s} "
            f"{model_zeta:>10s} {_zeta_cell(r):>12s}  {r.method} ({r.source})"
        )
    for note in summary.notes:
        print(f"note: {note}")
    return 0


def _zeta_cell(r: ModalRow) -> str:
    """Measured damping ratio(s), with the +- uncertainty where the fit gives one."""
    if not r.zeta or len(r.zeta_std) != len(r.zeta) or not all(_finite(s) for s in r.zeta_std):
        return _cell(r.zeta, 3)
    return "/".join(f"{z:.3f}+-{s:.3f}" for z, s in zip(r.zeta, r.zeta_std, strict=True))


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("process", help="FRFs, model comparison, modal fits and a report of a session")
    _add_common(p)
    p.add_argument("-o", "--outdir", required=True, help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--json", action="store_true", help="print summary.json's object instead of the summary")
    p.set_defaults(func=cmd_process)
    p = subparsers.add_parser("modal", help="modal table of a session (seed 000 form)")
    _add_common(p)
    p.add_argument("--json", action="store_true", help="print JSON (table, identified poles and fits, notes)")
    p.add_argument(
        "--event-time",
        type=finite,
        action="append",
        default=[],
        metavar="T_S",
        help="a drop or blow at T_S s on the session clock (repeatable; default: detected)",
    )
    p.set_defaults(func=cmd_modal)
