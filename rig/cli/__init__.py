"""Command-line entry point: ``rig <command> ...``.

:data:`COMMANDS` names every command with the module that implements it and its one-line help. Only the
module of the command being run is imported (``rig --help`` imports none), so a command pays for the
libraries it uses and no others: ``rig estop`` must send its frame at once. Each command module defines
``register(subparsers)``, which adds its commands and sets ``func(args) -> int`` on them. The library
never prints; commands do. Any :class:`rig.errors.RigError` becomes one ``rig: error: ...`` line on
stderr and exit code 2 (1 for a :class:`rig.errors.BusLostError`: the bridge went away mid-run).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from collections.abc import Sequence

from rig import __version__
from rig.errors import RigError

COMMANDS: dict[str, tuple[str, str]] = {
    "modes": ("rig.cli.model", "natural frequencies, damping ratios and mode shapes of a car"),
    "frf": ("rig.cli.model", "analytic frequency response function of a car"),
    "rootlocus": ("rig.cli.model", "poles as one axle's damper coefficient varies (seed 002 Figs 2-3)"),
    "session": ("rig.cli.procs", "run a plan end to end: bridge, car, logger, controller, analysis"),
    "car": ("rig.cli.procs", "run the real-time car daemon (ride model on the rig's actuators)"),
    "controller": ("rig.cli.procs", "stream a test plan to the car (rig controller)"),
    "logger": ("rig.cli.procs", "record every bus frame to an MCAP session file"),
    "monitor": ("rig.cli.procs", "live view of the bus: frames/s, latest values, faults"),
    "estop": ("rig.cli.procs", "send a RigControl e-stop (or --reset) on the bus"),
    "bus": ("rig.cli.bus", "CAN bus tools: the loopback bridge, send and dump frames"),
    "busload": ("rig.cli.bus", "worst-case CAN bus load of DBC cycle times"),
    "process": ("rig.cli.analysis", "FRFs, model comparison, modal fits and a report of a session"),
    "modal": ("rig.cli.analysis", "modal table of a session (seed 000 form)"),
    "import": (
        "rig.cli.io",
        "turn a car or lab log (CAN + DBC, CSV, MoTeC, LabVIEW, MDF) into a session file",
    ),
    "recover": ("rig.cli.io", "rewrite a session file cut short or damaged into a complete MCAP"),
    "replay": ("rig.cli.io", "play a CAN log (candump, ASC, BLF, CSV, TRC, MCAP) onto a bus"),
    "sweep": ("rig.cli.study", "setup sweep: contour maps, Pareto front, best setups (seed 002)"),
    "optimise": ("rig.cli.study", "optimise a weighted objective or a two-metric front"),
    "diagnose": (
        "rig.cli.diagnose",
        "find where measurement and model disagree, name the missing effect, write the corrected car",
    ),
    "iterate": (
        "rig.cli.iterate",
        "iterate a wheelpan drive until the rig reproduces a target (time waveform or PSD)",
    ),
    "track": (
        "rig.cli.track",
        "run a manoeuvre on the double-track + 7-DoF model; write histories, plots and a rig drive file",
    ),
    "road": ("rig.cli.road", "IRI and ISO 8608 class of a measured road profile (CSV)"),
    "tire": ("rig.cli.tire", "Magic Formula tyre: fit coefficients to test data, plot"),
    "diff": ("rig.cli.tire", "differential tools"),
}
"""Command -> (module, one-line help), in the order ``rig --help`` lists them."""


def finite(text: str) -> float:
    """argparse ``type`` of every float option: a finite number (nan, inf and 1e999 are refused with the
    usage error, exit 2, before anything runs)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def add_json_flag(parser: argparse.ArgumentParser, what: str = "the summary") -> None:
    """``--json``: every command prints a human summary by default and ``what`` as one JSON object with
    it (:func:`print_json`)."""
    parser.add_argument("--json", action="store_true", help=f"print {what} as one JSON object")


def print_json(obj: object) -> None:
    """One JSON object on stdout (rig.core.results.dumps: NaN as null)."""
    from rig.core.results import dumps

    print(dumps(obj), flush=True)


def command_of(argv: Sequence[str]) -> str | None:
    """The command named on the command line (the first argument that is not an option), if any."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg if arg in COMMANDS else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser: ``command``'s module registers its commands in full; every other command gets a
    placeholder with its help, so ``rig --help`` lists them all without importing any."""
    parser = argparse.ArgumentParser(prog="rig", description="A virtual seven-post rig over CAN.")
    parser.add_argument("--version", action="version", version=f"rig {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    if command is not None:
        importlib.import_module(COMMANDS[command][0]).register(subparsers)
    for name, (_module, text) in COMMANDS.items():
        if name not in subparsers.choices:
            subparsers.add_parser(name, help=text)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(command_of(argv)).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RigError as err:
        print(f"rig: error: {err}", file=sys.stderr)
        return getattr(err, "exit_code", 2)
    except KeyboardInterrupt:
        print("rig: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``rig modes --json | head``): stop quietly, as the Python docs advise.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
