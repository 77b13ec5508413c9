"""The ecosystem's CLI conventions (issue 19 item 6): every command has ``--json`` and prints a human
summary without it; ``rig session`` takes python-can's ``-b/--fd``; a standalone process without ``-i``
takes python-can's own configuration (environment, ``~/.canrc``); progress bars are tqdm's."""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rig.can import Codec
from rig.can.bus import close_bus, open_bus
from rig.can.options import bus_config
from rig.cli import COMMANDS, build_parser, main
from rig.cli.procs import ProgressBar

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "tests" / "smoke.yaml"
NO_SUMMARY = {("bus", "serve")}  # a server: it runs until stopped and prints the clients it refuses


def _leaves(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for name, sub in subs[0].choices.items():
        yield from _leaves(sub, (*path, name))


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_has_json(command: str) -> None:
    (top,) = [a for a in build_parser(command)._actions if isinstance(a, argparse._SubParsersAction)]
    for path, parser in _leaves(top.choices[command], (command,)):
        if path in NO_SUMMARY:
            continue
        flags = {opt for action in parser._actions for opt in action.option_strings}
        assert "--json" in flags, " ".join(path)


def test_controller_check_is_human_by_default_and_one_json_object_with_json(capsys) -> None:
    assert main(["controller", str(SMOKE), "--check"]) == 0
    human = capsys.readouterr().out
    assert human.startswith("plan smoke") and "stroke_m" in human
    with pytest.raises(json.JSONDecodeError):
        json.loads(human)
    assert main(["controller", str(SMOKE), "--check", "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and json.loads(out)["plan"] == "smoke"


def test_session_takes_python_cans_bitrate_and_fd_flags(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = {}

    def fake_run(options, **_kw):
        seen["options"] = options
        raise SystemExit(0)

    monkeypatch.setattr("rig.session.run_session", fake_run)
    with pytest.raises(SystemExit):
        main(["session", str(SMOKE), "--car", "c.yaml", "-o", "out", "-b", "500000", "--fd",
              "--data-bitrate", "2000000"])  # fmt: skip
    options = seen["options"]
    assert options.bus_args is None  # still its private bridge
    assert options.bus_timing == ("-b", "500000", "--fd", "--data-bitrate", "2000000")


def test_python_can_configuration_is_taken_without_i(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # python-can reads ~/.canrc, ~/can.conf, ~/.can
    assert bus_config({}) == {"interface": "remote", "channel": "ws://127.0.0.1:54701/"}
    canrc = "[default]\ninterface = virtual\nchannel = from_canrc\nbitrate = 250000\n"
    (tmp_path / ".canrc").write_text(canrc)
    assert bus_config({}) == {"interface": "virtual", "channel": "from_canrc", "bitrate": 250000}
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from_env")
    assert bus_config({})["channel"] == "from_env"  # the environment before the file, as python-can
    assert bus_config({"interface": "remote"}) == {"interface": "remote", "channel": "ws://127.0.0.1:54701/"}
    monkeypatch.setenv("CAN_INTERFACE", "no_such_interface")
    with pytest.raises(Exception, match="python-can configuration"):
        bus_config({})


def test_a_standalone_process_without_i_uses_can_interface_and_can_channel(bridge: str) -> None:
    listener = open_bus({"interface": "remote", "channel": bridge})
    env = {**os.environ, "CAN_INTERFACE": "remote", "CAN_CHANNEL": bridge}
    try:
        result = subprocess.run([sys.executable, "-m", "rig", "estop", "--json"], capture_output=True,
                                text=True, timeout=60, cwd=ROOT, env=env)  # fmt: skip
        assert result.returncode == 0, result.stderr
        frames = []
        while (frame := listener.recv(1.0)) is not None:
            frames.append(Codec().decode(frame))
    finally:
        close_bus(listener)
    assert [f.name for f in frames] == ["RigControl"] * 3
    assert json.loads(result.stdout) == {"sent": "estop", "frames": 3, "key": 0, "ack": False}


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_a_tqdm_bar_on_a_terminal_and_a_line_per_10_percent_elsewhere() -> None:
    tty = _Terminal()
    bar = ProgressBar(tty)
    for k in range(11):
        bar.update(k / 10, k * 1.0, 10.0)
    bar.message("bridge up")
    bar.close()
    text = tty.getvalue()
    assert "100%" in text and "10.0/10.0 s" in text and "rig session: bridge up" in text
    pipe = io.StringIO()
    quiet = ProgressBar(pipe)
    quiet.update(0.0, 0.0, 10.0)
    quiet.update(0.5, 5.0, 10.0)
    quiet.update(0.52, 5.2, 10.0)
    quiet.message("bridge up")
    quiet.close()
    assert pipe.getvalue().splitlines() == [
        "rig session: 0 % (t = 0.00 / 10.00 s)",
        "rig session: 50 % (t = 5.00 / 10.00 s)",
        "rig session: bridge up",
    ]
