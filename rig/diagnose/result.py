"""What :func:`rig.diagnose.diagnose_sessions` returns: the diagnosis of one route with the files written
and the time each stage took."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self

from rig.core.results import jsonable


@dataclass(frozen=True, kw_only=True)
class DiagnosisResult:
    """A diagnosis with its ``route``, the ``files`` written and ``timing_s`` (s per stage and ``total``).

    Two types, one per route, share this small interface: :class:`rig.diagnose.report.FrfDiagnosisResult`
    (rig sessions: ``diagnosis`` is a :class:`rig.diagnose.fit.Diagnosis`, FRF gaps and fitted steps) and
    :class:`rig.diagnose.modal_only.ModalDiagnosisResult` (car logs: a
    :class:`rig.diagnose.modal_only.ModalDiagnosis`, modal deltas and poles). The routes measure different
    things, so one type would carry two sets of fields with one always empty; here each ``diagnosis`` is
    complete, and a caller reads ``route``, ``verdict``, ``named``, ``files`` and ``timing_s`` alike and
    branches on ``route`` for the rest.

    JSON (``rig diagnose --json``): ``route``, the diagnosis' own keys, ``files``, ``timing_s``.
    """

    route: ClassVar[str]
    diagnosis: Any
    files: tuple[str, ...]
    timing_s: Mapping[str, float]

    @property
    def verdict(self) -> str:
        return self.diagnosis.verdict

    @property
    def named(self) -> list[str]:
        return self.diagnosis.named

    def with_stage(self, name: str, seconds: float) -> Self:
        """The result with ``seconds`` added to stage ``name`` and to ``total`` (work done around the
        route, e.g. reading the sessions)."""
        timing = dict(self.timing_s)
        timing[name] = timing.get(name, 0.0) + seconds
        timing["total"] = timing.get("total", 0.0) + seconds
        return dataclasses.replace(self, timing_s=timing)

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {"route": self.route, **self.diagnosis.to_json(), "files": self.files, "timing_s": self.timing_s}
        )
