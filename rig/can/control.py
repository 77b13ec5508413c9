"""The ``RigControl`` frame of ``dbc/rig.dbc`` packed without cantools, so ``rig estop`` sends its frame
before cantools could even be imported (about 0.3 s on these machines).

Layout (``BO_ 16 RigControl: 8``): ``Checksum`` 0|8, ``Counter`` 8|4, ``Command`` 12|4, ``Mode`` 16|8,
``TestId`` 24|16, ``Key`` 40|16, ``Ack`` 56|8, all little-endian unsigned with scale 1; the checksum is
the rig's CRC-8 over the id and the other bytes (:mod:`rig.can.checksum`). ``tests/test_cli_startup.py``
checks every frame this makes against :meth:`rig.can.codec.Codec.encode` on the DBC itself.
"""

from __future__ import annotations

from rig.can.checksum import frame_checksum
from rig.core.protocol import Command
from rig.errors import CodecError

CONTROL_ID = 0x10
CONTROL_LENGTH = 8
MODE_MAX = 7


def control_payload(
    command: Command, *, mode: int = 0, test_id: int = 0, counter: int = 0, key: int = 0, ack: int = 0
) -> bytes:
    """The 8 data bytes of one ``RigControl`` frame (module docstring); CodecError for a value its field
    cannot hold."""
    for name, value, hi in (("Command", int(command), max(Command)), ("Mode", mode, MODE_MAX),
                            ("TestId", test_id, 0xFFFF), ("Counter", counter, 0xF), ("Key", key, 0xFFFF),
                            ("Ack", ack, 0xFF)):
        if not 0 <= value <= hi:
            raise CodecError(f"RigControl.{name}: {value!r} outside 0..{int(hi)}")
    data = bytearray(CONTROL_LENGTH)
    data[1] = counter | (int(command) << 4)
    data[2] = mode
    data[3:5] = test_id.to_bytes(2, "little")
    data[5:7] = key.to_bytes(2, "little")
    data[7] = ack
    data[0] = frame_checksum(CONTROL_ID, data, 0)
    return bytes(data)
