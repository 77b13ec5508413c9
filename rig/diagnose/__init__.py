"""Discrepancy workflow (``rig diagnose``): where the measurement and the model disagree, which missing
effect explains it, the corrected model, and the gap shrinking (issue 7).

Entry point: :func:`diagnose_sessions` (read the sessions, route them, diagnose, write the outputs): rig
sessions with wheelpan channels go to the FRF workflow (:func:`rig.diagnose.report.run`: FRFs of
:func:`rig.diagnose.measure.frfs_from_session`, single- or multi-input, the loop of
:func:`rig.diagnose.fit.diagnose`), car logs without a road input (``rig import`` of hammer and bump tests)
to the modal-only comparison (:func:`rig.diagnose.modal_only.run`); the result is a
:class:`rig.diagnose.result.DiagnosisResult` of that route. The effect library is
:data:`rig.diagnose.effects.EFFECTS`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from rig.analysis.reader import Session, read_session
from rig.diagnose import modal_only, report
from rig.diagnose.effects import EFFECTS, Effect, with_truth
from rig.diagnose.fit import Diagnosis, diagnose
from rig.diagnose.measure import SessionFrfs, frfs_from_session, frfs_from_signals
from rig.diagnose.modal_only import ModalDiagnosisResult
from rig.diagnose.report import FrfDiagnosisResult
from rig.diagnose.result import DiagnosisResult
from rig.errors import ConfigError
from rig.model import CarConfig


def diagnose_sessions(
    sessions: Sequence[Session | str | Path],
    car: CarConfig | str | Path,
    outdir: str | Path,
    *,
    max_effects: int = 3,
    plots: bool = True,
) -> FrfDiagnosisResult | ModalDiagnosisResult:
    """Diagnose ``sessions`` (paths or read sessions) against the nominal ``car`` and write the outputs
    into ``outdir``; the result's ``route`` is ``"frf"`` (rig sessions) or ``"modal_only"`` (car logs),
    its ``timing_s`` per stage includes reading the MCAP files. ConfigError when car logs and rig sessions
    are mixed (diagnose them in separate runs)."""
    t0 = time.perf_counter()
    read = [s if isinstance(s, Session) else read_session(s) for s in sessions]
    t_read = time.perf_counter() - t0
    road = [modal_only.has_road_input(s) for s in read]
    if not any(road):
        result = modal_only.run(read, car, outdir, max_effects=max_effects)
    elif not all(road):
        logs = [s.path for s, r in zip(read, road, strict=True) if not r]
        raise ConfigError(
            f"{', '.join(map(str, logs))}: no wheelpan channels (car logs) among rig sessions; diagnose car "
            "logs (modal-only) and rig sessions (FRFs) in separate runs"
        )
    else:
        result = report.run(read, car, outdir, max_effects=max_effects, plots=plots)
    return result.with_stage("read", t_read)


__all__ = [
    "EFFECTS",
    "Diagnosis",
    "DiagnosisResult",
    "Effect",
    "FrfDiagnosisResult",
    "ModalDiagnosisResult",
    "SessionFrfs",
    "diagnose",
    "diagnose_sessions",
    "frfs_from_session",
    "frfs_from_signals",
    "with_truth",
]
