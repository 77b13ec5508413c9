"""FRF export: CSV (one row per frequency line) and UFF dataset 58 (ASCII, complex double, even spacing).

UFF58 layout written here (I-DEAS universal file, dataset 58 "function at nodal DOF"):
``-1`` / ``58`` / five 80-character ID lines / record 6 ``(I5,I10,I5,I10,1X,A10,I10,I4,1X,A10,I10,I4)``
function type 4 (FRF), response and reference entity/node/direction / record 7
``(3I10,3E13.5)`` ordinate type 6 (complex double), points, even spacing, f_min, df, z / records
8-11 ``(I10,3I5,2(1X,A20))`` specific data type, length, force and temperature unit exponents and
labels of abscissa (18 = frequency), numerator, denominator, z axis / data: re, im pairs as
``4E20.11`` per line / ``-1``.

Directions (record 6) in rig.model's body axes (x forward, y left, z up): vertical motion and forces
+Z translation (3); pitch, positive nose up, is a rotation about -Y (-5); roll, positive left side up,
about +X (4). Specific data types (records 9, 10): displacement 8, velocity 11, acceleration 12 (a
rotation: the same types, length exponent 0, radians), reaction force 9 (contact-patch load),
excitation force 13 (an actuator force input).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.errors import ConfigError

DIRECTIONS = {"z": 3, "pitch": -5, "roll": 4}
"""UFF58 direction code of each FrfSpec ``dof`` (module docstring)."""
_MOTION_TYPES = (8, 11, 12)  # displacement, velocity, acceleration: derivative order 0, 1, 2


@dataclass(frozen=True)
class UffAxis:
    """One UFF58 ordinate axis (records 9 and 10): specific data type and unit exponents."""

    data_type: int
    length_exp: int
    force_exp: int


_FORCE_TYPES = {"force": UffAxis(9, 0, 1), "input_force": UffAxis(13, 0, 1)}


def uff_axis(quantity: str, order: int, dof: str = "z") -> UffAxis:
    """The axis of a ``quantity`` (``motion``; ``force`` as a reaction, ``input_force`` as an
    excitation; anything else unknown, type 0) of derivative ``order`` along ``dof`` (module docstring)."""
    if quantity == "motion":
        return UffAxis(_MOTION_TYPES[order], 0 if dof in ("pitch", "roll") else 1, 0)
    return _FORCE_TYPES.get(quantity, UffAxis(0, 0, 0))


@dataclass(frozen=True)
class ExportFrf:
    """One FRF to export: ``h`` and ``coherence`` ``(freq,)``; node numbers for UFF (1-based);
    response and reference directions and axes for UFF58 (module docstring)."""

    name: str
    h: np.ndarray
    coherence: np.ndarray
    unit: str
    reference: str
    response_node: int
    numerator: UffAxis
    denominator: UffAxis
    response_direction: int = 3
    reference_node: int = 1
    reference_direction: int = 3


def write_csv(path: str | Path, f_hz: np.ndarray, frfs: Sequence[ExportFrf]) -> Path:
    """CSV with ``f_hz`` then per FRF ``<name>_re, _im, _mag, _phase_deg, _coh``."""
    path = Path(path)
    header = ["f_hz"]
    cols = [np.asarray(f_hz, dtype=float)]
    for e in frfs:
        header += [f"{e.name}_re", f"{e.name}_im", f"{e.name}_mag", f"{e.name}_phase_deg", f"{e.name}_coh"]
        cols += [e.h.real, e.h.imag, np.abs(e.h), np.degrees(np.angle(e.h)), e.coherence]
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(np.column_stack(cols).tolist())
    return path


def _label(text: str, width: int) -> str:
    return (text or "NONE")[:width].ljust(width)


def write_uff58(
    path: str | Path, f_hz: np.ndarray, frfs: Sequence[ExportFrf], *, description: str = ""
) -> Path:
    """All FRFs as UFF58 datasets in one ASCII file (module docstring); frequency must be evenly spaced."""
    f_hz = np.asarray(f_hz, dtype=float)
    if f_hz.size < 2:
        raise ConfigError(f"UFF58 export needs >= 2 frequency lines, got {f_hz.size}")
    df = float(f_hz[1] - f_hz[0])
    if not np.allclose(np.diff(f_hz), df, rtol=1e-9, atol=1e-12):
        raise ConfigError(f"UFF58 export: frequency lines are not evenly spaced (df {df})")
    lines: list[str] = []
    for e in frfs:
        h = np.nan_to_num(np.asarray(e.h, dtype=complex))
        lines += ["    -1", "    58"]
        lines += [
            _label(e.name, 80),
            _label(description, 80),
            _label("", 80),
            _label(f"unit {e.unit}", 80),
            _label(f"reference {e.reference}", 80),
        ]
        lines.append(
            f"{4:5d}{0:10d}{0:5d}{0:10d} {_label(e.name, 10):<10s}{e.response_node:10d}"
            f"{e.response_direction:4d} {_label(e.reference, 10):<10s}{e.reference_node:10d}"
            f"{e.reference_direction:4d}"
        )
        lines.append(f"{6:10d}{h.size:10d}{1:10d}{f_hz[0]:13.5e}{df:13.5e}{0.0:13.5e}")
        num, den = e.numerator, e.denominator
        for axis, label, unit in (
            (UffAxis(18, 0, 0), "Frequency", "Hz"),
            (num, _label(e.name, 20), _label(e.unit, 20)),
            (den, _label(e.reference, 20), "NONE"),
            (UffAxis(0, 0, 0), "NONE", "NONE"),
        ):
            lines.append(
                f"{axis.data_type:10d}{axis.length_exp:5d}{axis.force_exp:5d}{0:5d} {label:<20s} {unit:<20s}"
            )
        data = np.column_stack([h.real, h.imag]).ravel()
        for i in range(0, data.size, 4):
            lines.append("".join(f"{v:20.11e}" for v in data[i : i + 4]))
        lines.append("    -1")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path
