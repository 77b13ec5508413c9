"""Bus load: hand calculations for single frames, the default budget, the FD variant, the CLI."""

from __future__ import annotations

import json

import pytest

from rig.can import DEFAULT_DBC, FD_DBC, load_database
from rig.can.busload import bus_load, classic_frame_bits, fd_frame_bits, frame_time_s
from rig.cli.bus import register


def test_classic_frame_bits_by_hand():
    # standard id, 8 bytes: 47 + 64 = 111 bits unstuffed; stuffable SOF..CRC = 34 + 64 = 98 bits,
    # at most floor(97 / 4) = 24 stuff bits -> 135 bits; extended: 67 + 64 + floor((54 + 64 - 1) / 4) = 160
    assert classic_frame_bits(8) == 111 + 24 == 135
    assert classic_frame_bits(8, extended=True) == 131 + 29 == 160
    assert classic_frame_bits(0) == 55


def test_fd_frame_bits_by_hand():
    # 64 bytes, standard id: nominal 17 + floor(16 / 4) + 13 = 34 bits; data phase 5 + 512 = 517 bits,
    # + floor(517 / 4) = 129 stuff, + 4 stuff count + 21 CRC + ceil(25 / 4) = 7 fixed stuff -> 678
    assert fd_frame_bits(64) == (34, 678)
    # 12 bytes (CRC-17): 5 + 96 = 101, + 25, + 4 + 17 + ceil(21 / 4) = 6 -> 153; 10 bytes round up to 12
    assert fd_frame_bits(12) == fd_frame_bits(10) == (34, 153)
    seconds = frame_time_s(64, fd=True, bitrate=1_000_000, data_bitrate=5_000_000)
    assert seconds == pytest.approx(34e-6 + 678 / 5e6)


def test_one_message_load_by_hand():
    """CarLoadF alone: 8 bytes every 5 ms = 135 bits * 200 /s = 27 000 bit/s = 2.7 % of 1 Mbit/s."""
    message = load_database().get_message_by_name("CarLoadF")
    result = bus_load([message], bitrate=1_000_000)
    assert result.load_percent == pytest.approx(135 * 200 / 1e6 * 100)
    assert result.messages[0].time_per_frame_us == pytest.approx(135.0)
    assert bus_load([message], bitrate=500_000).load_percent == pytest.approx(5.4)


def test_default_dbc_fits_classic_can_at_60_percent():
    result = bus_load(load_database(DEFAULT_DBC).messages, bitrate=1_000_000)
    assert result.fits and not result.needs_fd and result.load_percent <= 60.0
    assert not result.skipped


def test_high_rate_variant_needs_fd_and_fits_fd():
    db = load_database(FD_DBC)
    classic = bus_load(db.messages, bitrate=1_000_000)
    assert classic.needs_fd and not classic.fits and "needs CAN FD" in classic.verdict
    fd = bus_load(db.messages, bitrate=1_000_000, fd=True, data_bitrate=5_000_000)
    assert fd.fits and fd.load_percent <= 60.0
    # the same 1 kHz sensors in 8-byte classic frames would not fit either
    sensors_1khz = 13 * 135 * 1000 / 1e6 * 100
    assert sensors_1khz > 100


def _run(argv, capsys):
    import argparse

    parser = argparse.ArgumentParser(prog="rig")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    code = args.func(args)
    return code, capsys.readouterr().out


def test_cli_json_and_verdicts(capsys):
    code, out = _run(["busload", str(DEFAULT_DBC), "--json"], capsys)
    data = json.loads(out)
    assert code == 0 and data["bitrate"] == 1_000_000 and data["load_percent"] <= 60
    assert {m["name"] for m in data["messages"]} >= {"CarLoadF", "RigAeroCmd"}
    code, out = _run(["busload", str(FD_DBC)], capsys)
    assert code == 1 and "needs CAN FD" in out
    code, out = _run(["busload", str(FD_DBC), "--fd", "--data-bitrate", "5000000", "--json"], capsys)
    assert code == 0 and json.loads(out)["fits"] and json.loads(out)["data_bitrate"] == 5_000_000
