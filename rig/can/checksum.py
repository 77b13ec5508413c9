"""CRC-8 SAE J1850, the frame checksum of every rig DBC message.

Parameters (the AUTOSAR/J1850 catalogue entry): polynomial 0x1D, initial value 0xFF, final XOR 0xFF,
no reflection; check value over ``b"123456789"`` is 0x4B. The frame checksum covers the two bytes of
the frame id, little-endian (``id & 0xFF``, ``(id >> 8) & 0xFF``, so a frame replayed under another
id fails), followed by every data byte except the checksum byte.

``crccheck.crc.Crc8SaeJ1850`` (a cantools dependency) computes the same CRC; it costs about 11 us
per 9-byte frame here, so the table below (built once, 1 us per frame) is used on the hot path and
the tests check it against crccheck on random data.

End-to-end protection (AUTOSAR E2E, "Data ID" variant): the frames of :data:`rig.core.protocol.KEYED_MESSAGES`
mix the 16-bit session key into their checksum without transmitting it: the CRC runs over the key's two
bytes (little-endian) first, then the id and the data as above. A receiver without the key (or with
another session's) sees a bad checksum.
"""

from __future__ import annotations

POLY = 0x1D
INIT = 0xFF
XOR_OUT = 0xFF


def _table() -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        rows.append(crc)
    return tuple(rows)


_TABLE = _table()


def crc8_j1850(data: bytes | bytearray | memoryview, crc: int = INIT) -> int:
    """CRC-8 SAE J1850 of ``data`` (with the final XOR)."""
    table = _TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ XOR_OUT


def frame_checksum(
    frame_id: int, data: bytes | bytearray, checksum_byte: int = 0, *, key: int | None = None
) -> int:
    """Frame checksum: CRC over the id (2 bytes, little-endian), then the data minus the checksum byte;
    with a session ``key``, over its two bytes (little-endian) before the id (module docstring)."""
    table = _TABLE
    crc = INIT
    if key is not None:
        crc = table[table[crc ^ (key & 0xFF)] ^ ((key >> 8) & 0xFF)]
    crc = table[crc ^ (frame_id & 0xFF)]
    crc = table[crc ^ ((frame_id >> 8) & 0xFF)]
    for index, byte in enumerate(data):
        if index != checksum_byte:
            crc = table[crc ^ byte]
    return crc ^ XOR_OUT
