"""Check a study's best setup on the virtual rig: write it as a car YAML, run ``rig session`` with the start
car and with the best car on the same test plan, and put the predicted and the measured changes side by
side.

Measured values are the session analysis' FRF peaks (``summary.json`` -> ``analysis.frfs.<heave|pitch|
roll>.peak_magnitude``, seed 002 eqs 13-14 and 17-18 from the centre-line accelerometers), so only the
``peak_*`` metrics have a measured counterpart; the rig car runs its ``truth`` elements (the "real" car)
while the prediction uses the nominal model, which is the point of the check.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rig.core.results import JsonFields
from rig.errors import ConfigError
from rig.model import CarConfig, save_car
from rig.study.metrics import SHORT
from rig.study.params import apply

MEASURED = {"peak_heave": "heave", "peak_pitch": "pitch", "peak_roll": "roll"}
BEST_CAR = "best_car.yaml"
START_CAR = "start_car.yaml"


@dataclass(frozen=True)
class RigCheckRow(JsonFields):
    """One metric predicted (nominal model) and measured (rig FRF peaks; None without a rig counterpart)
    for the start and the best setup, and the change of each in percent."""

    metric: str
    label: str
    predicted_start: float
    predicted_best: float
    predicted_pct: float
    measured_start: float | None
    measured_best: float | None
    measured_pct: float | None


@dataclass(frozen=True)
class RigCheck(JsonFields):
    """Result of :func:`check_on_rig`: the plan, the two car files written, the session directories
    (``start``, ``best``), one row per metric and the sessions' problems."""

    plan: str
    start_car: str
    best_car: str
    sessions: Mapping[str, str]
    rows: tuple[RigCheckRow, ...]
    problems: tuple[str, ...]


def write_car(
    car: CarConfig, paths: Sequence[str], values: Sequence[float], path: Path, *, note: str = ""
) -> CarConfig:
    """Write ``car`` with ``paths`` set to ``values`` (SI) as a car YAML readable by ``load_car``."""
    variant = apply(car, paths, values)
    changes = "; ".join(f"{p} = {v:.6g}" for p, v in zip(paths, values, strict=True))
    header = f"{car.name} from {car.path} with {changes}" + (f"\n{note}" if note else "")
    save_car(variant, path, header=header)
    return variant


def _peaks(summary: Any) -> dict[str, float]:
    """The measured FRF peaks of a rig.session.SessionSummary (none if its analysis failed or did not run)."""
    frfs = summary.frfs
    return {m: float(frfs[k].peak_magnitude) for m, k in MEASURED.items() if k in frfs}


def check_on_rig(
    car: CarConfig,
    paths: Sequence[str],
    best_values: Sequence[float],
    *,
    plan: str,
    outdir: Path,
    metric_names: Sequence[str],
    predicted_start: np.ndarray,
    predicted_best: np.ndarray,
    run: Callable[..., Any] | None = None,
    log: Callable[[str], None] = lambda line: None,
) -> RigCheck:
    """Run the start and the best car on ``plan`` (``rig.session.run_session``) and compare them, one
    :class:`RigCheckRow` per metric."""
    from rig.session import SessionOptions, run_session

    runner = run or run_session
    outdir.mkdir(parents=True, exist_ok=True)
    start_path, best_path = outdir / START_CAR, outdir / BEST_CAR
    start_vals = _start_values(car, paths)
    write_car(car, paths, start_vals, start_path, note="start setup (rig check)")
    write_car(car, paths, best_values, best_path, note="best setup of the study (rig check)")
    measured: dict[str, dict[str, float]] = {}
    problems: list[str] = []
    sessions = {}
    for label, path in (("start", start_path), ("best", best_path)):
        sdir = outdir / f"session_{label}"
        log(f"rig session {plan} --car {path} -o {sdir}")
        result = runner(SessionOptions(plan=plan, car=str(path), outdir=sdir))
        sessions[label] = str(sdir)
        problems += [f"{label}: {p}" for p in getattr(result, "problems", [])]
        measured[label] = _peaks(result.summary)
    rows = []
    for j, m in enumerate(metric_names):
        ms, mb = measured["start"].get(m), measured["best"].get(m)
        rows.append(
            RigCheckRow(
                metric=m,
                label=SHORT.get(m, m),
                predicted_start=float(predicted_start[j]),
                predicted_best=float(predicted_best[j]),
                predicted_pct=float(100 * (predicted_best[j] - predicted_start[j]) / predicted_start[j]),
                measured_start=ms,
                measured_best=mb,
                measured_pct=float(100 * (mb - ms) / ms) if ms and mb is not None else None,
            )
        )
    return RigCheck(
        plan=plan,
        start_car=str(start_path),
        best_car=str(best_path),
        sessions=sessions,
        rows=tuple(rows),
        problems=tuple(problems),
    )


def _start_values(car: CarConfig, paths: Sequence[str]) -> list[float]:
    from rig.study.params import numeric_paths

    cur = numeric_paths(car)
    missing = [p for p in paths if p not in cur]
    if missing:
        raise ConfigError(f"{car.path}: parameters {', '.join(missing)} not in the car")
    return [cur[p] for p in paths]


def format_rows(rows: Sequence[RigCheckRow]) -> list[str]:
    """Predicted vs measured, one line per metric."""
    out = [f"{'metric':<16}{'predicted':>30}{'measured':>30}"]
    for r in rows:
        pred = f"{r.predicted_start:.4g} -> {r.predicted_best:.4g} ({r.predicted_pct:+.0f} %)"
        if r.measured_pct is None:
            meas = "n/a (no rig FRF)"
        else:
            meas = f"{r.measured_start:.4g} -> {r.measured_best:.4g} ({r.measured_pct:+.0f} %)"
        out.append(f"{r.metric:<16}{pred:>30}{meas:>30}")
    return out
