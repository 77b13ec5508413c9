"""Raw CAN logs decoded with the car's own DBC: candump ``.log`` and python-can's other formats.

Every DBC signal becomes a channel ``Message.Signal`` (unit from the DBC; ``0x123.Signal`` for a message
whose name the DBC defines twice; every channel is also reachable as ``0x123.Signal``), sampled at the
times of the frames that carry it: a multiplexed signal only in frames with its multiplexer value
(cantools decodes the mux), so each mux page is its own sample stream. Standard and extended ids are kept
apart, byte order and scaling are the DBC's. Frames with an id the DBC does not define are skipped and
counted in one warning per id; frames of the wrong length are skipped and reported per id and length with
the cause (``0x001 (Msg): 820 frames of 5 bytes; the DBC says 8``, :class:`rig.can.codec.WrongLengths`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator

import can
import cantools
import numpy as np
from tqdm import tqdm

from rig.can.codec import WrongLengths, load_database, record_names
from rig.io.formats import ImportFormat, SourceChannel, SourceLog
from rig.io.frames import LAST_LINE, SKIPPED_KINDS, Warnings, iter_frames


class CanLogFormat(ImportFormat):
    """Shared decoding of a frame log (subclasses choose the suffixes)."""

    needs_dbc = True

    def frames(self, warnings: Warnings) -> Iterator[tuple[str, can.Message]]:
        return iter_frames(self.path, warnings)

    def _read(self) -> SourceLog:
        db = load_database(self.dbc, strict=self.strict)
        by_id = {(m.frame_id, m.is_extended_frame): m for m in db.messages}
        names = Counter(m.name for m in db.messages)
        prefix = {
            (m.frame_id, m.is_extended_frame): name
            for m, name in zip(db.messages, record_names(db.messages), strict=True)
        }
        signal_keys = {k: {s.name: f"{prefix[k]}.{s.name}" for s in m.signals} for k, m in by_id.items()}
        warnings = Warnings()
        times: dict[str, list[float]] = {}
        values: dict[str, list[float]] = {}
        unknown: dict[tuple[int, bool], list] = {}
        wrong = WrongLengths()
        frames: list[can.Message] = []
        skipped = Counter[str]()
        source = tqdm(
            self.frames(warnings),
            desc=f"reading {self.path.name}",
            unit="frame",
            disable=not self.progress,
            leave=False,
        )
        for where, msg in source:
            if msg.is_error_frame or msg.is_remote_frame:
                skipped["error or remote frame"] += 1
                continue
            frames.append(msg)
            ident = (msg.arbitration_id, msg.is_extended_id)
            message = by_id.get(ident)
            if message is None:
                unknown.setdefault(ident, [where, 0])[1] += 1
                continue
            if len(msg.data) != message.length:
                if where.endswith(LAST_LINE):
                    warnings.add(
                        "truncated",
                        f"{where.removesuffix(LAST_LINE)}: truncated last line (no newline) "
                        f"ignored: {len(msg.data)} of {message.length} data bytes",
                    )
                    continue
                wrong.add(msg.arbitration_id, message.name, len(msg.data), message.length)
                continue
            try:
                decoded = message.decode_simple(msg.data, decode_choices=False, scaling=True)
            except (cantools.database.DecodeError, ValueError, KeyError) as err:
                warnings.add("decode", f"{where}: {message.name}: cannot decode ({err}); frame skipped")
                skipped["cannot decode"] += 1
                continue
            keys = signal_keys[ident]
            stamp = msg.timestamp
            for sig, value in decoded.items():
                key = keys[sig]
                if key not in times:
                    times[key], values[key] = [], []
                times[key].append(stamp)
                values[key].append(value)
        for (frame_id, extended), (where, n) in unknown.items():
            kind = "extended" if extended else "standard"
            warnings.add(
                "unknown id",
                f"{where}: id 0x{frame_id:X} ({kind}) not in {', '.join(p.name for p in self.dbc)}; "
                f"{n} frame(s) with this id ignored",
            )
        source.close()
        skipped["unknown id"] += sum(n for _where, n in unknown.values())
        skipped["wrong length"] += wrong.total
        for kind in SKIPPED_KINDS:  # lines and records, counted as warned
            skipped[kind] = warnings.counts.get(kind, 0)
        for line in wrong.lines():
            warnings.add("length", f"{self.path}: {line}; skipped")
        t_zero = frames[0].timestamp if frames else 0.0
        units = {f"{prefix[k]}.{s.name}": s.unit or "" for k, m in by_id.items() for s in m.signals}
        aliases = {
            f"0x{m.frame_id:03X}.{s.name}": f"{prefix[k]}.{s.name}"
            for k, m in by_id.items()
            for s in m.signals
        }
        ambiguous: dict[str, list[str]] = {}
        for m in db.messages:
            if names[m.name] > 1:
                for s in m.signals:
                    ambiguous.setdefault(f"{m.name}.{s.name}", []).append(f"0x{m.frame_id:03X}.{s.name}")
        channels = {
            key: SourceChannel(
                key,
                units.get(key, ""),
                np.asarray(t, dtype=float) - t_zero,
                np.asarray(values[key], dtype=float),
            )
            for key, t in times.items()
        }
        return SourceLog(
            path=str(self.path),
            format=self.name,
            channels=channels,
            t_zero_ns=round(t_zero * 1e9),
            warnings=warnings,
            frames=frames,
            dbc_paths=tuple(str(p) for p in self.dbc),
            aliases=aliases,
            skipped={cause: n for cause, n in sorted(skipped.items()) if n},
            ambiguous={k: tuple(v) for k, v in ambiguous.items()},
        )


class CandumpFormat(CanLogFormat):
    """candump ``-L`` text logs (``(TIME) CHANNEL ID#DATA``), checked line by line."""

    name = "candump"
    suffixes = (".log",)
    description = "candump -L log (can-utils), decoded with --dbc"


class PythonCanFormat(CanLogFormat):
    """Vector ASC/BLF, PEAK TRC, python-can CSV/SQLite/MF4 through ``can.LogReader``."""

    name = "python-can"
    suffixes = (".asc", ".blf", ".trc", ".csv", ".db", ".mf4")
    description = "Vector ASC/BLF, PEAK TRC, python-can CSV (can.LogReader), decoded with --dbc"

    @classmethod
    def sniff(cls, head: str) -> bool:
        """Only ``.csv`` is shared: python-can's CSV starts with its ``timestamp,arbitration_id`` header."""
        return head.lstrip().lower().startswith("timestamp,arbitration_id")
