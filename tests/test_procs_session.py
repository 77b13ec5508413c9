"""The three processes and ``rig session`` as real OS processes over the loopback bridge.

Each test starts its own bridge on a free 127.0.0.1 port (``rig session`` does that itself) and
stops every process it started, also on failure.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import NonSeekingReader, make_reader

from rig.can.bus import free_port, start_bridge
from rig.can.options import remote_channel
from rig.controller.plans import load_plan
from rig.core.procs import stop_process
from rig.daq import format as fmt
from rig.model import build_model, load_car
from rig.model.simulate import simulate

pytestmark = pytest.mark.realtime

ROOT = Path(__file__).resolve().parents[1]
CHAMPCAR = str(ROOT / "configs" / "cars" / "champcar_street.yaml")
SMOKE = str(ROOT / "configs" / "tests" / "smoke.yaml")
RIG = [sys.executable, "-m", "rig"]
SENSOR_CYCLE_S = 0.005


def _messages(path: Path, topics=None) -> dict[str, list[tuple[int, dict]]]:
    out: dict[str, list[tuple[int, dict]]] = {}
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=topics, log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out


def _listening_sockets(pids: set[int]) -> list[tuple[str, int]]:
    """(local address, port) of every LISTEN socket owned by ``pids`` (from /proc/net/tcp{,6})."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # state LISTEN
                addr, port = cols[1].split(":")
                if len(addr) == 8:
                    ip = ".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0))
                else:
                    ip = "::1" if addr == "0" * 24 + "01000000" else addr
                found.append((ip, int(port, 16)))
    return found


def _children(pid: int) -> set[int]:
    out = {pid}
    for task in Path(f"/proc/{pid}/task").glob("*"):
        kids = (task / "children").read_text().split() if (task / "children").exists() else []
        for kid in kids:
            out |= _children(int(kid))
    return out


def _run_session(
    outdir: Path, *extra: str, on_progress=None
) -> tuple[subprocess.CompletedProcess, list[str]]:
    proc = subprocess.Popen(
        [*RIG, "session", SMOKE, "--car", CHAMPCAR, "-o", str(outdir), "--json", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []

    def read_err():
        for line in proc.stderr:
            lines.append(line)
            if on_progress is not None:
                on_progress(line, proc)

    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    listening: list[tuple[str, int]] = []
    try:
        while proc.poll() is None:
            if (outdir / "processes.json").exists():
                listening += _listening_sockets(_children(proc.pid))
            time.sleep(0.2)
        out = proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    reader.join(timeout=5)
    lines.append("LISTEN " + json.dumps(sorted(set(listening))))
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, "".join(lines)), lines


def _unwrap(idx: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(np.diff(idx) % 65536)]) + idx[0]


