"""A simulated seven-post session through the analysis: H1 vs the analytic FRF, outputs and exports.

The session is the nominal Champcar (configs/cars/champcar_street.yaml) simulated by rig.model under a
random heave input (white wheelpan velocity, 30 mm/s RMS, 0.3-22 Hz), sampled at the DBC rate
(200 Hz) and written as MCAP with DBC quantisation; the car YAML is attached, so the analysis
compares with the same car.
"""

import csv
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from rig.analysis.frf import FrfOptions
from rig.analysis.modal_id import CircleFit
from rig.analysis.pipeline import ProcessOptions, analyse_session, modal_table
from rig.analysis.reader import read_session
from rig.analysis.report import write_outputs
from rig.analysis.results import AnalysisSummary
from rig.analysis.synth import SynthOptions, simulated_session
from rig.model import build_model, load_car
from rig.model.frf import frf as model_frf
from rig.model.modal import modes

CAR = Path(__file__).resolve().parents[1] / "configs" / "cars" / "champcar_street.yaml"
OPTIONS = ProcessOptions(frf=FrfOptions(nperseg=4096))


@pytest.fixture(scope="module")
def heave_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_session(
        tmp_path_factory.mktemp("session") / "heave.mcap", CAR, duration_s=120.0, kind="heave"
    )


@pytest.fixture(scope="module")
def analysis(heave_session: Path):
    return analyse_session(read_session(heave_session), OPTIONS)


# FRF name -> (model output, derivative order of that output, order shown): the analytic FRF is
# rig.model.frf's "heave" input (all four wheelpans, with their velocity), converted to the shown kind.
ANALYTIC = {
    "heave": ("z_s", 0),
    "pitch": ("theta_p", 0),
    "sprung_fl": ("acc_fl", 2),
    "sprung_rr": ("acc_rr", 2),
    "unsprung_fl": ("z_u_fl", 0),
    "unsprung_rl": ("z_u_rl", 0),
    "cp_load_fl": ("f_cp_fl", 0),
    "cp_load_rr": ("f_cp_rr", 0),
    "damper_vel_fl": ("damper_v_fl", 1),
    "damper_vel_rl": ("damper_v_rl", 1),
}


def test_h1_equals_the_analytic_frf_where_coherence_is_high(analysis) -> None:
    """Must-show: within 2 % magnitude and 2 degrees wherever coherence > 0.95 (0.5-20 Hz).

    Lines the Welch resolution cannot resolve are held to 10 % and 5 degrees instead:
    window smoothing biases H1 in proportion to the curvature of ln|H| across the Hann main lobe
    (+-2 lines), so lines with ``|ln|H(f+2df)| + ln|H(f-2df)| - 2 ln|H(f)|| > 0.01`` (the lowest
    lines of the heave-input pitch FRF, which rises as f^4.6, and the anti-resonance of the rear
    corner near 9.9 Hz). At most 5 % of the checked lines are exempt.
    """
    car = load_car(CAR)
    model = build_model(car, "full7")
    f = analysis.frfs.f_hz
    specs = {s.name: s for s in analysis.specs}
    jw = 2j * np.pi * f
    checked = exempt = 0
    for name, (out, order) in ANALYTIC.items():
        h_model = model_frf(model, f, inputs=["heave"], outputs=[out])[0, 0]
        spec = specs[name]
        with np.errstate(divide="ignore", invalid="ignore"):
            h_model = h_model * jw ** (spec.shown_output_order - order) / jw**spec.shown_input_order
            log_mag = np.log(np.abs(h_model))
        curvature = np.zeros_like(f)
        curvature[2:-2] = np.abs(log_mag[4:] + log_mag[:-4] - 2 * log_mag[2:-2])
        ok = (analysis.coherence[name] > 0.95) & (f >= 0.5) & (f <= 20.0)
        assert ok.sum() > 300, name
        h = analysis.shown[name]
        mag_err = np.abs(np.abs(h[ok]) / np.abs(h_model[ok]) - 1)
        phase_err = np.degrees(np.abs(np.angle(h[ok] / h_model[ok])))
        steep = curvature[ok] > 0.01
        assert mag_err[~steep].max() < 0.02, (name, mag_err[~steep].max())
        assert mag_err[steep].max(initial=0.0) < 0.10, name
        assert phase_err[~steep].max() < 2.0, (name, phase_err[~steep].max())
        assert phase_err[steep].max(initial=0.0) < 5.0, name
        checked += int(ok.sum())
        exempt += int(steep.sum())
    assert checked > 3000
    assert exempt < 0.05 * checked


