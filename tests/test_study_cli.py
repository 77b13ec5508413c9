"""``rig sweep`` / ``rig optimise``: outputs, bad sweeps (exit 2, one line), and the rig check's car files."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from rig.cli import main
from rig.model import load_car
from rig.study import rigcheck

ROOT = Path(__file__).resolve().parents[1]
CHAMP = str(ROOT / "configs" / "cars" / "champcar_street.yaml")


def test_sweep_writes_results_summary_and_plots(tmp_path):
    out = tmp_path / "sw"
    proc = subprocess.run(
        [sys.executable, "-m", "rig", "sweep", CHAMP, "--vary", "front_damping=20:100:9",
         "--vary", "rear_damping=10:90:9", "--units", "imperial", "--n-freq", "200",
         "--metrics", "peak_heave,peak_pitch,cplv_rear", "-o", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "steepest improvement of peak_pitch: less front_damping" in proc.stdout
    assert "100.0 % 81/81 setups" in proc.stderr  # the progress bar
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 81 and "front_damping (lb/in/s)" in rows[0] and "pareto" in rows[0]
    summ = json.loads((out / "summary.json").read_text())
    assert summ["params"][0]["start"] == pytest.approx(8581.0 / 175.1268, rel=1e-6)
    assert summ["pareto_count"] == sum(int(r["pareto"]) for r in rows) > 1
    for name in ("contour_peak_heave.png", "contour_peak_pitch.png", "contour_overlay.png", "pareto.png"):
        assert (out / name).stat().st_size > 10_000
    best = {r["rank"]: r for r in summ["best"]}
    assert best["min peak_pitch"]["change"].split(", ")[1].startswith("pitch -")


def _fail(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rig: error: ") and "\n" not in err and "Traceback" not in err
    return err


def test_unknown_parameter_did_you_mean(capsys):
    err = _fail(["sweep", CHAMP, "--vary", "front_dampng=1000:2000:3", "--quiet"], capsys)
    assert "did you mean 'front_damping'" in err
    err = _fail(["sweep", CHAMP, "--vary", "corners.front.spring_n_per_n=1:2:3", "--quiet"], capsys)
    assert "did you mean 'corners.front.spring_n_per_m'" in err


@pytest.mark.parametrize(
    ("vary", "words"),
    [
        ("rear_damping=5000:1000:5", "empty range"),
        ("rear_damping=1000:5000:1", "empty range"),
        ("rear_damping=1000:5000", "expected LO:HI:N"),
        ("front_spring=-1000:100000:5", "corners.front.spring_n_per_m: must be > 0"),
        ("sprung_mass=0:700:3", "mass.sprung_kg: must be > 0"),
    ],
)
def test_bad_ranges_exit_2(vary, words, capsys):
    assert words in _fail(["sweep", CHAMP, "--vary", vary, "--quiet"], capsys)


def test_unstable_sweep_exit_2(tmp_path, capsys):
    tree = yaml.safe_load(Path(CHAMP).read_text())
    for axle in ("front", "rear"):
        tree["corners"][axle]["tyre_c_n_s_per_m"] = 0.0
    tree["corners"]["rear"]["damper_n_s_per_m"] = 0.0
    path = tmp_path / "undamped.yaml"
    path.write_text(yaml.safe_dump(tree))
    err = _fail(["sweep", str(path), "--vary", "front_damping=0,5000", "--quiet"], capsys)
    assert "unstable or undamped" in err and "corners.front.damper_n_s_per_m=0" in err


def test_other_bad_inputs_exit_2(capsys):
    assert "ISO8608:CLASS:SPEED" in _fail(
        ["sweep", CHAMP, "--vary", "front_damping=1:2:2", "--input", "ISO8608:Z:20"], capsys
    )
    assert "did you mean 'peak_pitch'" in _fail(
        ["sweep", CHAMP, "--vary", "front_damping=1:2:2", "--metrics", "peak_pich"], capsys
    )


def test_sweep_json_and_optimise_json(capsys):
    argv = ["sweep", CHAMP, "--vary", "front_damping=4000:12000:3", "--vary", "rear_arb=0:20000:3"]
    argv += ["--input", "ISO8608:C:30", "--metrics", "cplv_front,body_accel_rms", "--json"]
    assert main(argv) == 0
    summ = json.loads(capsys.readouterr().out)
    assert summ["n_setups"] == 9 and summ["input"] == "ISO8608:C:30" and summ["method"] == "frf"
    assert main(["optimise", CHAMP, "--vary", "front_damping=4000:12000", "--vary", "rear_damping=3000:15000",
                 "--metrics", "peak_pitch,peak_heave", "--front", "peak_pitch,peak_heave", "--n-front", "4",
                 "--maxiter", "10", "--n-freq", "200", "--json"]) == 0  # fmt: skip
    opt = json.loads(capsys.readouterr().out)
    pitch = [p["metrics"]["peak_pitch"] for p in opt["front"]]
    heave = [p["metrics"]["peak_heave"] for p in opt["front"]]
    assert len(pitch) == 4 and pitch[-1] <= pitch[0] and heave[0] <= heave[-1]
    assert opt["best"]["change"].startswith("pitch ")


def test_parallel_auto_keeps_a_small_time_domain_sweep_serial(tmp_path, capsys):
    # 50 setups of 0.5 s: a Dask cluster's start alone costs more than the serial run; a big FRF sweep
    # (200,000 setups) or time-domain sweep (4e6 steps) is what goes to Dask
    tree = yaml.safe_load(Path(CHAMP).read_text())
    tree["elements"] = [
        {"type": "bilinear_damper", "corner": "all", "bump_n_s_per_m": 800.0, "rebound_n_s_per_m": 2400.0}
    ]
    path = tmp_path / "bilinear.yaml"
    path.write_text(yaml.safe_dump(tree))
    argv = ["sweep", str(path), "--vary", "front_damping=4000:12000:10", "--vary", "rear_damping=3000:9000:5"]
    argv += ["--duration-s", "0.5", "--fmin", "2", "--parallel", "auto", "--json"]
    assert main(argv) == 0
    summ = json.loads(capsys.readouterr().out)
    assert summ["n_setups"] == 50 and summ["method"] == "time" and summ["scheduler"] == "serial"


def test_check_on_rig_writes_cars_and_compares(tmp_path, monkeypatch):
    car = load_car(CHAMP)
    paths = ["corners.front.damper_n_s_per_m", "corners.rear.damper_n_s_per_m"]
    seen = []

    def fake_run(options):
        seen.append(options)
        c = load_car(options.car)
        heave = 2.0 * (1 + (c.rear.damper_n_s_per_m - 5150.0) / 1e5)
        pitch = 0.6 * 5150.0 / c.rear.damper_n_s_per_m
        frfs = {name: SimpleNamespace(peak_magnitude=v) for name, v in (("heave", heave), ("pitch", pitch))}
        return SimpleNamespace(summary=SimpleNamespace(frfs=frfs), problems=[])

    res = rigcheck.check_on_rig(
        car, paths, [8000.0, 9000.0], plan="heave_sweep.yaml", outdir=tmp_path, run=fake_run,
        metric_names=("peak_heave", "peak_pitch", "cplv_rear"),
        predicted_start=np.array([2.03, 0.58, 0.2]), predicted_best=np.array([2.2, 0.35, 0.21]),
    )  # fmt: skip
    best = load_car(res.best_car)
    assert best.front.damper_n_s_per_m == 8000.0 and best.rear.damper_n_s_per_m == 9000.0
    assert load_car(res.start_car).rear.damper_n_s_per_m == 5150.0
    assert [o.car for o in seen] == [res.start_car, res.best_car]
    rows = {r.metric: r for r in res.rows}
    assert rows["peak_pitch"].measured_pct == pytest.approx(100 * (5150 / 9000 - 1))
    assert rows["peak_pitch"].predicted_pct == pytest.approx(100 * (0.35 / 0.58 - 1))
    assert rows["cplv_rear"].measured_pct is None
    assert res.sessions == {"start": str(tmp_path / "session_start"), "best": str(tmp_path / "session_best")}
    lines = rigcheck.format_rows(res.rows)
    assert "(-43 %)" in lines[2] and "n/a" in lines[3]


def _fake_sessions(monkeypatch) -> list:
    """``rig.session.run_session`` replaced by a rig whose measured pitch peak is 0.6 x 5150 / c_rear."""
    import rig.session

    seen = []

    def fake_run(options):
        seen.append(options)
        c = load_car(options.car)
        frfs = {"pitch": SimpleNamespace(peak_magnitude=0.6 * 5150.0 / c.rear.damper_n_s_per_m)}
        return SimpleNamespace(summary=SimpleNamespace(frfs=frfs), problems=["late frames"])

    monkeypatch.setattr(rig.session, "run_session", fake_run)
    return seen


def test_sweep_check_on_rig_through_the_cli(tmp_path, monkeypatch, capsys):
    seen = _fake_sessions(monkeypatch)
    out = tmp_path / "sw"
    argv = ["sweep", CHAMP, "--vary", "rear_damping=3000:15000:3", "--metrics", "peak_pitch,peak_heave"]
    argv += ["--weights", "peak_pitch=1", "--check-on-rig", "plan.yaml", "-o", str(out), "--no-plots"]
    argv += ["--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "rig check (predicted vs measured):" in text and "problem: start: late frames" in text
    summ = json.loads((out / "summary.json").read_text())
    assert list(summ)[-2:] == ["files", "rig_check"]
    best = next(r for r in summ["best"] if r["rank"] == "best objective")
    c_best = best["params"]["rear_damping (N s/m)"]
    assert load_car(seen[1].car).rear.damper_n_s_per_m == c_best
    rows = {r["metric"]: r for r in summ["rig_check"]["rows"]}
    assert rows["peak_pitch"]["measured_pct"] == pytest.approx(100 * (5150.0 / c_best - 1))
    assert rows["peak_heave"]["measured_pct"] is None


def test_optimise_check_on_rig_writes_optimum_json(tmp_path, monkeypatch, capsys):
    _fake_sessions(monkeypatch)
    out = tmp_path / "opt"
    argv = ["optimise", CHAMP, "--vary", "rear_damping=3000:15000", "--metrics", "peak_pitch,peak_heave"]
    argv += ["--maxiter", "3", "--n-freq", "100", "--check-on-rig", "plan.yaml", "-o", str(out), "--json"]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((out / "optimum.json").read_text())
    assert printed == written
    assert list(written) == [
        "car", "input", "method", "units", "start", "best", "front", "n_evaluations", "rig_check",
    ]  # fmt: skip
    (c_best,) = written["best"]["params"].values()
    rows = {r["metric"]: r for r in written["rig_check"]["rows"]}
    assert rows["peak_pitch"]["measured_pct"] == pytest.approx(100 * (5150.0 / c_best - 1))
    assert load_car(out / "best_car.yaml").rear.damper_n_s_per_m == pytest.approx(c_best)
