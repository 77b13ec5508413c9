"""Transports in one process: flags, python-can config files, virtual bus, clear errors."""

from __future__ import annotations

import argparse

import pytest

from rig.can import Codec, Status
from rig.can.bus import free_port, open_bus, socketcan_missing
from rig.can.options import add_bus_arguments, bus_config
from rig.errors import BusError


def _parse(argv):
    parser = argparse.ArgumentParser()
    add_bus_arguments(parser)
    return parser.parse_args(argv)


def test_default_is_the_remote_bridge():
    assert bus_config(_parse([])) == {"interface": "remote", "channel": "ws://127.0.0.1:54701/"}
    assert bus_config({"interface": "socketcan"})["channel"] == "vcan0"


def test_conventional_flags_reach_python_can():
    args = _parse(["-i", "virtual", "-c", "x", "-b", "500000", "--fd", "--data-bitrate", "2000000",
                   "--bus-kwargs", "receive_own_messages=True"])
    assert bus_config(args) == {"interface": "virtual", "channel": "x", "bitrate": 500000, "fd": True,
                                "data_bitrate": 2000000, "receive_own_messages": True}


def test_python_can_config_file_with_flag_override(tmp_path):
    ini = tmp_path / "can.ini"
    ini.write_text("[default]\ninterface = virtual\nchannel = fromfile\nbitrate = 250000\n"
                   "[fd]\ninterface = virtual\nchannel = fdchan\nfd = True\n")
    config = bus_config(_parse(["--bus-config", str(ini)]))
    assert (config["interface"], config["channel"], config["bitrate"]) == ("virtual", "fromfile", 250000)
    assert bus_config(_parse(["--bus-config", str(ini), "-c", "cli"]))["channel"] == "cli"
    assert bus_config(_parse(["--bus-config", str(ini), "--bus-context", "fd"]))["fd"] is True
    with pytest.raises(BusError, match="not found"):
        bus_config({"bus_config": str(tmp_path / "none.ini")})


def test_virtual_bus_pair_round_trip():
    tx, rx = Codec(), Codec()
    with open_bus({"interface": "virtual", "channel": "test_can_bus"}) as a, \
            open_bus({"interface": "virtual", "channel": "test_can_bus"}) as b:
        a.send(tx.encode("CarDamperF", {"DamperFL": 0.0123, "DamperFR": -0.004}))
        result = rx.decode(b.recv(1.0))
    assert result.status is Status.OK and result.values["DamperFL"] == pytest.approx(0.0123, abs=5e-6)


def test_bridge_not_running_says_how_to_start_it():
    port = free_port()
    hint = rf"no CAN bridge at ws://127\.0\.0\.1:{port}/ .*`rig bus serve --port {port}`"
    with pytest.raises(BusError, match=hint):
        open_bus({"channel": f"ws://127.0.0.1:{port}/"})


def test_unknown_interface_and_missing_socketcan_are_bus_errors():
    with pytest.raises(BusError, match="unknown CAN interface 'nosuch'"):
        open_bus({"interface": "nosuch"})
    reason = socketcan_missing("vcan0")
    if reason is None:
        pytest.skip("vcan0 exists here: the missing-SocketCAN message cannot be shown")
    with pytest.raises(BusError, match="socketcan channel vcan0"):
        open_bus({"interface": "socketcan", "channel": "vcan0"})
