"""Worst-case bus load from DBC cycle times.

Classic CAN (can-utils canbusload's worst-case formula; n data bytes):

* standard id: 47 + 8n bits unstuffed; the stuffable part (SOF..CRC, 34 + 8n bits) gains at most
  one stuff bit per 4 bits after the first, floor((34 + 8n - 1) / 4) = 8 + 2n, so 55 + 10n bits;
* extended id: 67 + 8n unstuffed, 80 + 10n worst case.

CAN FD (ISO 11898-1:2015; n = the FD payload length 0..8, 12, 16, 20, 24, 32, 48, 64):

* nominal (arbitration) rate: SOF, id, RRS, IDE, FDF, res, BRS = 17 bits standard (36 extended:
  SOF, 11-bit id, SRR, IDE, 18-bit id, RRS, FDF, res, BRS) plus worst-case stuffing
  floor((a - 1) / 4), then CRC delimiter, ACK, ACK delimiter, EOF (7), IFS (3) = 13 bits:
  34 bits standard, 57 extended;
* data rate (when BRS is set): ESI + DLC + 8n = 5 + 8n bits with worst-case dynamic stuffing
  floor((5 + 8n) / 4), then stuff count (4) + CRC (17 bits for n <= 16, 21 above) with a fixed stuff
  bit every 4 bits, ceil((4 + CRC) / 4).

Frame time = nominal bits / bitrate + data bits / data bitrate; load = sum(frame time / cycle time).
Messages without ``GenMsgCycleTime`` (event-only) are listed as skipped. On a classic bus an FD
message cannot be sent: it is costed as its payload split into classic frames of up to 8 bytes and marks the
configuration as needing CAN FD.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cantools.database.can import Message as DbcMessage

DEFAULT_BITRATE = 1_000_000
DEFAULT_DATA_BITRATE = 5_000_000
DEFAULT_LIMIT_PERCENT = 60.0


def classic_frame_bits(length: int, *, extended: bool = False) -> int:
    """Worst-case bits of a classic CAN data frame with ``length`` data bytes (0..8)."""
    if not 0 <= length <= 8:
        raise ValueError(f"classic CAN frames carry 0..8 data bytes, got {length}")
    return (80 if extended else 55) + 10 * length


def fd_frame_bits(length: int, *, extended: bool = False) -> tuple[int, int]:
    """Worst-case (nominal-rate bits, data-rate bits) of a CAN FD frame; ``length`` is rounded up to
    the next valid FD payload size."""
    import can.util  # here: `rig busload --help` and `rig bus serve` need not load python-can

    n = can.util.dlc2len(can.util.len2dlc(length))
    arbitration = 36 if extended else 17
    nominal = arbitration + (arbitration - 1) // 4 + 13
    dynamic = 5 + 8 * n
    crc = 17 if n <= 16 else 21
    data = dynamic + dynamic // 4 + 4 + crc + math.ceil((4 + crc) / 4)
    return nominal, data


def frame_time_s(length: int, *, extended: bool = False, fd: bool = False, brs: bool = True,
                 bitrate: int = DEFAULT_BITRATE, data_bitrate: int = DEFAULT_DATA_BITRATE) -> float:
    """Worst-case time on the wire of one frame (s)."""
    if not fd:
        return classic_frame_bits(length, extended=extended) / bitrate
    nominal, data = fd_frame_bits(length, extended=extended)
    return nominal / bitrate + data / (data_bitrate if brs else bitrate)


@dataclass(frozen=True)
class MessageLoad:
    name: str
    frame_id: int
    length: int
    fd: bool
    cycle_time_ms: float
    frames_per_s: float
    time_per_frame_us: float
    load_percent: float


@dataclass(frozen=True)
class BusLoad:
    """Bus-load budget of a set of messages."""

    load_percent: float
    bitrate: int
    data_bitrate: int | None
    fd: bool
    limit_percent: float
    fits: bool
    needs_fd: bool
    verdict: str
    messages: list[MessageLoad]
    skipped: list[str]

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def bus_load(messages: Iterable[DbcMessage], *, bitrate: int = DEFAULT_BITRATE, fd: bool = False,
             data_bitrate: int | None = None, limit_percent: float = DEFAULT_LIMIT_PERCENT) -> BusLoad:
    """Worst-case load of periodic ``messages`` on a classic (``fd=False``) or CAN FD bus."""
    from rig.can.codec import fd_bitrate_switch

    if bitrate <= 0:
        raise ValueError(f"bitrate must be positive, got {bitrate}")
    data_rate = (data_bitrate or DEFAULT_DATA_BITRATE) if fd else None
    rows: list[MessageLoad] = []
    skipped: list[str] = []
    fd_frames: list[str] = []
    for message in messages:
        if not message.cycle_time:
            skipped.append(message.name)
            continue
        extended = message.is_extended_frame
        if message.is_fd and not fd:
            fd_frames.append(message.name)
            seconds = sum(frame_time_s(min(8, message.length - start), extended=extended, bitrate=bitrate)
                          for start in range(0, max(message.length, 1), 8))
        else:
            seconds = frame_time_s(message.length, extended=extended, fd=message.is_fd and fd,
                                   brs=fd_bitrate_switch(message), bitrate=bitrate,
                                   data_bitrate=data_rate or DEFAULT_DATA_BITRATE)
        rate = 1000.0 / message.cycle_time
        rows.append(MessageLoad(message.name, message.frame_id, message.length, message.is_fd,
                                float(message.cycle_time), rate, seconds * 1e6, 100.0 * seconds * rate))
    load = sum(r.load_percent for r in rows)
    fits = load <= limit_percent and not fd_frames
    rate_text = f"{bitrate / 1e6:g} Mbit/s" + (f" / {data_rate / 1e6:g} Mbit/s data" if fd else "")
    kind = "CAN FD" if fd else "classic CAN"
    if fits:
        verdict = f"fits {kind} at {rate_text}: {load:.1f} % <= {limit_percent:g} %"
    else:
        reasons = []
        if fd_frames:
            shown = ", ".join(fd_frames[:3]) + (", ..." if len(fd_frames) > 3 else "")
            reasons.append(f"{len(fd_frames)} messages are CAN FD frames ({shown})")
        if load > limit_percent:
            reasons.append(f"{load:.1f} % > {limit_percent:g} %")
        verdict = f"does not fit {kind} at {rate_text}: {'; '.join(reasons)}"
        if not fd:
            verdict += "; needs CAN FD (try --fd --data-bitrate 5000000)"
    return BusLoad(load, bitrate, data_rate, fd, limit_percent, fits, not fd and not fits, verdict, rows,
                   skipped)