def test_heave_transmissibility_is_one_at_low_frequency(analysis) -> None:
    f = analysis.frfs.f_hz
    k = np.argmin(np.abs(f - 0.6))
    assert abs(analysis.shown["heave"][k]) == pytest.approx(1.0, abs=0.05)  # 1 at 0 Hz, +3 % by 0.6 Hz


def test_model_overlay_and_gap_metric(analysis) -> None:
    gaps = {n: v.gap_db for n, v in analysis.summary.frfs.items() if v.lines_trusted}
    assert gaps["heave"] < 0.1 and gaps["pitch"] < 0.2
    assert all(g < 0.5 for g in gaps.values()), gaps
    assert analysis.summary.reference_input.startswith("wheelpan_")


def test_modal_table_has_seed_000_form(analysis) -> None:
    rows = {r.mode: r for r in analysis.summary.modal_table}
    assert {"heave", "pitch", "roll"} <= set(rows)
    heave = rows["heave"]
    # Model pole of the heave mode: |lambda|/2pi = 4.32 Hz, zeta 0.384 (undamped K-M value 3.54 Hz).
    assert heave.fn_undamped_hz == pytest.approx(3.54, abs=0.01)
    assert len(heave.fn_measured_hz) == 1 and len(heave.zeta) == 1
    # 120 s with 4096-sample blocks: 20 averages, a clean arc -> a reliable fit, no extra peaks.
    assert heave.reliable and heave.unreliable_reasons == () and heave.extra_peaks_hz == ()
    # The circle fit of the base-excitation relative-motion FRF recovers the pole (heavily damped).
    assert heave.fn_measured_hz[0] == pytest.approx(heave.fn_theory_hz, rel=0.02)
    assert heave.zeta[0] == pytest.approx(heave.zeta_theory, rel=0.05)


@pytest.fixture(scope="module")
def processed(analysis, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, AnalysisSummary]:
    """The outputs of ``rig process`` (report.write_outputs, the last step of process_session) for the
    already analysed session: reading and analysing it a second time would check nothing new."""
    out = tmp_path_factory.mktemp("processed")
    return out, write_outputs(analysis, out, OPTIONS)


