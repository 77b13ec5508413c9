"""LabVIEW Measurement files (``.lvm``), read with lvm-read.

The layout (NI tutorial 4139, "The LabVIEW Measurement File Format"): a file header (``LabVIEW
Measurement``, ``Writer_Version``, ``Separator``, ``Multi_Headings``, ``X_Columns``, ``Time_Pref``,
``Date``, ``Time``, ``***End_of_Header***``), then one or more segments, each with its own header
(``Channels``, ``Samples``, ``Date``, ``Time``, ``Y_Unit_Label``, ``X_Dimension``, ``X0``, ``Delta_X``,
``***End_of_Header***``) and a data table whose first row names the columns (``X_Value``, the channels,
an optional ``Comment``). Channel names and units come from the segment header; the sample times from
the X column (``X_Columns One``) or from ``X0 + n Delta_X`` (``X_Columns No``); the absolute start from the
first segment's ``Date`` and ``Time``, taken as UTC (LabVIEW writes local time without a zone).
Segments with the same channels are joined in order. ``X_Columns Multi`` (one X column per channel) is
refused with a message.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import numpy as np

from rig.errors import SessionReadError
from rig.io.formats import ImportFormat, SourceChannel, SourceLog
from rig.io.frames import Warnings

_DATE_FORMATS = ("%Y/%m/%d %H:%M:%S", "%Y-%m-%d %H:%M:%S")


def _start_ns(date: str, time: str) -> int | None:
    """``Date`` ``2026/12/17`` and ``Time`` ``12:00:00.123456789...`` -> Unix ns (UTC), None if unreadable."""
    date, time = date.strip(), time.strip()
    whole, _, frac = time.partition(".")
    text = f"{date} {whole}"
    for fmt in _DATE_FORMATS:
        try:
            seconds = int(datetime.strptime(text, fmt).replace(tzinfo=UTC).timestamp())
        except ValueError:
            continue
        frac_ns = int((frac + "000000000")[:9]) if frac.isdigit() else 0
        return seconds * 10**9 + frac_ns
    return None


def _per_channel(segment: dict[str, Any], key: str, n: int) -> list[Any]:
    values = segment.get(key, [])
    if not isinstance(values, list):
        values = [values]
    return [values[i] if i < len(values) else None for i in range(n)]


class LvmFormat(ImportFormat):
    """LabVIEW ``.lvm`` text files (module docstring)."""

    name = "lvm"
    suffixes = (".lvm",)
    description = "LabVIEW Measurement file (lvm-read): names, units, rate and start from its headers"

    def _read(self) -> SourceLog:
        import lvm_read  # only when an .lvm is read

        try:
            lvm = lvm_read.read(str(self.path), read_from_pickle=False, dump_file=False)
        except (ValueError, KeyError, SyntaxError) as err:
            raise SessionReadError(f"{self.path}: not a readable LabVIEW .lvm file: {err}") from err
        x_columns = str(lvm.get("X_Columns", "One")).strip()
        if x_columns == "Multi":
            raise SessionReadError(
                f"{self.path}: X_Columns Multi (one X column per channel) is not supported; "
                f"save the file with one X column"
            )
        header = {k: str(v) for k, v in lvm.items() if isinstance(k, str) and not isinstance(v, dict)}
        segments = [lvm[k] for k in sorted(k for k in lvm if isinstance(k, int))]
        warnings = Warnings()
        names: list[str] | None = None
        units: list[str] = []
        times: list[np.ndarray] = []
        columns: list[np.ndarray] = []
        t_zero_ns = None
        for number, seg in enumerate(segments):
            if len(seg.get("data", [])) == 0:
                continue
            seg_names = [str(n) for n in seg["Channel names"]]
            width = len(seg_names)
            rows = [list(row)[:width] for row in seg["data"]]
            data = np.array([row + [np.nan] * (width - len(row)) for row in rows], dtype=float)
            if x_columns == "One":
                x, seg_names, data = data[:, 0], seg_names[1:], data[:, 1:]
            else:
                x0 = _per_channel(seg, "X0", 1)[0] or 0.0
                dx = _per_channel(seg, "Delta_X", 1)[0]
                if not dx:
                    raise SessionReadError(f"{self.path}: segment {number}: no X column and no Delta_X")
                x = float(x0) + float(dx) * np.arange(data.shape[0])
            if seg_names[-1:] == ["Comment"]:
                seg_names, data = seg_names[:-1], data[:, :-1]
            if names is None:
                names = seg_names
                units = [str(u or "") for u in _per_channel(seg, "Y_Unit_Label", len(names))]
                dates = _per_channel(seg, "Date", 1)[0] or header.get("Date", "")
                clock = _per_channel(seg, "Time", 1)[0] or header.get("Time", "")
                t_zero_ns = _start_ns(str(dates), str(clock))
                self._check_rate(seg, x, warnings)
            elif seg_names != names:
                warnings.add("segment", f"{self.path}: segment {number} has other channels; skipped")
                continue
            times.append(x)
            columns.append(data[:, : len(names)])
        if names is None:
            raise SessionReadError(f"{self.path}: no data segment in the .lvm file")
        t = np.concatenate(times)
        values = np.concatenate(columns)
        t_s = t - t[0]
        if np.any(np.diff(t_s) < 0):
            raise SessionReadError(f"{self.path}: the X column goes backwards")
        channels = {}
        for i, (name, unit) in enumerate(zip(names, units, strict=True)):
            keep = np.isfinite(values[:, i])
            channels[name] = SourceChannel(name=name, unit=unit, t_s=t_s[keep], values=values[keep, i])
        return SourceLog(
            path=str(self.path),
            format=self.name,
            channels=channels,
            t_zero_ns=t_zero_ns,
            header=header,
            warnings=warnings,
        )

    def _check_rate(self, seg: dict[str, Any], x: np.ndarray, warnings: Warnings) -> None:
        """Warn when the header's ``Delta_X`` disagrees with the X column by more than 1 %."""
        dx = _per_channel(seg, "Delta_X", 1)[0]
        if dx and x.size > 2:
            measured = float(np.median(np.diff(x)))
            if abs(measured / float(dx) - 1.0) > 0.01:
                warnings.add(
                    "rate",
                    f"{self.path}: header Delta_X {float(dx):g} s, X column spacing {measured:.4g} s; "
                    f"using the X column",
                )