def test_smoke_session_end_to_end(tmp_path):
    # The car plays the commands through a 250 ms jitter buffer: on this shared VM (2 cores, other
    # jobs, hypervisor steal) frames have been seen crossing the bridge 250 ms late, which the hold
    # mode would turn into waveform error; the generous watchdog keeps such a stall from failing it.
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text(
        yaml.safe_dump({"rig": {"command_buffer_s": 0.25, "watchdog_s": 1.0, "heartbeat_timeout_s": 1.5}})
    )
    result, _ = _run_session(tmp_path, "--dump", "--rig", str(rig_file))
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["controller"]["completed"] and not summary["problems"]
    # the session ends in the FRF processing of its own MCAP
    assert summary["analysis"]["frfs"]["heave"]["peak_magnitude"] > 1.0
    assert (tmp_path / "analysis" / "report.md").exists()
    # nothing listened anywhere but loopback while the session ran
    listen = json.loads(result.stderr.split("LISTEN ")[-1])
    assert listen, "the bridge should have been seen listening"
    assert all(ip == "127.0.0.1" for ip, _ in listen), listen
    # processes are gone
    pids = json.loads((tmp_path / "processes.json").read_text())
    for pid in pids.values():
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()

    mcap = tmp_path / "session.mcap"
    with mcap.open("rb") as f:
        reader = make_reader(f)
        stats = next(
            json.loads(m.metadata["stats"]) for m in reader.iter_metadata() if m.name == fmt.META_STATS
        )
        session = next(m.metadata for m in reader.iter_metadata() if m.name == fmt.META_SESSION)
        attachments = {a.name for a in reader.iter_attachments()}
    assert set(fmt.SESSION_KEYS) <= set(session) and session["car_name"] == "champcar_street"
    assert {fmt.ATTACH_CAR, fmt.ATTACH_PLAN, "rig.dbc"} <= attachments
    msgs = _messages(mcap)
    sensors = [t for t in msgs if t.startswith("/can/Car") and "SampleIdx" in msgs[t][0][1]]
    assert len(sensors) == 13
    for topic in sensors:
        idx = _unwrap(np.array([v["SampleIdx"] for _, v in msgs[topic]], dtype=np.int64))
        assert np.all(np.diff(idx) == 1), f"{topic}: sample indices not contiguous"
        assert stats["messages"][topic.removeprefix("/can/")]["lost"] == 0
    assert stats["totals"]["corrupt"] == 0

    # the recorded commands are the plan, sample for sample (5 um and 50 um/s LSBs)
    traj = load_plan(SMOKE).render(200.0)
    cmd = np.array([v["Position"] for _, v in msgs["/can/RigWheelpanCmdFL"]])
    assert cmd.size == traj.t_s.size
    np.testing.assert_allclose(cmd, traj.position_m[0], atol=2.6e-6)
    # the recorded wheelpan motion follows the plan (250 ms later): peak and RMS (servo gain at <= 6 Hz
    # is 1.00-1.02), zero crossings and the best-lag correlation.
    fb_idx = _unwrap(np.array([v["SampleIdx"] for _, v in msgs["/can/CarWheelpanF"]], dtype=np.int64))
    fb = np.array([v["WheelpanFL"] for _, v in msgs["/can/CarWheelpanF"]])
    plan_x = traj.position_m[0]
    start = np.nonzero(np.abs(fb) > 1e-5)[0][0] - 5
    seg = fb[start : start + plan_x.size + 40]
    assert np.abs(seg).max() == pytest.approx(np.abs(plan_x).max(), rel=0.02)
    rms = np.sqrt(np.mean(seg[: plan_x.size] ** 2))
    assert rms == pytest.approx(np.sqrt(np.mean(plan_x**2)), rel=0.03)

    def crossings(x):
        x = x[np.abs(x) > 2e-4]
        return int(np.sum(np.diff(np.sign(x)) != 0))

    assert abs(crossings(seg) - crossings(plan_x)) <= 2
    corr = max(np.corrcoef(seg[lag : lag + plan_x.size - 40], plan_x[:-40])[0, 1] for lag in range(40))
    assert corr > 0.995

    # real-time path == offline path: the car's recorded model input, simulated offline, gives the
    # outputs it computed (1e-9), and the bus carried them (one LSB of each signal)
    dump = np.load(tmp_path / "car_steps.npz")
    model = build_model(load_car(CHAMPCAR))
    y_offline = simulate(model, dump["u"], float(dump["dt_s"]))
    assert np.all(
        np.abs(y_offline - dump["y"]) <= 1e-9 * np.abs(dump["y"]).max(axis=1, keepdims=True) + 1e-12
    )
    decimation = round(SENSOR_CYCLE_S / float(dump["dt_s"]))
    steps = fb_idx * decimation
    inside = steps < dump["u"].shape[1]
    np.testing.assert_allclose(fb[inside], dump["u"][0, steps[inside]], atol=2.6e-6)
    names = list(dump["output_names"])
    acc = msgs["/can/CarAccSprungC"]
    acc_idx = _unwrap(np.array([v["SampleIdx"] for _, v in acc], dtype=np.int64)) * decimation
    ok = acc_idx < dump["y"].shape[1]
    np.testing.assert_allclose(
        np.array([v["AccSprungFront"] for _, v in acc])[ok],
        dump["y"][names.index("acc_front"), acc_idx[ok]],
        atol=5.1e-4,
    )