def test_process_session_writes_report_plots_and_exports(processed) -> None:
    out, summary = processed
    loaded = json.loads((out / "summary.json").read_text())
    assert loaded == summary.to_json()
    assert loaded["modal_table"] == [r.to_json() for r in summary.modal_table]
    assert {"frf_body.png", "nyquist_heave.png"} <= set(loaded["files"]["plots"]) == set(summary.files.plots)
    for name in loaded["files"]["plots"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    assert "| heave |" in report and "Modal table" in report
    with (out / "frf.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:3] == ["f_hz", "heave_re", "heave_im"]
    assert len(rows) - 1 == 2049


def test_uff58_round_trip_with_pyuff(processed, analysis) -> None:
    pyuff = pytest.importorskip("pyuff")
    out, _ = processed
    sets = pyuff.UFF(str(out / "frf.uff")).read_sets()
    sets = sets if isinstance(sets, list) else [sets]
    assert len(sets) == len(analysis.specs)
    first = sets[0]
    assert first["type"] == 58 and first["func_type"] == 4
    assert np.allclose(first["x"], analysis.frfs.f_hz, atol=1e-3)
    h = np.nan_to_num(analysis.shown[analysis.specs[0].name])
    assert np.allclose(first["data"], h, rtol=1e-9, atol=1e-12 * np.abs(h).max())


# UFF58 record 6 direction and records 9-10 (type, length exp, force exp) per FRF family, written out by
# hand from the dataset 58 definition and rig.model's axes (x forward, y left, z up; pitch nose up is a
# rotation about -Y, roll left side up about +X); the reference is a wheelpan displacement, +Z, except
# for the contact-patch load (per input acceleration) and the damper (per input velocity).
UFF_EXPECTED = {
    "heave": (3, (8, 1, 0), (8, 1, 0)),
    "pitch": (-5, (8, 0, 0), (8, 1, 0)),
    "roll": (4, (8, 0, 0), (8, 1, 0)),
    "sprung": (3, (8, 1, 0), (8, 1, 0)),
    "unsprung": (3, (8, 1, 0), (8, 1, 0)),
    "cp_load": (3, (9, 0, 1), (12, 1, 0)),
    "damper_vel": (3, (11, 1, 0), (11, 1, 0)),
}


def test_uff58_sets_directions_and_data_types_per_degree_of_freedom(processed) -> None:
    pyuff = pytest.importorskip("pyuff")
    out, _ = processed
    sets = pyuff.UFF(str(out / "frf.uff")).read_sets()
    seen = set()
    for ds in sets if isinstance(sets, list) else [sets]:
        name = ds["id1"].strip()
        family = name if name in UFF_EXPECTED else name.rsplit("_", 1)[0]
        direction, num, den = UFF_EXPECTED[family]
        seen.add(family)
        assert (ds["rsp_dir"], ds["ref_dir"]) == (direction, 3), name
        got_num = (ds["ordinate_spec_data_type"], ds["ordinate_len_unit_exp"], ds["ordinate_force_unit_exp"])
        got_den = (ds["orddenom_spec_data_type"], ds["orddenom_len_unit_exp"], ds["orddenom_force_unit_exp"])
        assert (got_num, got_den) == (num, den), name
        assert ds["abscissa_spec_data_type"] == 18
    assert {"heave", "pitch", "sprung", "cp_load", "damper_vel"} <= seen


def _fit(fn_hz: float, n_points: int = 40, residual_rel: float = 0.01) -> CircleFit:
    return CircleFit(
        fn_hz=fn_hz, zeta=0.2, zeta_std=0.01, n_pairs=100, center=1j, radius=1.0, f_lo_hz=fn_hz - 2,
        f_hi_hz=fn_hz + 2, n_points=n_points, damping_form="viscous", diameter=-2j, residual_rel=residual_rel,
    )


def test_modal_table_takes_one_fit_per_mode_nearest_the_pole_and_flags_unreliable_fits() -> None:
    """The short-session pitch FRF's three fits (9.56, 11.5, 12.9 Hz) against the 9.03 Hz pole."""
    pole = SimpleNamespace(name="pitch", wn_hz=9.03, fn_hz=7.13, zeta=0.16, energy={}, overdamped=False)
    circles = {"pitch": [_fit(12.9), _fit(9.56), _fit(11.5)]}
    [_, pitch, _] = modal_table([pole], circles, {}, n_averages=1)
    assert pitch.fn_measured_hz == (9.56,) and len(pitch.zeta) == 1
    assert sorted(pitch.extra_peaks_hz) == [11.5, 12.9]
    assert pitch.match_band_hz == pytest.approx((0.6 * 9.03, 1.6 * 9.03))
    assert not pitch.reliable and "1 average" in pitch.unreliable_reasons[0]
    [_, ok, _] = modal_table([pole], circles, {}, n_averages=20)
    assert ok.reliable and ok.unreliable_reasons == ()
    [_, short, _] = modal_table([pole], {"pitch": [_fit(9.5, n_points=6)]}, {}, n_averages=20)
    assert not short.reliable and "arc has 6 points" in short.unreliable_reasons[0]
    [_, ragged, _] = modal_table([pole], {"pitch": [_fit(9.5, residual_rel=0.16)]}, {}, n_averages=20)
    assert not ragged.reliable and "off the circle by 16%" in ragged.unreliable_reasons[0]
    [_, far, _] = modal_table([pole], {"pitch": [_fit(20.0)]}, {}, n_averages=20)
    assert far.fn_measured_hz == () and far.extra_peaks_hz == (20.0,) and not far.reliable


def test_an_overdamped_model_mode_is_matched_to_no_circle_fit() -> None:
    """The Champcar's roll mode has two real poles: a circle fit near its |lambda| is an extra peak, not
    its measurement, and the markdown table says overdamped instead of a pseudo damping ratio."""
    roll = next(m for m in modes(build_model(load_car(CAR))) if m.name == "roll")
    assert roll.overdamped and roll.zeta > 1
    [_, _, row] = modal_table([roll], {"roll": [_fit(roll.wn_hz)]}, {}, n_averages=20)
    assert row.overdamped and row.fn_measured_hz == () and row.extra_peaks_hz == (roll.wn_hz,)
    assert not row.reliable and "overdamped" in row.unreliable_reasons[0]
    assert row.to_json()["overdamped"] is True


def test_short_session_notes_one_average_and_reports_no_band_edge_peaks(tmp_path: Path) -> None:
    """4 s of random pitch input with the default 8 s blocks: one Welch average, said in the notes;
    every mode has at most one measured fn, none reliable; no FRF or half-power peak on a band edge."""
    path = simulated_session(
        tmp_path / "short.mcap", CAR, duration_s=4.0, kind="pitch", options=SynthOptions(jitter_s=0.02)
    )
    a = analyse_session(read_session(path))
    assert a.summary.frf.n_averages == 1
    assert any(n.startswith("n_averages = 1: a 4.0 s record with 8 s blocks") for n in a.summary.notes)
    assert all(len(r.fn_measured_hz) <= 1 and not r.reliable for r in a.summary.modal_table)
    assert a.summary.session.lost == a.summary.session.logger_lost == 0
    f = a.frfs.f_hz
    band = f[(f >= 0.5) & (f <= 20.0)]
    edge = (band[0], band[-1])
    for picks in a.summary.half_power.values():
        assert all(edge[0] < p.fn_hz < edge[1] for p in picks)
    for v in a.summary.frfs.values():
        assert not np.isfinite(v.peak_f_hz) or edge[0] < v.peak_f_hz < edge[1]


# summary.json keys, as documented in rig.analysis.results (and read by users and other tests)
SUMMARY_KEYS = [
    "session", "car", "reference_input", "input_quantity", "fs_hz", "frf", "estimator", "frfs",
    "modal_table", "circle_fits", "half_power", "decay_fits", "theory_modes", "notes",
]  # fmt: skip
SESSION_KEYS = [
    "path", "file_bytes", "bytes_read", "truncated", "read_error", "roles", "messages", "frames", "lost",
    "logger_lost", "duration_s", "metadata", "attachments", "damage",
]  # fmt: skip
FRF_KEYS = [
    "label", "unit", "peak_f_hz", "peak_magnitude", "gap_db", "coherence_mean_in_band", "lines_trusted",
    "lines_driven", "lines_trusted_driven", "coherent",
]  # fmt: skip
FRF_ROW_KEYS = [
    "mode", "fn_theory_hz", "fn_undamped_hz", "zeta_theory", "overdamped", "method", "source",
    "match_band_hz", "fn_measured_hz", "zeta", "zeta_std", "extra_peaks_hz", "reliable", "unreliable_reasons",
]  # fmt: skip


def test_summary_json_has_the_documented_keys_and_no_nan(analysis) -> None:
    """AnalysisSummary.to_json: the summary.json keys and nesting, NaN as null (json with allow_nan=False)."""
    import dataclasses

    s = analysis.summary
    heave = dataclasses.replace(s.frfs["heave"], gap_db=float("nan"), peak_f_hz=float("inf"))
    data = dataclasses.replace(s, frfs={**s.frfs, "heave": heave}).to_json()
    json.dumps(data, allow_nan=False)
    assert list(data) == SUMMARY_KEYS
    assert list(data["session"]) == SESSION_KEYS and data["session"]["path"] == s.session.path
    assert list(data["frf"]) == [
        "nperseg", "n_averages", "df_hz", "overlap", "window", "band_hz", "coherence_min", "driven_band_hz",
        "driven_band_source",
    ]  # fmt: skip
    assert data["frf"]["nperseg"] == 4096 and data["frf"]["band_hz"] == [0.5, 20.0]
    assert data["estimator"] == "h1" and data["reference_input"].startswith("wheelpan_")
    assert all(list(v) == FRF_KEYS for v in data["frfs"].values())
    assert data["frfs"]["heave"]["gap_db"] is None and data["frfs"]["heave"]["peak_f_hz"] is None
    assert all(list(r) == FRF_ROW_KEYS for r in data["modal_table"])
    fit = data["circle_fits"]["heave"][0]
    assert isinstance(fit["center"], list) and len(fit["center"]) == 2 and fit["damping_form"] == "viscous"
    assert {"fn_hz", "zeta", "peak_magnitude", "f1_hz", "f2_hz"} == set(data["half_power"]["heave"][0])
    assert {m["name"] for m in data["theory_modes"]} >= {"heave", "pitch", "roll"}
    theory_keys = ["name", "fn_hz", "fn_undamped_hz", "fd_hz", "zeta", "overdamped"]
    assert all(list(m) == theory_keys for m in data["theory_modes"])
    assert "files" not in data and "mimo" not in data and "output_only" not in data


def test_rig_modal_json_prints_one_object(heave_session, analysis, capsys) -> None:
    """``rig modal --json``: one JSON object, the modal table, the theory modes, the identified poles and
    fits and the notes as in summary.json."""
    from rig.cli import main

    assert main(["modal", str(heave_session), "--json", "--nperseg", "4096"]) == 0
    printed = json.loads(capsys.readouterr().out)
    keys = ["modal_table", "theory_modes", "circle_fits", "half_power", "decay_fits", "notes"]
    assert list(printed) == keys
    expected = analysis.summary.to_json()
    for key in keys:
        assert printed[key] == expected[key], key
    assert printed["circle_fits"]
    assert [r["mode"] for r in printed["modal_table"]][:3] == ["heave", "pitch", "roll"]
