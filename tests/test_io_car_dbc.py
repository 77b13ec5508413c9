"""A team's DBC as found (vendor ``BS_`` line, a signal past its frame, one message name twice) and logs
written by python-can's own writers: strictness, frame-id addressing, calibration, wrong-length frames,
the import summary and the logger on a car's own bus (issue 16)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
import yaml

from rig.analysis.reader import read_session
from rig.can.codec import Codec, FrameStats, load_database
from rig.can.options import add_dbc_arguments
from rig.cli import main
from rig.daq.logger import SessionRecorder, read_stats, run_logger
from rig.errors import ConfigError
from rig.io.mapping import parse_map
from rig.io.session import import_log

DBC_TEXT = """VERSION ""

NS_ :

BS_: 1000000 : 0,0

BU_: DAQ

BO_ 1 Wheel: 8 DAQ
 SG_ Speed : 0|16@1+ (0.01,0) [0|655.35] "m/s" DAQ

BO_ 256 Shock: 8 DAQ
 SG_ PotFL : 0|16@1+ (0.001,0) [0|65.535] "V" DAQ

BO_ 512 Shock: 8 DAQ
 SG_ PotFL : 0|16@1+ (0.001,0) [0|65.535] "V" DAQ
"""
BAD_FIT = """
BO_ 768 CTRLBrd: 2 DAQ
 SG_ ClutchPosition : 8|16@1+ (1,0) [0|100] "%" DAQ
"""
MAP_TEXT = """rate_hz: 500
channels:
  damper_fl: {channel: 0x200.PotFL, unit: mm, polynomial: [-12.5, 25.0, 2.0]}
  damper_fr: {channel: 0x0100.PotFL, unit: mm, gain: 10.0, sign: -1}
"""
N = 1000
N_SHORT = 820
RATE = 500.0
T0 = 1_700_000_000.0


def _volts(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two pots' voltages as the DBC carries them (1 mV steps): 0x100 and 0x200."""
    t = k / RATE
    v1 = np.round((2.0 + np.sin(2 * np.pi * 3.0 * t)) / 1e-3) * 1e-3
    v2 = np.round((1.5 + 0.5 * np.cos(2 * np.pi * 5.0 * t)) / 1e-3) * 1e-3
    return v1, v2


def _write_log(path: Path) -> None:
    """Frames encoded by cantools (the two ``Shock`` messages) and 5-byte ``Wheel`` frames, written by
    python-can's writer for the suffix."""
    db = cantools.database.load_string(DBC_TEXT.replace("BS_: 1000000 : 0,0", "BS_:"), strict=True)
    shock_a, shock_b = (db.get_message_by_frame_id(i) for i in (0x100, 0x200))
    v1, v2 = _volts(np.arange(N))
    with can.Logger(str(path)) as writer:
        for k in range(N):
            t = T0 + k / RATE
            for message, v in ((shock_a, v1[k]), (shock_b, v2[k])):
                data = message.encode({"PotFL": float(v)})
                writer(
                    can.Message(
                        timestamp=t,
                        arbitration_id=message.frame_id,
                        is_extended_id=False,
                        data=data,
                        channel="can0",
                    )
                )
            if k < N_SHORT:
                writer(
                    can.Message(
                        timestamp=t + 1e-4,
                        arbitration_id=0x001,
                        is_extended_id=False,
                        data=bytes(5),
                        channel="can0",
                    )
                )


@pytest.fixture
def car_dbc(tmp_path: Path) -> Path:
    path = tmp_path / "team.dbc"
    path.write_text(DBC_TEXT)
    return path


def test_vendor_bs_line_loads_strict(car_dbc: Path) -> None:
    db = load_database(car_dbc)
    assert sorted(m.frame_id for m in db.messages) == [0x001, 0x100, 0x200]


