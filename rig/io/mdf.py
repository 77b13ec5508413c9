"""ASAM MDF files (``.mf4``, ``.mdf``, ``.dat``), read with asammdf.

Every channel except the masters (time) becomes one channel under its MDF name; a name that occurs in
several channel groups is written ``Name.g<group index>`` for the later occurrences and a warning says so.
Units from the channel's unit, sample times from its group's master (s), the absolute start from the
file's ``start_time`` (MDF 4 stores UTC).

asammdf is the optional extra ``rig[mdf]``: python-can imports it (and with it pandas) in every
``import can`` once it is installed, about 0.5-1 s more start-up for each rig process and ``rig estop``.
"""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np

from rig.errors import ConfigError, SessionReadError
from rig.io.formats import ImportFormat, SourceChannel, SourceLog
from rig.io.frames import Warnings


class MdfFormat(ImportFormat):
    """ASAM MDF 3/4 files (module docstring)."""

    name = "mdf"
    suffixes = (".mf4", ".mdf", ".dat")
    description = "ASAM MDF 3/4 (asammdf): channels, units, time base and start from the file"

    def _read(self) -> SourceLog:
        try:
            from asammdf import MDF  # only when an MDF is read
        except ImportError:
            raise ConfigError(
                f"{self.path}: reading ASAM MDF needs asammdf: pip install 'rig[mdf]'"
            ) from None

        warnings = Warnings()
        channels: dict[str, SourceChannel] = {}
        try:
            with MDF(str(self.path)) as mdf:
                start = mdf.start_time
                for sig in mdf.iter_channels(skip_master=True):
                    key = sig.name
                    if key in channels:
                        key = f"{sig.name}.g{sig.group_index}"
                        warnings.add("duplicate", f"{self.path}: channel {sig.name!r} again; kept as {key!r}")
                    unit = sig.unit if isinstance(sig.unit, str) else ""
                    channels[key] = SourceChannel(
                        name=key,
                        unit=unit,
                        t_s=np.asarray(sig.timestamps, dtype=float),
                        values=np.asarray(sig.samples, dtype=float),
                    )
        except (ValueError, KeyError, OSError) as err:
            raise SessionReadError(f"{self.path}: not a readable MDF file: {err}") from err
        if start.tzinfo is None:
            start = start.replace(tzinfo=UTC)
        since = start - datetime(1970, 1, 1, tzinfo=UTC)
        return SourceLog(
            path=str(self.path),
            format=self.name,
            channels=channels,
            t_zero_ns=(since.days * 86400 + since.seconds) * 10**9 + since.microseconds * 1000,
            warnings=warnings,
        )