def test_killing_the_controller_brings_the_car_to_neutral_and_fails_the_session(tmp_path):
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text(yaml.safe_dump({"rig": {"watchdog_s": 0.4, "neutral_ramp_s": 0.3}}))
    killed: dict[str, float] = {}

    def kill_at_40_percent(line, proc):
        match = re.match(r"rig session: ([\d.]+) % \(t = ", line)
        percent = match.group(1) if match else "0"
        if "killed" not in killed and float(percent) >= 40.0:
            pid = json.loads((tmp_path / "processes.json").read_text())["controller"]
            os.kill(pid, signal.SIGKILL)
            killed["killed"] = time.time()

    result, _ = _run_session(
        tmp_path, "--rig", str(rig_file), "--no-analysis", on_progress=kill_at_40_percent
    )
    assert "killed" in killed
    assert result.returncode == 1
    assert "car fault: watchdog" in result.stderr
    summary = json.loads(result.stdout)
    assert summary["exit_codes"]["controller"] == -signal.SIGKILL
    msgs = _messages(
        tmp_path / "session.mcap",
        topics=["/can/RigWheelpanCmdFL", "/can/CarWheelpanF", "/can/CarWheelpanR", "/can/CarStatus"],
    )
    last_cmd_ns = msgs["/can/RigWheelpanCmdFL"][-1][0]
    neutral_by = last_cmd_ns + int((0.4 + 0.3 + 0.1) * 1e9)  # watchdog + ramp + 0.1 s for the bus
    after = [
        v for topic in ("/can/CarWheelpanF", "/can/CarWheelpanR") for t, v in msgs[topic] if t > neutral_by
    ]
    assert len(after) > 20, "the logger kept recording after the controller died"
    worst = max(abs(x) for v in after for k, x in v.items() if k.startswith("Wheelpan"))
    assert worst < 2e-5
    before = [abs(v["WheelpanFL"]) for t, v in msgs["/can/CarWheelpanF"] if t < last_cmd_ns]
    assert max(before) > 1e-3  # it was moving
    assert any(v["FaultWatchdog"] for t, v in msgs["/can/CarStatus"] if t > last_cmd_ns)


@pytest.fixture
def bridge():
    port = free_port()
    proc = start_bridge(port)
    started: list[subprocess.Popen] = []
    yield remote_channel(port), started
    for p in started:
        if p.poll() is None:
            p.kill()
        p.wait()
    stop_process(proc)


