"""``rig replay LOG`` (a CAN log onto a bus), ``rig import LOG --map MAP -o SESSION.mcap``: rig.io wrappers.

``rig replay`` prints one JSON summary on stdout; ``rig import`` a summary for a reader (roles, rates,
duration, frames skipped by cause), or one JSON object with ``--json``. Progress, warnings and a one-line
summary go to stderr.
"""

from __future__ import annotations

import argparse
import gc
import sys
from typing import TYPE_CHECKING

from rig.cli import finite

IMPORT_FORMATS = "candump, motec, python-can, csv, lvm, tdms, mdf"
"""The built-in import formats (rig.io.formats.FORMATS), spelt out so ``rig import --help`` loads none of
them; ``tests/test_io_import.py`` holds the two equal."""
IMPORT_SUFFIXES = ".log .asc .blf .trc .csv .txt .db .mf4 .mdf .dat .lvm .tdms"
"""The suffixes those formats read, as above."""

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rig.io.replay import Spread


def _warn(lines: Sequence[str]) -> None:
    for line in lines:
        print(f"rig: warning: {line}", file=sys.stderr)


def _ms(spread: Spread) -> str:
    return f"p50 {spread.p50 * 1e3:.3f} / p99 {spread.p99 * 1e3:.3f} / max {spread.max * 1e3:.3f} ms"


def cmd_replay(args: argparse.Namespace) -> int:
    from rig.can import load_database
    from rig.can.bus import close_bus, open_bus
    from rig.cli.procs import ProgressBar, set_scheduling
    from rig.core.procs import StopFlag
    from rig.core.results import dumps
    from rig.io.frames import Warnings
    from rig.io.replay import load_frames, parse_ids, replay, write_log

    db = load_database(args.dbc, strict=args.strict) if args.dbc else None
    ids = parse_ids(args.filter, db) if args.filter else None
    warnings = Warnings()
    frames = load_frames(args.log, ids=ids, start_s=args.start, stop_s=args.stop, warnings=warnings)
    _warn(warnings.summary())
    if args.write:
        n = write_log(frames, args.write)
        if args.json:
            print(dumps({"output": args.write, "frames": n}), flush=True)
        else:
            print(f"rig replay: wrote {n} frames to {args.write}", flush=True)
        return 0
    bar = ProgressBar(sys.stderr, "rig replay")

    def progress(sent: int, t_s: float, total_s: float) -> None:
        if not args.quiet:
            bar.update(min(1.0, t_s / total_s) if total_s > 0 else 1.0, t_s, total_s)

    scheduling = set_scheduling(args.sched)
    stop = StopFlag()
    bus = open_bus(args)
    gc.collect()
    gc.disable()
    gc.freeze()
    try:
        stats = replay(bus, frames, speed=args.speed, loop=args.loop, should_stop=stop, progress=progress)
    finally:
        close_bus(bus)
    bar.close()
    if args.json:
        print(dumps({**stats.to_json(), "log": args.log, "scheduling": scheduling}), flush=True)
    else:
        print(
            f"rig replay: {stats.frames_sent} frames in {stats.duration_s:.3f} s "
            f"(recorded {stats.recorded_s:.3f} s, {stats.loops} loop(s), {stats.stopped}); "
            f"spacing error {_ms(stats.spacing_error)}; lateness {_ms(stats.lateness)}",
            flush=True,
        )
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    from rig.core.results import dumps
    from rig.io.session import import_log

    result = import_log(
        args.log,
        map_path=args.map,
        output=args.output,
        dbc=args.dbc,
        strict=args.strict,
        format_name=args.format,
        car=args.car,
        rate_hz=args.rate_hz,
        progress=not args.quiet,
    )
    _warn(result.warnings)
    print(dumps(result.to_json()) if args.json else result.summary(), flush=True)
    print(
        f"rig import: {args.log} ({result.format}) -> {result.output}: {len(result.roles)} roles, "
        f"{result.n_samples} samples at {result.rate_hz:g} Hz from t = {result.t0_s:g} s "
        f"({', '.join(result.methods)}); {len(result.warnings)} warning(s)",
        file=sys.stderr,
    )
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from rig.core.results import dumps
    from rig.daq.recover import recover

    result = recover(args.session, args.output)
    _warn([f"{args.session}: damaged {line}; left out" for line in result.damaged])
    print(dumps(result) if args.json else result.summary(), flush=True)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    from rig.can.options import add_bus_arguments, add_dbc_arguments

    p = subparsers.add_parser("replay", help="play a CAN log (candump, ASC, BLF, CSV, TRC, MCAP) onto a bus")
    p.add_argument(
        "log", help="log file: .log (candump) .asc .blf .csv .trc (python-can) or .mcap (rig session)"
    )
    add_dbc_arguments(p, help="DBC file(s), for message names in --filter")
    p.add_argument(
        "--speed", type=finite, default=1.0, help="playback speed factor (default 1: recorded pace)"
    )
    p.add_argument("--loop", action="store_true", help="start again after the last frame until interrupted")
    p.add_argument(
        "--filter",
        default=None,
        metavar="IDS",
        help="only these frames: comma-separated ids (0x123, 291) or DBC message names",
    )
    p.add_argument(
        "--start", type=finite, default=None, metavar="S", help="skip frames before S s (from the first)"
    )
    p.add_argument(
        "--stop", type=finite, default=None, metavar="S", help="stop at S s (from the first frame)"
    )
    p.add_argument(
        "--write",
        default=None,
        metavar="OUT",
        help="write the (filtered) frames to a log file instead of a bus (suffix picks the format)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the replay statistics as one JSON object")
    p.add_argument(
        "--sched",
        choices=("auto", "fifo", "nice", "normal"),
        default="auto",
        help="scheduling of the paced send loop, as for rig car (default auto: SCHED_FIFO if allowed)",
    )
    add_bus_arguments(p)
    p.set_defaults(func=cmd_replay)

    p = subparsers.add_parser(
        "import", help="turn a car or lab log (CAN + DBC, CSV, MoTeC, LabVIEW, MDF) into a session file"
    )
    p.add_argument("log", help=f"log file ({IMPORT_SUFFIXES})")
    p.add_argument("--map", required=True, metavar="MAP.yaml", help="channel -> role map (configs/maps/...)")
    p.add_argument("-o", "--output", required=True, metavar="SESSION.mcap", help="session file to write")
    add_dbc_arguments(p, help="the car's DBC file(s) (CAN logs)")
    p.add_argument(
        "--format",
        default=None,
        help=f"import format (default: by suffix and content): {IMPORT_FORMATS}",
    )
    p.add_argument("--car", default=None, help="nominal car YAML to attach (overrides the MAP's 'car')")
    p.add_argument("--rate-hz", type=finite, default=None, help="session rate (overrides the MAP's rate_hz)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.add_argument("--quiet", action="store_true", help="no progress bars (shown for large logs)")
    p.set_defaults(func=cmd_import)

    p = subparsers.add_parser(
        "recover", help="rewrite a session file cut short or damaged into a complete MCAP"
    )
    p.add_argument("session", help="the session file (MCAP) to recover; it is not changed")
    p.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="complete session file to write")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=cmd_recover)
