"""The JSON of the typed results (diagnosis, sweep, optimisation, rig check, iterate, track, import, replay):
every ``to_json()`` dumps with ``allow_nan=False`` (NaN and infinity become null) and holds the documented
keys in the documented order. The results are built by hand (or from a cheap run) with values chosen
here, so each expected key list and value is stated by the test, not taken from the code."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from rig.analysis.output_only import GENERIC_PLAN
from rig.analysis.results import ModalRow
from rig.core.results import JsonFields, jsonable
from rig.diagnose.fit import (
    AmplitudeCheck,
    Candidate,
    Check,
    Diagnosis,
    FinalEffect,
    FrfGap,
    LocalGap,
    ModalComparison,
    ModeComparison,
    Resimulation,
    SessionGap,
    State,
    StepResult,
    Unexplained,
)
from rig.diagnose.measure import Gap
from rig.diagnose.modal_only import (
    Fit,
    FittedEffect,
    MeasuredMode,
    ModalDiagnosis,
    ModalDiagnosisResult,
    ModalStep,
    ModalView,
    ModeRow,
    PoleMatch,
    pooled,
)
from rig.diagnose.report import FrfDiagnosisResult
from rig.io.replay import ReplayStats, Spread
from rig.io.session import ImportResult
from rig.iterate import IterateOptions, IterateResult, IterationRecord
from rig.iterate.report import FrfRunInfo, TargetInfo
from rig.model import load_car
from rig.study import SweepOptions, parse_vary, run_sweep
from rig.study.optimise import OptimResult, OptimumPoint, optimum_summary
from rig.study.report import summary
from rig.study.rigcheck import RigCheck, RigCheckRow
from rig.track.drive import DriveFiles, LimitCheck, summarise
from rig.track.vehicle import TrackResult

FSAE = "configs/cars/fsae.yaml"
CHAMP = "configs/cars/champcar_street.yaml"
NAN, INF = float("nan"), float("inf")


def dumped(result) -> dict:
    """``result.to_json()`` through ``json.dumps(..., allow_nan=False)`` and back."""
    return json.loads(json.dumps(result.to_json(), allow_nan=False))


# ----------------------------------------------------------------------------------------- the floor


def test_jsonable_makes_every_result_value_json_safe():
    @dataclasses.dataclass(frozen=True)
    class Inner(JsonFields):
        x: float
        z: complex

    @dataclasses.dataclass(frozen=True)
    class Outer(JsonFields):
        name: str
        inner: Inner
        rows: tuple[Inner, ...]
        arr: np.ndarray
        table: dict

    out = Outer(
        "o",
        Inner(NAN, complex(1.0, INF)),
        (Inner(np.float64(2.5), 1j),),
        np.array([1.0, np.nan]),
        {1: np.int64(3), "b": (np.bool_(True), -INF)},
    )
    assert dumped(out) == {
        "name": "o",
        "inner": {"x": None, "z": [1.0, None]},
        "rows": [{"x": 2.5, "z": [0.0, 1.0]}],
        "arr": [1.0, None],
        "table": {"1": 3, "b": [True, None]},
    }
    assert jsonable(Inner) is Inner  # a class is not a result


# ----------------------------------------------------------------------------------------- diagnosis

GAP_KEYS = ["gap_db", "floor_db", "excess_db", "chi2_per_residual"]
CANDIDATE_KEYS = [
    "effect", "title", "params", "units", "values", "std", "chi2", "delta_bic", "signature_fit", "gap",
    "signature",
]  # fmt: skip
DIAGNOSIS_KEYS = [
    "verdict", "named", "approximate", "caveats", "notes", "unexplained", "model_kinds", "gap_before",
    "gap_after",
    "excess_reduction", "steps", "checks", "final_effects", "sensor_corrections", "localisation", "modal",
    "frf_table", "amplitude_dependence", "time_domain_resimulation", "not_tested",
]  # fmt: skip


def test_gap_json_is_its_four_numbers_and_null_without_residuals():
    g = Gap(gap_db=2.0, floor_db=0.5, chi2=300.0, n=100, info=4e4)
    j = dumped(g)
    assert list(j) == GAP_KEYS
    # excess_db = (20 / ln 10) sqrt((chi2 - n) / info) = 8.686 * sqrt(200 / 4e4)
    assert j["excess_db"] == pytest.approx(20 / math.log(10) * math.sqrt(200 / 4e4))
    assert j["chi2_per_residual"] == pytest.approx(3.0)
    assert dumped(Gap(NAN, NAN)) == {
        "gap_db": None,
        "floor_db": None,
        "excess_db": 0.0,
        "chi2_per_residual": None,
    }


@pytest.fixture(scope="module")
def diagnosis() -> Diagnosis:
    car = load_car(FSAE)
    g0, g1 = Gap(1.2, 0.3, 500.0, 100, 1e4), Gap(0.4, 0.3, 110.0, 100, 1e4)
    cand = Candidate(
        effect="heave_spring_rear",
        title="rear heave spring",
        params=("k_n_per_m",),
        units=("N/m",),
        values=(25000.0,),
        std=(900.0,),
        chi2=110.0,
        delta_bic=385.0,
        signature_fit=0.97,
        gap=g1,
        signature="raises the rear heave frequency",
    )
    final = State(car, {"acc_sprung": (1.02, 0.004)}, [("heave_spring_rear", [25000.0])], car)
    analysis_row = ModalRow(
        mode="heave", fn_theory_hz=3.5, fn_undamped_hz=3.2, zeta_theory=0.3, method="circle fit",
        source="heave FRF", fn_measured_hz=(3.8,), zeta=(0.35,), zeta_std=(0.01,), reliable=True,
        unreliable_reasons=(), match_band_hz=(2.1, 5.6), extra_peaks_hz=(),
    )  # fmt: skip
    row = ModeComparison(analysis_row, (3.55,), (0.34,))
    return Diagnosis(
        base=car,
        final=final,
        steps=(StepResult((cand,), cand, final, g0, g1),),
        localisation=(
            LocalGap("heave.mcap", "heave", None, 1.2, 0.3, 0.9, 8.0, True),
            LocalGap("heave.mcap", "heave", (0.5, 4.0), 0.2, 0.3, 0.0, 0.9, False),
        ),
        modal=ModalComparison(nominal=(row,), corrected=(row,)),
        frf_table=(FrfGap("heave.mcap", "heave", 1.2, 0.4, 0.3, 0.9, 0.1),),
        gap_before=g0,
        gap_after=g1,
        amplitude=(AmplitudeCheck(("a.mcap", "b.mcap"), (0.03, 0.09), NAN, False),),
        excess_reduction=0.975,
        resimulated=Resimulation((SessionGap("a.mcap", g0),), (SessionGap("a.mcap", g1),)),
        not_tested={"friction_front": "needs amplitude dependence"},
        final_effects=(
            FinalEffect(
                "heave_spring_rear", "rear heave spring", ("rate_n_per_m",), ("N/m",), (25000.0,), (900.0,)
            ),
        ),
        checks=(Check("heave_spring_rear", 380.0, 350.0, True), Check("arb_rear", 12.0, None, False)),
        model_kinds=("full7",),
    )


def test_diagnosis_json_holds_the_documented_keys(diagnosis):
    j = dumped(diagnosis)
    assert list(j) == DIAGNOSIS_KEYS
    assert j["verdict"] == "missing effect(s): heave_spring_rear" and j["named"] == ["heave_spring_rear"]
    assert list(j["gap_before"]) == GAP_KEYS
    step = j["steps"][0]
    assert list(step) == ["winner", "candidates", "gap_before", "gap_after"]
    assert list(step["winner"]) == CANDIDATE_KEYS and step["winner"]["values"] == [25000.0]
    assert list(step["winner"]["gap"]) == GAP_KEYS
    assert j["final_effects"] == [
        {
            "effect": "heave_spring_rear", "title": "rear heave spring", "params": ["rate_n_per_m"],
            "units": ["N/m"], "values": [25000.0], "std": [900.0], "at_bound": [],
        }
    ]  # fmt: skip
    assert j["checks"] == [
        {"effect": "heave_spring_rear", "delta_bic": 380.0, "heldout_gain": 350.0, "named": True},
        {"effect": "arb_rear", "delta_bic": 12.0, "heldout_gain": None, "named": False},
    ]
    assert j["approximate"] is False and j["caveats"] == [] and j["notes"] == [] and j["unexplained"] == []
    assert j["model_kinds"] == ["full7"]
    assert j["sensor_corrections"] == {"acc_sprung": {"gain": 1.02, "latency_s": 0.004}}
    # only the significant rows; the whole band is "all"
    assert [r["band_hz"] for r in j["localisation"]] == ["all"]
    assert list(j["localisation"][0]) == [
        "session", "frf", "band_hz", "gap_db", "floor_db", "excess_db", "chi2_per_line", "significant",
    ]  # fmt: skip
    assert list(j["modal"]) == ["nominal", "corrected"]
    assert j["modal"]["nominal"][0] == {
        "mode": "heave", "fn_theory_hz": 3.5, "fn_undamped_hz": 3.2, "zeta_theory": 0.3,
        "overdamped": False, "method": "circle fit",
        "source": "heave FRF", "match_band_hz": [2.1, 5.6], "fn_measured_hz": [3.8], "zeta": [0.35],
        "zeta_std": [0.01], "extra_peaks_hz": [], "reliable": True, "unreliable_reasons": [],
        "fn_model_fit_hz": [3.55], "zeta_model_fit": [0.34],
    }  # fmt: skip
    assert list(j["frf_table"][0]) == [
        "session", "frf", "gap_before_db", "gap_after_db", "floor_db", "excess_before_db", "excess_after_db",
    ]  # fmt: skip
    assert j["amplitude_dependence"] == [
        {
            "sessions": ["a.mcap", "b.mcap"],
            "input_rms_m_per_s": [0.03, 0.09],
            "chi2_per_line": None,
            "amplitude_dependent": False,
        }
    ]
    assert list(j["time_domain_resimulation"]) == ["nominal", "corrected"]
    assert list(j["time_domain_resimulation"]["nominal"][0]) == ["session", *GAP_KEYS]
    assert j["not_tested"] == {"friction_front": "needs amplitude dependence"}


def test_approximate_diagnosis_says_where_the_residual_is(diagnosis):
    """With residual left (issue 15): the verdict calls the named effects an approximation and says where;
    with nothing named it says that nothing in the library explains it."""
    left = Unexplained((6.0, 9.0), ("pitch", "damper-velocity"), ("pitch.mcap",), 420.0, 9.5)
    note = "unexplained residual at 6-9 Hz in the pitch and damper-velocity FRFs"
    d = dataclasses.replace(diagnosis, unexplained=(left,), caveats=(note,))
    j = dumped(d)
    assert j["verdict"] == f"best approximation: heave_spring_rear ({note})" and j["approximate"] is True
    assert j["unexplained"] == [
        {
            "band_hz": [6.0, 9.0], "frfs": ["pitch", "damper-velocity"], "sessions": ["pitch.mcap"],
            "excess_chi2": 420.0, "sigmas": 9.5,
        }
    ]  # fmt: skip
    none = dataclasses.replace(d, final=dataclasses.replace(d.final, added=[]), final_effects=())
    assert none.verdict == f"no effect of the library explains the residual: {note}"


def test_no_resimulation_and_no_winner_give_empty_json(diagnosis):
    step = dataclasses.replace(diagnosis.steps[0], winner=None)
    d = dataclasses.replace(diagnosis, resimulated=None, steps=(step,))
    j = dumped(d)
    assert j["time_domain_resimulation"] == {}
    assert j["steps"][0]["winner"] is None


def test_frf_route_result_json_and_read_stage(diagnosis, tmp_path):
    res = FrfDiagnosisResult(
        diagnosis=diagnosis, files=(str(tmp_path / "report.md"),), timing_s={"read": 0.5, "total": 2.0}
    )
    res = res.with_stage("read", 0.25)
    assert res.route == "frf" and res.verdict == diagnosis.verdict and res.named == ["heave_spring_rear"]
    assert res.timing_s == {"read": 0.75, "total": 2.25}
    j = dumped(res)
    assert list(j) == ["route", *DIAGNOSIS_KEYS, "files", "timing_s"]
    assert j["route"] == "frf" and j["files"] == [str(tmp_path / "report.md")]


def test_modal_only_result_json_holds_the_documented_keys(tmp_path):
    car = load_car(FSAE)
    fe = FittedEffect("unsprung_mass_rear", "rear unsprung mass", "moves the rear wheel hop", ("dm_kg",),
                      ("kg",), (3.1,), (0.2,))  # fmt: skip
    fit = Fit((fe,), chi2=12.0, delta_bic=40.0)
    amplitude = {"acc_sprung_fl": 0.135, "acc_unsprung_fl": 1.0}
    mode = MeasuredMode("hammer.mcap", "hammer", "hop", 15.0, 0.03, 0.2, 0.01, amplitude, 1.0)
    pooled_mode = dataclasses.replace(pooled([mode]), label="wheel_hop_heave")
    row = ModeRow(
        sessions=("hammer.mcap",),
        sources=("hammer",),
        mode="wheel_hop_heave",
        n_repeats=1,
        fn_measured_hz=15.0,
        sigma_fn_hz=0.2,
        spread_fn_hz=0.0,
        zeta_measured=0.03,
        sigma_zeta=0.01,
        spread_zeta=0.0,
        nominal=PoleMatch("wheel_hop_heave", 14.2, 0.025),
        corrected=PoleMatch(None, None, None),
        ratios={"sprung/unsprung": {"measured": 0.135, "nominal": 0.12, "corrected": None}},
    )
    view = ModalView(kind="full7", corner="fl", roles=("acc_sprung_fl", "acc_unsprung_fl"))
    d = ModalDiagnosis(
        base=car,
        car=car,
        added=(("unsprung_mass_rear", [3.1]),),
        view=view,
        plan=GENERIC_PLAN,
        meas=(pooled_mode,),
        steps=(ModalStep(80.0, (fit,), "unsprung_mass_rear", fit), ModalStep(12.0, (), None)),
        table=(row,),
        chi2_before=80.0,
        chi2_after=12.0,
        n=10,
        final=fit,
        not_tested={"arb_front": "does not change the quarter model's poles"},
        notes=("hammer.mcap: 4 hammer blow(s)",),
    )
    res = ModalDiagnosisResult(
        diagnosis=d, files=("car_corrected.yaml",), timing_s={"identify": 1.0, "total": 1.0}
    )
    res = res.with_stage("read", 0.5)
    j = dumped(res)
    assert list(j) == [
        "route", "mode", "model_kind", "verdict", "named", "final_effects", "unexplained", "chi2_before",
        "chi2_after", "n_residuals", "noise_floor_chi2", "steps", "modes", "measured", "plan", "view",
        "not_tested", "notes", "files", "timing_s",
    ]  # fmt: skip
    assert j["route"] == "modal_only" and j["verdict"] == "missing effect(s): unsprung_mass_rear"
    assert j["model_kind"] == "full7" and j["unexplained"] == []
    assert j["noise_floor_chi2"] == pytest.approx(23.209, abs=1e-3)  # chi2 0.99 quantile, 10 dof (tables)
    assert j["timing_s"] == {"identify": 1.0, "total": 1.5, "read": 0.5}
    assert j["final_effects"] == [
        {
            "effect": "unsprung_mass_rear",
            "title": "rear unsprung mass",
            "signature": "moves the rear wheel hop",
            "params": ["dm_kg"],
            "units": ["kg"],
            "values": [3.1],
            "std": [0.2],
        }
    ]
    # the joint re-fit only on a step with a winner
    assert list(j["steps"][0]) == ["chi2_before", "candidates", "winner", "joint"]
    assert list(j["steps"][1]) == ["chi2_before", "candidates", "winner"] and j["steps"][1]["winner"] is None
    assert list(j["steps"][0]["joint"]) == ["effects", "chi2", "delta_bic"]
    assert j["modes"][0] == {
        "sessions": ["hammer.mcap"], "sources": ["hammer"], "mode": "wheel_hop_heave", "n_repeats": 1,
        "fn_measured_hz": 15.0, "sigma_fn_hz": 0.2, "spread_fn_hz": 0.0, "zeta_measured": 0.03,
        "sigma_zeta": 0.01, "spread_zeta": 0.0, "mode_nominal": "wheel_hop_heave", "fn_nominal_hz": 14.2,
        "zeta_nominal": 0.025, "mode_corrected": None, "fn_corrected_hz": None, "zeta_corrected": None,
        "ratios": {"sprung/unsprung": {"measured": 0.135, "nominal": 0.12, "corrected": None}},
    }  # fmt: skip
    # measured ratios are stored as logs and written as ratios; a pooled mode lists its repeats
    measured = j["measured"][0]
    assert measured["ratios"] == {"sprung/unsprung": pytest.approx(0.135)}
    assert list(measured) == [
        "label", "band", "fn_hz", "zeta", "sigma_fn_hz", "sigma_zeta", "spread_fn_hz", "spread_zeta",
        "ratios", "ratio_roles", "repeats", "n_repeats", "sessions", "sources",
    ]  # fmt: skip
    assert list(measured["repeats"][0]) == [
        "session", "source", "band", "fn_hz", "zeta", "fn_std_hz", "zeta_std", "amplitude", "weight",
        "resolved", "sigma_fn_hz", "sigma_zeta", "ratios",
    ]  # fmt: skip
    assert measured["repeats"][0]["ratios"] == {"sprung/unsprung": pytest.approx(0.135)}
    assert list(j["plan"]) == [
        "hop_band_hz", "body_band_hz", "hop_window_s", "hop_rows_s", "body_window_s", "body_rows_s",
        "settle_s", "basis",
    ]  # fmt: skip
    assert j["view"] == {"kind": "full7", "corner": "fl", "roles": ["acc_sprung_fl", "acc_unsprung_fl"]}
    assert j["not_tested"] == {"arb_front": "does not change the quarter model's poles"}


# ----------------------------------------------------------------------------------------- studies

SWEEP_KEYS = [
    "car", "car_path", "input", "v_peak_m_per_s", "band_hz", "n_freq", "method", "assembly", "scheduler",
    "duration_s", "dt_s", "units", "params", "n_setups", "wall_s", "metrics", "start", "min", "max",
    "weights", "best", "top_objective", "pareto_count", "steepest_improvement", "chunks", "chunk_size",
]  # fmt: skip


def _rig_check() -> RigCheck:
    row = RigCheckRow("peak_pitch", "pitch", 0.58, 0.35, NAN, 0.6, None, None)
    return RigCheck(
        "heave_sweep.yaml", "start_car.yaml", "best_car.yaml", {"start": "s", "best": "b"}, (row,), ()
    )


def test_sweep_summary_json_holds_the_documented_keys():
    car = load_car(CHAMP)
    params = [parse_vary(car, "front_damping=4000:12000:3"), parse_vary(car, "rear_damping=3000:15000:2")]
    result = run_sweep(car, params, SweepOptions(n_freq=50))
    summ = summary(result, weights={"peak_pitch": 1.0}, top=2)
    j = dumped(summ)
    assert list(j) == SWEEP_KEYS  # no files, no rig check
    assert j["n_setups"] == 6 and j["chunks"] == 1 and j["chunk_size"] == 500
    assert j["weights"] == {"peak_heave": 0.0, "peak_pitch": 1.0}
    assert list(j["params"][0]) == ["name", "path", "unit", "n", "start"]
    assert j["params"][0]["start"] == pytest.approx(car.front.damper_n_s_per_m)
    assert [r["rank"] for r in j["best"]] == ["min peak_heave", "min peak_pitch", "best objective"]
    assert list(j["best"][0]) == ["rank", "setup", "params", "metrics", "change"]
    assert len(j["top_objective"]) == 2 and list(j["top_objective"][0]) == [
        "setup",
        "objective",
        "params",
        "change",
    ]
    with_all = dumped(
        dataclasses.replace(summ, files=("results.csv", "summary.json"), rig_check=_rig_check())
    )
    assert list(with_all) == [*SWEEP_KEYS, "files", "rig_check"]
    check = with_all["rig_check"]
    assert list(check) == ["plan", "start_car", "best_car", "sessions", "rows", "problems"]
    assert check["rows"][0] == {
        "metric": "peak_pitch", "label": "pitch", "predicted_start": 0.58, "predicted_best": 0.35,
        "predicted_pct": None, "measured_start": 0.6, "measured_best": None, "measured_pct": None,
    }  # fmt: skip


def test_optimum_summary_json_and_display_units():
    car = load_car(CHAMP)
    params = (parse_vary(car, "front_damping=4000:12000", bounds_only=True),)
    names = ("peak_heave", "peak_pitch")
    best = OptimumPoint(
        np.array([6000.0]), np.array([1.9, 0.4]), "pitch -30 %, heave -5 %", {"peak_pitch": -30.0}
    )
    front = (OptimumPoint(np.array([9000.0]), np.array([2.0, 0.3]), "pitch -48 %", {"peak_pitch": INF}),)
    res = OptimResult(
        car=car,
        params=params,
        options=SweepOptions(metrics=names),
        metric_names=names,
        start_values=np.array([4000.0]),
        start_metrics=np.array([2.0, 0.58]),
        best=best,
        front=front,
        n_evaluations=120,
    )
    j = dumped(optimum_summary(res))
    assert list(j) == ["car", "input", "method", "units", "start", "best", "front", "n_evaluations"]
    assert j["start"] == {
        "params": {"front_damping (N s/m)": 4000.0},
        "metrics": {"peak_heave": 2.0, "peak_pitch": 0.58},
    }
    assert list(j["best"]) == ["params", "metrics", "change", "percent"]
    assert list(j["front"][0]) == ["params", "metrics", "change"]
    imperial = dumped(dataclasses.replace(optimum_summary(res, units="imperial"), rig_check=_rig_check()))
    assert imperial["units"] == "imperial" and list(imperial)[-1] == "rig_check"
    (col, value), = imperial["best"]["params"].items()  # fmt: skip
    assert "lb" in col and value == pytest.approx(6000.0 / 175.1268, rel=1e-6)  # 1 lb s/in = 175.1268 N s/m


# ----------------------------------------------------------------------------------------- iterate


def test_iterate_result_json_holds_the_documented_keys(tmp_path):
    opts = IterateOptions(mode="psd")
    rec = IterationRecord(
        iteration=1,
        label="iter_01",
        rms_error={"damper_fl": 0.05},
        rms_error_broadband={"damper_fl": 0.07},
        psd_error_db={"damper_fl": INF},
        drive_peak_m=0.004,
        drive_rms_m=0.001,
        wall_s=2.0,
        offset_s=0.0,
        extra={"psd_band_db": {"damper_fl": [0.5, -0.2]}},
    )
    res = IterateResult(
        mode="psd",
        converged=False,
        stop="max_iter",
        reason="reached --max-iter 1",
        records=(rec,),
        best=1,
        outdir=tmp_path,
        channels=("damper_fl",),
        tolerance=opts.tolerance,
        target=TargetInfo("target.mcap", 10.0, 500.0, 2.0),
        drive_t0_in_target_s=0.0,
        pad_s=2.0,
        options=opts,
        wall_s=30.0,
        files={"drive": str(tmp_path / "drive.csv")},
    )
    keys = [
        "mode", "converged", "stop", "reason", "tolerance", "channels", "iterations", "best_iteration",
        "best", "records", "files", "target", "drive_t0_in_target_s", "pad_s", "options", "wall_s",
    ]  # fmt: skip
    j = dumped(res)
    assert list(j) == keys  # no baseline, no FRF run
    assert j["iterations"] == 1 and j["tolerance"] == 1.0
    assert j["best"] == j["records"][0] and j["best"]["psd_error_db"] == {"damper_fl": None}
    assert list(j["best"]) == [
        "iteration", "label", "rms_error", "rms_error_broadband", "psd_error_db", "drive_peak_m",
        "drive_rms_m", "wall_s", "offset_s", "extra",
    ]  # fmt: skip
    assert j["target"] == {"source": "target.mcap", "duration_s": 10.0, "fs_hz": 500.0, "t0_s": 2.0}
    assert j["options"]["band_hz"] == [0.8, 30.0] and j["options"]["mode"] == "psd"
    frf = FrfRunInfo(16.0, 3.0, 0.01, 14.2, {"damper_fl": 0.97})
    full = dumped(dataclasses.replace(res, baseline="plain replay not run: stroke", frf=frf))
    assert list(full) == [*keys, "baseline", "frf"]
    assert list(full["frf"]) == [
        "duration_s",
        "wall_s",
        "reg",
        "condition_median",
        "multiple_coherence_median",
    ]
    assert dataclasses.replace(res, records=()).to_json()["best"] is None


# ----------------------------------------------------------------------------------------- track


def _track_result(path: bool) -> TrackResult:
    n = 3001
    k = np.arange(n)
    t = k * 1e-3
    ones = np.ones((1, n))
    channels = {
        "vx_m_per_s": np.linspace(10.0, 20.0, n)[None],
        "vy_m_per_s": 0 * ones,
        "ax_m_per_s2": 2.0 * ones,
        "ay_m_per_s2": np.sin(2 * np.pi * t)[None],
        "yaw_rate_rad_per_s": 0 * ones,
        "steer_rad": np.radians(np.linspace(0.0, 3.0, n))[None],
        "slip_angle_rad": np.zeros((4, n)),
        "slip_ratio": np.zeros((4, n)),
        "fz_n": np.vstack([np.full(n, 700.0)] * 3 + [np.where(k > 2000, 0.0, 700.0)]),
        "downforce_n": 0 * ones,
        "actuator_force_n": np.zeros((3, n)),
        "drive_torque_n_m": 50.0 * ones,
        "brake_torque_n_m": 0 * ones,
        "diff_locked": (k < 750)[None].astype(float),
        "speed_target_m_per_s": 20.0 * ones,
    }
    if path:
        channels["path_s_m"] = np.linspace(0.0, 45.0, n)[None]
        channels["path_offset_m"] = np.linspace(-0.1, 0.2, n)[None]
    loads = dict.fromkeys(("fl", "fr", "rl", "rr"), 700.0)
    return TrackResult(
        t,
        channels,
        ("aero_front", "aero_rl", "aero_rr"),
        loads,
        285.0,
        1e-3,
        {"manoeuvre": "test", "distance_m": 45.0},
    )


def test_track_summary_values_and_json(tmp_path):
    s = summarise(_track_result(path=False))
    assert s.speed_m_per_s == (10.0, 20.0) and s.duration_s == pytest.approx(3.0)
    assert s.steer_deg == pytest.approx((0.0, 3.0))
    assert s.wheel_lift_samples == 1000  # rr off the ground for t > 2 s
    assert s.diff_locked_fraction == pytest.approx(750 / 3001)
    assert s.speed_error_m_per_s == pytest.approx((0.0, 10.0))
    j = dumped(s)
    assert list(j)[:2] == ["manoeuvre", "distance_m"]  # the run's information first
    assert "path_offset_m" not in j and "drive" not in j
    assert j["tyre_load_n"]["rr"] == [0.0, 700.0]
    on_path = summarise(_track_result(path=True))
    assert on_path.path_distance_m == 45.0 and on_path.path_offset_m == pytest.approx((-0.1, 0.2))
    drive = DriveFiles(tmp_path / "w.csv", tmp_path / "a.csv", tmp_path / "p.yaml", 200.0, 1.0, 1.0, 5.0, 0.8)
    limits = LimitCheck(False, "too much", {"force_max_n": 900.0}, (-500.0, 800.0), 1e4, 2e4, 0.842)
    j = dumped(on_path.with_drive(drive, limits))
    assert list(j)[-3:] == ["path_offset_m", "path_distance_m", "drive"]
    assert j["drive"] == {
        "plan": str(tmp_path / "p.yaml"), "wheelpan": str(tmp_path / "w.csv"),
        "aero": str(tmp_path / "a.csv"), "duration_s": 5.0, "manoeuvre_starts_at_s": 1.0, "aero_scale": 0.8,
        "within_limits": False, "limit_message": "too much", "peaks": {"force_max_n": 900.0},
        "force_limits_n": [-500.0, 800.0], "peak_force_rate_n_per_s": 1e4, "force_rate_limit_n_per_s": 2e4,
        "suggested_aero_scale": 0.842,
    }  # fmt: skip


# ----------------------------------------------------------------------------------------- import, replay


def test_import_result_json(tmp_path):
    roles = {
        "acc_sprung_fl": {"channel": "AccFL", "method": "on-grid", "snap_shift_s": NAN},
        "damper_fl": {"channel": "PotFL", "method": "linear"},
        "damper_fr": {"channel": "PotFR", "method": "linear"},
    }
    res = ImportResult(tmp_path / "s.mcap", "candump", 500.0, 2500, 0.0, roles, ("late frame",), 12)
    assert res.duration_s == 5.0 and res.methods == ["linear", "on-grid"]
    j = dumped(res)
    assert list(j) == [
        "output",
        "format",
        "rate_hz",
        "samples",
        "t0_s",
        "duration_s",
        "raw_frames",
        "skipped",
        "roles",
        "warnings",
    ]
    assert j["output"] == str(tmp_path / "s.mcap") and j["warnings"] == ["late frame"]
    assert j["roles"]["acc_sprung_fl"]["snap_shift_s"] is None


def test_replay_stats_spread_and_json():
    stats = ReplayStats(
        frames_sent=4,
        loops=1,
        duration_s=1.0,
        recorded_s=1.0,
        lateness_s=np.array([0.001, -0.003, 0.002, 0.0]),
        spacing_error_s=np.array([]),
    )
    # |lateness| sorted 0, 1, 2, 3 ms: median 1.5 ms, 99th percentile 2 + 0.97 ms (linear), max 3 ms
    late = stats.lateness
    assert (late.p50, late.p99, late.max) == pytest.approx((0.0015, 0.00297, 0.003))
    assert stats.spacing_error == Spread(0.0, 0.0, 0.0)
    j = dumped(stats)
    assert list(j) == [
        "frames_sent",
        "loops",
        "duration_s",
        "recorded_s",
        "stopped",
        "lateness_s",
        "spacing_error_s",
    ]
    assert j["stopped"] == "completed" and list(j["lateness_s"]) == ["p50", "p99", "max"]
    assert j["spacing_error_s"] == {"p50": 0.0, "p99": 0.0, "max": 0.0}


def test_results_are_frozen(diagnosis):
    with pytest.raises(dataclasses.FrozenInstanceError):
        diagnosis.excess_reduction = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        ReplayStats(0, 0, 0.0, 0.0, np.zeros(0), np.zeros(0)).loops = 2  # type: ignore[misc]
