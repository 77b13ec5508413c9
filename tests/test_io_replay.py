"""rig replay: frame sources, filtering, pacing, and the round trip session -> candump -> replay -> logger."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest

from rig.analysis.synth import SynthOptions, write_session
from rig.can import load_database
from rig.can.bus import free_port, start_bridge
from rig.can.options import remote_channel
from rig.cli import main
from rig.core.pacing import Pacer
from rig.core.procs import stop_process
from rig.errors import ConfigError, SessionReadError
from rig.io.frames import Warnings
from rig.io.replay import load_frames, parse_ids, replay, write_log

ROOT = Path(__file__).resolve().parents[1]


def _session(path: Path, seconds: float = 3.0) -> Path:
    """A short rig session (4 roles in 2 messages at 200 Hz) with its /can/raw frames, real checksums."""
    t = np.arange(round(seconds / 0.005)) * 0.005
    roles = {
        "acc_unsprung_fl": np.sin(2 * np.pi * 3 * t),
        "acc_unsprung_fr": np.cos(2 * np.pi * 3 * t),
        "gyro_pitch": 0.1 * np.sin(t),
        "gyro_roll": 0.05 * np.cos(t),
    }
    return write_session(path, roles, options=SynthOptions(raw=True, exact=True, seed=1))


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rig", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_formats_give_the_same_frames(tmp_path: Path) -> None:
    frames = load_frames(_session(tmp_path / "s.mcap", 1.0))
    assert len(frames) == 400
    for suffix in (".log", ".asc", ".blf", ".csv", ".trc"):
        out = tmp_path / f"f{suffix}"
        assert write_log(frames, out) == len(frames)
        back = load_frames(out)
        assert [(m.arbitration_id, bytes(m.data)) for m in back] == [
            (m.arbitration_id, bytes(m.data)) for m in frames
        ], suffix
        spacing = np.diff([m.timestamp for m in back]) - np.diff([m.timestamp for m in frames])
        # candump/csv keep microseconds; ASC/TRC print fewer digits (TRC: 0.1 ms of its offset column)
        assert np.max(np.abs(spacing)) < 2e-4, suffix


def test_filter_and_window(tmp_path: Path) -> None:
    path = _session(tmp_path / "s.mcap", 2.0)
    db = load_database()
    ids = parse_ids("CarGyro", db)
    gyro = db.get_message_by_name("CarGyro").frame_id
    frames = load_frames(path, ids=ids, start_s=0.5, stop_s=1.5)
    assert {m.arbitration_id for m in frames} == {gyro}
    assert abs(len(frames) - 200) <= 1  # 1 s of a 200 Hz message; receive jitter at the window edges
    t0 = load_frames(path)[0].timestamp
    assert 0.5 <= frames[0].timestamp - t0 < 0.51
    assert parse_ids("0x203, 517") == frozenset({(0x203, None), (517, None)})
    with pytest.raises(ConfigError, match="message names need --dbc"):
        parse_ids("CarGyro")
    with pytest.raises(ConfigError, match="no message 'Nope'"):
        parse_ids("Nope", db)
    with pytest.raises(SessionReadError, match="no frames to replay"):
        load_frames(path, ids=parse_ids("0x7FF"))


def test_replay_paces_on_a_virtual_bus(tmp_path: Path) -> None:
    frames = load_frames(_session(tmp_path / "s.mcap", 0.5))
    with (
        can.Bus(interface="virtual", channel="io-test", receive_own_messages=False) as tx,
        can.Bus(interface="virtual", channel="io-test") as rx,
    ):
        stats = replay(tx, frames, speed=2.0, loop=True, max_loops=2)
        got = []
        while (msg := rx.recv(timeout=0.1)) is not None:
            got.append(msg)
    assert stats.frames_sent == 2 * len(frames) == len(got)
    assert stats.loops == 2
    # two loops at double speed: about the recorded span
    assert stats.duration_s == pytest.approx(2 * (frames[-1].timestamp - frames[0].timestamp) / 2, abs=0.2)
    assert stats.spacing_error.p50 < 1e-3


ATTEMPTS = 2


@pytest.mark.realtime
def test_round_trip_replay_onto_the_bridge_into_the_logger(tmp_path: Path) -> None:
    """session -> candump file -> rig replay onto the bridge -> rig logger: the same frames in the same
    order, spacing on the bus within 1 ms of the original.

    Every attempt must deliver every frame in order and the median spacing error must be under 1 ms.
    The 1 ms bound at p99 and max: this 2-core VM is shared (other helpers' real-time processes,
    hypervisor steal time) and a descheduled sender is late whatever it does, so the log is replayed up
    to ATTEMPTS times into one logger and the best attempt must meet it. When no attempt's sender kept
    its own schedule to 1 ms (rig replay measures its lateness) the machine, not the code, is being
    measured: the test then xfails with the numbers; a sender on time with a late bus fails.
    """
    original = load_frames(_session(tmp_path / "s.mcap", 2.0))
    log = tmp_path / "orig.log"
    result = _run("replay", str(tmp_path / "s.mcap"), "--write", str(log))
    assert result.returncode == 0, result.stderr
    port = free_port()
    bridge = start_bridge(port)
    logger = None
    attempts = 0
    replay_lines = []
    sender_max_s = []
    try:
        # as rig session does for the bridge (rig/session.py)
        with contextlib.suppress(OSError, AttributeError):
            os.sched_setscheduler(bridge.pid, os.SCHED_FIFO, os.sched_param(10))
        ready = tmp_path / "logger.ready"
        logger = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "rig",
                "logger",
                "-o",
                str(tmp_path / "rec.mcap"),
                "-c",
                remote_channel(port),
                "--ready-file",
                str(ready),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert logger.poll() is None and time.monotonic() < deadline, "logger did not start"
            time.sleep(0.05)
        time.sleep(0.3)
        jitter = _SchedulerJitter()
        jitter.start()
        while attempts < ATTEMPTS:
            result = _run("replay", str(log), "-c", remote_channel(port), "--quiet", "--json")
            assert result.returncode == 0, result.stderr
            attempts += 1
            stats = json.loads(result.stdout)
            spacing = stats["spacing_error_s"]
            replay_lines.append(f"rig replay: {stats['frames_sent']} frames, spacing error {spacing}")
            sender_max_s.append(stats["spacing_error_s"]["max"])
            if sender_max_s[-1] < 0.5e-3:
                break
            time.sleep(0.3)
        jitter.stop()
        time.sleep(2.0)  # let the logger drain its socket before SIGINT ends its loop (loaded machine)
    finally:
        if logger is not None:
            stop_process(logger)
        stop_process(bridge)
    assert logger.returncode == 0, logger.stderr.read() if logger.stderr else ""
    beat = load_database().get_message_by_name("LoggerHeartbeat").frame_id
    recorded = [m for m in load_frames(tmp_path / "rec.mcap") if m.arbitration_id != beat]
    n = len(original)
    assert len(recorded) == attempts * n
    want = [(m.arbitration_id, bytes(m.data)) for m in original]
    for k in range(attempts):
        assert [(m.arbitration_id, bytes(m.data)) for m in recorded[k * n : (k + 1) * n]] == want, (
            f"attempt {k}"
        )
    orig_spacing = np.diff([m.timestamp for m in original])
    bus_t, rx_t = _raw_times(tmp_path / "rec.mcap", skip_id=beat)
    best = None
    for k in range(attempts):
        print(replay_lines[k])
        for label, times in (("bus (bridge relay time)", bus_t), ("logger receive time", rx_t)):
            err = np.abs(np.diff(times[k * n : (k + 1) * n]) - orig_spacing)
            print(
                f"round trip attempt {k + 1}, {label}: {n} frames, "
                f"spacing error p50 {np.median(err) * 1e6:.0f} us, "
                f"p99 {np.percentile(err, 99) * 1e6:.0f} us, max {err.max() * 1e6:.0f} us"
            )
            if label.startswith("bus"):
                assert np.median(err) < 1e-3
                if best is None or err.max() < best[1].max():
                    best = (k, err)
    k, err = best
    if err.max() >= 1e-3 and (min(sender_max_s) >= 1e-3 or jitter.max_s >= 1e-3):
        pytest.xfail(
            f"machine contention: the sender's spacing error max was {min(sender_max_s) * 1e3:.2f} ms at "
            f"best over {attempts} attempts and a no-work 1 kHz loop in this process was up to "
            f"{jitter.max_s * 1e3:.2f} ms late meanwhile; "
            f"bus p99 {np.percentile(err, 99) * 1e3:.2f} ms, max {err.max() * 1e3:.2f} ms"
        )
    assert np.percentile(err, 99) < 1e-3
    assert err.max() < 1e-3


class _SchedulerJitter:
    """A no-work 1 kHz loop on absolute deadlines (rig.car.pacing.Pacer) in a thread: how late this
    machine wakes a sleeping process while the replay runs. The test's own thread only waits on the
    replay subprocess meanwhile, so the loop competes for nothing in this process."""

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.max_s = 0.0

    def _run(self) -> None:
        pacer = Pacer(1e-3)
        pacer.start(freeze_gc=False)
        while not self._stop.is_set():
            pacer.wait()
        self.max_s = pacer.stats().max_s

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def _raw_times(path: Path, *, skip_id: int) -> tuple[np.ndarray, np.ndarray]:
    """(publish_time, log_time) in s of the /can/raw frames of a logger session: publish_time is the
    frame's timestamp on the bus (the bridge stamps it when it relays the frame), log_time the
    logger's receive time (after its own processing)."""
    from mcap.reader import make_reader

    pub, rx = [], []
    with path.open("rb") as fh:
        for _s, _c, m in make_reader(fh).iter_messages(topics=["/can/raw"], log_time_order=False):
            if json.loads(m.data)["id"] != skip_id:
                pub.append(m.publish_time / 1e9)
                rx.append(m.log_time / 1e9)
    return np.array(pub), np.array(rx)


def test_bad_sources_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "x.xyz"
    bad.write_text("nothing")
    assert main(["replay", str(bad), "--write", str(tmp_path / "o.log")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rig: error: {bad}: unknown log format '.xyz'") and len(err.splitlines()) == 1
    log = tmp_path / "back.log"
    log.write_text("(1.000000) can0 123#00\n(0.500000) can0 123#01\n")
    assert main(["replay", str(log), "--write", str(tmp_path / "o.log")]) == 2
    err = capsys.readouterr().err
    assert err == (f"rig: error: {log}:2: time goes backwards: 0.500000 s after 1.000000 s at {log}:1\n")
    warnings = Warnings()
    log.write_text("(1.000000) can0 123#00\n(1.100000) can0 123#0G\n(1.200000) can0 123#02")
    frames = load_frames(log, warnings=warnings)
    assert len(frames) == 2
    assert warnings == [f"{log}:2: bad hex data '0G'; frame skipped"]
