"""Session reader: sample-index timing, gaps, truncated / empty / non-MCAP files, and the CLI's exit 2."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rig.analysis.reader import read_session
from rig.analysis.synth import SynthOptions, write_session
from rig.cli import main
from rig.core.protocol import ROLES
from rig.errors import SessionReadError

N = 1200  # 6 s at the default 200 Hz
DT = 0.005


def role_signals() -> dict[str, np.ndarray]:
    t = np.arange(N) * DT
    sig = {
        role: 0.01 * np.sin(2 * np.pi * (1 + i % 7) * t) for i, role in enumerate(sorted(set(ROLES.values())))
    }
    sig["load_fl"] = 2000.0 + 100.0 * np.sin(2 * np.pi * 2 * t)
    sig.update({f"vr_{c}": np.zeros(N) for c in ("fl", "fr", "rl", "rr")})
    return sig


@pytest.fixture(scope="module")
def session_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("reader") / "s.mcap"
    write_session(
        path,
        role_signals(),
        attachments={"car.yaml": b"name: x\n", "plan.yaml": b"steps: []\n"},
        options=SynthOptions(
            start_index=65000, drop={"CarLoadF": [5, 6, 7, 500]}, raw=True, chunk_size=16384
        ),
    )
    return path


def test_roundtrip_values_times_and_gaps(session_file: Path) -> None:
    s = read_session(session_file)
    assert not s.truncated
    assert s.attachments["plan.yaml"] == b"steps: []\n"
    assert s.metadata["source"] == "rig.analysis.synth"
    load = s.channels["load_fl"]
    # SampleIdx starts at 65000 and wraps at 65536; time is index x 5 ms, not receive time.
    assert load.t0_s == pytest.approx(65000 * DT)
    assert load.n == N
    truth = 2000.0 + 100.0 * np.sin(2 * np.pi * 2 * np.arange(N) * DT)
    # DBC resolution 0.5 N -> quantisation error <= 0.25 N; lost samples are interpolated (< 1 N here).
    assert np.max(np.abs(load.values - truth)[~load.filled]) <= 0.25 + 1e-9
    assert np.max(np.abs(load.values - truth)) < 1.0
    assert load.filled.sum() == 4
    rep = s.messages["CarLoadF"]
    assert (rep.frames, rep.lost, rep.duplicates) == (N - 4, 4, 0)
    assert s.messages["CarAccSprungF"].lost == 0
    assert s.messages["RigWheelpanCmdFL"].timed_by == "Counter"
    assert s.messages["CarAccSprungF"].timed_by == "SampleIdx"


def test_aligned_grid_is_exact_for_same_rate_messages(session_file: Path) -> None:
    s = read_session(session_file)
    t, v = s.aligned(["acc_sprung_fl", "load_fl", "wheelpan_fl"])
    assert v.shape == (3, t.size)
    assert t.size == N
    assert np.allclose(np.diff(t), DT)


def _cut(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


@pytest.mark.parametrize("fraction", [0.35, 0.6, 0.93])
def test_truncated_file_is_an_error_that_reports_the_partial_read(
    session_file: Path, tmp_path: Path, fraction: float
) -> None:
    cut = _cut(session_file, tmp_path / "cut.mcap", fraction)
    with pytest.raises(SessionReadError, match=r"truncated .*read \d+ of \d+ bytes, \d+ frames") as info:
        read_session(cut)
    assert "\n" not in str(info.value)
    partial = info.value.session
    assert partial.truncated
    frames = partial.messages["CarAccSprungF"].frames
    assert 0 < frames < N
    s = read_session(cut, allow_truncated=True)
    assert s.truncated and s.read_error
    assert 0 < s.channels["acc_sprung_fl"].n < N


def test_empty_and_non_mcap_files(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(SessionReadError, match="empty file"):
        read_session(empty)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all\n" * 10)
    with pytest.raises(SessionReadError, match="not an MCAP file"):
        read_session(junk)
    with pytest.raises(SessionReadError, match="cannot open"):
        read_session(tmp_path / "missing.mcap")


def test_header_only_file(session_file: Path, tmp_path: Path) -> None:
    cut = tmp_path / "head.mcap"
    cut.write_bytes(session_file.read_bytes()[:40])
    with pytest.raises(SessionReadError, match=r"not a readable MCAP session|no decoded sensor"):
        read_session(cut)


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rig", *args], capture_output=True, text=True, timeout=120)


def test_cli_exit_2_with_one_line_for_bad_files(
    session_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Empty and junk files through ``rig.cli.main`` in-process; the truncated file through a real
    ``python -m rig`` process (exit status and stderr end to end, one process to keep the test fast)."""
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 100)
    for path, pattern in ((empty, "empty file"), (junk, "not an MCAP file")):
        assert main(["modal", str(path)]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rig: error: ") and pattern in lines[0]
    cut = _cut(session_file, tmp_path / "cut.mcap", 0.5)
    r = run_cli("process", str(cut), "-o", str(tmp_path / "out"))
    # a crashed logger's file is read and said to be cut short (this one's car.yaml is a stub: the
    # analysis then stops on it, one line); tests/test_analysis_damage.py analyses a whole one
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines[0].startswith(f"rig: warning: {cut}: truncated, cut short") and "bytes" in lines[0]
    assert r.returncode == 2 and len(lines) == 2 and "car.yaml" in lines[1]


def test_reads_a_file_written_by_the_logger(tmp_path: Path) -> None:
    """The real writer (rig.daq.logger.SessionRecorder) with codec-encoded frames, one frame lost."""
    logger = pytest.importorskip("rig.daq.logger")
    from rig.can.codec import Codec

    codec = Codec()
    path = tmp_path / "logged.mcap"
    t = np.arange(400) * DT
    z = 0.01 * np.sin(2 * np.pi * 2 * t)
    t0_ns = 1_800_000_000 * 10**9
    with logger.SessionRecorder(path, codec=codec, metadata={"car_name": "x"},
                                attachments={"car.yaml": b"name: x\n"}) as rec:
        for k in range(400):
            for msg, values in (("CarWheelpanF", {"WheelpanFL": z[k], "WheelpanFR": -z[k]}),
                                ("CarAccSprungC", {"AccSprungFront": 10 * z[k], "AccSprungRear": 0.0})):
                if msg == "CarAccSprungC" and k == 100:
                    continue
                frame = codec.encode(msg, {**values, "SampleIdx": 65500 + k}, timestamp=0.0)
                rec.record(frame, t0_ns + int((65500 + k) * DT * 1e9) + 300_000)
    s = read_session(path)
    assert s.attachments["car.yaml"] == b"name: x\n" and s.metadata["car_name"] == "x"
    assert np.allclose(s.channels["wheelpan_fl"].values, z, atol=5e-6)
    assert np.allclose(s.channels["wheelpan_fr"].values, -z, atol=5e-6)
    assert s.messages["CarAccSprungC"].lost == 1 and s.messages["CarWheelpanF"].lost == 0
    assert s.channels["acc_sprung_front"].t0_s == s.channels["wheelpan_fl"].t0_s == pytest.approx(65500 * DT)


def test_every_cut_point_gives_a_session_read_error(session_file: Path, tmp_path: Path) -> None:
    """A sweep of cut points (inside chunks, indexes, metadata, summary): never another exception."""
    data = session_file.read_bytes()
    cut = tmp_path / "cut.mcap"
    for i in range(1, 25):
        cut.write_bytes(data[: len(data) * i // 25 + i])
        with pytest.raises(SessionReadError, match=r"truncated|not a readable|no decoded|not an MCAP"):
            read_session(cut)


def test_command_loss_is_counted_from_the_counter_and_agrees_with_the_logger(tmp_path: Path) -> None:
    """Commands (no SampleIdx) received up to 60 ms late in bursts: no invented losses or duplicates.

    Rounding each receive time to the 5 ms grid would see the 0-12 cycle jitter as gaps and repeats;
    the 4-bit Counter gives the frame numbers (3 + 1 dropped here, fewer than 16 in a row).
    """
    drop = {"RigWheelpanCmdFL": [100, 101, 102, 700], "CarLoadF": [5, 500]}
    options = SynthOptions(drop=drop, jitter_s=0.06, seed=3)
    path = write_session(tmp_path / "j.mcap", role_signals(), options=options)
    s = read_session(path)
    cmd = s.messages["RigWheelpanCmdFL"]
    assert cmd.timed_by == "Counter"
    assert (cmd.frames, cmd.lost, cmd.duplicates) == (N - 4, 4, 0)
    for name in ("RigAeroCmd", "RigWheelpanCmdRR"):
        assert (s.messages[name].lost, s.messages[name].duplicates) == (0, 0)
    summary = s.summary()
    assert summary.lost == summary.logger_lost == 6
    # Placed on the sensor grid at the right cycle: command k at t = k x 5 ms, like the sensors.
    ch = s.channels["cmd_wheelpan_fl"]
    assert ch.t0_s == pytest.approx(0.0) and ch.n == N
    truth = role_signals()["cmd_wheelpan_fl"]
    assert np.max(np.abs(ch.values - truth)[~ch.filled]) < 1e-5
    assert np.flatnonzero(ch.filled).tolist() == [100, 101, 102, 700]