def _start(started, *args, **kwargs):
    proc = subprocess.Popen(
        [*RIG, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs
    )
    started.append(proc)
    return proc


def _wait_file(path: Path, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} not created"
        time.sleep(0.05)


def test_logger_sigkill_keeps_a_readable_file_and_sigterm_finalises_and_monitor(bridge, tmp_path):
    channel, started = bridge
    bus = ["-i", "remote", "-c", channel]
    car = _start(started, "car", CHAMPCAR, "--ready-file", str(tmp_path / "car.ready"), *bus)
    _wait_file(tmp_path / "car.ready")
    killed_path, done_path = tmp_path / "killed.mcap", tmp_path / "done.mcap"
    victim = _start(
        started, "logger", "-o", str(killed_path), "--ready-file", str(tmp_path / "a.ready"), *bus
    )
    keeper = _start(started, "logger", "-o", str(done_path), "--ready-file", str(tmp_path / "b.ready"), *bus)
    _wait_file(tmp_path / "a.ready")
    _wait_file(tmp_path / "b.ready")
    # meanwhile `rig monitor` sees the car's frames and states (and makes the loggers' run longer)
    monitor = subprocess.run(
        [*RIG, "monitor", "--duration", "1.5", "--json", *bus], capture_output=True, text=True, timeout=60
    )
    assert monitor.returncode == 0, monitor.stderr
    snap = json.loads(monitor.stdout)
    # 200 Hz on a quiet machine; under heavy load (load average 7 seen here) the bridge relays in bursts
    assert snap["rates_hz"]["CarWheelpanF"] > 10.0
    assert snap["stats"]["messages"]["CarWheelpanF"]["lost"] == 0
    assert snap["faults"]["CarHeartbeat"] == "idle" and snap["faults"]["LoggerHeartbeat"] == "running"
    assert "LatenessP99" in snap["latest"]["CarStatus"]
    victim.send_signal(signal.SIGKILL)
    kill_ns = time.time_ns()
    victim.wait()
    keeper.send_signal(signal.SIGTERM)
    assert keeper.wait(timeout=20) == 0
    car.send_signal(signal.SIGINT)
    assert car.wait(timeout=20) == 0

    # SIGKILL: no footer, the seeking reader gives up, the streaming reader reads every chunk
    with killed_path.open("rb") as f, pytest.raises(Exception):  # noqa: B017 - any mcap error
        make_reader(f).get_summary().statistics  # noqa: B018
    last_ns, count = 0, 0
    with killed_path.open("rb") as f:
        try:
            for _, _, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                last_ns = max(last_ns, message.log_time)
                count += 1
        except Exception:  # the record cut off by the kill (EndOfFile): everything before it was read
            pass
    assert count > 1000
    assert kill_ns - last_ns < 1.0e9, "lost more than the last second"
    # SIGTERM: a complete file with statistics and every sensor frame in order
    with done_path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        stats = next(
            json.loads(m.metadata["stats"]) for m in reader.iter_metadata() if m.name == fmt.META_STATS
        )
    assert summary.statistics.message_end_time > kill_ns  # it kept recording past the other's death
    assert stats["totals"]["frames"] > 5000 and stats["totals"]["corrupt"] == 0
    assert stats["messages"]["CarWheelpanF"]["lost"] == 0


def test_plan_over_a_limit_is_refused_before_anything_starts(tmp_path, capsys):
    from rig.cli import main

    plan = tmp_path / "too_fast.yaml"
    dwell = {"type": "sine_dwell", "mode": "rr", "frequency_hz": 10.0, "amplitude_m": 0.02, "duration_s": 2}
    plan.write_text(yaml.safe_dump({"wheelpan": [dwell]}))
    assert main(["controller", str(plan), "--check"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rig: error:") and "velocity limit of wheelpan_rr at t=" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["session", str(plan), "--car", CHAMPCAR, "-o", str(tmp_path / "out")]) == 2
    assert "velocity limit" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # refused before any directory or process


def test_ctrl_c_stops_every_process_and_leaves_no_orphans(tmp_path):
    interrupted: dict[str, bool] = {}

    def interrupt_at_30_percent(line, proc):
        match = re.match(r"rig session: ([\d.]+) % \(t = ", line)
        percent = match.group(1) if match else "0"
        if not interrupted and float(percent) >= 30.0:
            proc.send_signal(signal.SIGINT)
            interrupted["yes"] = True

    result, _ = _run_session(tmp_path, "--no-analysis", on_progress=interrupt_at_30_percent)
    assert interrupted and result.returncode == 1
    assert "interrupted" in result.stderr
    for pid in json.loads((tmp_path / "processes.json").read_text()).values():
        assert not Path(f"/proc/{pid}").exists(), f"process {pid} left behind"
    with (tmp_path / "session.mcap").open("rb") as f:  # the logger still finalised its file
        assert make_reader(f).get_summary().statistics.message_count > 0


def test_truth_section_is_never_recorded(tmp_path):
    from rig.daq.writer import nominal_car_yaml

    raw = yaml.safe_load(Path(CHAMPCAR).read_text())
    raw["truth"] = {"sensors": {"load_fl": {"offset": 50.0}}}
    car = tmp_path / "car.yaml"
    car.write_text(yaml.safe_dump(raw))
    assert "truth" not in yaml.safe_load(nominal_car_yaml(car))
