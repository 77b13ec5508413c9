"""``rig diagnose SESSION.mcap [MORE.mcap ...] --model CAR.yaml -o OUTDIR [--json]``.

Thin CLI over :func:`rig.diagnose.diagnose_sessions`, which routes rig sessions (with wheelpan channels) to
the FRF workflow and car logs without a road input (``rig import`` of hammer and bump tests) to the
modal-only comparison."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rig.diagnose.modal_only import ModalDiagnosis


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
    from rig.diagnose import diagnose_sessions

    result = diagnose_sessions(
        args.sessions, args.model, args.outdir, max_effects=args.max_effects, plots=not args.no_plots
    )
    if args.json:
        from rig.core.results import dumps

        print(dumps(result.to_json(), indent=1))
        return 0
    if result.route == "modal_only":
        return _print_modal(result.diagnosis, args)
    from rig.diagnose.report import values_text

    d = result.diagnosis
    print(d.verdict)
    checks = {c.effect: c for c in d.checks}
    for e in d.final_effects:
        print(f"  {e.effect}: {values_text(e, sep='')} (joint delta BIC {checks[e.effect].delta_bic:.0f})")
    g0, g1 = d.gap_before, d.gap_after
    print(
        f"complex gap {g0.gap_db:.3f} -> {g1.gap_db:.3f} dB (floor {g0.floor_db:.3f}), excess over the noise "
        f"floor {g0.excess_db:.3f} -> {g1.excess_db:.3f} dB; outputs in {args.outdir}"
    )
    return 0


def _fmt(x: float | None, spec: str = ".2f") -> str:
    return "-" if x is None else format(x, spec)


def _print_modal(d: ModalDiagnosis, args: argparse.Namespace) -> int:
    from rig.diagnose.report import values_text

    print(f"{d.verdict} (modal-only: no road input)")
    for e in d.final_effects:
        print(f"  {e.effect}: {values_text(e, sep='')}")
    print(f"  {'mode':22s} {'measured fn/zeta':>18s} {'nominal':>14s} {'corrected':>14s}")
    for r in d.table:
        print(
            f"  {r.mode:22s} {_fmt(r.fn_measured_hz):>8s} Hz {_fmt(r.zeta_measured, '.3f'):>6s} "
            f"{_fmt(r.nominal.fn_hz):>7s} {_fmt(r.nominal.zeta, '.3f'):>6s} "
            f"{_fmt(r.corrected.fn_hz):>7s} {_fmt(r.corrected.zeta, '.3f'):>6s}"
        )
    print(
        f"chi2 of the modal deltas {d.chi2_before:.1f} -> {d.chi2_after:.1f} "
        f"({d.n} residuals); outputs in {args.outdir}"
    )
    return 0
