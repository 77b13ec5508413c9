"""Import formats: a small base class and a registry keyed by name and suffix (as python-can's log readers).

A format reads one log into a :class:`SourceLog`: named channels, each with its own sample times (s from
the log's time zero) and values in the log's units. :class:`ImportFormat` does the shared work (the file
check, the channel lookup with a useful error); a format implements only :meth:`ImportFormat._read`.
:data:`FORMATS` names the built-in formats with their module, each loaded when first used;
``@FORMATS.register`` adds one. For a suffix claimed by several formats (``.csv``: MoTeC i2 export,
python-can CSV, plain CSV) each candidate's :meth:`ImportFormat.sniff` looks at the first lines, in
registration order.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import can
import numpy as np

from rig.core.registry import Registry
from rig.errors import ConfigError, SessionReadError
from rig.io.frames import Warnings


@dataclass
class SourceChannel:
    """One channel as logged: ``t_s`` (s from the log's time zero, non-decreasing) and ``values``."""

    name: str
    unit: str
    t_s: np.ndarray
    values: np.ndarray


@dataclass
class SourceLog:
    """What a format read: channels by name, the absolute time of t = 0, header fields, warnings.

    ``t_zero_ns``: Unix-epoch ns of t = 0 when the log says (candump, MoTeC Log Date/Time), else None.
    ``frames``: the raw CAN frames of a CAN log (for the session's ``/can/raw``), else empty;
    ``dbc_paths``: the DBC files that decoded them; ``skipped``: frames or lines left out, by cause.
    """

    path: str
    format: str
    channels: dict[str, SourceChannel]
    t_zero_ns: int | None = None
    header: dict[str, str] = field(default_factory=dict)
    warnings: Warnings = field(default_factory=Warnings)
    frames: list[can.Message] = field(default_factory=list)
    dbc_paths: tuple[str, ...] = ()
    aliases: dict[str, str] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)
    ambiguous: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def channel(self, name: str, *, where: str) -> SourceChannel:
        """The channel called ``name``; CAN logs also take frame-id addressing ``0x123.Signal``
        (``aliases``) and a unique bare signal name. A ``Message.Signal`` of a message name the DBC
        defines twice (``ambiguous``) is refused naming the frame-id forms. ConfigError naming ``where``
        (the MAP key) and the available channels otherwise."""
        if name in self.channels:
            return self.channels[name]
        key = self.aliases.get(frame_id_key(name) or name)
        if key is not None:
            return self.channels[key]
        if name in self.ambiguous:
            raise ConfigError(
                f"{where}: channel {name!r} is ambiguous in {self.path}: the DBC defines message "
                f"{name.split('.', 1)[0]!r} more than once; write one of {list(self.ambiguous[name])}"
            )
        matches = [c for key, c in self.channels.items() if key.rsplit(".", 1)[-1] == name]
        if len(matches) == 1:
            return matches[0]
        if len(matches) > 1:
            raise ConfigError(
                f"{where}: channel {name!r} is ambiguous in {self.path}: "
                f"{sorted(c.name for c in matches)}; write Message.Signal"
            )
        shown = sorted(self.channels)
        listing = ", ".join(shown[:40]) + (f", ... ({len(shown)} in all)" if len(shown) > 40 else "")
        raise ConfigError(
            f"{where}: mapped channel {name!r} not in {self.path}; channels: {listing or 'none'}"
        )


def frame_id_key(name: str) -> str | None:
    """``0x0123.Sig`` / ``0x123.Sig`` -> the canonical ``0x123.Sig`` (three hex digits at least, upper
    case); None when ``name`` is not frame-id addressed."""
    head, dot, signal = name.partition(".")
    if not dot or not signal or head[:2].lower() != "0x":
        return None
    try:
        frame_id = int(head[2:], 16)
    except ValueError:
        return None
    return f"0x{frame_id:03X}.{signal}"


LARGE_LOG_BYTES = 20_000_000
"""Logs of at least this size get a progress bar while read (``progress``)."""


class ImportFormat(ABC):
    """Base of the import formats. Subclasses set ``name``, ``suffixes``, ``description`` (and
    ``needs_dbc``), implement :meth:`_read` and are named in :data:`FORMATS`; :meth:`sniff` refines a
    shared suffix. ``progress`` is true for a large log whose reader asked for a bar."""

    name: ClassVar[str]
    suffixes: ClassVar[tuple[str, ...]]
    description: ClassVar[str]
    needs_dbc: ClassVar[bool] = False

    def __init__(
        self,
        path: str | Path,
        *,
        dbc: str | Path | Sequence[str | Path] | None = None,
        strict: bool = True,
        time_column: str | None = None,
        progress: bool = False,
    ) -> None:
        self.path = Path(path)
        paths = [] if dbc is None else [dbc] if isinstance(dbc, str | Path) else list(dbc)
        self.dbc = tuple(Path(p) for p in paths)
        self.strict = strict
        self.time_column = time_column
        self.progress = progress and self.path.is_file() and self.path.stat().st_size >= LARGE_LOG_BYTES

    @classmethod
    def sniff(cls, head: str) -> bool:
        """True when the first lines ``head`` look like this format (default: any)."""
        return True

    def read(self) -> SourceLog:
        """Read the whole log (SessionReadError for a missing or unreadable file)."""
        if not self.path.is_file():
            raise SessionReadError(f"{self.path}: log file not found")
        if self.needs_dbc and not self.dbc:
            raise ConfigError(f"{self.path}: a {self.name} log needs --dbc CAR.dbc to decode its frames")
        return self._read()

    @abstractmethod
    def _read(self) -> SourceLog:
        """Format-specific reading."""


FORMATS: Registry[type[ImportFormat]] = Registry("import format", plural="formats")
"""Import formats by name; the built-ins load lazily. Registration order is the sniffing order for shared
suffixes."""
FORMATS.add_lazy("candump", "rig.io.canlog", "CandumpFormat")
FORMATS.add_lazy("motec", "rig.io.csvlog", "MotecCsvFormat")
FORMATS.add_lazy("python-can", "rig.io.canlog", "PythonCanFormat")
FORMATS.add_lazy("csv", "rig.io.csvlog", "PlainCsvFormat")
FORMATS.add_lazy("lvm", "rig.io.lvm", "LvmFormat")
FORMATS.add_lazy("tdms", "rig.io.tdms", "TdmsFormat")
FORMATS.add_lazy("mdf", "rig.io.mdf", "MdfFormat")


def format_for(path: str | Path, name: str | None = None) -> type[ImportFormat]:
    """The format of ``path``: ``name`` if given, else by suffix, sniffing among formats that share it."""
    if name is not None:
        return FORMATS.get(name)
    path = Path(path)
    suffix = path.suffix.lower()
    candidates = [cls for cls in FORMATS.values() if suffix in cls.suffixes]
    if not candidates:
        known = sorted({s for cls in FORMATS.values() for s in cls.suffixes})
        raise ConfigError(
            f"{path}: no import format for suffix {path.suffix!r}; known: {', '.join(known)} "
            f"(or name one with --format)"
        )
    if len(candidates) == 1:
        return candidates[0]
    try:
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            head = fh.read(4096)
    except OSError as err:
        raise SessionReadError(f"{path}: cannot read log: {err.strerror}") from err
    for cls in candidates:
        if cls.sniff(head):
            return cls
    return candidates[-1]
