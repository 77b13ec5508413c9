"""Duplicated and reordered frames are counted as such, by the receive codec (the logger's statistics)
and by the session reader, never as a 16-bit (65,535) or 4-bit (15) wrap of lost frames. Frames are
built by the codec's own encoder and recorded by the real logger's recorder."""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.analysis.reader import counter_sequence, read_session
from rig.can import Codec, FrameStats, Status
from rig.daq.logger import SessionRecorder

T0 = 1_800_000_000 * 10**9


def _frames(name: str, n: int) -> list:
    codec = Codec()
    if name == "CarLoadF":
        return [codec.encode(name, {"LoadFL": 2000.0 + k, "LoadFR": 2100.0}) for k in range(n)]
    return [codec.encode(name, {"Position": 0.001 * (k % 7), "Velocity": 0.0}) for k in range(n)]


# (received order of frame numbers, expected (frames, lost, duplicates, reordered))
CASES = {
    "in order": ([0, 1, 2, 3, 4, 5], (6, 0, 0, 0)),
    "one duplicate": ([0, 1, 2, 2, 3, 4], (5, 0, 1, 0)),
    "one swap": ([0, 1, 3, 2, 4, 5], (6, 0, 0, 1)),
    "late by two": ([0, 1, 3, 4, 2, 5], (6, 0, 0, 1)),
    "lost and late": ([0, 2, 4, 1, 5], (5, 1, 0, 1)),
    "duplicate of a late one": ([0, 2, 1, 1, 3], (4, 0, 1, 1)),
    "one lost": ([0, 1, 3, 4], (4, 1, 0, 0)),
}


@pytest.mark.parametrize("message", ["CarLoadF", "RigWheelpanCmdFL"])  # SampleIdx, 4-bit Counter
@pytest.mark.parametrize("case", list(CASES))
def test_codec_counts_duplicates_and_reorders(message: str, case: str) -> None:
    order, (frames, lost, duplicates, reordered) = CASES[case]
    sent = _frames(message, max(order) + 1)
    rx, stats = Codec(), FrameStats()
    for k in order:
        stats.add(rx.decode(sent[k]))
    got = stats.messages[message]
    assert (got.frames, got.lost, got.duplicates, got.reordered) == (frames, lost, duplicates, reordered)


def test_sample_index_wrap_is_still_a_wrap() -> None:
    codec, rx, stats = Codec(), Codec(), FrameStats()
    frames = [codec.encode("CarLoadF", {"LoadFL": 1.0, "LoadFR": 1.0, "SampleIdx": k}) for k in
              (65533, 65534, 65535, 0, 1, 3)]
    results = [rx.decode(f) for f in frames]
    for r in results:
        stats.add(r)
    assert [r.status for r in results][-1] is Status.COUNTER_GAP
    assert (stats.messages["CarLoadF"].frames, stats.messages["CarLoadF"].lost) == (6, 1)


def test_counter_sequence_puts_a_late_frame_back() -> None:
    assert counter_sequence([14, 15, 1, 0, 2]).tolist() == [0, 1, 3, 2, 4]
    assert counter_sequence([3, 3, 4]).tolist() == [0, 0, 1]


@pytest.mark.parametrize("case", ["one duplicate", "one swap", "late by two", "duplicate of a late one"])
def test_recorded_session_counts_them(case: str, tmp_path: Path) -> None:
    """The logger's recorder writes the frames in received order; its statistics record and the
    reader's per-message report both count duplicates and reorders, with nothing lost."""
    order, (frames, lost, duplicates, reordered) = CASES[case]
    loads = _frames("CarLoadF", max(order) + 1)
    cmds = _frames("RigWheelpanCmdFL", max(order) + 1)
    path = tmp_path / "s.mcap"
    with SessionRecorder(path, codec=Codec(), metadata={}) as rec:
        for i, k in enumerate(order):
            t = T0 + (i + 1) * 5_000_000
            rec.record(loads[k], t)
            rec.record(cmds[k], t + 1000)
    logged = rec.stats.messages
    for name in ("CarLoadF", "RigWheelpanCmdFL"):
        got = logged[name]
        assert (got.frames, got.lost, got.duplicates, got.reordered) == (frames, lost, duplicates, reordered)
    session = read_session(path)
    for name in ("CarLoadF", "RigWheelpanCmdFL"):
        rep = session.messages[name]
        assert (rep.frames, rep.lost, rep.duplicates, rep.reordered) == (frames, lost, duplicates, reordered)
    assert session.summary().logger_lost == 0
