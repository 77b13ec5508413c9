"""The rig's processes: ``rig car``, ``controller``, ``logger``, ``session``, ``monitor``, ``estop``.

Each long-running command stops cleanly on SIGINT or SIGTERM (a flag its loop polls) and prints a
human summary on stdout at exit, or with ``--json`` one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rig.can.options import add_bus_arguments, add_dbc_arguments
from rig.cli import add_json_flag, finite, print_json
from rig.core.procs import StopFlag, one_thread_each
from rig.errors import BusError

if TYPE_CHECKING:
    from rig.can.codec import Codec
    from rig.car.daemon import DaemonSummary
    from rig.daq.live import LiveServer
    from rig.session import SessionSummary


def _touch(path: str | None) -> None:
    if path:
        Path(path).write_text("ready\n")


def _dbc_args(parser: argparse.ArgumentParser) -> None:
    add_dbc_arguments(
        parser, help="DBC file(s) (default: dbc/rig.dbc); every process of a session must use the same"
    )
    parser.add_argument("--ready-file", default=None, help=argparse.SUPPRESS)


def _codec(args: argparse.Namespace) -> Codec:
    from rig.can.codec import Codec, load_database

    return Codec(load_database(args.dbc, strict=args.strict))


def _open_bus(args: argparse.Namespace) -> Any:
    from rig.can.bus import open_bus

    return open_bus(args)


def tcp_port(text: str) -> int:
    """``--live-port``: 0..65535 (0 = any free port)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 0xFFFF:
        raise argparse.ArgumentTypeError(f"{text}: a TCP port is 0..65535 (0 = any free port)")
    return port


def _live_port_arg(parser: argparse.ArgumentParser, enabled_by: str) -> None:
    from rig.daq.live import DEFAULT_LIVE_PORT

    parser.add_argument(
        "--live-port", type=tcp_port, default=DEFAULT_LIVE_PORT, metavar="PORT",
        help=f"with {enabled_by}: the live view's port on 127.0.0.1 (default {DEFAULT_LIVE_PORT}, "
             "Foxglove's own; 0 = any free port, printed)",
    )


def _start_live(args: argparse.Namespace, codec: Codec, command: str) -> LiveServer:
    """The live view (:class:`rig.daq.live.LiveServer`) with the codec's channels; its address on stderr."""
    from rig.daq.live import LiveServer
    from rig.daq.writer import dbc_channels

    live = LiveServer(dbc_channels(codec.db.messages), port=args.live_port)
    print(f"rig {command}: live view on {live.url} (Foxglove: Open connection -> Foxglove WebSocket -> "
          f"{live.url})", file=sys.stderr, flush=True)
    return live


def session_key(text: str) -> int:
    """``--session-key`` / ``--key``: 1..65535, decimal or 0x hex."""
    try:
        key = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= key <= 0xFFFF:
        raise argparse.ArgumentTypeError(f"{text}: a session key is 1..65535 (0x0001..0xFFFF)")
    return key


def set_scheduling(mode: str) -> str:
    """Real-time scheduling for the physics loop where the OS allows it; what was obtained."""
    import os

    if mode in ("auto", "fifo"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))
            return "fifo"
        except (OSError, AttributeError):
            if mode == "fifo":
                raise BusError(
                    "SCHED_FIFO not permitted here (needs CAP_SYS_NICE); use --sched auto"
                ) from None
    if mode in ("auto", "nice"):
        try:
            os.nice(-5)
            return "nice-5"
        except OSError:
            pass
    return "normal"


# ---- rig car ---------------------------------------------------------------------------------