def test_a_signal_past_its_frame_needs_no_strict(tmp_path: Path) -> None:
    path = tmp_path / "bad.dbc"
    path.write_text(DBC_TEXT + BAD_FIT)
    with pytest.raises(
        ConfigError, match=r"bad\.dbc: not a valid DBC file: .*ClutchPosition.*; try --no-strict$"
    ):
        load_database(path)
    db = load_database(path, strict=False)
    assert db.get_message_by_frame_id(0x300).name == "CTRLBrd"


def test_dbc_flag_takes_several_files_after_one_flag() -> None:
    parser = argparse.ArgumentParser()
    add_dbc_arguments(parser, help="x")
    assert parser.parse_args(["--dbc", "a.dbc", "b.dbc"]).dbc == ["a.dbc", "b.dbc"]
    both = parser.parse_args(["--dbc", "a.dbc", "--dbc", "b.dbc", "--no-strict"])
    assert both.dbc == ["a.dbc", "b.dbc"] and both.strict is False
    assert parser.parse_args([]).strict is True


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_import_with_frame_ids_calibration_and_wrong_lengths(
    tmp_path: Path, car_dbc: Path, suffix: str
) -> None:
    log = tmp_path / f"car{suffix}"
    _write_log(log)
    map_path = tmp_path / "map.yaml"
    map_path.write_text(MAP_TEXT)
    result = import_log(log, map_path=map_path, output=tmp_path / "s.mcap", dbc=[car_dbc])
    assert f"{log}: 0x001 (Wheel): {N_SHORT} frames of 5 bytes; the DBC says 8; skipped" in result.warnings
    assert result.skipped == {"wrong length": N_SHORT}
    assert result.n_samples == N and result.rate_hz == RATE
    v1, v2 = _volts(np.arange(N))
    session = read_session(tmp_path / "s.mcap")
    # polynomial c0 + c1 v + c2 v^2 in mm, then mm -> m; gain 10 mm/V with the sign flipped
    np.testing.assert_allclose(
        session.channels["damper_fl"].values, (-12.5 + 25.0 * v2 + 2.0 * v2**2) * 1e-3, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(session.channels["damper_fr"].values, -10.0 * v1 * 1e-3, rtol=0, atol=1e-9)
    assert result.roles["damper_fl"]["calibration"] == {"polynomial": [-12.5, 25.0, 2.0]}


def test_a_duplicated_message_name_is_refused_naming_the_frame_ids(tmp_path: Path, car_dbc: Path) -> None:
    log = tmp_path / "car.log"
    _write_log(log)
    map_path = tmp_path / "map.yaml"
    map_path.write_text("channels:\n  damper_fl: {channel: Shock.PotFL, unit: V}\n")
    with pytest.raises(
        ConfigError,
        match=r"defines message 'Shock' more than once; write one of "
        r"\['0x100.PotFL', '0x200.PotFL'\]",
    ):
        import_log(log, map_path=map_path, output=tmp_path / "s.mcap", dbc=car_dbc)


def test_cli_import_suggests_no_strict_and_prints_a_summary(
    tmp_path: Path, car_dbc: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text(DBC_TEXT + BAD_FIT)
    log = tmp_path / "car.log"
    _write_log(log)
    map_path = tmp_path / "map.yaml"
    map_path.write_text(MAP_TEXT)
    argv = ["import", str(log), "--dbc", str(bad), "--map", str(map_path), "-o", str(tmp_path / "s.mcap")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "try --no-strict" in err and "Traceback" not in err
    assert main([*argv, "--no-strict"]) == 0
    out = capsys.readouterr().out
    assert f"{N} samples at 500 Hz" in out and f"skipped: {N_SHORT} wrong length" in out
    assert "damper_fl" in out and "0x200.PotFL" in out
    assert main([*argv, "--no-strict", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["skipped"] == {"wrong length": N_SHORT} and summary["samples"] == N


def test_frame_stats_count_wrong_lengths_per_id() -> None:
    db = load_database(Path(__file__).resolve().parents[1] / "dbc" / "rig.dbc")
    codec = Codec(db)
    message = db.messages[0]
    stats = FrameStats()
    for n in (3, 3, 1):
        stats.add(
            codec.decode(
                can.Message(
                    arbitration_id=message.frame_id, data=bytes(n), is_extended_id=message.is_extended_frame
                )
            )
        )
    fid = f"0x{message.frame_id:03X}"
    assert stats.wrong_length.lines() == [
        f"{fid} ({message.name}): 1 frame of 1 byte; the DBC says {message.length}",
        f"{fid} ({message.name}): 2 frames of 3 bytes; the DBC says {message.length}",
    ]
    assert stats.to_json()["wrong_length"][fid]["frames"] == {"1": 1, "3": 2}
    assert stats.total_corrupt == 3


def test_logger_records_a_cars_own_bus_without_the_rig_dbc(tmp_path: Path, car_dbc: Path) -> None:
    channel = f"car-{time.monotonic_ns()}"
    codec = Codec(load_database(car_dbc))
    db = codec.db
    frames = [can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(8)) for _ in range(40)]
    frames += [can.Message(arbitration_id=0x001, is_extended_id=False, data=bytes(5)) for _ in range(7)]
    path = tmp_path / "car.mcap"
    with (
        can.Bus(interface="virtual", channel=channel) as rx,
        can.Bus(interface="virtual", channel=channel) as tx,
    ):
        for frame in frames:
            tx.send(frame)
        with SessionRecorder(path, codec=codec, metadata={"car_name": "team"}) as recorder:
            stats = run_logger(rx, recorder, should_stop=lambda: False, duration_s=0.3)
        assert tx.recv(timeout=0.2) is None  # the logger sent nothing (no LoggerHeartbeat in the car's DBC)
    assert stats.messages["0x100"].frames == 40  # "Shock" is defined twice: recorded by frame id
    assert stats.wrong_length.lines() == ["0x001 (Wheel): 7 frames of 5 bytes; the DBC says 8"]
    recorded = read_stats(path)
    assert recorded is not None and recorded["totals"]["frames"] == 40
    assert recorded["wrong_length"]["0x001"]["frames"] == {"5": 7}
    assert db.get_message_by_frame_id(0x100).name == "Shock"


def test_table_and_gain_calibrations() -> None:
    text = (
        "channels:\n"
        "  load_fl: {channel: a, unit: N, table: [[0.5, -1000], [2.5, 0], [4.5, 3000]]}\n"
        "  load_fr: {channel: b, unit: kN, gain: 0.25}\n"
    )
    mapping = parse_map(yaml.safe_load(text), path="m.yaml")
    table = mapping.channels["load_fl"].calibration
    assert table is not None
    # piecewise linear through the points, held at the end values
    np.testing.assert_allclose(table.apply(np.array([0.0, 1.5, 2.5, 3.5, 9.0])), [-1000, -500, 0, 1500, 3000])
    gain = mapping.channels["load_fr"].calibration
    assert gain is not None and gain.apply(np.array([8.0]))[0] == 2.0
    assert mapping.to_json()["channels"]["load_fl"]["calibration"] == {
        "table": [[0.5, -1000.0], [2.5, 0.0], [4.5, 3000.0]]
    }


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("{channel: a, gain: 2}", r"channels\.load_fl: a gain calibration needs 'unit'"),
        (
            "{channel: a, unit: N, gain: 2, polynomial: [1, 2]}",
            r"give one calibration of .*got \['gain', 'polynomial'\]",
        ),
        ("{channel: a, unit: N, polynomial: []}", r"load_fl\.polynomial: expected a list"),
        ("{channel: a, unit: N, table: [[1, 0], [1, 5]]}", r"load_fl\.table: raw values must increase"),
        ("{channel: a, unit: N, table: [[1, 0]]}", r"load_fl\.table: expected at least two"),
        ("{channel: a, unit: N, gain: x}", r"load_fl\.gain: expected a number"),
    ],
)
def test_calibration_errors_name_the_key(spec: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_map(yaml.safe_load(f"channels:\n  load_fl: {spec}\n"), path="m.yaml")
