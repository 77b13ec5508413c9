"""Discrepancy workflow (``rig diagnose``): where the measurement and the model disagree, which missing
effect explains it, the corrected model, and the gap shrinking (issue 7).

Main API: :func:`rig.diagnose.fit.diagnose` on :class:`rig.diagnose.measure.SessionFrfs`
(:func:`rig.diagnose.measure.frfs_from_session`), :func:`rig.diagnose.report.run` (read sessions, diagnose,
write the outputs), the effect library :data:`rig.diagnose.effects.EFFECTS`.
"""

from rig.diagnose.effects import EFFECTS, Effect, with_truth
from rig.diagnose.fit import Diagnosis, diagnose
from rig.diagnose.measure import SessionFrfs, frfs_from_session, frfs_from_signals

__all__ = [
    "EFFECTS",
    "Diagnosis",
    "Effect",
    "SessionFrfs",
    "diagnose",
    "frfs_from_session",
    "frfs_from_signals",
    "with_truth",
]