def _cmd_car(args: argparse.Namespace) -> int:
    from rig.car.daemon import CarDaemon
    from rig.core.rigspec import load_rig_file
    from rig.core.sensors import car_imperfections
    from rig.model import load_car

    one_thread_each()  # a session's processes share the cores
    car = load_car(args.car)
    rig_file = load_rig_file(args.rig)
    scheduling = set_scheduling(args.sched)
    codec = _codec(args)
    stop = StopFlag()
    bus = _open_bus(args)
    try:
        daemon = CarDaemon(
            car,
            bus,
            codec,
            rig=rig_file.rig,
            dt_s=1.0 / args.rate_hz,
            imperfections=car_imperfections(car, rig_file.imperfections),
            seed=rig_file.seed,
            kind=args.kind,
            record_inputs=args.dump is not None,
            session_key=args.session_key,
        )
        _touch(args.ready_file)
        summary = dataclasses.replace(daemon.run(stop, duration_s=args.duration), scheduling=scheduling)
    finally:
        bus.shutdown()
    if args.dump:
        import numpy as np

        u, y = daemon.recorded()
        np.savez(
            args.dump,
            u=u,
            y=y,
            dt_s=daemon.dt_s,
            input_names=np.array(daemon.physics.model.input_names),
            output_names=np.array(daemon.physics.model.output_names),
        )
    if args.summary:
        from rig.core.results import dumps

        Path(args.summary).write_text(dumps(summary.to_json(), indent=1))
    p = summary.pacing
    if args.json:
        print_json(summary.to_json())
    else:
        print(
            f"rig car: {summary.steps} steps, lateness p50 {p.p50_s * 1e6:.0f} us, "
            f"p99 {p.p99_s * 1e6:.0f} us, max {p.max_s * 1e3:.2f} ms, "
            f"overruns {p.overruns}, faults {len(summary.faults)}\n"
            f"rig car: {command_path_report(summary)}",
            flush=True,
        )
    for fault in summary.faults:
        line = f"rig car: fault {fault.fault} at t = {fault.t_s:.3f} s {fault.detail}"
        print(line.rstrip(), file=sys.stderr)
    return 0


# ---- rig controller --------------------------------------------------------------------------


def _cmd_controller(args: argparse.Namespace) -> int:
    from rig.controller.plans import peaks, prepare_plan
    from rig.controller.streamer import Streamer, wait_for_nodes
    from rig.core.protocol import new_session_key
    from rig.core.rigspec import load_rig_file
    from rig.model import load_car

    one_thread_each()
    codec = _codec(args)
    codec.key = args.session_key or new_session_key()
    plan, traj, limits = prepare_plan(
        args.plan,
        car=load_car(args.car) if args.car else None,
        rig=load_rig_file(args.rig).rig,
        rate_hz=args.rate_hz,
        cycle_s=codec.command_cycle_s,
    )
    if args.check:
        checked = {
            "plan": plan.name,
            "duration_s": plan.duration_s,
            "rate_hz": traj.rate_hz,
            "samples": int(traj.t_s.size),
            "peaks": peaks(traj),
            "limits": limits.__dict__,
        }
        if args.json:
            print_json(checked)
        else:
            print(
                f"plan {plan.name}: {plan.duration_s:g} s at {traj.rate_hz:g} Hz, {traj.t_s.size} samples,"
                " within the actuator limits; peaks:"
            )
            for channel, peak in checked["peaks"].items():
                print(f"  {channel}: {peak:.4g}")
        return 0

    def progress(fraction: float, t_s: float) -> None:
        if args.progress:
            print_json({"progress": round(fraction, 4), "t_s": round(t_s, 3), "duration_s": plan.duration_s})

    set_scheduling(args.sched)
    if args.session_key is None:
        print(
            f"rig controller: session key 0x{codec.key:04X} (reset an e-stop with "
            f"rig estop --reset --ack --key 0x{codec.key:04X})",
            file=sys.stderr,
        )
    stop = StopFlag()
    bus = _open_bus(args)
    try:
        _touch(args.ready_file)
        nodes = tuple(n for n in (args.wait_for or "").split(",") if n)
        missing = wait_for_nodes(bus, codec, nodes, timeout_s=args.wait_timeout, should_stop=stop)
        if missing:
            raise BusError(
                f"no heartbeat from {', '.join(missing)} within {args.wait_timeout:g} s on the bus"
            )
        result = Streamer(bus, codec, plan, traj, progress=progress).run(stop)
    finally:
        bus.shutdown()
    if args.json:
        print_json(result.to_json())
    else:
        state = "completed" if result.completed else "stopped early"
        sent = f"{result.samples_sent}/{result.total_samples}"
        print(f"rig controller: plan {plan.name} {state}: {sent} samples")
    if not result.completed:
        print(
            f"rig controller: plan {plan.name} stopped early: {result.reason} "
            f"({result.samples_sent}/{result.total_samples} samples)",
            file=sys.stderr,
        )
    return result.exit_code


# ---- rig logger ------------------------------------------------------------------------------


