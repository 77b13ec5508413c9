"""Damaged session files: a flipped bit in a chunk fails its CRC and is named with the messages it held;
one outside the chunks fails the data section CRC; a flipped message index still reads the right data.
Offsets come from mcap's own SeekingReader summary, not from the reader under test."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader

from rig.analysis.reader import read_session
from rig.analysis.synth import SynthOptions, write_session
from rig.core.protocol import ROLES
from rig.errors import SessionReadError


def role_signals(n: int = 1200, dt: float = 0.005) -> dict[str, np.ndarray]:
    t = np.arange(n) * dt
    roles = sorted(set(ROLES.values()))
    return {role: 0.01 * np.sin(2 * np.pi * (1 + i % 7) * t) for i, role in enumerate(roles)}


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("damage") / "good.mcap"
    write_session(path, role_signals(), options=SynthOptions(raw=True, chunk_size=16384))
    return path


def _chunks(path: Path) -> list:
    with path.open("rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def _flip(src: Path, dst: Path, offset: int, bit: int = 0) -> Path:
    data = bytearray(src.read_bytes())
    data[offset] ^= 1 << bit
    dst.write_bytes(bytes(data))
    return dst


def test_a_flipped_bit_in_a_chunk_is_named_with_the_messages_lost(good: Path, tmp_path: Path) -> None:
    chunk = _chunks(good)[3]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    bad = _flip(good, tmp_path / "bad.mcap", middle, 3)
    with pytest.raises(SessionReadError, match=r"damaged: chunk 4 at byte \d+ \(.*\d+ messages lost\)"):
        read_session(bad)
    ok = read_session(good)
    partial = read_session(bad, allow_damaged=True)
    assert len(partial.damage) == 1 and partial.damage[0].where == "chunk 4"
    # each index record: 15 bytes of header and channel, then 16 bytes per message
    held = (chunk.message_index_length - 15 * len(chunk.message_index_offsets)) // 16
    assert partial.damage[0].messages == held
    assert sum(m.frames for m in partial.messages.values()) < sum(m.frames for m in ok.messages.values())
    r = subprocess.run([sys.executable, "-m", "rig", "process", str(bad), "-o", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "damaged: chunk 4" in r.stderr


def test_a_flipped_bit_outside_the_chunks_fails_the_data_section_crc(good: Path, tmp_path: Path) -> None:
    where = good.read_bytes().index(b"rig.analysis.synth")  # the metadata record's "source" value
    assert where < _chunks(good)[0].chunk_start_offset
    bad = _flip(good, tmp_path / "meta.mcap", where)  # "rig..." -> "sig...": still valid UTF-8
    with pytest.raises(SessionReadError, match=r"damaged: data section"):
        read_session(bad)


def test_a_flipped_message_index_still_reads_the_same_data(good: Path, tmp_path: Path) -> None:
    chunk = _chunks(good)[2]
    index_start = chunk.chunk_start_offset + chunk.chunk_length
    bad = _flip(good, tmp_path / "index.mcap", index_start + 9 + 6 + 8 + 3)  # an offset entry
    partial = read_session(bad, allow_damaged=True)
    ok = read_session(good)
    assert [d.where for d in partial.damage] == ["data section"]
    assert partial.messages == ok.messages
    for role, chan in ok.channels.items():
        assert (partial.channels[role].values == chan.values).all()


def test_recover_leaves_a_damaged_chunk_out_and_names_it(good: Path, tmp_path: Path) -> None:
    chunk = _chunks(good)[3]
    bad = _flip(good, tmp_path / "bad.mcap", chunk.chunk_start_offset + chunk.chunk_length // 2, 3)
    fixed = tmp_path / "fixed.mcap"
    r = subprocess.run([sys.executable, "-m", "rig", "recover", str(bad), "-o", str(fixed)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr.startswith(f"rig: warning: {bad}: damaged chunk 4: ") and r.stderr.count("\n") == 1
    assert "1 damaged chunks left out" in r.stdout
    partial = read_session(bad, allow_damaged=True)
    whole = read_session(fixed)  # complete: no damage, no truncation, the same data as what was readable
    assert not whole.damage and not whole.truncated
    assert whole.messages == partial.messages
    with fixed.open("rb") as f:
        summary = make_reader(f).get_summary()
    held = (chunk.message_index_length - 15 * len(chunk.message_index_offsets)) // 16
    with good.open("rb") as f:
        total = make_reader(f).get_summary().statistics.message_count
    assert summary.statistics.message_count == total - held


@pytest.mark.parametrize("case", ["same file", "missing", "junk"])
def test_recover_refuses_with_one_line(good: Path, tmp_path: Path, case: str) -> None:
    src = {"same file": good, "missing": tmp_path / "nope.mcap", "junk": tmp_path / "junk.mcap"}[case]
    if case == "junk":
        src.write_bytes(b"\x00" * 64)
    out = good if case == "same file" else tmp_path / "out.mcap"
    r = subprocess.run([sys.executable, "-m", "rig", "recover", str(src), "-o", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.startswith("rig: error: ") and r.stderr.count("\n") == 1, r.stderr


def test_rig_modal_analyses_a_file_cut_short_and_says_so(good: Path, tmp_path: Path) -> None:
    """A file cut in its fifth chunk (a killed logger's): ``rig modal`` reads it by default, says it was
    cut short, and gives the table from what was read."""
    chunk = _chunks(good)[4]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: chunk.chunk_start_offset + chunk.chunk_length // 2])
    r = subprocess.run([sys.executable, "-m", "rig", "modal", str(cut), "--json"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    (warning,) = [line for line in r.stderr.splitlines() if line.startswith("rig: warning: ")]
    assert warning.startswith(f"rig: warning: {cut}: truncated, cut short")
    assert json.loads(r.stdout)["modal_table"]


@pytest.mark.parametrize("into_index", [0, 20])
def test_a_cut_after_a_chunk_keeps_that_chunk(good: Path, tmp_path: Path, into_index: int) -> None:
    """Cut just after chunk 5's record, with none or part of its message indexes written (a logger killed
    mid-flush): every message of the five chunks is read (chunk 5 by scanning its records), as many as
    mcap's own NonSeekingReader yields from the same file before it stops."""
    chunk = _chunks(good)[4]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: chunk.chunk_start_offset + chunk.chunk_length + into_index])
    s = read_session(cut, allow_truncated=True)
    assert s.truncated and not s.damage
    theirs: dict[str, int] = {}
    with cut.open("rb") as f, pytest.raises((EndOfFile, struct.error)):  # mcap stops at the cut
        for _schema, channel, _msg in NonSeekingReader(f).iter_messages(log_time_order=False):
            name = channel.topic.removeprefix("/can/")
            theirs[name] = theirs.get(name, 0) + 1
    assert {name: m.frames for name, m in s.messages.items()} == {n: theirs[n] for n in s.messages}


