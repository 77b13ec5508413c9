"""The CAN layer: DBC loading, the frame codec, bus transports and the bus-load budget.

* :func:`load_database`, :class:`Codec` (SI dict <-> ``can.Message`` with counter + checksum),
  :class:`Decoded`, :class:`Status`, :class:`FrameStats` (:mod:`rig.can.codec`);
* :func:`add_bus_arguments`, :func:`open_bus`, :func:`close_bus`, :data:`BUS_LOST`,
  :func:`start_bridge` (:mod:`rig.can.bus`) and the bridge server
  (:mod:`rig.can.bridge`, ``rig bus serve``);
* :func:`bus_load` (:mod:`rig.can.busload`).
"""

from rig.can.bus import BUS_LOST, add_bus_arguments, close_bus, open_bus, start_bridge
from rig.can.busload import bus_load
from rig.can.codec import (
    DEFAULT_DBC,
    FD_DBC,
    Codec,
    Decoded,
    FrameStats,
    MessageStats,
    Status,
    load_database,
)

__all__ = [
    "BUS_LOST",
    "DEFAULT_DBC",
    "FD_DBC",
    "Codec",
    "Decoded",
    "FrameStats",
    "MessageStats",
    "Status",
    "add_bus_arguments",
    "bus_load",
    "close_bus",
    "load_database",
    "open_bus",
    "start_bridge",
]
