"""The CAN layer: DBC loading, the frame codec, bus transports and the bus-load budget.

* :func:`load_database`, :class:`Codec` (SI dict <-> ``can.Message`` with counter + checksum),
  :class:`Decoded`, :class:`Status`, :class:`FrameStats` (:mod:`rig.can.codec`);
* :func:`add_bus_arguments`, :func:`bus_config` (:mod:`rig.can.options`, light to import);
  :func:`open_bus`, :func:`close_bus`, :data:`BUS_LOST`, :func:`start_bridge` (:mod:`rig.can.bus`) and the
  bridge server (:mod:`rig.can.bridge`, ``rig bus serve``);
* :func:`bus_load` (:mod:`rig.can.busload`);
* :mod:`rig.can.checksum` (CRC-8 SAE J1850) and :mod:`rig.can.control` (the ``RigControl`` frame without
  cantools, for ``rig estop``).

The names above are imported from their module on first use (PEP 562), so ``import rig.can.options`` does
not load cantools or python-can.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "BUS_LOST": "rig.can.bus",
    "close_bus": "rig.can.bus",
    "open_bus": "rig.can.bus",
    "start_bridge": "rig.can.bus",
    "add_bus_arguments": "rig.can.options",
    "add_dbc_arguments": "rig.can.options",
    "bus_config": "rig.can.options",
    "bus_load": "rig.can.busload",
    "DEFAULT_DBC": "rig.can.codec",
    "FD_DBC": "rig.can.codec",
    "Codec": "rig.can.codec",
    "Decoded": "rig.can.codec",
    "FrameStats": "rig.can.codec",
    "MessageStats": "rig.can.codec",
    "Status": "rig.can.codec",
    "WrongLengths": "rig.can.codec",
    "load_database": "rig.can.codec",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'rig.can' has no attribute {name!r}")
