"""Command-line entry point: ``rig <command> ...``.

Each command module in ``rig.cli`` defines ``register(subparsers)``, which adds its sub-commands
and sets ``func(args) -> int`` on them. The library never prints; commands do. Any
:class:`rig.errors.RigError` becomes one ``rig: error: ...`` line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from rig import __version__
from rig.errors import RigError

_COMMAND_MODULES = (
    "rig.cli.analysis",
    "rig.cli.model",
    "rig.cli.bus",
    "rig.cli.procs",
    "rig.cli.io",
    "rig.cli.study",
    "rig.cli.diagnose",
    "rig.cli.iterate",
    "rig.cli.tire",
    "rig.cli.track",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rig", description="A virtual seven-post rig over CAN.")
    parser.add_argument("--version", action="version", version=f"rig {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RigError as err:
        print(f"rig: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rig: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (``rig modes --json | head``): stop quietly, as the Python docs advise.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
