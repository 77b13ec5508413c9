"""Bad lines in candump and ASC logs are counted and reported with their reason and line, and the rest
of the file is kept: a short ASC line (python-can's reader ends the log there), nan and 1e300 times,
classic frames over 8 bytes (never replayed). Logs are written by python-can's own writers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can
import pytest

from rig.io.frames import Warnings, iter_frames
from rig.io.replay import load_frames

N = 2716


def _frames(n: int = N) -> list[can.Message]:
    return [
        can.Message(timestamp=1_700_000_000.0 + 0.001 * i, arbitration_id=0x100 + i % 5, is_extended_id=False,
                    data=bytes((i + k) % 256 for k in range(8)))
        for i in range(n)
    ]


def _write(path: Path, frames: list[can.Message]) -> list[str]:
    with can.Logger(str(path)) as log:
        for f in frames:
            log.on_message_received(f)
    return path.read_text().split("\n")


def _read(path: Path) -> tuple[list[can.Message], Warnings]:
    warnings = Warnings()
    return [m for _w, m in iter_frames(path, warnings)], warnings


def _first_frame_line(lines: list[str], text: str) -> int:
    return next(i for i, line in enumerate(lines) if text in line)


def test_a_short_asc_line_loses_only_itself(tmp_path: Path) -> None:
    asc = tmp_path / "log.asc"
    lines = _write(asc, _frames())
    k = _first_frame_line(lines, " Rx ") + 1048
    lines[k] = lines[k][: lines[k].index(" Rx ") + 4]  # cut after the direction: no DLC, no data
    asc.write_text("\n".join(lines))
    with pytest.raises(ValueError):  # the reason: python-can's own reader stops at that line
        list(can.LogReader(asc))
    frames, warnings = _read(asc)
    assert len(frames) == N - 1
    assert warnings.counts == {"bad line": 1}
    assert warnings[0].startswith(f"{asc}:{k + 1}: ")


@pytest.mark.parametrize(
    ("bad", "kind", "reason"),
    [
        ("{t} 1  101             Rx   d 8 00 11 22", "bad line", "3 data bytes, the DLC says 8"),
        ("nan 1  101             Rx   d 8 00 11 22 33 44 55 66 77", "bad timestamp", "'nan' is not a time"),
        ("1e300 1  101   Rx   d 8 00 11 22 33 44 55 66 77", "bad timestamp", "'1e300' is not a time"),
        ("{t} 1  101   Rx   d 9 00 11 22 33 44 55 66 77 88", "bad frame", "classic CAN frame of DLC"),
        ("{t} 1  101", "bad line", "no Rx/Tx"),
    ],
)
def test_asc_bad_lines_are_reported_and_skipped(tmp_path: Path, bad: str, kind: str, reason: str) -> None:
    asc = tmp_path / "log.asc"
    lines = _write(asc, _frames(200))
    k = _first_frame_line(lines, " Rx ") + 100
    t = lines[k].split()[0]
    lines.insert(k, bad.format(t=t))
    asc.write_text("\n".join(lines))
    frames, warnings = _read(asc)
    assert len(frames) == 200
    assert warnings.counts == {kind: 1}
    assert warnings[0].startswith(f"{asc}:{k + 1}: ") and reason in warnings[0]


@pytest.mark.parametrize(
    ("bad", "kind", "reason"),
    [
        ("({t}) can0 101#001122334455667788", "bad line", "classic CAN frame with 9 data bytes"),
        ("(1" + "0" * 300 + ".0) can0 101#0011223344556677", "bad timestamp", "is not a time"),
        ("(nan) can0 101#0011223344556677", "bad line", "not a candump line"),
    ],
)
def test_candump_bad_lines_are_reported_and_skipped(tmp_path: Path, bad: str, kind: str, reason: str) -> None:
    log = tmp_path / "log.log"
    lines = _write(log, _frames(200))
    t = lines[100][1 : lines[100].index(")")]
    lines.insert(100, bad.format(t=t))
    log.write_text("\n".join(lines))
    frames, warnings = _read(log)
    assert len(frames) == 200 and all(len(f.data) <= 8 for f in frames)
    assert warnings.counts == {kind: 1}
    assert warnings[0].startswith(f"{log}:101: ") and reason in warnings[0]


def test_replay_never_sends_a_classic_frame_over_8_bytes(tmp_path: Path) -> None:
    """python-can's own candump reader gives the 9-byte classic frame; ``rig replay`` refuses it and
    its ``--write`` output (what it would send) has every other frame."""
    log = tmp_path / "log.log"
    lines = _write(log, _frames(50))
    t = lines[10][1 : lines[10].index(")")]
    lines.insert(10, f"({t}) can0 101#001122334455667788")
    log.write_text("\n".join(lines))
    assert any(len(m.data) == 9 and not m.is_fd for m in can.LogReader(log))
    assert len(load_frames(log)) == 50
    out = tmp_path / "out.log"
    r = subprocess.run([sys.executable, "-m", "rig", "replay", str(log), "--write", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "Traceback" not in r.stderr
    assert f"{log}:11: classic CAN frame with 9 data bytes" in r.stderr
    written = list(can.LogReader(out))
    assert len(written) == 50 and all(len(m.data) <= 8 for m in written)