def _cmd_logger(args: argparse.Namespace) -> int:
    from rig.can.codec import DEFAULT_DBC
    from rig.daq.logger import SessionRecorder, run_logger
    from rig.daq.writer import session_attachments, session_metadata

    codec = _codec(args)
    dbc_paths = [Path(p) for p in (args.dbc or [DEFAULT_DBC])]
    car_name = plan_name = ""
    if args.car:
        from rig.model import load_car

        car_name = load_car(args.car).name
    if args.plan:
        plan_name = Path(args.plan).stem
    metadata = session_metadata(
        car_name=car_name,
        plan_name=plan_name,
        dbc_name=",".join(p.name for p in dbc_paths),
        physics_dt_s=args.physics_dt_s,
        source=args.source,
    )
    attachments = session_attachments(car=args.car, plan=args.plan, dbc=dbc_paths)
    live = _start_live(args, codec, "logger") if args.live else None
    if live is not None and args.progress_stdin:
        from rig.daq.live import follow_progress

        follow_progress(sys.stdin, live)
    stop = StopFlag()
    bus = _open_bus(args)
    try:
        with SessionRecorder(
            args.output,
            codec=codec,
            metadata=metadata,
            attachments=attachments,
            flush_interval_s=args.flush_interval_s,
            live=live,
        ) as recorder:
            _touch(args.ready_file)
            stats = run_logger(bus, recorder, should_stop=stop, duration_s=args.duration)
    finally:
        bus.shutdown()
        if live is not None:
            live.close()
    for line in stats.wrong_length.lines():
        print(f"rig logger: warning: {line}", file=sys.stderr)
    if args.json:
        totals = {**stats.totals.to_json(), "wrong_length": stats.wrong_length.to_json()}
        print_json({"output": str(args.output), **totals})
    else:
        t = stats.totals
        print(
            f"rig logger: wrote {args.output}: {t.frames} frames, lost {t.lost}, corrupt {t.corrupt}, "
            f"unknown {t.unknown}"
        )
    return 0


# ---- rig session -----------------------------------------------------------------------------


