"""NI TDMS files (``.tdms``), read with npTDMS.

Every channel of every group becomes ``Group.Channel`` (a unique bare channel name also matches, as for
CAN logs). Units from the channel property ``unit_string``; sample times from the waveform properties
``wf_increment`` (s) and ``wf_start_offset`` (npTDMS ``time_track``), else the channel's index; the
absolute start from ``wf_start_time`` (TDMS timestamps are UTC). Channels without waveform properties are
kept only when a ``time_column`` names a channel of their group that holds seconds.
"""

from __future__ import annotations

import numpy as np

from rig.errors import ConfigError, SessionReadError
from rig.io.formats import ImportFormat, SourceChannel, SourceLog
from rig.io.frames import Warnings

TDMS_TAG = b"TDSm"
"""The tag every TDMS segment's lead-in starts with (NI, "TDMS File Format Internal Structure")."""


def _epoch_ns(value: object) -> int | None:
    """A TDMS timestamp property (numpy datetime64, UTC) -> Unix ns."""
    if isinstance(value, np.datetime64):
        return int(value.astype("datetime64[ns]").astype(np.int64))
    return None


class TdmsFormat(ImportFormat):
    """NI ``.tdms`` binary files (module docstring)."""

    name = "tdms"
    suffixes = (".tdms",)
    description = "NI TDMS file (npTDMS): groups, channels, units, rate and start from its properties"

    def _read(self) -> SourceLog:
        from nptdms import TdmsFile  # only when a .tdms is read

        with self.path.open("rb") as fh:
            if fh.read(4) != TDMS_TAG:
                raise SessionReadError(f"{self.path}: not a readable TDMS file (no {TDMS_TAG!r} lead-in)")
        try:
            tdms = TdmsFile.read(str(self.path))
        except (ValueError, KeyError, OSError, EOFError) as err:
            raise SessionReadError(f"{self.path}: not a readable TDMS file: {err}") from err
        warnings = Warnings()
        channels: dict[str, SourceChannel] = {}
        starts: dict[str, int] = {}
        header = {str(k): str(v) for k, v in tdms.properties.items()}
        for group in tdms.groups():
            by_name = {ch.name: ch for ch in group.channels()}
            clock = None
            if self.time_column is not None and self.time_column in by_name:
                clock = np.asarray(by_name[self.time_column][:], dtype=float)
            for ch in group.channels():
                if ch.name == self.time_column:
                    continue
                values = np.asarray(ch[:], dtype=float)
                start = _epoch_ns(ch.properties.get("wf_start_time"))
                if "wf_increment" in ch.properties:
                    t_s = np.asarray(ch.time_track(), dtype=float)
                elif clock is not None and clock.size == values.size:
                    t_s = clock
                else:
                    warnings.add(
                        "no time",
                        f"{self.path}: {group.name}/{ch.name} has no wf_increment and no time_column; "
                        f"skipped",
                    )
                    continue
                key = f"{group.name}.{ch.name}"
                unit = str(ch.properties.get("unit_string", ""))
                channels[key] = SourceChannel(name=key, unit=unit, t_s=t_s, values=values)
                if start is not None:
                    starts[key] = start
        if self.time_column is not None and not any(
            self.time_column in {c.name for c in g.channels()} for g in tdms.groups()
        ):
            raise ConfigError(f"{self.path}: time column {self.time_column!r} not in any TDMS group")
        if not channels:
            raise SessionReadError(f"{self.path}: no channel with sample times in the TDMS file")
        t_zero_ns = min(starts.values()) if starts else None
        for key, start in starts.items():
            channels[key].t_s = channels[key].t_s + (start - t_zero_ns) * 1e-9
        return SourceLog(
            path=str(self.path),
            format=self.name,
            channels=channels,
            t_zero_ns=t_zero_ns,
            header=header,
            warnings=warnings,
        )
