"""The reader decodes payloads batch by batch as it streams and writes the channels block by block: the
session read does not depend on where the batches or blocks fall (corrupt payloads, lost, duplicated and
late frames straddling them), and what it counts is what was written."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rig.analysis import reader
from rig.analysis.reader import read_session
from rig.analysis.synth import SynthOptions, write_session
from rig.core.protocol import ROLES
from rig.daq.writer import DecodedChannel, SessionWriter, session_metadata

T0_NS = 1_800_000_000 * 10**9
N = 3000
LOAD = DecodedChannel("CarLoadF", {"LoadFL": "N", "SampleIdx": ""}, frame_id=0x207, cycle_time_ms=5.0)
CMD = DecodedChannel("RigWheelpanCmdFL", {"Position": "m", "Counter": ""}, frame_id=0x100, cycle_time_ms=5.0)
CORRUPT = {0, 1, 700, 2048, 2049, 2999}  # the first two too: the first good payload names the signals
LOST = {10, 11, 1500}
DUPLICATED = {300, 2050}
LATE = {1200, 2500}  # sent after the next frame


def _write(path: Path) -> Path:
    meta = session_metadata(
        car_name="x", plan_name="p", dbc_name="rig.dbc", physics_dt_s=0.001, start_ns=T0_NS
    )
    with SessionWriter(path, channels=[LOAD, CMD], metadata=meta, raw=False, chunk_size=4096) as w:
        order = [i for i in range(N) if i not in LOST]
        for i in LATE:
            k = order.index(i)
            order[k], order[k + 1] = order[k + 1], order[k]
        for i in order:
            for _ in range(2 if i in DUPLICATED else 1):
                t = T0_NS + (i + (i in LATE)) * 5_000_000 + (600_000 if i in LATE else 300_000)
                load = {"LoadFL": 2000.0 + i, "SampleIdx": i % 65536}
                data = b'{"LoadFL": 20' if i in CORRUPT else json.dumps(load).encode()
                w.write(t, message="CarLoadF", values=data)
                cmd = json.dumps({"Position": 1e-4 * i, "Counter": i % 16}).encode()
                w.write(t + 1000, message="RigWheelpanCmdFL", values=cmd)
        w.close({"messages": {}, "unknown": {}})
    return path


@pytest.mark.parametrize(
    ("name", "size"), [("DECODE_BATCH", 1), ("DECODE_BATCH", 7), ("BUILD_BLOCK", 1), ("BUILD_BLOCK", 5)]
)
def test_session_does_not_depend_on_decode_batch_or_build_block(
    name: str, size: int, tmp_path: Path, monkeypatch
) -> None:
    """Neither the payload batches decoded at once nor the grid blocks the channels are written in
    (lost frames filled across block edges, late frames gathered from before them)."""
    path = _write(tmp_path / "s.mcap")
    whole = read_session(path)
    monkeypatch.setattr(reader, name, size)
    part = read_session(path)
    assert part.messages == whole.messages
    for role, ch in whole.channels.items():
        got = part.channels[role]
        assert dataclasses.replace(got, values=None, filled=None) == dataclasses.replace(
            ch, values=None, filled=None
        )
        np.testing.assert_array_equal(got.values, ch.values)
        np.testing.assert_array_equal(got.filled, ch.filled)
    load = part.messages["CarLoadF"]
    assert load.corrupt == len(CORRUPT)
    assert load.duplicates == len(DUPLICATED - CORRUPT)
    assert load.t0_s == pytest.approx(2 * 0.005)  # frames 0 and 1 corrupt
    ch = part.channels["load_fl"]
    kept = np.array(sorted(set(range(2, N)) - CORRUPT - LOST))
    np.testing.assert_array_equal(ch.values[kept - 2], 2000.0 + kept)
    assert ch.filled.sum() == len((CORRUPT | LOST) - {0, 1, N - 1})
    cmd = part.messages["RigWheelpanCmdFL"]
    assert (cmd.lost, cmd.duplicates, cmd.reordered) == (len(LOST), len(DUPLICATED), len(LATE))


def test_batch_written_synthetic_session_reads_the_same(tmp_path: Path) -> None:
    t = np.arange(1500) * 0.005
    roles = {r: 0.01 * np.sin(2 * np.pi * (1 + i % 5) * t) for i, r in enumerate(sorted(set(ROLES.values())))}
    roles.update({f"vr_{c}": np.zeros(t.size) for c in ("fl", "fr", "rl", "rr")})
    opts = SynthOptions(raw=True, chunk_size=8192, jitter_s=0.01, drop={"CarLoadF": [3, 700]}, seed=2)
    one = read_session(write_session(tmp_path / "one.mcap", roles, options=opts))
    batched = dataclasses.replace(opts, batch=True)
    batch = read_session(write_session(tmp_path / "b.mcap", roles, options=batched))
    assert batch.messages == one.messages
    assert set(batch.channels) == set(one.channels)
    for role, ch in one.channels.items():
        np.testing.assert_array_equal(batch.channels[role].values, ch.values)
