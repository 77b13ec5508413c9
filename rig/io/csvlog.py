"""Time-history CSV logs: plain CSV and the MoTeC i2 CSV export.

Plain CSV: a header row of channel names, an optional units row (any cell that is not a number makes
the second row a units row), then one row per sample; the time column (``--map`` ``time_column``, else
the column called ``time``/``t``/``time_s``) in seconds.

MoTeC i2 CSV export: a header block of ``"Key","Value"`` rows (Format, Venue, Vehicle, Driver, Device,
Comment, Log Date, Log Time, Sample Rate, Duration, ...; some rows carry a second pair in columns 5-6),
blank lines, the channel-name row (starting with ``Time``), the units row, blank lines, the data. The
``Log Date`` (dd/mm/yyyy) and ``Log Time`` give the absolute start, taken as UTC (i2 does not say).

Rows that cannot be used (wrong number of cells, a cell that is not a number) are skipped with a warning
naming the line; a truncated last line (no newline at the end) likewise. Time going backwards is fatal.
Empty cells are missing samples of that channel only.
"""

from __future__ import annotations

import csv
import io
from datetime import UTC, datetime

import numpy as np

from rig.errors import ConfigError, SessionReadError
from rig.io.formats import ImportFormat, SourceChannel, SourceLog
from rig.io.frames import Warnings

TIME_NAMES = ("time", "t", "time_s", "time[s]", "time(s)")
MOTEC_DATE_FORMATS = ("%d/%m/%Y %H:%M:%S", "%d/%m/%Y %I:%M:%S %p", "%Y-%m-%d %H:%M:%S", "%m/%d/%Y %H:%M:%S")


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _rows(path: str) -> tuple[list[tuple[int, list[str]]], bool]:
    """(line number, cells) of every non-blank row, and whether the file ends with a newline."""
    try:
        with open(path, encoding="utf-8-sig", errors="replace", newline="") as fh:
            text = fh.read()
    except OSError as err:
        raise SessionReadError(f"{path}: cannot read log: {err.strerror}") from err
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        cells = next(csv.reader(io.StringIO(line)))
        if any(c.strip() for c in cells):
            out.append((number, [c.strip() for c in cells]))
    return out, text.endswith(("\n", "\r"))


def read_table(
    path: str,
    rows: list[tuple[int, list[str]]],
    *,
    names: list[str],
    units: list[str],
    time_column: str | None,
    ends_with_newline: bool,
    warnings: Warnings,
    fmt: str,
) -> dict[str, SourceChannel]:
    """Data rows -> channels (module docstring rules)."""
    if time_column is not None:
        if time_column not in names:
            raise ConfigError(f"{path}: time column {time_column!r} not found; columns: {', '.join(names)}")
        t_col = names.index(time_column)
    else:
        found = [i for i, n in enumerate(names) if n.strip().lower().replace(" ", "") in TIME_NAMES]
        if not found:
            raise ConfigError(
                f"{path}: no time column (one of {', '.join(TIME_NAMES)}); name it with "
                f"'time_column' in the MAP file; columns: {', '.join(names)}"
            )
        t_col = found[0]
    width = len(names)
    table: list[list[float]] = []
    last_t, last_line = None, 0
    final_line = rows[-1][0] if rows else 0
    for number, cells in rows:
        truncated_row = number == final_line and not ends_with_newline
        if len(cells) != width:
            if truncated_row:
                warnings.add(
                    "truncated",
                    f"{path}:{number}: truncated last line ({len(cells)} of {width} cells) ignored",
                )
            else:
                warnings.add(
                    "bad row", f"{path}:{number}: {len(cells)} cells, header has {width}; row skipped"
                )
            continue
        row = []
        bad = None
        for name, cell in zip(names, cells, strict=True):
            value = np.nan if cell == "" else _number(cell)
            if value is None:
                bad = f"column {name!r}: {cell!r} is not a number"
                break
            row.append(value)
        if bad is not None:
            action = "truncated last line ignored" if truncated_row else "row skipped"
            warnings.add("truncated" if truncated_row else "bad row", f"{path}:{number}: {bad}; {action}")
            continue
        t = row[t_col]
        if not np.isfinite(t):
            warnings.add("bad row", f"{path}:{number}: no time value; row skipped")
            continue
        if last_t is not None and t < last_t:
            raise SessionReadError(
                f"{path}:{number}: time goes backwards: {t:g} s after {last_t:g} s on line {last_line}"
            )
        last_t, last_line = t, number
        table.append(row)
    if not table:
        raise SessionReadError(f"{path}: no data rows ({fmt})")
    data = np.asarray(table, dtype=float).T
    t_s = data[t_col]
    channels = {}
    for i, name in enumerate(names):
        if i == t_col:
            continue
        ok = np.isfinite(data[i])
        channels[name] = SourceChannel(name, units[i] if i < len(units) else "", t_s[ok], data[i][ok])
    return channels


