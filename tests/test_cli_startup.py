"""A command line that starts at once: only the running command's module is imported, ``--help`` of the
top level and of ``rig estop`` loads no heavy library, the bus flags are python-can's own, and the e-stop
frame packed without cantools is the DBC's frame byte for byte."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys
from pathlib import Path

import can
import can.cli
import pytest

from rig.can.bus import close_bus, open_bus
from rig.can.codec import DEFAULT_DBC, Codec, Status, load_database
from rig.can.control import CONTROL_ID, control_payload
from rig.can.options import add_bus_arguments
from rig.cli import COMMANDS, build_parser, command_of
from rig.core.protocol import Command
from rig.errors import CodecError

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "can", "cantools", "can_remote", "mcap", "matplotlib", "yaml", "foxglove")

PROBE = """
import sys
from rig.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(" ".join(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)
"""


@pytest.mark.parametrize("argv", [["--help"], ["estop", "--help"]])
def test_top_level_and_estop_help_import_no_heavy_library(argv):
    """In a fresh interpreter: nothing of numpy, scipy, python-can, cantools, mcap, matplotlib or yaml."""
    result = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=HEAVY), *argv],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert "usage: rig" in result.stdout
    assert result.stderr.strip() == ""


HEAVY_FOR_HELP = (
    "scipy.signal", "scipy.optimize", "scipy.stats", "matplotlib", "mcap", "cantools", "can_remote",
    "foxglove",
)  # fmt: skip


@pytest.mark.parametrize("command", list(COMMANDS))
def test_no_command_help_loads_what_only_its_work_needs(command):
    """``rig <command> --help`` builds the parser only: no signal processing, optimiser, plotting, MCAP,
    DBC or bridge library, whatever the command later uses."""
    result = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=HEAVY_FOR_HELP), command, "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert f"usage: rig {command}" in result.stdout
    assert result.stderr.strip() == ""


def test_rig_help_lists_every_command_with_its_help(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    text = capsys.readouterr().out
    for name, (_module, help_text) in COMMANDS.items():
        assert name in text
        assert help_text.split()[0] in text


@pytest.mark.parametrize("name", list(COMMANDS))
def test_each_command_is_registered_by_its_module_with_the_table_help(name):
    """The table is the only place a command is named before its module loads: it must not drift from
    what the module registers."""
    module, help_text = COMMANDS[name]
    parser = argparse.ArgumentParser()
    subparsers = parser.add_subparsers()
    importlib.import_module(module).register(subparsers)
    helps = {a.dest: a.help for a in subparsers._choices_actions}
    assert name in subparsers.choices
    assert helps[name] == help_text
    assert all(command in COMMANDS for command in subparsers.choices)


def test_command_of_finds_the_command_word():
    assert command_of(["estop", "--reset"]) == "estop"
    assert command_of(["--version"]) is None
    assert command_of(["frobnicate"]) is None


def _flags(add) -> dict[str, tuple]:
    parser = argparse.ArgumentParser()
    add(parser)
    return {
        a.dest: (tuple(a.option_strings), a.nargs, a.type, a.default)
        for a in parser._actions
        if a.dest not in ("help", "bus_config", "bus_context", "token_file")
    }


def test_bus_flags_are_python_cans_own():
    """Same option strings, destinations, arity, types and defaults as ``can.cli.add_bus_arguments``."""
    ours = _flags(add_bus_arguments)
    theirs = _flags(can.cli.add_bus_arguments)
    assert ours == theirs


def test_timing_and_bus_kwargs_parse_as_python_can_parses_them():
    argv = ["-i", "virtual", "--timing", "f_clock=8000000", "tseg1=5", "tseg2=2", "sjw=2", "brp=2",
            "nof_samples=1", "--bus-kwargs", "app_name=MyCanApp", "serial=1234", "receive_own_messages=True"]
    ours, theirs = argparse.ArgumentParser(), argparse.ArgumentParser()
    add_bus_arguments(ours)
    can.cli.add_bus_arguments(theirs)
    a, b = ours.parse_args(argv), theirs.parse_args(argv)
    kwargs = {"app_name": "MyCanApp", "serial": 1234, "receive_own_messages": True}
    assert a.bus_kwargs == b.bus_kwargs == kwargs
    assert a.timing == b.timing
    assert a.timing.f_clock == 8_000_000


def test_control_payload_is_the_dbc_frame_byte_for_byte():
    codec = Codec(load_database(DEFAULT_DBC))
    for command in Command:
        for mode, test_id, key, ack in ((0, 0, 0, 0), (7, 65535, 65535, 255), (3, 4660, 0x1234, 0xA5)):
            codec.key = key
            for counter in range(16):
                values = {"Command": int(command), "Mode": mode, "TestId": test_id, "Ack": ack}
                frame = codec.encode("RigControl", values)
                ours = control_payload(command, mode=mode, test_id=test_id, counter=counter, key=key, ack=ack)
                assert ours == bytes(frame.data)
                assert frame.arbitration_id == CONTROL_ID


@pytest.mark.parametrize(("kwargs", "field"), [({"mode": 8}, "Mode"), ({"test_id": -1}, "TestId"),
                                               ({"counter": 16}, "Counter"), ({"key": 65536}, "Key"),
                                               ({"ack": 256}, "Ack")])
def test_control_payload_refuses_what_its_field_cannot_hold(kwargs, field):
    with pytest.raises(CodecError, match=rf"RigControl\.{field}: "):
        control_payload(Command.ESTOP, **kwargs)


@pytest.mark.parametrize(("extra", "command"), [([], Command.ESTOP), (["--reset"], Command.RESET),
                                                (["--dbc", str(DEFAULT_DBC)], Command.ESTOP)])
def test_rig_estop_puts_three_valid_control_frames_on_the_bus(bridge, extra, command):
    """A real ``rig estop`` process; a listener decodes its frames with the DBC (checksum, counter)."""
    listener = open_bus({"interface": "remote", "channel": bridge})
    codec = Codec()
    try:
        result = subprocess.run(
            [sys.executable, "-m", "rig", "estop", "-i", "remote", "-c", bridge, *extra],
            capture_output=True, text=True, timeout=60, cwd=ROOT,
        )
        assert result.returncode == 0, result.stderr
        decoded = []
        while (frame := listener.recv(1.0)) is not None:
            decoded.append(codec.decode(frame))
    finally:
        close_bus(listener)
    assert [d.status for d in decoded] == [Status.OK] * 3
    assert [d.name for d in decoded] == ["RigControl"] * 3
    assert {int(d.values["Command"]) for d in decoded} == {int(command)}
    assert [int(d.values["Counter"]) for d in decoded] == [0, 1, 2]
    assert f"sent RigControl {command.name.lower()}" in result.stdout


def test_bench_cli_prints_its_ratios():
    """scripts/bench_cli.py at its smallest size, so it cannot rot."""
    result = subprocess.run(
        [sys.executable, "scripts/bench_cli.py", "--repeat", "1"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr

    out = json.loads(result.stdout)
    assert set(out["ratio_vs_numpy_import"]) == {"rig_help", "rig_estop_help"}
    assert out["estop_first_frame_s"]["max"] > 0


def test_python_can_is_below_5():
    """The bridge passes ``bustype``, which python-can 5 removes (the brief pins < 5)."""
    assert int(can.__version__.split(".")[0]) < 5
