"""Car logs in and out: ``rig replay`` (a CAN log onto a bus) and ``rig import`` (a log -> a session).

* :mod:`rig.io.frames`: CAN frame logs (candump, python-can formats, MCAP ``/can/raw``), checked;
* :mod:`rig.io.formats`: the import-format base class and registry :data:`FORMATS` (candump, motec,
  python-can, csv);
* :mod:`rig.io.mapping` and :mod:`rig.io.units`: MAP files (channel -> role, unit, sign, location);
* :mod:`rig.io.session`: resampling onto one time base and writing the session (:func:`import_log`);
* :mod:`rig.io.replay`: :func:`load_frames`, :func:`replay`, :func:`write_log`.
"""

from rig.io.formats import FORMATS, ImportFormat, SourceChannel, SourceLog, format_for
from rig.io.mapping import ChannelMap, MapFile, load_map, parse_map
from rig.io.replay import ReplayStats, load_frames, parse_ids, replay, write_log
from rig.io.session import ImportResult, import_log, to_uniform

__all__ = [
    "FORMATS",
    "ChannelMap",
    "ImportFormat",
    "ImportResult",
    "MapFile",
    "ReplayStats",
    "SourceChannel",
    "SourceLog",
    "format_for",
    "import_log",
    "load_frames",
    "load_map",
    "parse_ids",
    "parse_map",
    "replay",
    "to_uniform",
    "write_log",
]