def test_replay_of_a_damaged_session_leaves_the_chunk_out(good: Path, tmp_path: Path) -> None:
    """``rig replay``'s frame reader (``/can/raw``) names the damaged chunk and replays only intact frames."""
    from rig.io.frames import Warnings
    from rig.io.replay import load_frames

    chunk = _chunks(good)[3]
    bad = _flip(good, tmp_path / "bad.mcap", chunk.chunk_start_offset + chunk.chunk_length // 2, 3)
    warnings = Warnings()
    frames = load_frames(bad, warnings=warnings)
    assert warnings.counts == {"damaged": 1} and "damaged chunk 4" in warnings[0]
    intact = {(f.timestamp, f.arbitration_id, bytes(f.data)) for f in load_frames(good)}
    assert 0 < len(frames) < len(intact)
    assert all((f.timestamp, f.arbitration_id, bytes(f.data)) in intact for f in frames)


def test_allow_damaged_analyses_the_rest_with_a_warning(good: Path, tmp_path: Path) -> None:
    chunk = _chunks(good)[3]
    bad = _flip(good, tmp_path / "bad.mcap", chunk.chunk_start_offset + chunk.chunk_length // 2, 3)
    r = subprocess.run([sys.executable, "-m", "rig", "modal", str(bad), "--allow-damaged", "--json"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    warnings = [line for line in r.stderr.splitlines() if line.startswith("rig: warning: ")]
    assert any(f"{bad}: damaged chunk 4 at byte {chunk.chunk_start_offset}" in w for w in warnings), r.stderr
