"""Track simulation (issue 9, seed 000): tyres, limited-slip differential, double-track vehicle.

Re-exports the tyre (:mod:`rig.track.tire`) and differential (:mod:`rig.track.diff`) API; the tyre fit
lives in :mod:`rig.track.tirefit`.
"""

from rig.track.diff import Differential, DiffSplit, differential_from_mapping
from rig.track.tire import LinearTire, PacejkaTire, Tire, load_tire

__all__ = [
    "DiffSplit",
    "Differential",
    "LinearTire",
    "PacejkaTire",
    "Tire",
    "differential_from_mapping",
    "load_tire",
]
