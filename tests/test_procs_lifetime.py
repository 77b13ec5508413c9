"""How a session's processes end: ``rig session`` SIGKILLed, interrupted with SIGINT, its bridge killed,
and its ready timeout. Each test runs the smoke plan (3.5 s) as real OS processes and looks at them by
pid (``/proc``), at their logs, and at the session file the logger wrote (read with the mcap library)."""

from __future__ import annotations

import json
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from rig.can.bus import open_bus
from rig.can.options import remote_channel
from rig.errors import BusError

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[1]
CHAMPCAR = str(ROOT / "configs" / "cars" / "champcar_street.yaml")
SMOKE = str(ROOT / "configs" / "tests" / "smoke.yaml")
CHILDREN = ("bridge", "car", "logger", "controller")


def _session(outdir: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "rig", "session", SMOKE, "--car", CHAMPCAR, "-o", str(outdir), "--json",
         "--no-analysis", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _until_progress(proc: subprocess.Popen, percent: float) -> list[str]:
    """Read the session's stderr up to the first progress line at ``percent`` or more."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        match = re.match(r"rig session: ([\d.]+) % \(t = ", line)
        if match and float(match.group(1)) >= percent:
            return lines
    raise AssertionError(f"session ended before {percent} %: {''.join(lines)}")


def _alive(pid: int) -> bool:
    """A process that exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _wait_gone(pids: dict[str, int], timeout_s: float = 15.0) -> dict[str, int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        left = {name: pid for name, pid in pids.items() if _alive(pid)}
        if not left:
            return left
        time.sleep(0.1)
    return {name: pid for name, pid in pids.items() if _alive(pid)}


def _bridge_port(outdir: Path) -> int:
    match = re.search(r"ws://127\.0\.0\.1:(\d+)/", (outdir / "bridge.log").read_text())
    assert match, "the bridge did not say where it listens"
    return int(match.group(1))


def test_sigkill_of_the_session_takes_every_child_with_it(tmp_path):
    proc = _session(tmp_path)
    try:
        lines = _until_progress(proc, 30.0)
        pids = json.loads((tmp_path / "processes.json").read_text())
        assert set(pids) == set(CHILDREN) and all(_alive(p) for p in pids.values())
        # while it runs: the private bridge takes no client without the session's token
        token_file = Path(re.search(r"token in (\S+);", (tmp_path / "bridge.log").read_text()).group(1))
        assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
        assert stat.S_IMODE(token_file.parent.stat().st_mode) == 0o700
        with pytest.raises(BusError, match="401 token required"):
            open_bus({"channel": remote_channel(_bridge_port(tmp_path))})
        proc.kill()
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    left = _wait_gone(pids)
    assert not left, f"outlived the SIGKILLed session: {left}; session said {''.join(lines)}"
    # told to stop together, the logger finished with the bus before the bridge went: a complete file
    assert json.loads((tmp_path / "logger.log").read_text().strip().splitlines()[-1])["frames"] > 0
    with (tmp_path / "session.mcap").open("rb") as f:
        assert make_reader(f).get_summary().statistics.message_count > 0


def test_sigint_lets_the_car_finish_its_ramp_to_neutral(tmp_path):
    proc = _session(tmp_path)
    try:
        _until_progress(proc, 40.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1 and "rig session: interrupted" in err
    assert not _wait_gone(json.loads((tmp_path / "processes.json").read_text()))
    last: dict[str, dict[str, float]] = {}
    moved = 0.0
    with (tmp_path / "session.mcap").open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(
            topics=["/can/CarWheelpanF", "/can/CarWheelpanR"], log_time_order=True
        ):
            values = json.loads(message.data)
            last[channel.topic] = values
            moved = max([moved] + [abs(v) for k, v in values.items() if k.startswith("Wheelpan")])
    assert moved > 1e-3, "the car never moved: the test did not interrupt a running plan"
    final = {k: v for values in last.values() for k, v in values.items() if k.startswith("Wheelpan")}
    assert len(final) == 4
    assert max(abs(v) for v in final.values()) <= 5e-5, final  # at neutral within 0.05 mm


def test_a_dead_bridge_is_named_by_every_client_and_by_the_session(tmp_path):
    proc = _session(tmp_path)
    try:
        _until_progress(proc, 40.0)
        os.kill(json.loads((tmp_path / "processes.json").read_text())["bridge"], signal.SIGKILL)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    gone = f"bus bridge at 127.0.0.1:{_bridge_port(tmp_path)} went away"
    summary = json.loads(out)
    assert proc.returncode == 1
    assert summary["exit_codes"] == {"controller": 1, "car": 1, "logger": 1, "bridge": -signal.SIGKILL}
    assert summary["problems"] == [f"{gone} (exit code {-signal.SIGKILL})"]
    assert "controller" not in err, err
    for name in ("car", "logger", "controller"):
        log = (tmp_path / f"{name}.log").read_text()
        assert "Traceback" not in log, (name, log)
        assert log.strip().splitlines()[-1] == f"rig: error: {gone}", (name, log)


def test_ready_timeout_is_the_users_and_checked(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "rig", "session", SMOKE, "--car", CHAMPCAR, "-o", str(tmp_path / "a"),
         "--ready-timeout", "0"],
        capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 2
    last = result.stderr.strip().splitlines()[-1]
    assert last.endswith("--ready-timeout: expected seconds above 0, got '0'")
    # 1 ms is too short for the bridge to import python-can: the session fails naming it and the wait
    proc = _session(tmp_path / "b", "--ready-timeout", "0.001")
    out, _ = proc.communicate(timeout=60)
    summary = json.loads(out)
    assert proc.returncode == 1 and set(summary["exit_codes"]) == {"bridge"}
    log = tmp_path / "b" / "bridge.log"
    assert summary["problems"][0] == f"bridge did not start within 0.001 s (log: {log})"


PARENT = r"""
import subprocess, sys, time
from rig.core.procs import die_with_parent
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"], preexec_fn=die_with_parent())
print(child.pid, flush=True)
time.sleep(120)
"""


def test_a_child_started_with_die_with_parent_dies_with_its_sigkilled_parent():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert _alive(child)
        parent.kill()
        parent.wait(10)
        assert not _wait_gone({"child": child})
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_die_with_parent_falls_back_to_nothing_off_linux(monkeypatch):
    from rig.core.procs import die_with_parent

    assert callable(die_with_parent())
    monkeypatch.setattr(sys, "platform", "darwin")
    assert die_with_parent() is None
