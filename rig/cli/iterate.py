"""``rig iterate``: drive-file iteration until the rig reproduces a target's responses.

Exit codes: 0 converged, 1 stopped without converging (reason printed and in the JSON), 2 user error.
"""

from __future__ import annotations

import argparse
import sys

from rig.cli import finite
from rig.errors import RigError


def _pair(text: str, flag: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise RigError(f"{flag}: expected LO:HI (two numbers), got {text!r}") from None
    return lo, hi


def _cmd_iterate(args: argparse.Namespace) -> int:
    from rig.core.results import dumps
    from rig.iterate import IterateOptions, run_iterate

    extra = {}
    if args.band is not None:
        lo, hi = _pair(args.band, "--band")
        if not 0 < lo < hi:
            raise RigError(f"--band: expected 0 < LO < HI, got {args.band}")
        extra["band_hz"] = (lo, hi)
    if args.gain is not None:
        if not 0 < args.gain <= 2:
            raise RigError(f"--gain: expected 0 < GAIN <= 2, got {args.gain:g}")
        extra["gain"] = args.gain
    if args.reg is not None:
        if args.reg < 0:
            raise RigError(f"--reg: expected >= 0, got {args.reg:g}")
        extra["reg"] = args.reg
    if args.command_buffer is not None:
        if args.command_buffer < 0:
            raise RigError(f"--command-buffer: expected >= 0, got {args.command_buffer:g}")
        extra["command_buffer_s"] = args.command_buffer
    options = IterateOptions(mode=args.mode, max_iter=args.max_iter, tol=args.tol, **extra)
    result = run_iterate(
        args.target,
        car=args.car,
        outdir=args.output,
        options=options,
        channels=args.channels,
        rig=args.rig,
        runner=args.runner,
        window_s=_pair(args.window, "--window") if args.window else None,
        log=lambda line: print(f"rig iterate: {line}", file=sys.stderr, flush=True),
    )
    if args.json:
        print(dumps(result.to_json(), indent=1))
    else:
        print((result.outdir / "convergence.md").read_text(), end="")
        for key in ("drive", "plan", "summary"):
            if key in result.files:
                print(f"{key}: {result.files[key]}")
    if not result.converged:
        print(f"rig iterate: stopped without converging: {result.reason}", file=sys.stderr)
    return result.exit_code


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "iterate",
        help="iterate a wheelpan drive until the rig reproduces a target (time waveform or PSD)",
        description="Exit codes: 0 converged, 1 stopped without converging, 2 user error.",
    )
    p.add_argument("target", help="session MCAP or imported car log holding the responses to reproduce")
    p.add_argument("--car", required=True, help="car YAML")
    p.add_argument(
        "--mode", required=True, choices=("psd", "time"), help="PSD matching or time-waveform replication"
    )
    p.add_argument(
        "--channels", default=None, help="target channels (roles), comma-separated (default damper_fl..rr)"
    )
    p.add_argument("--max-iter", type=int, default=8, help="most iterations (default 8)")
    p.add_argument(
        "--tol", type=finite, default=None, help="time: RMS error fraction (0.05); psd: dB per band (1.0)"
    )
    p.add_argument("--rig", default=None, help="rig file (actuators, limits, sensor imperfections)")
    p.add_argument("-o", "--output", required=True, help="output directory")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--window", default=None, metavar="START:END", help="target window in seconds (default: active part)"
    )
    p.add_argument("--band", default=None, metavar="LO:HI", help="iteration band in Hz (default 0.8:30)")
    p.add_argument("--gain", type=finite, default=None, help="update gain (default 1)")
    p.add_argument("--reg", type=finite, default=None, help="Tikhonov factor, time mode (default 0.01)")
    p.add_argument(
        "--command-buffer",
        type=finite,
        default=None,
        metavar="S",
        help="command jitter buffer (s) for the drives when the rig file has none (default 0.25)",
    )
    p.add_argument(
        "--runner",
        choices=("session", "inprocess"),
        default="session",
        help="session: every run a real rig session (default); inprocess: the same daemon physics, unpaced",
    )
    p.set_defaults(func=_cmd_iterate)
