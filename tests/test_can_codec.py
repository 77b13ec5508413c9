"""Codec: SI round trips within one LSB, counters, checksums and receive statuses that never raise."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from crccheck.crc import Crc8SaeJ1850

from rig.can import DEFAULT_DBC, FD_DBC, Codec, FrameStats, Status, load_database
from rig.can.checksum import crc8_j1850, frame_checksum
from rig.errors import CodecError, ConfigError

AUTO = {"Checksum", "Counter", "SampleIdx"}


def _random_values(message, rng):
    values = {}
    for s in message.signals:
        if s.name in AUTO:
            continue
        lo, hi = round((s.minimum - s.offset) / s.scale), round((s.maximum - s.offset) / s.scale)
        raw = int(rng.integers(lo, hi, endpoint=True))
        values[s.name] = raw * s.scale + s.offset + rng.uniform(-0.49, 0.49) * s.scale
        values[s.name] = min(max(values[s.name], s.minimum), s.maximum)
    return values


@pytest.mark.parametrize("path", [DEFAULT_DBC, FD_DBC], ids=["classic", "fd"])
def test_every_message_round_trips_within_one_lsb(path):
    rng = np.random.default_rng(20261212)
    tx, rx = Codec(load_database(path)), Codec(load_database(path))
    for message in tx.db.messages:
        for _ in range(50):
            values = _random_values(message, rng)
            frame = tx.encode(message.name, values)
            assert tx.last_saturated == ()
            assert frame.dlc == message.length and frame.is_fd == message.is_fd and not frame.is_extended_id
            result = rx.decode(frame)
            assert result.status is Status.OK, (message.name, result)
            for name, value in values.items():
                lsb = message.get_signal_by_name(name).scale
                assert abs(result.values[name] - value) <= lsb * 0.5 + 1e-9, (message.name, name)


def test_counter_and_sample_index_wrap_without_gaps():
    tx, rx = Codec(), Codec()
    counters, samples = [], []
    for _ in range(40):
        r = rx.decode(tx.encode("RigHeartbeat", {"State": "running"}))
        assert r.status is Status.OK
        counters.append(r.values["Counter"])
    assert counters[:18] == [*range(16), 0, 1]
    for k in range(5):
        r = rx.decode(tx.encode("CarGyroYaw", {"GyroYaw": 0.0, "SampleIdx": 65533 + k}))
        assert r.status is Status.OK, r
        samples.append(r.values["SampleIdx"])
    assert samples == [65533, 65534, 65535, 0, 1]


def test_counter_gap_reports_the_number_of_lost_frames():
    tx, rx = Codec(), Codec()
    frames = [tx.encode("RigWheelpanCmdFL", {"Position": 0.01, "Velocity": 0.1}) for _ in range(10)]
    results = [rx.decode(f) for i, f in enumerate(frames) if i not in (3, 4, 5)]
    assert [r.status for r in results].count(Status.COUNTER_GAP) == 1
    gap = next(r for r in results if r.status is Status.COUNTER_GAP)
    assert gap.gap == 3 and gap.valid and gap.values["Position"] == pytest.approx(0.01, abs=5e-6)
    # sensor frames measure the gap with the 16-bit SampleIdx: 20 lost frames are not aliased mod 16
    rx.decode(tx.encode("CarGyroYaw", {"GyroYaw": 0.0, "SampleIdx": 100}))
    r = rx.decode(tx.encode("CarGyroYaw", {"GyroYaw": 0.0, "SampleIdx": 121}))
    assert (r.status, r.gap) == (Status.COUNTER_GAP, 20)


def test_bad_frames_are_reported_not_raised():
    tx, rx = Codec(), Codec()
    stats = FrameStats()
    good = tx.encode("CarLoadF", {"LoadFL": 2500.0, "LoadFR": 2600.0})
    corrupt = bytearray(good.data)
    corrupt[5] ^= 0x10
    bad = [
        can.Message(arbitration_id=0x555, is_extended_id=False, data=b"\x00" * 8),  # unknown id
        can.Message(arbitration_id=0x200, is_extended_id=True, data=good.data),  # extended twin: unknown
        can.Message(arbitration_id=good.arbitration_id, is_extended_id=False, data=good.data[:7]),  # short
        can.Message(arbitration_id=good.arbitration_id, is_extended_id=False, data=bytes(good.data) + b"\0"),
        can.Message(arbitration_id=good.arbitration_id, is_extended_id=False, data=corrupt),  # checksum
        can.Message(arbitration_id=0x201, is_extended_id=False, data=good.data),  # wrong id: checksum fails
        can.Message(arbitration_id=good.arbitration_id, is_extended_id=False, is_remote_frame=True, dlc=8),
        can.Message(is_error_frame=True),
    ]
    statuses = []
    for frame in [*bad, good]:
        result = rx.decode(frame)
        stats.add(result)
        statuses.append(result.status)
    assert statuses == [Status.UNKNOWN_ID, Status.UNKNOWN_ID, Status.BAD_DLC, Status.BAD_DLC,
                        Status.BAD_CHECKSUM, Status.BAD_CHECKSUM, Status.UNKNOWN_ID, Status.UNKNOWN_ID,
                        Status.OK]
    none = {"duplicates": 0, "reordered": 0}
    assert stats.to_json()["messages"]["CarLoadF"] == {"frames": 1, "lost": 0, "corrupt": 3, **none}
    assert stats.to_json()["messages"]["CarAccSprungR"] == {"frames": 0, "lost": 0, "corrupt": 1, **none}
    assert stats.total_unknown == 4


def test_random_garbage_never_raises():
    rng = np.random.default_rng(7)
    rx = Codec()
    ids = [m.frame_id for m in rx.db.messages] + [0x7FF, 0]
    for _ in range(2000):
        n = int(rng.integers(0, 9))
        frame = can.Message(arbitration_id=int(rng.choice(ids)), is_extended_id=bool(rng.random() < 0.1),
                            data=rng.integers(0, 256, n, dtype=np.uint8).tobytes())
        assert isinstance(rx.decode(frame).status, Status)


def test_out_of_range_values_saturate_and_flag():
    tx, rx = Codec(), Codec()
    frame = tx.encode("CarAccUnsprungF", {"AccUnsprungFL": 500.0, "AccUnsprungFR": -3.0})
    assert tx.last_saturated == ("AccUnsprungFL",) and tx.saturations["CarAccUnsprungF"] == 1
    values = rx.decode(frame).values
    assert values["AccUnsprungFL"] == pytest.approx(131.068)
    assert values["AccUnsprungFR"] == pytest.approx(-3.0)
    tx.encode("CarLoadF", {"LoadFL": -5000.0, "LoadFR": 1.0})
    assert tx.last_saturated == ("LoadFL",)
    tx.encode("CarLoadF", {"LoadFL": 0.0, "LoadFR": 1.0})
    assert tx.last_saturated == ()


@pytest.mark.parametrize(("name", "values", "match"), [
    ("NoSuchMessage", {}, "unknown message 'NoSuchMessage'"),
    ("CarLoadF", {"LoadFL": 1.0}, r"missing signals \['LoadFR'\]"),
    ("CarLoadF", {"LoadFL": 1.0, "LoadFR": 1.0, "Counter": 3}, "set by the codec"),
    ("CarLoadF", {"LoadFL": math.nan, "LoadFR": 1.0}, "not a finite number"),
    ("RigControl", {"Command": "launch", "Mode": 0, "TestId": 0}, "unknown value 'launch'"),
])
def test_caller_mistakes_raise_one_line_codec_errors(name, values, match):
    with pytest.raises(CodecError, match=match) as info:
        Codec().encode(name, values)
    assert "\n" not in str(info.value)


def test_enum_labels_encode_to_dbc_values():
    tx, rx = Codec(), Codec()
    values = rx.decode(tx.encode("RigControl", {"Command": "estop", "Mode": "warp", "TestId": 12})).values
    assert (values["Command"], values["Mode"], values["TestId"]) == (3, 4, 12)


def test_checksum_matches_crccheck_and_covers_the_frame_id():
    rng = np.random.default_rng(3)
    assert crc8_j1850(b"123456789") == 0x4B == Crc8SaeJ1850.calc(b"123456789")
    for _ in range(200):
        data = rng.integers(0, 256, int(rng.integers(1, 65)), dtype=np.uint8).tobytes()
        fid = int(rng.integers(0, 0x800))
        expected = Crc8SaeJ1850.calc(bytes([fid & 0xFF, fid >> 8]) + data[1:])
        assert frame_checksum(fid, data) == expected


def test_load_database_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.dbc"
    bad.write_text('VERSION ""\nBO_ 1 Broken: 8 Car\n SG_ X : 0|8@1+ (1,0) [0|1 "" Car\n')
    with pytest.raises(ConfigError, match=r"bad\.dbc: not a valid DBC file") as info:
        load_database(bad)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="DBC file not found"):
        load_database(tmp_path / "missing.dbc")
    with pytest.raises(ConfigError, match="already defined"):
        load_database([DEFAULT_DBC, DEFAULT_DBC])
