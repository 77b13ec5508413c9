"""``rig bus serve|send|dump`` and ``rig busload``: the CAN bridge, one-frame tools, the bus-load budget."""

from __future__ import annotations

import argparse
import math
import sys

from rig.can.busload import DEFAULT_BITRATE, DEFAULT_DATA_BITRATE, DEFAULT_LIMIT_PERCENT
from rig.can.options import DEFAULT_HOST, DEFAULT_PORT, add_bus_arguments, add_dbc_arguments, remote_channel
from rig.cli import finite
from rig.errors import CodecError


def register(subparsers: argparse._SubParsersAction) -> None:
    bus = subparsers.add_parser("bus", help="CAN bus tools: the loopback bridge, send and dump frames")
    sub = bus.add_subparsers(dest="bus_command", metavar="SUBCOMMAND")
    sub.required = True

    p = sub.add_parser("serve", help="run the loopback CAN bridge (python-can-remote's protocol, -i remote)")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT})")
    p.add_argument("--token-file", default=None, metavar="FILE",
                   help="accept only clients presenting the token in FILE (their --bus-token-file); "
                        "FILE is created with a new token (mode 0600) if it does not exist")
    p.set_defaults(func=_serve)

    p = sub.add_parser("send", help="encode one message from SI values and send it")
    p.add_argument("message", help="DBC message name, e.g. RigControl")
    p.add_argument("values", nargs="*", metavar="SIGNAL=VALUE", help="SI values or enum labels")
    add_dbc_arguments(p, help="DBC file(s) (default dbc/rig.dbc)")
    p.add_argument("--json", action="store_true", help="print the frame sent as one JSON object")
    add_bus_arguments(p)
    p.set_defaults(func=_send)

    p = sub.add_parser("dump", help="receive frames, decode them, print one line each (--json: JSON lines)")
    add_dbc_arguments(p, help="DBC file(s) (default dbc/rig.dbc)")
    p.add_argument("--count", type=int, default=0, help="stop after this many frames (0: until Ctrl-C)")
    p.add_argument("--timeout", type=finite, default=0.0, help="stop after this many idle seconds (0: never)")
    p.add_argument("--json", action="store_true", help="one JSON object per frame, and the totals as JSON")
    add_bus_arguments(p)
    p.set_defaults(func=_dump)

    p = subparsers.add_parser("busload", help="worst-case CAN bus load of DBC cycle times")
    p.add_argument("dbc", nargs="+", help="DBC file(s)")
    p.add_argument("--no-strict", dest="strict", action="store_false", help="load the DBC leniently")
    p.add_argument("-b", "--bitrate", type=int, default=DEFAULT_BITRATE,
                   help="nominal bitrate (default 1000000)")
    p.add_argument("--fd", action="store_true", help="a CAN FD bus (FD frames use the data bitrate)")
    p.add_argument("--data-bitrate", type=int, default=None,
                   help=f"CAN FD data-phase bitrate (default {DEFAULT_DATA_BITRATE} with --fd)")
    p.add_argument("--limit", type=finite, default=DEFAULT_LIMIT_PERCENT,
                   help="load budget in percent (default 60)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_busload)


def _serve(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rig.can.bridge import is_loopback, make_server, serve
    from rig.can.remote import read_token, write_token

    token = None
    if args.token_file is not None:
        path = Path(args.token_file)
        token = read_token(path, private=True) if path.exists() else write_token(path)
    if not is_loopback(args.host):
        print(f"rig bus: warning: --host {args.host} lets other machines reach the bus "
              f"(unencrypted{'' if token else ', and no --token-file'})", file=sys.stderr, flush=True)
    server = make_server(args.host, args.port, token=token)
    access = f"token in {args.token_file}" if token else "any local client"
    print(f"rig bus: CAN bridge on {remote_channel(args.port, args.host)} (python-can-remote protocol, "
          f"{access}; Ctrl-C to stop)", file=sys.stderr, flush=True)
    serve(server)
    print("rig bus: bridge stopped", file=sys.stderr, flush=True)
    return 0


def _parse_values(message: str, pairs: list[str]) -> dict[str, float | str]:
    values: dict[str, float | str] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep or not name:
            raise CodecError(f"{message}: expected SIGNAL=VALUE, got {pair!r}")
        try:
            values[name] = float(text)
        except ValueError:
            values[name] = text
    return values


def _send(args: argparse.Namespace) -> int:
    from rig.can.bus import open_bus
    from rig.can.codec import Codec, load_database

    codec = Codec(load_database(args.dbc, strict=args.strict))
    frame = codec.encode(args.message, _parse_values(args.message, args.values))
    if codec.last_saturated:
        print(f"rig bus: saturated to range: {', '.join(codec.last_saturated)}", file=sys.stderr)
    with open_bus(args) as bus:
        bus.send(frame)
    if args.json:
        from rig.cli import print_json

        print_json({"message": args.message, "id": f"0x{frame.arbitration_id:X}", "data": frame.data.hex()})
    else:
        print(f"{frame.arbitration_id:03X}#{frame.data.hex().upper()}")
    return 0


def _dump(args: argparse.Namespace) -> int:
    from rig.can.bus import open_bus
    from rig.can.codec import Codec, FrameStats, load_database
    from rig.core.results import dumps

    codec = Codec(load_database(args.dbc, strict=args.strict))
    stats = FrameStats()
    timeout = args.timeout if args.timeout > 0 else None
    with open_bus(args) as bus:
        try:
            seen = 0
            while not args.count or seen < args.count:
                frame = bus.recv(timeout=timeout if timeout else 0.5)
                if frame is None:
                    if timeout:
                        break
                    continue
                result = codec.decode(frame)
                stats.add(result)
                seen += 1
                if args.json:
                    line = {"t": frame.timestamp, "id": f"0x{frame.arbitration_id:X}", "name": result.name,
                            "status": str(result.status), "gap": result.gap, "values": result.values}
                    print(dumps(line), flush=True)
                else:
                    values = " ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}"
                                      for k, v in (result.values or {}).items())
                    print(f"{frame.timestamp:.6f} {frame.arbitration_id:03X} {result.name or '?'} "
                          f"{result.status} {values}".rstrip(), flush=True)
        except KeyboardInterrupt:
            pass
    if args.json:
        print(dumps({"stats": stats.to_json()}), file=sys.stderr)
    else:
        t = stats.totals
        print(f"rig bus dump: {t.frames} frames, lost {t.lost}, corrupt {t.corrupt}, unknown {t.unknown}",
              file=sys.stderr)
    return 0


def _busload(args: argparse.Namespace) -> int:
    from rig.can.busload import bus_load
    from rig.can.codec import load_database
    from rig.core.results import dumps

    db = load_database(args.dbc, strict=args.strict)
    result = bus_load(db.messages, bitrate=args.bitrate, fd=args.fd, data_bitrate=args.data_bitrate,
                      limit_percent=args.limit)
    if args.json:
        out = result.to_json()
        out["dbc"] = list(args.dbc)
        print(dumps(out, indent=2))
    else:
        print(f"{'message':<20} {'id':>5} {'bytes':>5} {'cycle ms':>8} {'us/frame':>8} {'load %':>7}")
        for m in result.messages:
            print(f"{m.name:<20} {m.frame_id:>5X} {m.length:>5} {m.cycle_time_ms:>8g} "
                  f"{m.time_per_frame_us:>8.1f} {m.load_percent:>7.2f}")
        if result.skipped:
            print(f"skipped (no GenMsgCycleTime): {', '.join(result.skipped)}")
        print(f"total {result.load_percent:.1f} % -- {result.verdict}")
    return 0 if result.fits and math.isfinite(result.load_percent) else 1
