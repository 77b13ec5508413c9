"""A real ``rig logger`` process SIGKILLed while frames flow over a real bridge: at most 1 s before the
kill is missing, the session reader says the file was cut short, ``rig recover`` rewrites it into a
complete MCAP that mcap's own readers (and @mcap/core, where node has it) open."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader

from rig.analysis.reader import read_session
from rig.can import Codec
from rig.can.bus import free_port, open_bus, start_bridge
from rig.can.options import remote_channel
from rig.core.procs import stop_process
from rig.errors import SessionReadError

pytestmark = pytest.mark.realtime

PERIOD_S = 0.005
BEFORE_KILL_S = 2.5


def _wait_file(path: Path, proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else "logger exited"
        assert time.monotonic() < deadline, "logger never became ready"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[float], float]:
    """The file of a logger killed mid-stream, the send time of each SampleIdx, the kill time."""
    tmp = tmp_path_factory.mktemp("crash")
    port = free_port()
    bridge = start_bridge(port)
    out, ready = tmp / "killed.mcap", tmp / "ready"
    logger = subprocess.Popen(
        [sys.executable, "-m", "rig", "logger", "-o", str(out), "-c", remote_channel(port),
         "--ready-file", str(ready)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    sent: list[float] = []
    try:
        _wait_file(ready, logger)
        codec = Codec()
        with open_bus({"interface": "remote", "channel": remote_channel(port)}) as bus:
            start = time.monotonic()
            killed_at = None
            k = 0
            while True:
                now = time.monotonic()
                if killed_at is None and now - start >= BEFORE_KILL_S:
                    os.kill(logger.pid, signal.SIGKILL)
                    killed_at = time.time()
                if killed_at is not None and now - start >= BEFORE_KILL_S + 0.3:
                    break
                for name, values in (
                    ("CarLoadF", {"LoadFL": 2000.0 + k % 100, "LoadFR": 2100.0}),
                    ("CarAccSprungF", {"AccSprungFL": 0.01 * (k % 50), "AccSprungFR": 0.0}),
                ):
                    bus.send(codec.encode(name, {**values, "SampleIdx": k}))
                sent.append(time.time())
                k += 1
                time.sleep(max(0.0, start + k * PERIOD_S - time.monotonic()))
        assert logger.wait(10) == -signal.SIGKILL
    finally:
        if logger.poll() is None:
            logger.kill()
            logger.wait()
        assert stop_process(bridge) == 0
    assert killed_at is not None
    return out, sent, killed_at


def test_at_most_one_second_before_the_kill_is_missing(killed: tuple[Path, list[float], float]) -> None:
    path, sent, killed_at = killed
    session = read_session(path, allow_truncated=True)
    assert session.truncated
    load = session.messages["CarLoadF"]
    last_idx = round((load.t0_s + load.duration_s) / PERIOD_S)
    missing_s = killed_at - sent[last_idx]
    assert 0 <= missing_s <= 1.0, f"{missing_s:.3f} s before the kill missing"
    assert load.lost == 0 and load.duplicates == 0
    assert load.frames == last_idx + 1  # every frame from the first


def test_reader_says_cut_short(killed: tuple[Path, list[float], float]) -> None:
    path = killed[0]
    with pytest.raises(SessionReadError, match=r"truncated \(cut short.*rig process. analyses.*rig recover"):
        read_session(path)
    r = subprocess.run(
        [sys.executable, "-m", "rig", "process", str(path), "-o", str(path.parent / "out")],
        capture_output=True, text=True, timeout=120,
    )
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    # read, said to be cut short; the logger recorded sensors only, so the analysis stops on no inputs
    assert lines[0].startswith(f"rig: warning: {path}: truncated, cut short"), r.stderr
    assert r.returncode == 2 and len(lines) == 2 and "no input channels" in lines[1]


def test_recover_writes_a_complete_mcap(killed: tuple[Path, list[float], float]) -> None:
    path = killed[0]
    fixed = path.parent / "recovered.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "rig", "recover", str(path), "-o", str(fixed), "--json"],
        capture_output=True, text=True, timeout=120,
    )
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout)
    assert not result["complete"] and result["stopped"] and not result["damaged"]
    with fixed.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert summary.statistics.message_count == result["messages"]
        assert sum(1 for _ in reader.iter_messages()) == result["messages"]
    with fixed.open("rb") as f:
        assert sum(1 for _ in NonSeekingReader(f).iter_messages()) == result["messages"]
    before = read_session(path, allow_truncated=True)
    after = read_session(fixed)
    assert not after.truncated and not after.damage
    assert after.messages == before.messages
    assert after.metadata == before.metadata and after.attachments == before.attachments
    for role, chan in before.channels.items():
        assert (after.channels[role].values == chan.values).all()


MCAP_JS = r"""
const {McapIndexedReader} = require("@mcap/core");
const fs = require("fs");
const {decompress} = require("fzstd");
(async () => {
  const buf = fs.readFileSync(process.argv[process.argv.length - 1]);
  const readable = {size: async () => BigInt(buf.length),
                    read: async (o, n) => buf.subarray(Number(o), Number(o) + Number(n))};
  const reader = await McapIndexedReader.Initialize({readable, decompressHandlers: {
    zstd: (data, size) => decompress(data, new Uint8Array(Number(size)))}});
  let n = 0;
  for await (const _ of reader.readMessages()) n++;
  console.log(JSON.stringify({messages: n}));
})().catch((e) => { console.error(String(e)); process.exit(1); });
"""


def test_mcap_core_opens_the_recovered_file(killed: tuple[Path, list[float], float]) -> None:
    """The independent TypeScript reader (field notes, "MCAP"); needs node with @mcap/core and fzstd
    on NODE_PATH (``npm install @mcap/core fzstd``)."""
    node = shutil.which("node")
    if node is None or not os.environ.get("NODE_PATH"):
        pytest.skip("node with @mcap/core and fzstd (NODE_PATH) not available")
    path = killed[0]
    fixed = path.parent / "recovered_js.mcap"
    from rig.daq.recover import recover

    result = recover(path, fixed)
    r = subprocess.run([node, "-e", MCAP_JS, str(fixed)], capture_output=True, text=True, timeout=60)
    if "Cannot find module" in r.stderr:
        pytest.skip(f"node module missing: {r.stderr.splitlines()[0]}")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["messages"] == result.messages
