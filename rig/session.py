"""``rig session``: one test end to end, each part a separate OS process, as on a real rig.

Order (field notes, "Buses between processes"): the loopback bridge on a free 127.0.0.1 port
(unless a bus is given), then the car daemon, the logger and the controller, started together (the
controller streams only once it has heard the car's and the logger's heartbeats). The private bridge
takes only clients holding the session's token (:mod:`rig.can.remote`: a file of mode 0600 in a
private directory of the session, mode 0700, removed at the end; the children get its path). Each
child runs in its own process group (a Ctrl-C at the terminal reaches only the session, which then
stops the children in order), dies with the session (:func:`rig.core.procs.die_with_parent`: SIGTERM
when the session is SIGKILLed), writes a ready file when its loop runs, and logs to
``OUTDIR/<name>.log``. After the controller exits, the session waits ``settle_s`` so the logger
records the car returning to neutral, then stops the car, the logger (which first drains what is
still queued for it), and only then the bridge. Stopped early (Ctrl-C, SIGTERM, a failure) it stops
the controller (which sends STOP) and still waits ``settle_s`` before stopping the car, so the car
finishes its ramp to neutral. When the bridge dies, the session names it as the problem (its clients
each exit with one line naming it too). Each wait for a child to be ready is ``ready_timeout_s``
(default :func:`default_ready_timeout`). Where the OS permits, the car and the controller run under
SCHED_FIFO (their ``--sched auto``), the bridge, which every frame crosses, just below them, and the
logger below the bridge. With ``live_port`` the logger also serves the live view
(:mod:`rig.daq.live`: every frame, the car's state and faults) on 127.0.0.1, and the session feeds it the
controller's progress lines on its standard input. Finally it runs ``rig.analysis`` ``process_session`` on
the MCAP (into ``OUTDIR/analysis``) when that exists, and writes ``OUTDIR/summary.json``
(:class:`SessionSummary`).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from rig.analysis.results import AnalysisSummary, FrfSummary, JsonFields
from rig.can import Codec, load_database
from rig.can.bus import free_port, port_accepts
from rig.can.codec import FrameTotals
from rig.can.options import DEFAULT_HOST, remote_channel
from rig.can.remote import write_token
from rig.controller.plans import prepare_plan
from rig.controller.streamer import StreamResult
from rig.core.procs import die_with_parent, stop_process
from rig.core.protocol import new_session_key
from rig.core.results import dumps
from rig.core.rigspec import RigSpec, load_rig_file
from rig.errors import BusError, RigError
from rig.model import load_car

if TYPE_CHECKING:
    from rig.car.daemon import DaemonSummary

SESSION_FILE = "session.mcap"
SUMMARY_FILE = "summary.json"
PROCESSES_FILE = "processes.json"
CAR_SUMMARY = "car_summary.json"
CAR_DUMP = "car_steps.npz"
ANALYSIS_DIR = "analysis"
TOKEN_FILE = "bridge.token"
READY_TIMEOUT_S = 60.0


def default_ready_timeout() -> float:
    """:data:`READY_TIMEOUT_S`, times the machine's load per core (1-minute load average) when that is
    above one: each child imports numpy, scipy and python-can before it is ready, slower on a busy
    machine."""
    try:
        load = os.getloadavg()[0] / (os.cpu_count() or 1)
    except OSError:
        load = 1.0
    return READY_TIMEOUT_S * max(1.0, load)


@dataclass(frozen=True)
class SessionOptions:
    """What ``rig session`` runs. ``bus_args`` None = a private bridge on a free 127.0.0.1 port;
    ``bus_timing``: python-can's ``-b``/``--fd``/``--data-bitrate`` flags, given to every process on
    either bus; ``ready_timeout_s`` None = :func:`default_ready_timeout`; ``live_port`` None = no live
    view, 0 = the live view on a free port."""

    plan: str
    car: str
    outdir: Path
    rig: str | None = None
    bus_args: list[str] | None = None
    bus_timing: tuple[str, ...] = ()
    rate_hz: float = 1000.0
    dbc: list[str] | None = None
    strict: bool = True
    dump: bool = False
    analysis: bool = True
    settle_s: float | None = None
    ready_timeout_s: float | None = None
    live_port: int | None = None


@dataclass(frozen=True)
class Failure:
    """A part of the session summary that could not be produced (the logger's statistics of a cut
    file, the analysis): ``error`` is ``"<ExceptionType>: <message>"``. JSON ``{"error": error}``."""

    error: str

    def to_json(self) -> dict[str, str]:
        """``{"error": error}``."""
        return {"error": self.error}


@dataclass(frozen=True, kw_only=True)
class SessionSummary(JsonFields):
    """What one session did (``OUTDIR/summary.json``): the plan, the car, the plan's duration and the
    wall time (s), the session file (None if none was written), each child's exit code, the
    controller's exit report (None if it printed none), the car daemon's exit summary (None if it
    wrote none), the logger's frame totals from the file's statistics record (a :class:`Failure` for a
    file cut short, None without the record), the problems that failed the session, the plan's sample
    count, and the analysis of the file (None when not run: left out of the JSON). JSON: the fields by
    name, NaN as null (rig.analysis.results.JsonFields)."""

    OPTIONAL = ("analysis",)

    plan: str
    car: str
    duration_s: float
    wall_s: float
    mcap: str | None
    exit_codes: Mapping[str, int]
    controller: StreamResult | None
    car_summary: DaemonSummary | None
    logger: FrameTotals | Failure | None
    problems: tuple[str, ...]
    samples: int
    analysis: AnalysisSummary | Failure | None = None

    @property
    def frfs(self) -> Mapping[str, FrfSummary]:
        """The analysis' FRF summaries by name; empty when the analysis failed or did not run."""
        return self.analysis.frfs if isinstance(self.analysis, AnalysisSummary) else {}


