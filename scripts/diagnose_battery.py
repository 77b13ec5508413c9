"""Diagnosis battery (issue 15): hidden effects on an independent truth simulator, diagnosed the way a
user's data would be.

For each case, the real car (a car YAML of configs/cars plus hidden effects in physical units,
tests/truthsim, which shares no code with rig) runs the sessions a rig engineer would (heave, pitch,
roll, warp; two amplitudes where the effect depends on amplitude; a static aero load for aero ride
height; a large input for tyre lift-off; drop and hammer tests for the modal-only cases), written as CSV
+ MAP + nominal car YAML. Then, each as a subprocess of the CALLER's rig (``sys.executable -m rig``):

1. ``rig import CSV --map MAP --car CAR -o SESSION.mcap`` per session;
2. ``rig diagnose SESSIONS --model CAR -o DIR --json --no-plots``;
3. the round trip: ``rig diagnose SESSIONS --model DIR/car_corrected.yaml`` must name nothing more.

Per case (JSON ``cases[]``): the hidden effects (physical, and in rig's library terms), the effects
named (in order) with the final joint re-fit (diagnosis.json ``final_effects``), whether the right effect
came first, spurious names, the excess over the noise floor before/after and the fraction removed, the
verdict, what the round trip named, wall times, and the error line of a step that failed (the battery
goes on). ``summary``: right first n/N (cases whose hidden effects are in the caller's library, and the
clean cases; a failed case counts as not right), also per route, spurious names in total, median excess
removed (FRF route), round trips clean n/N. Cases whose hidden effect the library does not hold are
scored apart: right = nothing named, or the verdict says it is an approximation or unexplained.

Usage (from any rig checkout; the simulator and car files are found next to this file)::

    python scripts/diagnose_battery.py [--cases NAME,...] [--sessions NAME,...] [--duration-s 30]
                                       [-o OUTDIR] [--keep] [--markdown FILE] [--list]

Prints one JSON object. Deterministic (every case seeded). A full run of the 34 default cases at 30 s
per session took 36 min on 2 cores shared with other work (per case: simulation 3-31 s, the imports
3-34 s, each diagnosis 4-61 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import json
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from truthsim import effects as fx  # noqa: E402
from truthsim.car import car_from_mapping, half_car_mapping, quarter_car_mapping, read_car_yaml  # noqa: E402
from truthsim.daq import DaqTruth  # noqa: E402
from truthsim.excitation import DropTest, HammerTest, RigTest  # noqa: E402
from truthsim.session import write_case  # noqa: E402

CARS = {
    "fsae": ROOT / "configs" / "cars" / "fsae.yaml",
    "champcar": ROOT / "configs" / "cars" / "champcar_street.yaml",
}
FSAE_AERO = {"aero_front": 380.0, "aero_rear_left": 210.0, "aero_rear_right": 210.0}
CHAMP_AERO = {"aero_front": 5500.0, "aero_rear_left": 3500.0, "aero_rear_right": 3500.0}
TIMEOUT_S = 1800


def standard(seed: int) -> list[RigTest]:
    """What a rig engineer runs on every car: heave, pitch, roll and warp at track-like levels."""
    return [
        RigTest("heave", "heave", 0.03, seed),
        RigTest("pitch", "pitch", 0.03, seed + 1),
        RigTest("roll", "roll", 0.06, seed + 2),
        RigTest("warp", "warp", 0.05, seed + 3),
    ]


def amplitudes(seed: int) -> list[RigTest]:
    """Standard plus heave at a low and a high level (amplitude-dependent effects)."""
    return [
        *standard(seed),
        RigTest("heave_lo", "heave", 0.012, seed + 4),
        RigTest("heave_hi", "heave", 0.09, seed + 5),
    ]


def aero(seed: int, load: dict[str, float]) -> list[RigTest]:
    """Standard plus heave and pitch with a static aero load."""
    return [
        *standard(seed),
        RigTest("heave_aero", "heave", 0.03, seed + 4, aero_n=load),
        RigTest("pitch_aero", "pitch", 0.03, seed + 5, aero_n=load),
    ]


def big(seed: int) -> list[RigTest]:
    """Standard plus a large heave and roll input (tyre lift-off)."""
    return [
        *standard(seed),
        RigTest("heave_big", "heave", 0.25, seed + 4),
        RigTest("roll_big", "roll", 0.1, seed + 5),
    ]


def road(seed: int) -> list[RigTest]:
    """A replayed road (left and right tracks independent, the rear following the front) at two speeds,
    and a heave test."""
    return [
        RigTest("road_fast", "road", 0.05, seed, speed_m_per_s=25.0),
        RigTest("road_slow", "road", 0.04, seed + 1, speed_m_per_s=12.0),
        RigTest("heave", "heave", 0.03, seed + 2),
    ]


def half_tests(seed: int) -> list[RigTest]:
    return [
        RigTest("heave", "heave", 0.03, seed),
        RigTest("pitch", "pitch", 0.03, seed + 1),
        RigTest("front", "fl", 0.03, seed + 2),
    ]


def quarter_tests(seed: int) -> list[RigTest]:
    return [RigTest("heave", "heave", 0.03, seed), RigTest("heave_hi", "heave", 0.06, seed + 1)]


def modal_tests(seed: int) -> list[DropTest | HammerTest]:
    """Workshop tests without a road input: body drops in heave, pitch and roll, the car dropped onto
    its wheels, and hammer blows on each wheel."""
    return [
        DropTest("drop_heave", "heave", lift_n=600.0, repeats=2, seed=seed),
        DropTest("drop_front", "front", lift_n=400.0, repeats=2, seed=seed + 1),
        DropTest("drop_left", "left", lift_n=300.0, repeats=2, seed=seed + 2),
        DropTest("drop_car", "car", height_m=0.02, seed=seed + 3),
        *(HammerTest(f"hammer_{c}", c, seed=seed + 4 + i) for i, c in enumerate(("fl", "fr", "rl", "rr"))),
    ]


@dataclass(frozen=True)
class Case:
    """One battery case: hidden ``effects`` on ``car`` of ``kind``, its sessions, the DAQ's noise scale.
    ``expect``: fnmatch patterns of the rig effect names that count as right first (default: the hidden
    effects' rig terms); ``route``: the diagnosis route the sessions should take."""

    name: str
    effects: tuple[fx.Effect, ...]
    sessions: list[Any]
    car: str = "fsae"
    kind: str = "full7"
    noise_scale: float = 1.0
    expect: tuple[str, ...] = ()
    route: str = "frf"
    note: str = ""


def cases() -> list[Case]:
    """The battery (module docstring); realistic magnitudes for a Formula SAE car and a Champcar."""
    return [
        Case("clean_fsae", (), standard(11), note="no hidden effect, nominal noise"),
        Case(
            "clean_champcar_noisy",
            (),
            standard(12),
            car="champcar",
            noise_scale=3.0,
            note="no hidden effect, 3x sensor noise",
        ),
        Case("heave_spring_rear", (fx.HeaveSpring("rear", 25000.0),), standard(21)),
        Case("heave_spring_front", (fx.HeaveSpring("front", 15000.0),), standard(22)),
        Case("arb_front_soft", (fx.ArbRate("front", 122040.0),), standard(23), note="front bar 20 % softer"),
        Case("arb_rear_stiff", (fx.ArbRate("rear", 156012.0),), standard(24), note="rear bar 25 % stiffer"),
        Case("spring_rear_stiff", (fx.SpringRate("rear", 60000.0),), standard(25)),
        Case("spring_front_soft", (fx.SpringRate("front", 26000.0),), standard(26)),
        Case("damper_front_worn", (fx.DamperRate("front", 780.0),), standard(27), note="0.6 x nominal"),
        Case("damper_rear_stiff", (fx.DamperRate("rear", 2408.0),), standard(28), note="1.4 x nominal"),
        Case(
            "damper_champcar_worn",
            (fx.DamperRate("rear", 3605.0),),
            standard(29),
            car="champcar",
            note="0.7 x nominal",
        ),
        Case("tyre_damping_rear", (fx.TyreDamping("rear", 400.0),), standard(30)),
        Case("unsprung_front_heavy", (fx.UnsprungMass("front", 13.0),), standard(31)),
        Case("tyre_rate_front", (fx.TyreRate("front", 110000.0),), standard(32), note="lower tyre pressure"),
        Case("friction_rear", (fx.Friction("rear", 25.0),), amplitudes(33)),
        Case("digressive_front", (fx.Digressive("front", 0.05, 0.4),), amplitudes(34)),
        Case(
            "asymmetry_rear",
            (fx.DamperAsymmetry("rear", 1200.0, 2240.0),),
            amplitudes(35),
            note="rebound 1.87 x bump, mean = nominal",
        ),
        Case("bump_stop_front", (fx.BumpStop("front", 0.003, 150000.0),), amplitudes(36)),
        Case("pitch_inertia", (fx.PitchInertia(66.0),), standard(37), note="1.2 x nominal"),
        Case("roll_inertia", (fx.RollInertia(15.3),), standard(38), note="0.85 x nominal"),
        Case(
            "aero_front_champcar", (fx.AeroSensitivity("front", 10.0),), aero(39, CHAMP_AERO), car="champcar"
        ),
        Case("aero_rear_fsae", (fx.AeroSensitivity("rear", 30.0),), aero(40, FSAE_AERO)),
        Case("liftoff_front", (fx.TyreLiftoff("front"),), big(41)),
        Case("chassis_torsion", (fx.ChassisTorsion(85944.0),), standard(42), note="1500 N m/deg"),
        Case("latency_acc", (fx.SensorLatency(acc_s=0.005),), standard(43), expect=("*latency*",)),
        Case(
            "latency_all",
            (fx.SensorLatency(acc_s=0.004, damper_s=0.002, load_s=0.003, gyro_s=0.008),),
            standard(44),
            expect=("*latency*",),
        ),
        Case("acc_gain", (fx.AccGain(0.95),), standard(45)),
        Case(
            "two_front_rate_heave",
            (fx.SpringRate("front", 33551.0), fx.HeaveSpring("front", 12000.0)),
            standard(46),
            note="front springs +12 % and a front heave spring",
        ),
        Case(
            "two_rear_damper_front_arb",
            (fx.DamperRate("rear", 1118.0), fx.ArbRate("front", 183060.0)),
            standard(47),
            note="rear dampers 0.65 x, front bar +20 %",
        ),
        Case(
            "road_damper_rear_worn",
            (fx.DamperRate("rear", 1204.0),),
            road(52),
            note="road replay sessions, rear dampers 0.7 x",
        ),
        Case(
            "half_damper_rear",
            (fx.DamperRate("rear", 1032.0),),
            half_tests(48),
            kind="half",
            note="half car (bounce-pitch on two wheelpans), rear dampers 0.6 x",
        ),
        Case(
            "quarter_spring_soft",
            (fx.SpringRate("front", 25463.0),),
            quarter_tests(49),
            kind="quarter",
            expect=("wheel_rate_*",),
            note="quarter car (FSAE front corner), spring 0.85 x",
        ),
        Case(
            "modal_clean",
            (),
            modal_tests(50),
            route="modal_only",
            note="drop and hammer tests, no road input",
        ),
        Case(
            "modal_damper_worn",
            (fx.DamperRate("front", 650.0),),
            modal_tests(51),
            route="modal_only",
            note="drop and hammer tests, front dampers 0.5 x",
        ),
    ]


# ---- running rig ---------------------------------------------------------------------------------------


def rig(*args: str) -> subprocess.CompletedProcess:
    """The caller's rig (``sys.executable -m rig``), output captured."""
    return subprocess.run(
        [sys.executable, "-m", "rig", *args], capture_output=True, text=True, timeout=TIMEOUT_S
    )


def error_line(proc: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in (proc.stderr or proc.stdout or "").strip().splitlines() if ln.strip()]
    return f"exit {proc.returncode}: {lines[-1] if lines else '(no output)'}"


def library() -> list[str]:
    """The caller's effect library names (a subprocess of its rig), [] if it cannot say."""
    code = "from rig.diagnose.effects import EFFECTS; print('\\n'.join(EFFECTS))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    return proc.stdout.split() if proc.returncode == 0 else []


def diagnose(
    sessions: list[Path], model: Path, outdir: Path
) -> tuple[dict[str, Any] | None, str | None, float]:
    t0 = time.perf_counter()
    proc = rig(
        "diagnose", *map(str, sessions), "--model", str(model), "-o", str(outdir), "--json", "--no-plots"
    )
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        return None, error_line(proc), dt
    try:
        return json.loads(proc.stdout), None, dt
    except json.JSONDecodeError:
        return None, f"not JSON on stdout: {proc.stdout.strip().splitlines()[-1:]}", dt


# ---- scoring --------------------------------------------------------------------------------------------


def param_names(result: dict[str, Any]) -> dict[str, list[str]]:
    """Effect -> parameter names, from every candidate and winner the diagnosis lists."""
    names: dict[str, list[str]] = {}

    def visit(obj: Any) -> None:
        if isinstance(obj, dict):
            if "effect" in obj and isinstance(obj.get("params"), list):
                names.setdefault(obj["effect"], [str(p) for p in obj["params"]])
            for v in obj.values():
                visit(v)
        elif isinstance(obj, list):
            for v in obj:
                visit(v)

    visit(result)
    return names


def final_fit(result: dict[str, Any]) -> list[dict[str, Any]]:
    """The final joint re-fit: [{effect, values: {param: value}}] in the order named."""
    names = param_names(result)
    out = []
    for item in result.get("final_effects") or []:
        values = item.get("values", [])
        if isinstance(values, dict):
            named = {str(k): float(v) for k, v in values.items()}
        else:
            params = item.get("params") or names.get(item["effect"]) or [f"p{i}" for i in range(len(values))]
            named = {str(p): float(v) for p, v in zip(params, values, strict=False)}
        out.append({"effect": item["effect"], "values": named})
    return out


def matches(name: str, patterns: tuple[str, ...]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def excess(result: dict[str, Any], key: str) -> float | None:
    gap = result.get(key) or {}
    value = gap.get("excess_db")
    return None if value is None else float(value)


@dataclass
class Outcome:
    """A case's result (module docstring), JSON-ready by :meth:`to_json`."""

    case: Case
    hidden: list[dict[str, Any]] = field(default_factory=list)
    in_library: bool = True
    named: list[str] = field(default_factory=list)
    fitted: list[dict[str, Any]] = field(default_factory=list)
    verdict: str = ""
    route: str | None = None
    right_first: bool | None = None
    spurious: list[str] = field(default_factory=list)
    excess_before_db: float | None = None
    excess_after_db: float | None = None
    removed: float | None = None
    modal_chi2: tuple[float, float, float] | None = None
    comparison: list[dict[str, Any]] = field(default_factory=list)
    round_trip: list[str] | None = None
    round_trip_verdict: str = ""
    error: str | None = None
    timing_s: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        c = self.case
        return _finite(
            {
                "case": c.name,
                "car": c.car,
                "kind": c.kind,
                "route_expected": c.route,
                "route": self.route,
                "noise_scale": c.noise_scale,
                "note": c.note,
                "sessions": [s.name for s in c.sessions],
                "hidden": self.hidden,
                "in_library": self.in_library,
                "named": self.named,
                "final_fit": self.fitted,
                "verdict": self.verdict,
                "right_first": self.right_first,
                "spurious": self.spurious,
                "excess_before_db": self.excess_before_db,
                "excess_after_db": self.excess_after_db,
                "excess_removed": self.removed,
                "modal_chi2_before_after_n": self.modal_chi2,
                "fitted_vs_hidden": self.comparison,
                "round_trip_named": self.round_trip,
                "round_trip_verdict": self.round_trip_verdict,
                "error": self.error,
                "timing_s": {k: round(v, 2) for k, v in self.timing_s.items()},
            }
        )


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def score(out: Outcome, result: dict[str, Any], nominal: Any, lib: list[str]) -> None:
    c = out.case
    terms = [t for e in c.effects for t in e.rig_terms(nominal)]
    expect = c.expect or tuple(t.effect for t in terms)
    out.in_library = not terms or not lib or any(matches(n, expect) for n in lib)
    out.route = result.get("route")
    out.named = [str(n) for n in result.get("named") or []]
    out.verdict = str(result.get("verdict", ""))
    out.fitted = final_fit(result)
    out.excess_before_db, out.excess_after_db = excess(result, "gap_before"), excess(result, "gap_after")
    out.removed = result.get("excess_reduction")
    if "chi2_before" in result:  # the modal-only route: the excess of the modal deltas' chi2 over N
        n = float(result.get("n_residuals") or 0)
        out.modal_chi2 = (float(result["chi2_before"]), float(result["chi2_after"]), n)
        before, after = max(out.modal_chi2[0] - n, 0.0), max(out.modal_chi2[1] - n, 0.0)
        out.removed = 1.0 - after / before if before > 0 else None
    elif out.removed is None and out.excess_before_db:
        out.removed = 1.0 - (out.excess_after_db or 0.0) / out.excess_before_db
    if not c.effects:
        out.right_first = not out.named
        out.spurious = list(out.named)
    elif out.in_library:
        out.right_first = bool(out.named) and matches(out.named[0], expect)
        out.spurious = [n for n in out.named if not matches(n, expect)]
    else:
        flagged = any(w in out.verdict.lower() for w in ("approximat", "unexplained", "not in the library"))
        out.right_first = not out.named or flagged
        out.spurious = [] if flagged else list(out.named)
    fits = {f["effect"]: f["values"] for f in out.fitted}
    for t in terms:
        fit_name = (
            t.effect
            if t.effect in fits
            else next(
                (n for n in fits if matches(n, expect) and n.rsplit("_", 1)[0] == t.effect.rsplit("_", 1)[0]),
                None,
            )
        )
        for p, truth in t.values.items():
            got = fits.get(fit_name, {}).get(p) if fit_name else None
            rel = None if got is None or truth == 0 else (got - truth) / abs(truth)
            out.comparison.append(
                {
                    "effect": t.effect,
                    "param": p,
                    "hidden": truth,
                    "fitted": got,
                    "fitted_as": fit_name,
                    "rel_error": rel,
                }
            )


# ---- one case ---------------------------------------------------------------------------------------------


def car_mapping(case: Case) -> tuple[dict[str, Any], Path]:
    source = CARS[case.car]
    _, mapping = read_car_yaml(source)
    if case.kind == "half":
        mapping = half_car_mapping(mapping)
    elif case.kind == "quarter":
        mapping = quarter_car_mapping(mapping, "fl")
    return mapping, source


def run_case(case: Case, outdir: Path, duration_s: float, lib: list[str]) -> Outcome:
    out = Outcome(case)
    mapping, source = car_mapping(case)
    nominal = car_from_mapping(mapping)
    out.hidden = [
        {**e.to_json(), "rig_terms": [t.to_json() for t in e.rig_terms(nominal)]} for e in case.effects
    ]
    t0 = time.perf_counter()
    try:
        car_path, files = write_case(
            outdir,
            car_mapping=mapping,
            source=source,
            effects=case.effects,
            tests=case.sessions,
            kind=case.kind,
            duration_s=duration_s,
            daq=DaqTruth(noise_scale=case.noise_scale),
        )
    except Exception as err:  # a simulator failure is reported with the case, the battery goes on
        out.error = f"simulate: {type(err).__name__}: {err}"
        return out
    out.timing_s["simulate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sessions = []
    for csv, mp in files:
        mcap = csv.with_suffix(".mcap")
        proc = rig("import", str(csv), "--map", str(mp), "--car", str(car_path), "-o", str(mcap))
        if proc.returncode != 0:
            out.error = f"import {csv.name}: {error_line(proc)}"
            return out
        sessions.append(mcap)
    out.timing_s["import"] = time.perf_counter() - t0
    result, err, dt = diagnose(sessions, car_path, outdir / "diag")
    out.timing_s["diagnose"] = dt
    if result is None:
        out.error = f"diagnose: {err}"
        return out
    score(out, result, nominal, lib)
    corrected = outdir / "diag" / "car_corrected.yaml"
    if out.named and corrected.exists():
        again, err, dt = diagnose(sessions, corrected, outdir / "diag_round_trip")
        out.timing_s["round_trip"] = dt
        if again is None:
            out.error = f"round trip: {err}"
        else:
            out.round_trip = [str(n) for n in again.get("named") or []]
            out.round_trip_verdict = str(again.get("verdict", ""))
    elif out.named:
        out.error = "round trip: diagnosis named effects but wrote no car_corrected.yaml"
    return out


# ---- summary and table ---------------------------------------------------------------------------------


def summary(outcomes: list[Outcome]) -> dict[str, Any]:
    """Totals over the cases (module docstring). A case that failed counts as not right first; cases
    whose hidden effect the library lacks are counted apart; the median excess removed is over the FRF
    route's cases with a hidden effect (the modal-only route's chi2 reduction is listed per case)."""
    scored = [o for o in outcomes if o.in_library or not o.case.effects]
    apart = [o for o in outcomes if o.case.effects and not o.in_library]
    removed = [
        o.removed
        for o in outcomes
        if o.removed is not None and o.case.effects and o.error is None and o.modal_chi2 is None
    ]
    trips = [o for o in outcomes if o.round_trip is not None]
    by_route = {}
    for route in dict.fromkeys(o.case.route for o in scored):
        mine = [o for o in scored if o.case.route == route]
        by_route[route] = f"{sum(bool(o.right_first) for o in mine)}/{len(mine)}"
    return _finite(
        {
            "cases": len(outcomes),
            "failed": [o.case.name for o in outcomes if o.error],
            "right_first": f"{sum(bool(o.right_first) for o in scored)}/{len(scored)}",
            "right_first_n": sum(bool(o.right_first) for o in scored),
            "scored_n": len(scored),
            "right_first_by_route": by_route,
            "outside_library": {o.case.name: o.right_first for o in apart},
            "spurious_names_total": sum(len(o.spurious) for o in outcomes),
            "median_excess_removed": statistics.median(removed) if removed else None,
            "round_trips_clean": f"{sum(not o.round_trip for o in trips)}/{len(trips)}",
            "round_trips_clean_n": sum(not o.round_trip for o in trips),
            "round_trips_n": len(trips),
        }
    )


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "-" if x is None else format(x, spec)


def markdown(outcomes: list[Outcome], summ: dict[str, Any]) -> str:
    rows = [
        "| case | hidden (physical) | hidden (rig terms) | named | final fit vs hidden | right first "
        "| spurious | excess dB (modal: chi2) before -> after (removed) | round trip | s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        hidden = "; ".join(e.describe() for e in o.case.effects) or "none"
        terms = (
            "; ".join(
                f"{t['effect']}: " + ", ".join(f"{k}={_fmt(v, '.4g')}" for k, v in t["values"].items())
                for h in o.hidden
                for t in h["rig_terms"]
            )
            or "-"
        )
        fits = "; ".join(
            f"{c['param']} {_fmt(c['fitted'], '.4g')} vs {_fmt(c['hidden'], '.4g')}"
            + (f" ({c['rel_error']:+.1%})" if c["rel_error"] is not None else "")
            for c in o.comparison
        )
        if not fits and o.fitted:
            fits = "; ".join(
                f"{f['effect']}: " + ", ".join(f"{k}={v:.4g}" for k, v in f["values"].items())
                for f in o.fitted
            )
        right = "-" if o.right_first is None else ("yes" if o.right_first else "no")
        if o.case.effects and not o.in_library:
            right += " (not in library)"
        trip = "-" if o.round_trip is None else (", ".join(o.round_trip) or "clean")
        removed = o.removed * 100 if o.removed is not None and o.case.effects else None
        excess_s = f"{_fmt(o.excess_before_db)} -> {_fmt(o.excess_after_db)} ({_fmt(removed, '.0f')} %)"
        if o.modal_chi2 is not None:
            before, after, n = o.modal_chi2
            excess_s = f"chi2 {before:.0f} -> {after:.0f} of N={n:.0f} ({_fmt(removed, '.0f')} %)"
        named = ", ".join(o.named) or "none"
        if o.error:
            named += f" **error: {o.error}**"
        rows.append(
            f"| {o.case.name} | {hidden} | {terms} | {named} | {fits or '-'} | {right} | "
            f"{', '.join(o.spurious) or '-'} | {excess_s} | {trip} | {sum(o.timing_s.values()):.0f} |"
        )
    s = summ
    rows.append("")
    med = s["median_excess_removed"]
    rows.append(
        f"Right first {s['right_first']}, spurious names {s['spurious_names_total']}, median excess "
        f"removed {_fmt(med * 100 if med is not None else None, '.0f')} %, "
        f"round trips clean {s['round_trips_clean']}; by route {s['right_first_by_route']}; outside the "
        f"library: {s['outside_library'] or '-'}; "
        f"failed: {', '.join(s['failed']) or '-'}."
    )
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--cases", default=None, help="comma-separated case names (default: all; --list shows them)"
    )
    p.add_argument(
        "--duration-s", type=float, default=30.0, help="recorded length of each session (default 30)"
    )
    p.add_argument(
        "-o", "--outdir", default=None, help="where the case folders go (default: a temporary one)"
    )
    p.add_argument("--sessions", default=None, help="keep only these sessions of each case (heave,pitch)")
    p.add_argument("--keep", action="store_true", help="keep the CSV, MAP, MCAP and diagnosis files")
    p.add_argument("--markdown", default=None, help="also write the table as Markdown to this file")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    args = p.parse_args(argv)
    table = cases()
    if args.list:
        print(json.dumps({c.name: [e.describe() for e in c.effects] or ["none"] for c in table}, indent=1))
        return 0
    if args.cases:
        wanted = [n.strip() for n in args.cases.split(",") if n.strip()]
        known = {c.name: c for c in table}
        unknown = [n for n in wanted if n not in known]
        if unknown:
            print(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(known)}", file=sys.stderr)
            return 2
        table = [known[n] for n in wanted]
    if args.sessions:
        keep = {n.strip() for n in args.sessions.split(",")}
        table = [dataclasses.replace(c, sessions=[s for s in c.sessions if s.name in keep]) for c in table]
        empty = [c.name for c in table if not c.sessions]
        if empty:
            print(f"--sessions {args.sessions}: no session left in {', '.join(empty)}", file=sys.stderr)
            return 2
    root = Path(args.outdir) if args.outdir else Path(tempfile.mkdtemp(prefix="diagnose_battery_"))
    root.mkdir(parents=True, exist_ok=True)
    lib = library()
    outcomes = []
    for case in table:
        case_dir = root / case.name
        if case_dir.exists():
            shutil.rmtree(case_dir)
        outcomes.append(run_case(case, case_dir, args.duration_s, lib))
        if not args.keep:
            shutil.rmtree(case_dir, ignore_errors=True)
    summ = summary(outcomes)
    report = {
        "rig": sys.executable,
        "library": lib,
        "duration_s": args.duration_s,
        "outdir": str(root),
        "summary": summ,
        "cases": [o.to_json() for o in outcomes],
    }
    if args.markdown:
        Path(args.markdown).write_text(markdown(outcomes, summ))
    if not args.keep and not args.outdir:
        shutil.rmtree(root, ignore_errors=True)
    json.dump(report, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
