"""The bus flags and their defaults, with nothing heavy imported: a command's ``--help`` and ``rig estop``
must not wait for python-can to load.

:func:`add_bus_arguments` adds python-can's conventional flags under python-can's own names and
destinations (``-i -c -b --fd --data-bitrate --timing --bus-kwargs``, as ``can.cli.add_bus_arguments``;
``tests/test_cli_startup.py`` holds the two to the same flags), plus ``--bus-config FILE`` and
``--bus-context NAME`` for a python-can configuration file and ``--bus-token-file FILE`` for a bridge
that requires a token (key ``token_file``). ``--timing`` and ``--bus-kwargs`` are parsed by
python-can's own actions, imported when the flag is given. :func:`bus_config` turns the parsed flags into
the keyword arguments of ``can.Bus``: without ``-i`` and ``--bus-config`` a standalone process takes
python-can's own configuration (``can.util.load_config``: the ``CAN_INTERFACE``, ``CAN_CHANNEL``,
``CAN_BITRATE`` environment variables, ``~/can.conf``, ``/etc/can.conf``, ``~/.can``, ``~/.canrc``,
``can.ini`` on Windows), and the rig's loopback bridge where that names no interface. ``rig session``
gives its processes ``-i`` explicitly, so it keeps its private bridge unless told otherwise.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping, Sequence
from typing import Any

from rig.errors import BusError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 54701
DEFAULT_INTERFACE = "remote"
DEFAULT_CHANNELS = {
    "remote": f"ws://{DEFAULT_HOST}:{DEFAULT_PORT}/",
    "socketcan": "vcan0",
    "virtual": "rig",
}
_KEYS = ("interface", "channel", "bitrate", "fd", "data_bitrate", "timing", "token_file")


def remote_channel(port: int = DEFAULT_PORT, host: str = DEFAULT_HOST) -> str:
    """The python-can-remote channel URL of a bridge."""
    return f"ws://{host}:{port}/"


class _PythonCanAction(argparse.Action):
    """Parse a flag with the python-can action class ``can.cli.<name>``, imported only when the flag is
    given (``--timing`` -> ``_BitTimingAction``, ``--bus-kwargs`` -> ``_BusKwargsAction``)."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, python_can: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.python_can = python_can

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        import can.cli

        action = getattr(can.cli, self.python_can)(self.option_strings, self.dest, nargs=self.nargs)
        action(parser, namespace, values, option_string)


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the bus flags (module docstring). The interface is checked when the bus opens
    (:func:`rig.can.bus.open_bus` lists python-can's interfaces)."""
    group = parser.add_argument_group("CAN bus (default: remote bridge ws://127.0.0.1:54701/)")
    group.add_argument("-c", "--channel", dest="channel", default=argparse.SUPPRESS, metavar="CHANNEL",
                       help="channel, e.g. vcan0 or ws://127.0.0.1:54701/")
    group.add_argument("-i", "--interface", dest="interface", default=argparse.SUPPRESS,
                       help="python-can interface (remote, socketcan, virtual, ...)")
    group.add_argument("-b", "--bitrate", dest="bitrate", type=int, default=argparse.SUPPRESS,
                       metavar="BITRATE", help="bit rate of the CAN bus")
    group.add_argument("--fd", dest="fd", action="store_true", default=argparse.SUPPRESS,
                       help="activate CAN FD")
    group.add_argument("--data-bitrate", dest="data_bitrate", type=int, default=argparse.SUPPRESS,
                       metavar="DATA_BITRATE", help="bit rate of the CAN FD data phase")
    group.add_argument("--timing", dest="timing", action=_PythonCanAction, python_can="_BitTimingAction",
                       nargs=argparse.ONE_OR_MORE, default=argparse.SUPPRESS, metavar="TIMING_ARG",
                       help="bit timing, e.g. f_clock=8_000_000 tseg1=5 tseg2=2 sjw=2 brp=2 nof_samples=1")
    group.add_argument("--bus-kwargs", dest="bus_kwargs", action=_PythonCanAction,
                       python_can="_BusKwargsAction", nargs=argparse.ONE_OR_MORE, default=argparse.SUPPRESS,
                       metavar="BUS_KWARG", help="keyword arguments of the bus class, e.g. app_name=MyCanApp")
    group = parser.add_argument_group("CAN bus configuration file")
    group.add_argument("--bus-config", metavar="FILE", default=None,
                       help="python-can configuration file (can.ini / .canrc format); flags override it")
    group.add_argument("--bus-context", metavar="NAME", default=None,
                       help="section of --bus-config to use (default: [default])")
    group.add_argument("--bus-token-file", dest="token_file", metavar="FILE", default=None,
                       help="present the token in FILE to the remote bridge (`rig bus serve --token-file`)")


def bus_config(args_or_mapping: argparse.Namespace | Mapping[str, Any]) -> dict[str, Any]:
    """The keyword arguments :func:`rig.can.bus.open_bus` passes to ``can.Bus`` (defaults filled in)."""
    if isinstance(args_or_mapping, argparse.Namespace):
        given = vars(args_or_mapping)
    else:
        given = dict(args_or_mapping)
    explicit = {k: given[k] for k in _KEYS if given.get(k) is not None}
    explicit.update(given.get("bus_kwargs") or {})
    path = given.get("bus_config")
    if path is not None:
        import can
        import can.util

        if not os.path.isfile(path):
            raise BusError(f"{path}: python-can configuration file not found")
        try:
            config = can.util.load_config(path=path, config=explicit, context=given.get("bus_context"))
        except (can.CanInterfaceNotImplementedError, ValueError) as err:
            raise BusError(f"{path}: {err}") from err
    elif "interface" in explicit:
        config = dict(explicit)
    else:
        config = _python_can_config(explicit, given.get("bus_context")) or dict(explicit)
    config.setdefault("interface", DEFAULT_INTERFACE)
    if config.get("channel") is None and config["interface"] in DEFAULT_CHANNELS:
        config["channel"] = DEFAULT_CHANNELS[config["interface"]]
    return config


def _python_can_config(explicit: dict[str, Any], context: str | None) -> dict[str, Any] | None:
    """python-can's own configuration under the ``explicit`` flags (module docstring), or None when no
    source names an interface."""
    import can
    import can.util

    try:
        return dict(can.util.load_config(config=explicit, context=context))
    except can.CanInterfaceNotImplementedError as err:
        env, files = can.util.load_environment_config(context), can.util.load_file_config(None, context)
        sources = [can.rc, env, files]
        if any(src.get("interface") or src.get("bustype") for src in sources):
            raise BusError(f"python-can configuration (environment or config file): {err}") from err
        return None


def add_dbc_arguments(parser: argparse.ArgumentParser, *, required: bool = False, help: str) -> None:
    """``--dbc FILE [FILE ...]`` (repeatable: ``--dbc A B`` and ``--dbc A --dbc B`` are the same) and
    ``--no-strict`` (cantools' lenient DBC loading, ``args.strict`` False)."""
    parser.add_argument(
        "--dbc", nargs="+", action="extend", default=None, required=required, metavar="FILE", help=help
    )
    parser.add_argument(
        "--no-strict",
        dest="strict",
        action="store_false",
        help="load the DBC leniently (cantools strict=False: overlapping signals, signals past the frame)",
    )