@dataclass(frozen=True)
class SessionResult:
    """The session's exit code (0, or 1 when any problem failed it) and its summary."""

    exit_code: int
    summary: SessionSummary

    @property
    def problems(self) -> tuple[str, ...]:
        """What failed the session (empty when it passed)."""
        return self.summary.problems


class _Child:
    """One child process in its own process group, output to a log file."""

    def __init__(
        self, name: str, argv: list[str], outdir: Path, *, stdout_pipe: bool = False, stdin_pipe: bool = False
    ) -> None:
        self.name = name
        self.log_path = outdir / f"{name}.log"
        self.ready_path = outdir / f".{name}.ready"
        self.ready_path.unlink(missing_ok=True)
        self._log: IO[str] = self.log_path.open("w")
        argv = [*argv, "--ready-file", str(self.ready_path)] if name != "bridge" else argv
        self.proc = subprocess.Popen(
            argv,
            stdin=subprocess.PIPE if stdin_pipe else subprocess.DEVNULL,
            stdout=subprocess.PIPE if stdout_pipe else self._log,
            stderr=self._log,
            text=True,
            start_new_session=True,
            preexec_fn=die_with_parent(),
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def wait_ready(self, timeout_s: float, ready: Callable[[], bool] | None = None) -> None:
        deadline = time.monotonic() + timeout_s
        check = ready or self.ready_path.exists
        while time.monotonic() < deadline:
            if check():
                return
            if self.proc.poll() is not None:
                raise RigError(
                    f"{self.name} exited with code {self.proc.returncode} while starting: "
                    f"{self.last_log_line()}"
                )
            time.sleep(0.02)
        raise RigError(f"{self.name} did not start within {timeout_s:g} s (log: {self.log_path})")

    def last_log_line(self) -> str:
        self._log.flush()
        lines = [ln for ln in self.log_path.read_text().splitlines() if ln.strip()]
        return lines[-1] if lines else "no output"

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL (to the whole group) until it exits."""
        code = stop_process(self.proc, timeout_s=timeout_s, group=True)
        if self.proc.stdin is not None:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()
        self.ready_path.unlink(missing_ok=True)
        self._log.close()
        return code


def _rig_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "rig", *args]


def run_session(
    options: SessionOptions,
    *,
    progress: Callable[[float, float, float], None] | None = None,
    log: Callable[[str], None] = lambda line: None,
) -> SessionResult:
    """Run one session (module docstring). Plan and limits (and the live view's foxglove-sdk) are checked
    before any process starts."""
    if options.live_port is not None:
        from rig.daq.live import require_sdk

        require_sdk()
    codec = Codec(load_database(options.dbc, strict=options.strict))
    car = load_car(options.car)
    rig = load_rig_file(options.rig).rig
    plan, traj, _ = prepare_plan(
        options.plan,
        car=car,
        rig=rig,
        rate_hz=None,
        cycle_s=codec.command_cycle_s,
    )
    outdir = options.outdir
    outdir.mkdir(parents=True, exist_ok=True)
    mcap_path = outdir / SESSION_FILE
    dbc_args = [a for path in (options.dbc or []) for a in ("--dbc", path)]
    if not options.strict:
        dbc_args.append("--no-strict")
    rig_args = ["--rig", options.rig] if options.rig else []
    ready_timeout_s = options.ready_timeout_s or default_ready_timeout()
    key = new_session_key()
    key_args = ["--session-key", str(key)]  # the car obeys this session's controller only
    children: dict[str, _Child] = {}
    problems: list[str] = []
    controller_out: list[dict[str, Any]] = []
    settled = False
    private: Path | None = None
    t_start = time.time()
    previous_term = signal.signal(signal.SIGTERM, _raise_interrupt)

    def bridge_gone(grace_s: float = 0.5) -> str | None:
        """Why the private bridge is gone (within ``grace_s``: its clients notice first), None if it runs."""
        bridge = children.get("bridge")
        if bridge is None:
            return None
        deadline = time.monotonic() + grace_s
        while bridge.proc.poll() is None:
            if time.monotonic() >= deadline:
                return None
            time.sleep(0.02)
        return f"bus bridge at {DEFAULT_HOST}:{port} went away (exit code {bridge.proc.returncode})"

    try:
        if options.bus_args is None:
            port = free_port()
            private = Path(tempfile.mkdtemp(prefix="rig-session-"))
            token_file = private / TOKEN_FILE
            write_token(token_file)
            children["bridge"] = _Child(
                "bridge",
                _rig_argv("bus", "serve", "--host", DEFAULT_HOST, "--port", str(port),
                          "--token-file", str(token_file)),
                outdir,
            )
            _raise_priority(children["bridge"].pid)  # before any client: its threads inherit it
            children["bridge"].wait_ready(ready_timeout_s, lambda: port_accepts(port))
            bus_args = ["-i", "remote", "-c", remote_channel(port), "--bus-token-file", str(token_file)]
            bus_args += options.bus_timing
            log(f"bridge on {remote_channel(port)} (its token: --bus-token-file {token_file})")
        else:
            bus_args = [*options.bus_args, *options.bus_timing]
        log(f"e-stop: rig estop {' '.join(bus_args)}")
        log(f"reset after an e-stop: rig estop --reset --ack --key 0x{key:04X} {' '.join(bus_args)}")
        car_args = [
            "car",
            options.car,
            "--rate-hz",
            str(options.rate_hz),
            "--summary",
            str(outdir / CAR_SUMMARY),
            "--json",
            *rig_args,
            *key_args,
            *dbc_args,
            *bus_args,
        ]
        if options.dump:
            car_args += ["--dump", str(outdir / CAR_DUMP)]
        live_args: list[str] = []
        if options.live_port is not None:
            live_port = options.live_port or free_port()
            live_args = ["--live", "--live-port", str(live_port), "--progress-stdin"]
        (outdir / CAR_SUMMARY).unlink(missing_ok=True)
        # All three start at once (their imports overlap); the controller streams only after it has
        # heard the car's and the logger's heartbeats, so nothing is missed.
        children["car"] = _Child("car", _rig_argv(*car_args), outdir)
        children["logger"] = _Child(
            "logger",
            _rig_argv(
                "logger",
                "-o",
                str(mcap_path),
                "--car",
                options.car,
                "--plan",
                options.plan,
                "--physics-dt-s",
                repr(1.0 / options.rate_hz),
                "--source",
                "rig session",
                *live_args,
                "--json",
                *dbc_args,
                *bus_args,
            ),
            outdir,
            stdin_pipe=bool(live_args),
        )
        children["controller"] = _Child(
            "controller",
            _rig_argv(
                "controller",
                options.plan,
                "--car",
                options.car,
                "--progress",
                "--json",
                "--wait-for",
                "car,logger",
                "--wait-timeout",
                str(ready_timeout_s),
                *rig_args,
                *key_args,
                *dbc_args,
                *bus_args,
            ),
            outdir,
            stdout_pipe=True,
        )
        (outdir / PROCESSES_FILE).write_text(json.dumps({n: c.pid for n, c in children.items()}))
        for name in ("car", "logger"):
            children[name].wait_ready(ready_timeout_s)
        _raise_priority(children["logger"].pid, priority=5)  # below the bridge; it must keep up
        if live_args:
            url = f"ws://{DEFAULT_HOST}:{live_port}"
            log(f"live view on {url} (Foxglove: Open connection -> Foxglove WebSocket -> {url})")
        reader = threading.Thread(
            target=_read_controller,
            args=(children["controller"], controller_out, progress, children["logger"].proc.stdin),
            daemon=True,
        )
        reader.start()
        code = _wait_controller(children)
        reader.join(timeout=2.0)
        gone = bridge_gone() if code != 0 else None
        if code != 0:
            problems.append(gone or f"controller exited with code {code}")
        if gone is None:
            time.sleep(_settle_s(options, rig, clean=code == 0))
        settled = True
    except KeyboardInterrupt:
        problems.append("interrupted")
    except RigError as err:
        problems.append(bridge_gone() or str(err))
    finally:
        codes = {}
        lost = bridge_gone(0.0)
        if lost:  # its clients stop by themselves, each with the line naming it: not signalled mid-exit
            _wait_exit([c.proc for c in children.values()], timeout_s=5.0)
            if lost not in problems:
                problems.append(lost)
        # senders first (the logger then drains what is still queued for it), the bridge last
        if "controller" in children:
            codes["controller"] = children["controller"].stop()
        if not settled and not lost and "car" in children and children["car"].proc.poll() is None:
            with contextlib.suppress(KeyboardInterrupt):  # a second Ctrl-C skips the ramp, not the stop
                time.sleep(_settle_s(options, rig, clean=True))
        for name in ("car", "logger", "bridge"):
            if name in children:
                codes[name] = children[name].stop(timeout_s=15.0 if name == "logger" else 5.0)
        if private is not None:
            shutil.rmtree(private, ignore_errors=True)
        signal.signal(signal.SIGTERM, previous_term)
    car_summary = _read_car_summary(outdir / CAR_SUMMARY)
    for fault in car_summary.faults if car_summary else ():
        problems.append(f"car fault: {fault.fault} at t = {fault.t_s:.3f} s {fault.detail}".strip())
    if car_summary is None and not lost:
        problems.append(f"car wrote no summary (log: {outdir / 'car.log'})")
    final = next((o for o in reversed(controller_out) if "completed" in o), None)
    wall_s = time.time() - t_start
    logger = _logger_stats(mcap_path)
    analysis = (
        _analyse(mcap_path, outdir, log) if options.analysis and mcap_path.exists() and not problems else None
    )
    summary = SessionSummary(
        plan=plan.name,
        car=car.name,
        duration_s=plan.duration_s,
        wall_s=wall_s,
        mcap=str(mcap_path) if mcap_path.exists() else None,
        exit_codes=codes,
        controller=StreamResult.from_json(final) if final else None,
        car_summary=car_summary,
        logger=logger,
        problems=tuple(problems),
        samples=int(traj.t_s.size),
        analysis=analysis,
    )
    (outdir / SUMMARY_FILE).write_text(dumps(summary.to_json(), indent=1))
    return SessionResult(exit_code=1 if problems else 0, summary=summary)


def _raise_priority(pid: int, priority: int = 10) -> str:
    """SCHED_FIFO (below the car's 20) for the bridge, which every frame crosses; nice -5 where FIFO is
    not permitted; unchanged where neither is. Returns what it got."""
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
        return "fifo"
    except (OSError, AttributeError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, pid, -5)
        return "nice-5"
    except OSError:
        return "normal"


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _settle_s(options: SessionOptions, rig: RigSpec, *, clean: bool) -> float:
    """How long the car needs to reach neutral after the controller stopped: its command buffer and
    neutral ramp (``clean``: the controller sent STOP), plus its watchdog when the controller died."""
    if options.settle_s is not None:
        return options.settle_s
    settle = rig.command_buffer_s + rig.neutral_ramp_s + 0.3
    return settle if clean else settle + rig.watchdog_s + rig.heartbeat_timeout_s


def _wait_exit(procs: list[subprocess.Popen], *, timeout_s: float) -> None:
    """Wait until every one of ``procs`` has exited, at most ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while any(p.poll() is None for p in procs) and time.monotonic() < deadline:
        time.sleep(0.02)


def _wait_controller(children: dict[str, _Child]) -> int:
    """Wait for the controller; if the bridge, the car or the logger dies first, report it."""
    controller = children["controller"].proc
    while controller.poll() is None:
        for name in ("bridge", "car", "logger"):
            if name not in children:
                continue
            code = children[name].proc.poll()
            if code is not None:
                raise RigError(
                    f"{name} exited with code {code} during the test: {children[name].last_log_line()}"
                )
        time.sleep(0.05)
    return controller.returncode


def _read_controller(
    child: _Child,
    out: list[dict[str, Any]],
    progress: Callable[[float, float, float], None] | None,
    forward: IO[str] | None = None,
) -> None:
    """Collect the controller's JSON lines; pass its progress to ``progress`` and, verbatim, to
    ``forward`` (the live view's logger) until that pipe closes."""
    assert child.proc.stdout is not None
    for line in child.proc.stdout:
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            continue
        out.append(obj)
        if "progress" not in obj:
            continue
        if progress is not None:
            progress(obj["progress"], obj["t_s"], obj["duration_s"])
        if forward is not None:
            try:
                forward.write(line)
                forward.flush()
            except (OSError, ValueError):  # the logger is gone or stopping: the file is what counts
                forward = None


def _read_car_summary(path: Path) -> DaemonSummary | None:
    """The car daemon's exit summary (``rig car --summary``), None if it wrote none (or not all of it)."""
    from rig.car.daemon import DaemonSummary

    try:
        return DaemonSummary.from_json(json.loads(path.read_text()))
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError):
        return None


def _logger_stats(mcap_path: Path) -> FrameTotals | Failure | None:
    """The logger's frame totals from the session file's statistics record (rig.daq.logger.read_stats);
    a file without one (the logger was killed before it closed the file) is read for what it holds and
    reported as a :class:`Failure` saying so, never as zero frames."""
    from rig.analysis.reader import read_session
    from rig.daq.logger import read_stats

    if not mcap_path.exists():
        return None
    try:
        stats = read_stats(mcap_path)
    except Exception:  # a truncated file: no statistics record to find; counted from its frames below
        stats = None
    if stats:
        return FrameTotals.from_json(stats["totals"])
    try:
        session = read_session(mcap_path, allow_truncated=True, allow_damaged=True)
    except RigError as err:
        return Failure(f"{type(err).__name__}: {err}")
    return Failure(
        f"SessionReadError: {mcap_path}: cut short (the logger did not close it): {session.describe()}"
    )


def _analyse(mcap_path: Path, outdir: Path, log: Callable[[str], None]) -> AnalysisSummary | Failure:
    """:func:`rig.analysis.report.process_session` into ``OUTDIR/analysis``."""
    from rig.analysis.report import process_session  # matplotlib: only once the test has run

    try:
        return process_session(mcap_path, outdir / ANALYSIS_DIR)
    except (RigError, ValueError, ArithmeticError) as err:
        log(f"analysis failed: {err}")
        return Failure(f"{type(err).__name__}: {err}")


__all__ = ["BusError", "Failure", "SessionOptions", "SessionResult", "SessionSummary", "run_session"]