class PlainCsvFormat(ImportFormat):
    """A time column in s and one column per channel, optional units row."""

    name = "csv"
    suffixes = (".csv", ".txt")
    description = "plain time-history CSV (time column in s, optional units row)"

    def _read(self) -> SourceLog:
        rows, newline = _rows(str(self.path))
        if not rows:
            raise SessionReadError(f"{self.path}: empty CSV file")
        names = rows[0][1]
        units = [""] * len(names)
        body = rows[1:]
        if body and any(c and _number(c) is None for c in body[0][1]):
            units = body[0][1]
            body = body[1:]
        warnings = Warnings()
        channels = read_table(
            str(self.path),
            body,
            names=names,
            units=units,
            time_column=self.time_column,
            ends_with_newline=newline,
            warnings=warnings,
            fmt=self.name,
        )
        return SourceLog(path=str(self.path), format=self.name, channels=channels, warnings=warnings)


class MotecCsvFormat(ImportFormat):
    """MoTeC i2 "Export to CSV" files."""

    name = "motec"
    suffixes = (".csv",)
    description = "MoTeC i2 CSV export (header block, names, units, data)"

    @classmethod
    def sniff(cls, head: str) -> bool:
        first = head.lstrip().split("\n", 1)[0]
        return (
            first.replace('"', "").split(",", 1)[0].strip().lower() == "format" and "motec" in first.lower()
        )

    def _read(self) -> SourceLog:
        rows, newline = _rows(str(self.path))
        header: dict[str, str] = {}
        names_at = None
        for i, (_line, cells) in enumerate(rows):
            if cells[0].lower() == "time" and len(cells) > 2:
                names_at = i
                break
            for k in range(0, len(cells) - 1, 4):
                if cells[k]:
                    header[cells[k]] = cells[k + 1]
        if names_at is None or names_at + 1 >= len(rows):
            raise SessionReadError(
                f"{self.path}: MoTeC CSV without a channel-name row starting with 'Time' and a units row"
            )
        names = rows[names_at][1]
        units = rows[names_at + 1][1]
        warnings = Warnings()
        channels = read_table(
            str(self.path),
            rows[names_at + 2 :],
            names=names,
            units=units,
            time_column=self.time_column or names[0],
            ends_with_newline=newline,
            warnings=warnings,
            fmt=self.name,
        )
        rate = _number(header.get("Sample Rate", ""))
        any_channel = next(iter(channels.values()), None)
        if rate and any_channel is not None and any_channel.t_s.size > 2:
            measured = 1.0 / float(np.median(np.diff(any_channel.t_s)))
            if abs(measured / rate - 1.0) > 0.01:
                warnings.add(
                    "rate",
                    f"{self.path}: header Sample Rate {rate:g} Hz, time column spacing gives "
                    f"{measured:.4g} Hz; using the time column",
                )
        return SourceLog(
            path=str(self.path),
            format=self.name,
            channels=channels,
            header=header,
            t_zero_ns=_motec_start_ns(header),
            warnings=warnings,
        )


def _motec_start_ns(header: dict[str, str]) -> int | None:
    text = f"{header.get('Log Date', '')} {header.get('Log Time', '')}".strip()
    for fmt in MOTEC_DATE_FORMATS:
        try:
            return int(datetime.strptime(text, fmt).replace(tzinfo=UTC).timestamp()) * 10**9
        except ValueError:
            continue
    return None
