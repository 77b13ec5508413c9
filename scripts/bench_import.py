"""Frames per second of ``rig import`` against python-can's ``LogReader`` + cantools decoding (one process).

The log is ``tests/data/fsae_hammer.log`` repeated back to back (``--repeat`` times, each copy shifted by
the span of the one before plus one frame period) and written by python-can's own writer for each format
(candump ``.log``, Vector ``.blf``). The reference reads it with ``can.LogReader`` and decodes every frame
with ``cantools`` (``Database.decode_message``); rig imports it with ``configs/maps/fsae_daq.yaml``
(:func:`rig.io.session.import_log`, the MCAP session included). Issue 16 asks for >= 50k frames/s.

    .venv/bin/python scripts/bench_import.py --repeat 10

prints one JSON object: per format the frame count (read by each), both rates (frames/s, best of
``--runs``) and ``ratio`` = rig / reference.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
import time
from pathlib import Path

import can
import cantools

from rig.io.session import import_log

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "fsae_hammer.log"
DBC = ROOT / "dbc" / "fsae_daq.dbc"
MAP = ROOT / "configs" / "maps" / "fsae_daq.yaml"
SUFFIXES = (".log", ".blf")


def write_logs(outdir: Path, repeat: int) -> dict[str, Path]:
    """The hammer log ``repeat`` times back to back, one file per suffix."""
    frames = list(can.LogReader(LOG))
    span = frames[-1].timestamp - frames[0].timestamp + 0.002
    paths = {s: outdir / f"bench{s}" for s in SUFFIXES}
    for path in paths.values():
        with can.Logger(str(path)) as writer:
            for r in range(repeat):
                for msg in frames:
                    writer(
                        can.Message(
                            timestamp=msg.timestamp + r * span,
                            arbitration_id=msg.arbitration_id,
                            is_extended_id=msg.is_extended_id,
                            data=msg.data,
                            channel="can0",
                        )
                    )
    return paths


def reference(path: Path, db: cantools.database.can.Database) -> int:
    """LogReader + cantools decode of every frame the DBC defines; the frames read."""
    n = 0
    for msg in can.LogReader(path):
        n += 1
        with contextlib.suppress(KeyError, cantools.database.DecodeError):
            db.decode_message(msg.arbitration_id, msg.data)
    return n


def best_rate(run: object, n: int, runs: int) -> float:
    best = float("inf")
    for _ in range(runs):
        t0 = time.perf_counter()
        run()  # type: ignore[operator]
        best = min(best, time.perf_counter() - t0)
    return n / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10, help="copies of the hammer log (18100 frames each)")
    parser.add_argument("--runs", type=int, default=2, help="runs per measurement (best is kept)")
    args = parser.parse_args()
    db = cantools.database.load_file(DBC)
    out: dict[str, object] = {"repeat": args.repeat, "runs": args.runs}
    with tempfile.TemporaryDirectory() as tmp:
        paths = write_logs(Path(tmp), args.repeat)
        for suffix, path in paths.items():
            n = reference(path, db)
            ref = best_rate(lambda p=path: reference(p, db), n, args.runs)
            session = Path(tmp) / "session.mcap"
            imported = import_log(path, map_path=MAP, output=session, dbc=DBC)
            rig = best_rate(
                lambda p=path, o=session: import_log(p, map_path=MAP, output=o, dbc=DBC),
                n,
                args.runs,
            )
            out[suffix.lstrip(".")] = {
                "frames": n,
                "rig_frames": imported.raw_frames,
                "reference_frames_per_s": round(ref),
                "rig_frames_per_s": round(rig),
                "ratio": round(rig / ref, 3),
            }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
