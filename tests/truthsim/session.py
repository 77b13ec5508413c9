"""One case's sessions end to end: the nominal car YAML plus hidden effects -> the real car and DAQ ->
the tests integrated (batched where they share a grid) -> per test a CSV, a MAP YAML and the nominal car
YAML (without any hidden effect), ready for ``rig import CSV --map MAP --car CAR -o SESSION.mcap``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from truthsim.car import CarTruth, car_from_mapping
from truthsim.daq import Channel, DaqTruth, channels, map_mapping, quantities, record, write_csv
from truthsim.effects import Effect, real_car, real_daq
from truthsim.excitation import LEAD_S, RigTest, Session, grid, session_inputs, stack_inputs
from truthsim.integrate import simulate
from truthsim.model import Model

PHYSICS_STEP_S = 0.0005
"""Default integration step (2 kHz; halving it changes the FRFs far below their noise floor,
tests/test_truthsim.py)."""
NOMINAL_DAQ = DaqTruth()


@dataclass(frozen=True)
class Recorded:
    """One test as logged: its channels and their samples (raw units)."""

    test: Session
    channels: list[Channel]
    data: dict[str, np.ndarray]
    rate_hz: float


def simulate_tests(
    nominal: CarTruth,
    effects: tuple[Effect, ...],
    tests: list[Session],
    *,
    kind: str = "full7",
    corner: str = "fl",
    duration_s: float = 30.0,
    daq: DaqTruth = NOMINAL_DAQ,
    h_s: float = PHYSICS_STEP_S,
) -> list[Recorded]:
    """Simulate ``tests`` on the real car (``nominal`` with ``effects``) of ``kind`` and record them,
    each ``duration_s`` after the lead-in (:data:`truthsim.excitation.LEAD_S`)."""
    model = Model(real_car(nominal, effects), kind, corner=corner)
    real = real_daq(daq, effects)
    t = grid(duration_s, h_s)
    groups: dict[tuple[bool, bool], list[int]] = {}
    for i, test in enumerate(tests):
        groups.setdefault((test.external, test.unilateral), []).append(i)
    out: list[Recorded | None] = [None] * len(tests)
    for (_external, unilateral), members in groups.items():
        inputs = [session_inputs(tests[i], model, t) for i in members]
        u, layout, x0 = stack_inputs(model, inputs)
        lifts = np.full(len(model.corners), unilateral)
        traj = simulate(model, u, layout, h_s=h_s, x0=x0, unilateral=lifts)
        hammer = None
        if any(i.hammer_n is not None for i in inputs):
            hammer = np.stack(
                [i.hammer_n[::2] if i.hammer_n is not None else np.zeros(traj.x.shape[0]) for i in inputs],
                axis=-1,
            )
        values = quantities(model, traj, hammer)
        for col, i in enumerate(members):
            test = tests[i]
            chans = channels(
                model,
                rig=isinstance(test, RigTest),
                aero=isinstance(test, RigTest) and bool(test.aero_n),
                lvdt=not isinstance(test, RigTest),
                hammer=inputs[col].hammer_n is not None,
            )
            data = record(
                chans,
                {k: v[:, col] for k, v in values.items()},
                h_s=h_s,
                t_start_s=LEAD_S,
                duration_s=duration_s,
                daq=real,
                seed=test.seed,
            )
            out[i] = Recorded(test, chans, data, real.rate_hz)
    return [r for r in out if r is not None]


def nominal_yaml(source: str | Path, mapping: dict[str, Any]) -> str:
    """The nominal car as YAML text: the mapping without ``truth``, with file references of its sections
    (``tires: {front: {file: ...}}``) made absolute from ``source``'s folder, so it loads anywhere."""
    data = {k: v for k, v in mapping.items() if k != "truth"}
    base = Path(source).resolve().parent

    def fix(obj: Any) -> Any:
        if isinstance(obj, dict):
            return {
                k: (str((base / v).resolve()) if k == "file" and isinstance(v, str) else fix(v))
                for k, v in obj.items()
            }
        if isinstance(obj, list):
            return [fix(v) for v in obj]
        return obj

    return yaml.safe_dump(fix(data), sort_keys=False)


def write_recorded(outdir: str | Path, rec: Recorded, *, car_file: str = "car.yaml") -> tuple[Path, Path]:
    """``<test>.csv`` and ``<test>_map.yaml`` of one recorded test in ``outdir`` (the MAP names
    ``car_file`` next to it)."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    csv = outdir / f"{rec.test.name}.csv"
    mp = outdir / f"{rec.test.name}_map.yaml"
    write_csv(str(csv), rec.channels, rec.data, rec.rate_hz)
    mapping = map_mapping(rec.channels, car_file=car_file, description=f"truthsim {rec.test.name}")
    mp.write_text(yaml.safe_dump(mapping, sort_keys=False))
    return csv, mp


def write_case(
    outdir: str | Path,
    *,
    car_mapping: dict[str, Any],
    source: str | Path,
    effects: tuple[Effect, ...],
    tests: list[Session],
    kind: str = "full7",
    duration_s: float = 30.0,
    daq: DaqTruth = NOMINAL_DAQ,
    h_s: float = PHYSICS_STEP_S,
) -> tuple[Path, list[tuple[Path, Path]]]:
    """Simulate and write one case: ``car.yaml`` (nominal) and per test its CSV and MAP in ``outdir``."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    car_path = outdir / "car.yaml"
    car_path.write_text(nominal_yaml(source, car_mapping))
    nominal = car_from_mapping(car_mapping)
    recs = simulate_tests(nominal, effects, tests, kind=kind, duration_s=duration_s, daq=daq, h_s=h_s)
    return car_path, [write_recorded(outdir, r) for r in recs]