def _positive_seconds(text: str) -> float:
    """argparse type: a finite number of seconds above zero."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected seconds above 0, got {text!r}")
    return value


def _cmd_session(args: argparse.Namespace) -> int:
    from rig.session import SessionOptions, run_session

    bus_args = None
    if any(v is not None for v in (args.interface, args.channel, args.bus_config, args.token_file)):
        bus_args = []
        for flag, value in (
            ("-i", args.interface),
            ("-c", args.channel),
            ("--bus-config", args.bus_config),
            ("--bus-context", args.bus_context),
            ("--bus-token-file", args.token_file),
        ):
            if value is not None:
                bus_args += [flag, str(value)]
    timing = [*(["-b", str(args.bitrate)] if args.bitrate else []), *(["--fd"] if args.fd else [])]
    timing += ["--data-bitrate", str(args.data_bitrate)] if args.data_bitrate else []
    options = SessionOptions(
        plan=args.plan,
        car=args.car,
        outdir=Path(args.output),
        rig=args.rig,
        bus_args=bus_args,
        bus_timing=tuple(timing),
        rate_hz=args.rate_hz,
        dbc=args.dbc,
        strict=args.strict,
        dump=args.dump,
        analysis=not args.no_analysis,
        ready_timeout_s=args.ready_timeout,
        live_port=args.live_port if args.live else None,
    )
    bar = ProgressBar(sys.stderr)
    result = run_session(options, progress=bar.update, log=lambda line: bar.message(line))
    bar.close()
    if args.json:
        print_json(result.summary.to_json())
    else:
        print(session_report(result.summary, Path(args.output)))
    for problem in result.problems:
        print(f"rig session: {problem}", file=sys.stderr)
    return result.exit_code


def _fmt(value: float | None, width: int, spec: str) -> str:
    """``value`` right-aligned in ``width`` by ``spec``, or a dash where there is no value (None, NaN)."""
    return f"{value:>{width}{spec}}" if value is not None and math.isfinite(value) else f"{'-':>{width}}"


def command_path_report(car: DaemonSummary) -> str:
    """One line: the command-path frames the car rejected, by cause, and the flood of unknown ids."""
    r = car.rejections
    return (
        f"car rejected {r.total} command-path frames (bad crc {r.bad_crc}, foreign {r.foreign}, "
        f"repeated {r.repeated}, out of order {r.out_of_order}, stale {r.stale}, refused controls "
        f"{r.refused_control}); unknown ids {r.unknown_frames} frames, peak {car.unknown_per_s_max}/s"
    )


def session_report(summary: SessionSummary, outdir: Path) -> str:
    """A few lines for the engineer at the rig: what ran, what was lost, the FRF peaks and modes."""
    from rig.can.codec import FrameTotals
    from rig.session import Failure

    logger = summary.logger if isinstance(summary.logger, FrameTotals) else None
    frames = f"frames {logger.frames}, lost {logger.lost}, corrupt {logger.corrupt}" if logger else "frames ?"
    pacing = summary.car_summary.pacing if summary.car_summary else None
    lines = [
        f"session {summary.plan} on {summary.car}: {summary.duration_s:.1f} s of plan "
        f"in {summary.wall_s:.1f} s wall",
        f"{frames}; "
        f"car step lateness p50 {(pacing.p50_s if pacing else 0) * 1e3:.2f} ms, "
        f"p99 {(pacing.p99_s if pacing else 0) * 1e3:.2f} ms, overruns {pacing.overruns if pacing else 0}",
    ]
    if isinstance(summary.logger, Failure):
        lines.append(f"logger statistics unavailable: {summary.logger.error}")
    if summary.car_summary is not None:
        lines.append(command_path_report(summary.car_summary))
    frfs = summary.frfs
    if frfs:
        lines.append(f"{'FRF':<16}{'peak':>10}  {'unit':<12}{'at Hz':>7}{'gap dB':>8}")
        for name in ("heave", "pitch", "roll", "cp_load_fl", "cp_load_rl"):
            if name in frfs:
                frf = frfs[name]
                lines.append(
                    f"{name:<16}{_fmt(frf.peak_magnitude, 10, '.3g')}  {frf.unit:<12}"
                    f"{_fmt(frf.peak_f_hz, 7, '.2f')}{_fmt(frf.gap_db, 8, '.2f')}"
                    + ("" if frf.coherent else "  no coherent content")
                )
    if isinstance(summary.analysis, Failure):
        lines.append(f"analysis failed: {summary.analysis.error}")
    elif summary.analysis is not None:
        lines.append(f"report: {outdir / 'analysis' / 'report.md'} and report.html")
    lines.append(f"session file: {summary.mcap}; summary: {outdir / 'summary.json'}")
    return "\n".join(lines)


class ProgressBar:
    """tqdm's bar over a run's seconds on a terminal ``stream``; where the stream is not a terminal (a
    log, a pipe) one line per 10 % instead, ``<prefix>: 30 % (t = 3.00 / 10.00 s)``. :meth:`message`
    prints a line above the bar (``tqdm.write``)."""

    def __init__(self, stream: Any, prefix: str = "rig session") -> None:
        from tqdm import tqdm

        self._tqdm = tqdm
        self.stream, self.prefix = stream, prefix
        self.tty = stream.isatty()
        self._bar: Any = None
        self._decile = -1

    def update(self, fraction: float, t_s: float, duration_s: float) -> None:
        if not self.tty:
            decile = int(fraction * 10 + 1e-9)
            if decile > self._decile:
                self._decile = decile
                self.message(f"{10 * decile} % (t = {t_s:.2f} / {duration_s:.2f} s)")
            return
        if self._bar is None:
            self._bar = self._tqdm(
                total=round(duration_s, 2), unit="s", file=self.stream, leave=True,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]",
            )  # fmt: skip
        self._bar.update(round(min(max(t_s, 0.0), duration_s), 2) - self._bar.n)

    def message(self, line: str) -> None:
        self._tqdm.write(f"{self.prefix}: {line}", file=self.stream)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


# ---- rig monitor / estop ---------------------------------------------------------------------


def _cmd_monitor(args: argparse.Namespace) -> int:
    from rig.daq.logger import BusMonitor
    from rig.daq.writer import raw_frame_json

    codec = _codec(args)
    live = _start_live(args, codec, "monitor") if args.foxglove else None
    stop = StopFlag()
    bus = _open_bus(args)
    monitor = BusMonitor(codec)
    if args.once:
        args.duration = args.duration or 1.0
    try:
        start = time.monotonic()
        next_print = start + args.interval
        while not stop():
            msg = bus.recv(timeout=0.05)
            if msg is not None:
                rx_ns = time.time_ns()
                result = monitor.add(msg, rx_ns / 1e9)
                if live is not None:
                    raw = raw_frame_json(msg.arbitration_id, bytes(msg.data), extended=msg.is_extended_id,
                                         fd=msg.is_fd)
                    live.publish(rx_ns, raw=raw, result=result)
            now = time.monotonic()
            if args.duration is not None and now - start >= args.duration:
                break
            if args.duration is None and now >= next_print:
                print(monitor.table(), flush=True)
                next_print += args.interval
    finally:
        bus.shutdown()
        if live is not None:
            live.close()
    if args.json:
        print_json(monitor.snapshot())
    else:
        print(monitor.table(), flush=True)
    return 0


def _cmd_estop(args: argparse.Namespace) -> int:
    """Three ``RigControl`` frames, 20 ms apart. With the rig's own DBC (no ``--dbc``) the frames are
    packed without cantools (:mod:`rig.can.control`), so the first leaves as soon as the bus is open.
    Anyone may e-stop; a reset is obeyed only with the master's ``--key`` and ``--ack``."""
    import can

    from rig.core.protocol import ACK_CODE, Command

    command = Command.RESET if args.reset else Command.ESTOP
    key = args.key or 0
    ack = ACK_CODE if args.ack else 0
    if args.dbc is None:
        from rig.can.control import CONTROL_ID, control_payload

        payloads = [control_payload(command, counter=k, key=key, ack=ack) for k in range(3)]
        frames = [can.Message(arbitration_id=CONTROL_ID, is_extended_id=False, data=p) for p in payloads]
    else:
        codec = _codec(args)
        codec.key = key
        values = {"Command": int(command), "Mode": 0, "TestId": 0, "Ack": ack}
        frames = [codec.encode("RigControl", values) for _ in range(3)]
    bus = _open_bus(args)
    try:
        for k, frame in enumerate(frames):
            if k:
                time.sleep(0.02)
            bus.send(frame)
    finally:
        bus.shutdown()
    if args.json:
        print_json({"sent": command.name.lower(), "frames": len(frames), "key": key, "ack": bool(ack)})
    else:
        print(f"rig estop: sent RigControl {command.name.lower()} ({len(frames)} frames)")
    if args.reset and not (args.key and args.ack):
        print("rig estop: the car refuses a reset without the master's --key and --ack", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("car", help="run the real-time car daemon (ride model on the rig's actuators)")
    p.add_argument("car", help="car YAML (configs/cars/...)")
    p.add_argument("--rig", default=None, help="rig file: actuators, safety timing, sensor imperfections")
    p.add_argument("--rate-hz", type=finite, default=1000.0, help="physics rate (default 1000)")
    p.add_argument("--kind", default="full7", help="model kind (default full7)")
    p.add_argument(
        "--sched",
        choices=("auto", "fifo", "nice", "none"),
        default="auto",
        help="scheduling: auto tries SCHED_FIFO, then nice -5, then leaves it (default auto)",
    )
    p.add_argument("--duration", type=finite, default=None, help="stop after this many seconds")
    p.add_argument("--summary", default=None, help="also write the exit summary JSON here")
    p.add_argument("--dump", default=None, help="write every step's model inputs and outputs (.npz) at exit")
    add_json_flag(p, "the exit summary")
    p.add_argument(
        "--session-key",
        type=session_key,
        default=None,
        help="obey only the controller with this key (default: the first to start)",
    )
    _dbc_args(p)
    add_bus_arguments(p)
    p.set_defaults(func=_cmd_car)

    p = subparsers.add_parser("controller", help="stream a test plan to the car (rig controller)")
    p.add_argument("plan", help="test plan YAML (configs/tests/...)")
    p.add_argument("--car", default=None, help="car YAML (geometry for road delays and aero moments)")
    p.add_argument("--rig", default=None, help="rig file (actuator limits)")
    p.add_argument("--rate-hz", type=finite, default=None, help="command rate (default: the DBC cycle)")
    p.add_argument("--check", action="store_true", help="validate and limit-check only; print peaks")
    p.add_argument(
        "--sched",
        choices=("auto", "fifo", "nice", "none"),
        default="auto",
        help="scheduling of the paced stream, as for rig car (default auto)",
    )
    p.add_argument("--progress", action="store_true", help="print JSON progress lines on stdout")
    add_json_flag(p, "the result (or with --check the checked plan)")
    p.add_argument(
        "--wait-for",
        default="",
        metavar="NODES",
        help="start only after heartbeats from these nodes, e.g. car,logger",
    )
    p.add_argument("--wait-timeout", type=finite, default=60.0, help="seconds to wait for --wait-for")
    p.add_argument(
        "--session-key", type=session_key, default=None, help="the key to command under (default: random)"
    )
    _dbc_args(p)
    add_bus_arguments(p)
    p.set_defaults(func=_cmd_controller)

    p = subparsers.add_parser("logger", help="record every bus frame to an MCAP session file")
    p.add_argument("-o", "--output", required=True, help="session file (.mcap)")
    p.add_argument("--car", default=None, help="car YAML to attach (nominal part only)")
    p.add_argument("--plan", default=None, help="test plan YAML to attach")
    p.add_argument("--physics-dt-s", type=finite, default=1e-3, help="the car's physics step (metadata)")
    p.add_argument("--source", default="rig logger", help="metadata 'source'")
    p.add_argument("--duration", type=finite, default=None, help="stop after this many seconds")
    p.add_argument("--flush-interval-s", type=finite, default=0.5, help="close a chunk at least this often")
    p.add_argument("--live", action="store_true",
                   help="also serve every frame live over the Foxglove WebSocket protocol (needs rig[live])")
    _live_port_arg(p, "--live")
    p.add_argument("--progress-stdin", action="store_true", help=argparse.SUPPRESS)
    add_json_flag(p, "the frame totals")
    _dbc_args(p)
    add_bus_arguments(p)
    p.set_defaults(func=_cmd_logger)

    p = subparsers.add_parser(
        "session", help="run a plan end to end: bridge, car, logger, controller, analysis"
    )
    p.add_argument("plan", help="test plan YAML")
    p.add_argument("--car", required=True, help="car YAML")
    p.add_argument("-o", "--output", required=True, help="output directory")
    p.add_argument("--rig", default=None, help="rig file")
    p.add_argument("--rate-hz", type=finite, default=1000.0, help="physics rate (default 1000)")
    p.add_argument("--dump", action="store_true", help="car writes its model inputs/outputs (car_steps.npz)")
    p.add_argument("--no-analysis", action="store_true", help="skip the FRF processing")
    p.add_argument("--json", action="store_true", help="print the whole session summary as one JSON object")
    p.add_argument("--ready-timeout", type=_positive_seconds, default=None, metavar="S",
                   help="seconds each process may take to start (default 60, times the load per core "
                        "when the machine is busy)")
    p.add_argument("--live", action="store_true",
                   help="live view: serve the bus and the controller's progress over the Foxglove WebSocket "
                        "protocol on 127.0.0.1 while the test runs (needs rig[live])")
    _live_port_arg(p, "--live")
    add_dbc_arguments(p, help="DBC file(s)")
    g = p.add_argument_group("CAN bus (default: a private loopback bridge on a free 127.0.0.1 port)")
    g.add_argument("-i", "--interface", default=None, help="use this python-can interface instead")
    g.add_argument("-c", "--channel", default=None, help="channel, e.g. vcan0 or ws://127.0.0.1:54701/")
    g.add_argument("-b", "--bitrate", type=int, default=None, metavar="BITRATE", help="CAN bit rate")
    g.add_argument("--fd", action="store_true", help="activate CAN FD")
    g.add_argument("--data-bitrate", type=int, default=None, metavar="DATA_BITRATE",
                   help="bit rate of the CAN FD data phase")
    g.add_argument("--bus-config", default=None, help="python-can configuration file")
    g.add_argument("--bus-context", default=None, help="section of --bus-config")
    g.add_argument("--bus-token-file", dest="token_file", default=None, metavar="FILE",
                   help="token file of the bridge at -c (default ws://127.0.0.1:54701/), from "
                        "`rig bus serve --token-file`")
    p.set_defaults(func=_cmd_session)

    p = subparsers.add_parser("monitor", help="live view of the bus: frames/s, latest values, faults")
    p.add_argument("--duration", type=finite, default=None, help="collect this long, print once, exit")
    p.add_argument("--once", action="store_true", help="collect 1 s (or --duration), print once, exit")
    p.add_argument("--interval", type=finite, default=1.0, help="refresh period (s) when running live")
    p.add_argument("--json", action="store_true", help="print one JSON object at exit")
    p.add_argument("--foxglove", action="store_true",
                   help="also serve the bus live over the Foxglove WebSocket protocol (needs rig[live])")
    _live_port_arg(p, "--foxglove")
    _dbc_args(p)
    add_bus_arguments(p)
    p.set_defaults(func=_cmd_monitor)

    p = subparsers.add_parser("estop", help="send a RigControl e-stop (or --reset) on the bus")
    p.add_argument(
        "--reset", action="store_true", help="send reset instead (clears a latched e-stop; --key, --ack)"
    )
    p.add_argument("--key", type=session_key, default=None, help="the command master's key (for --reset)")
    p.add_argument("--ack", action="store_true", help="acknowledge the reset deliberately")
    add_json_flag(p, "what was sent")
    _dbc_args(p)
    add_bus_arguments(p)
    p.set_defaults(func=_cmd_estop)
