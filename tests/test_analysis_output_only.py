"""Output-only modal analysis of imported car logs (rig.analysis.output_only; seed 000 hammer and bump tests).

References are computed here from the nominal car's matrices (scipy eigenvalues of the state matrix, not
rig.model.modal), so the identification is checked against the physics that generated the logs
(scripts/make_sample_logs.py: the blows are exact free responses of configs/cars/fsae.yaml from an initial
wheel velocity M^-1 e_c J).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from rig.analysis.modal_id import fit_decays
from rig.analysis.output_only import (
    BAND_MARGIN,
    OutputOnlyOptions,
    choose_kind,
    classify_events,
    identify,
    search_plan,
    stable_poles,
)
from rig.analysis.pipeline import analyse_session
from rig.analysis.reader import read_session
from rig.analysis.results import ModalRow
from rig.cli import main
from rig.io import import_log
from rig.model import build_model, load_car
from rig.model.modal import modes

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
CORNERS = ("fl", "fr", "rl", "rr")
BLOWS_S = {"fl": 0.5, "fr": 3.0, "rl": 5.5, "rr": 8.0}
HAMMER_J_N_S = 4.0


@pytest.fixture(scope="module")
def model():
    return build_model(load_car(ROOT / "configs/cars/fsae.yaml"), "full7")


@pytest.fixture(scope="module")
def poles(model) -> np.ndarray:
    """Independent reference: the model's damped poles (upper half plane), eigenvalues of A."""
    lam = scipy.linalg.eigvals(model.state_space().A)
    return lam[lam.imag > 0]


@pytest.fixture(scope="module")
def sessions(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("output_only")
    paths = {}
    for test in ("hammer", "bump"):
        paths[f"{test}_candump"] = out / f"{test}_can.mcap"
        import_log(
            DATA / f"fsae_{test}.log",
            map_path=ROOT / "configs/maps/fsae_daq.yaml",
            output=paths[f"{test}_candump"],
            dbc=ROOT / "dbc/fsae_daq.dbc",
        )
    paths["hammer_motec"] = out / "hammer_motec.mcap"
    import_log(
        DATA / "fsae_hammer_motec.csv",
        map_path=ROOT / "configs/maps/fsae_motec.yaml",
        output=paths["hammer_motec"],
    )
    return paths


def _hz(lam: np.ndarray) -> np.ndarray:
    return np.abs(lam) / (2 * np.pi)


def _wheel_residues(model, poles: np.ndarray, corner: str) -> np.ndarray:
    """|residue| of each pole in the struck wheel's acceleration after the blow: y = C e^{At} x0 with
    x0 = [0, M^-1 e_c J], C the row of A giving that wheel's acceleration."""
    a = model.state_space().A
    n = len(model.dof_names)
    k = model.dof_names.index(f"z_u_{corner}")
    lam, v = scipy.linalg.eig(a)
    e = np.zeros(n)
    e[k] = HAMMER_J_N_S
    x0 = np.concatenate([np.zeros(n), np.linalg.solve(model.M, e)])
    res = (a[n + k] @ v) * np.linalg.solve(v, x0)
    return np.array([abs(res[np.argmin(abs(lam - p))]) for p in poles])


def _rows(table: tuple[ModalRow, ...], method: str) -> dict[str, ModalRow]:
    return {r.mode.split(" ")[0]: r for r in table if r.method.startswith(method)}


@pytest.mark.parametrize("source", ["hammer_candump", "hammer_motec"])
def test_hammer_per_wheel_fits_match_the_model_poles(source, sessions, model, poles) -> None:
    """Each struck wheel: the ERA pole dominant at that wheel within 5 % in fn (and 15 % in zeta) of the
    model pole nearest it, that pole being a wheel-hop pole carrying >= 25 % of the largest residue in the
    wheel's own free response (so it is that wheel's mode, not a body mode); the seed 000 SDoF decay fit
    within 10 % of the nearest wheel-hop pole (it fits one damped cosine to a sum of four comparable
    wheel-hop modes: an effective value, measured here 0.1-6 % off)."""
    a = analyse_session(read_session(sessions[source]))
    era_rows = _rows(a.summary.modal_table, "ERA, mode dominant")
    sdof_rows = _rows(a.summary.modal_table, "decay fit")
    hop = poles[(_hz(poles) > 12.0) & (_hz(poles) < 45.0)]
    assert hop.size == 4
    print(f"\n{source}: model wheel-hop poles " + ", ".join(f"{f:.2f}" for f in sorted(_hz(hop))) + " Hz")
    for c in CORNERS:
        era, sdof = era_rows[f"wheel_{c}"], sdof_rows[f"wheel_{c}"]
        assert len(era.fn_measured_hz) == 1 and len(sdof.fn_measured_hz) == 1
        fn, zeta = era.fn_measured_hz[0], era.zeta[0]
        k = int(np.argmin(abs(_hz(hop) - fn)))
        ref_fn, ref_zeta = _hz(hop)[k], -hop[k].real / abs(hop[k])
        residues = _wheel_residues(model, poles, c)
        share = residues[np.argmin(abs(poles - hop[k]))] / residues.max()
        f_sdof = sdof.fn_measured_hz[0]
        ref_sdof = _hz(hop)[np.argmin(abs(_hz(hop) - f_sdof))]
        print(
            f"  {c}: ERA {fn:6.2f} Hz z {zeta:.3f}+-{era.zeta_std[0]:.3f} vs model {ref_fn:6.2f} Hz z "
            f"{ref_zeta:.3f} (residue share {share:.2f}); SDoF {f_sdof:6.2f} Hz z {sdof.zeta[0]:.3f}"
            f"+-{sdof.zeta_std[0]:.3f} vs nearest {ref_sdof:6.2f} Hz"
        )
        assert fn == pytest.approx(ref_fn, rel=0.05)
        assert zeta == pytest.approx(ref_zeta, rel=0.15)
        assert share >= 0.25
        assert era.fn_theory_hz == pytest.approx(ref_fn, rel=1e-6)
        assert f_sdof == pytest.approx(ref_sdof, rel=0.10)
        assert sdof.zeta_std[0] > 0


def test_struck_wheel_rule_drops_cross_talk(sessions) -> None:
    """Per-channel blow detection (modal_id.fit_decays) also fits the un-struck wheels' responses to each
    blow (cross-talk through the bar and body); the struck-wheel rule keeps exactly one blow per wheel, at
    its own blow time, with the struck wheel's peak >= 3x every other wheel's."""
    session = read_session(sessions["hammer_candump"])
    res = identify(session)
    assert [(b.struck, round(b.t_s, 1)) for b in res.blows] == [(c, t) for c, t in BLOWS_S.items()]
    for b in res.blows:
        others = [v for c, v in b.peaks_m_s2.items() if c != b.struck]
        assert b.peaks_m_s2[b.struck] >= 3 * max(others)
    cross_talk = 0
    for c in CORNERS:
        ch = session.channels[f"acc_unsprung_{c}"]
        naive = fit_decays(ch.values, 1.0 / ch.dt_s, t0_s=ch.t0_s)
        cross_talk += sum(
            1 for f in naive for o, t in BLOWS_S.items() if o != c and abs(f.t_start_s - t) < 0.15
        )
        kept = res.decays[f"acc_unsprung_{c}"]
        assert len(kept) == 1 and abs(kept[0].t_start_s - BLOWS_S[c]) < 0.02
    assert cross_talk >= 4  # measured: fits on other wheels' blows exist, so the rule has work to do


def test_bump_run_chassis_modes(sessions, poles) -> None:
    """Bump run: roll from the free responses after the road events within 5 % in fn and 40 % in zeta of
    the model's roll pole (the lightly damped pole near 11 Hz; road roughness keeps forcing during the
    'free' windows, measured -1.7 % and -25 %); heave and pitch (zeta 0.34 and 0.5, under a cycle to 1/e)
    are reported as not identifiable, and the output says so."""
    a = analyse_session(read_session(sessions["bump_candump"]))
    rows = {r.mode: r for r in a.summary.modal_table}
    assert not any(r.mode.startswith("wheel_") for r in a.summary.modal_table)
    res = a.summary.output_only  # the four bumps (rear wheels 0.13 s after the fronts): road events
    assert len(res.road_events_s) == 4 and res.drop_events_s == () and res.blows == ()
    roll_pole = poles[(_hz(poles) > 8) & (_hz(poles) < 14) & (-poles.real / abs(poles) < 0.1)]
    assert roll_pole.size == 1
    roll = rows["roll"]
    print(f"\nbump roll {roll.fn_measured_hz} Hz z {roll.zeta} vs model {_hz(roll_pole)[0]:.2f} Hz")
    assert roll.fn_measured_hz[0] == pytest.approx(_hz(roll_pole)[0], rel=0.05)
    assert roll.zeta[0] == pytest.approx(-roll_pole[0].real / abs(roll_pole[0]), rel=0.40)
    for body in ("heave", "pitch"):
        assert rows[body].fn_measured_hz == ()
        assert rows[body].note.startswith("not identifiable from this data")
        assert any(n.startswith(f"{body}: not identifiable") for n in a.summary.notes)


def test_rig_modal_and_process_on_imported_logs(sessions, tmp_path, capsys) -> None:
    """``rig modal`` exits 0 with the seed 000 table on both logs; ``rig process`` writes its report."""
    assert main(["modal", str(sessions["hammer_motec"])]) == 0
    out, _ = capsys.readouterr()
    for c in CORNERS:
        assert f"wheel_{c}" in out
    assert "+-" in out and "note: hammer: 4 blow(s)" in out
    assert main(["modal", str(sessions["bump_candump"])]) == 0
    out, _ = capsys.readouterr()
    assert "roll" in out and "heave: not identifiable from this data" in out
    assert main(["modal", str(sessions["bump_candump"]), "--json"]) == 0
    table = json.loads(capsys.readouterr()[0])["modal_table"]
    assert {r["mode"] for r in table} == {"heave", "pitch", "roll"}
    assert main(["process", str(sessions["hammer_candump"]), "-o", str(tmp_path / "p"), "--no-plots"]) == 0
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert len(summary["output_only"]["blows"]) == 4
    # the output-only summary.json: no estimator, no FRF settings beyond the band, output-only rows
    assert "estimator" not in summary and summary["reference_input"] is None and summary["frfs"] == {}
    assert summary["frf"] == {
        "nperseg": 0, "n_averages": 0, "df_hz": None, "overlap": None, "window": None, "band_hz": [0.5, 20.0],
    }  # fmt: skip
    assert list(summary["output_only"]) == [
        "blows", "wheel_poles", "hop_poles", "body_poles", "road_events_s", "drop_events_s", "drop_hop_poles",
        "drop_body_poles", "plan",
    ]  # fmt: skip
    assert summary["output_only"]["drop_events_s"] == [] and summary["output_only"]["road_events_s"] == []
    assert list(summary["output_only"]["blows"][0]) == ["struck", "start", "t_s", "peaks_m_s2"]
    assert summary["files"] == {
        "summary": "summary.json",
        "report": "report.md",
        "report_html": "report.html",
        "plots": [],
    }
    assert set(summary["decay_fits"]) == {f"acc_unsprung_{c}" for c in CORNERS}
    for row in summary["modal_table"]:
        assert list(row) == [
            "mode", "fn_theory_hz", "fn_undamped_hz", "zeta_theory", "overdamped", "method", "source",
            "fn_measured_hz",
            "fn_std_hz", "zeta", "zeta_std", "note", "reliable", "unreliable_reasons",
        ]  # fmt: skip
    assert "Modal table" in (tmp_path / "p" / "report.md").read_text()


def test_no_input_and_no_unsprung_accelerometer_is_a_one_line_error(tmp_path, capsys) -> None:
    """Without inputs and without unsprung accelerometers there is nothing to identify: exit 2, one line."""
    import yaml

    spec = yaml.safe_load((ROOT / "configs/maps/fsae_motec.yaml").read_text())
    spec["car"] = str(ROOT / "configs/cars/fsae.yaml")
    spec["channels"] = {k: v for k, v in spec["channels"].items() if k.startswith("acc_sprung_")}
    map_path = tmp_path / "sprung_only.yaml"
    map_path.write_text(yaml.safe_dump(spec))
    session = tmp_path / "sprung_only.mcap"
    import_log(DATA / "fsae_hammer_motec.csv", map_path=map_path, output=session)
    assert main(["modal", str(session)]) == 2
    err = capsys.readouterr()[1].strip()
    assert err.startswith("rig: error:") and "no acc_unsprung_<c>" in err and "\n" not in err


@pytest.mark.parametrize(
    ("car", "roles", "expected"),
    [
        ("fsae", [f"acc_unsprung_{c}" for c in CORNERS], ("full7", "fl")),
        (
            "fsae",
            ["acc_unsprung_fl", "acc_unsprung_rl", "acc_sprung_front", "acc_sprung_rear"],
            ("bounce_pitch", "fl"),
        ),
        ("fsae", ["acc_unsprung_fr", "acc_unsprung_fl"], ("roll4", "fl")),
        ("fsae", ["acc_unsprung_rr", "acc_sprung_rr"], ("quarter", "rr")),
        ("passenger_quarter", [f"acc_unsprung_{c}" for c in CORNERS], ("quarter", "fl")),
        ("bounce_pitch_2dof", ["acc_sprung_front", "acc_sprung_rear", "gyro_pitch"], ("bounce_pitch", "fl")),
        ("bounce_pitch_2dof", [f"acc_sprung_{c}" for c in CORNERS], ("bounce_pitch", "fl")),
    ],
)
def test_model_kind_follows_from_the_channels(car, roles, expected) -> None:
    """Four wheels -> 7-DoF, two axles -> the half car, two sides -> the roll plane, one corner -> the
    quarter car at that corner; a car that supports one kind only gets that kind."""
    assert choose_kind(load_car(ROOT / "configs" / "cars" / f"{car}.yaml"), roles) == expected


def test_search_plan_from_the_model_poles(model, poles) -> None:
    """The bands and windows follow from the model's poles (independent eigenvalues of A): the FSAE
    car's three lowest poles (heave, pitch, roll) are its body modes, the four above them wheel hop; the
    bands meet at the geometric mean of roll and the lowest hop pole and reach BAND_MARGIN beyond; the
    hop window is 5 periods of the lowest hop pole, the body window 4 of the lowest body pole, the Hankel
    rows one period; body windows start 5 decay times ``1 / -Re(lambda)`` of the slowest wheel pole after
    an event. Without wheels (seed 001's half car) there is no hop band."""
    fn = np.sort(_hz(poles))
    body, wheel = fn[:3], fn[3:]
    plan = search_plan(modes(model))
    split = np.sqrt(body[-1] * wheel[0])
    assert plan.body_band_hz == pytest.approx((body[0] / BAND_MARGIN, split), rel=1e-6)
    assert plan.hop_band_hz == pytest.approx((split, wheel[-1] * BAND_MARGIN), rel=1e-6)
    assert (plan.hop_window_s, plan.hop_rows_s) == pytest.approx((5 / wheel[0], 1 / wheel[0]), rel=1e-6)
    assert (plan.body_window_s, plan.body_rows_s) == pytest.approx((4 / body[0], 1 / body[0]), rel=1e-6)
    wheel_poles = poles[np.argsort(_hz(poles))[3:]]
    assert plan.settle_s == pytest.approx(5 * np.max(-1 / wheel_poles.real), rel=1e-6)  # 5 decay times
    rigid = build_model(load_car(ROOT / "configs/cars/bounce_pitch_2dof.yaml"), "bounce_pitch")
    lam = scipy.linalg.eigvals(rigid.state_space().A)
    rigid_fn = np.sort(_hz(lam[lam.imag > 0]))
    plan = search_plan(modes(rigid))
    assert plan.hop_band_hz is None
    assert plan.body_band_hz == pytest.approx((rigid_fn[0] / 1.5, rigid_fn[-1] * 1.5), rel=1e-6)


def _decay(n: int, start: int, fn_hz: float, zeta: float, fs_hz: float, amplitude: float) -> np.ndarray:
    t = (np.arange(n) - start) / fs_hz
    wd = 2 * np.pi * fn_hz * np.sqrt(1 - zeta**2)
    x = amplitude * np.exp(-zeta * 2 * np.pi * fn_hz * t) * np.sin(wd * t)
    return np.where(t >= 0, x, 0.0)


def test_events_are_blows_drops_or_road_bumps() -> None:
    """Synthetic wheel responses (damped 15 Hz decays, noise): a blow on RL alone is a hammer blow on rl;
    all four wheels at once a drop; the fronts and the rears 0.12 s apart a road bump (12 m/s over a 1.5 m
    wheelbase: the rears replay the fronts); the fronts ringing and the rears moving slowly 0.1 s later
    (the body released at the front axle) a drop; with one wheel sensor, an event is a drop; without
    wheel sensors (``wheels=False``), a lag of the body's responses does not make a road event."""
    fs, n = 500.0, 6000
    rng = np.random.default_rng(4)
    sig = {c: 0.05 * rng.standard_normal(n) for c in CORNERS}
    sig["rl"] += _decay(n, 500, 15.0, 0.2, fs, 30.0)
    for c in CORNERS:
        sig[c] += _decay(n, 2000, 15.0, 0.2, fs, 20.0 * (1.1 if c[1] == "l" else 1.0))
        sig[c] += _decay(n, 3500 + (60 if c[0] == "r" else 0), 15.0, 0.2, fs, 20.0)
        # the body released at the front axle: the rear wheels move later, through the body only
        sig[c] += _decay(n, 5000, 15.0, 0.2, fs, 8.0) if c[0] == "f" else _decay(n, 5050, 3.5, 0.3, fs, 5.0)
    ev = classify_events(sig, fs, wheels=True)
    assert [(b.struck, round(b.start / fs, 1)) for b in ev.blows] == [("rl", 1.0)]
    assert [round(d / fs, 1) for d in ev.drops] == [4.0, 10.0]
    assert len(ev.road) == 1 and 7.11 <= ev.road[0] / fs <= 7.15  # the rear axle's strike
    one = classify_events({"rl": sig["rl"]}, fs, wheels=True)
    assert not one.blows and not one.road and len(one.drops) == 4
    body = classify_events(sig, fs, wheels=False)
    assert not body.blows and not body.road and len(body.drops) == 4


def test_noise_poles_are_left_out() -> None:
    """A 20 Hz, zeta 0.3 free decay on three channels in noise (200 Hz, three windows): the ERA keeps the
    mode within 2 % and 10 %, and leaves out the noise pole it also finds (weight per window and channel
    below ``min_share``; kept with ``min_share=0``)."""
    rng = np.random.default_rng(1)
    n, fs = 63, 200.0
    mode = _decay(n, 0, 20.0, 0.3, fs, 1.0)
    windows = [
        np.vstack([a * mode for a in (1.0, 0.5, -0.8)]) + 0.02 * rng.standard_normal((3, n)) for _ in range(3)
    ]
    kw = {"band_hz": (8.0, 40.0), "rows": 13}
    kept = stable_poles(windows, fs, ["a", "b", "c"], options=OutputOnlyOptions(), **kw)
    assert len(kept) == 1
    assert kept[0].fn_hz == pytest.approx(20.0, rel=0.02) and kept[0].zeta == pytest.approx(0.3, rel=0.10)
    everything = stable_poles(windows, fs, ["a", "b", "c"], options=OutputOnlyOptions(min_share=0.0), **kw)
    assert len(everything) > 1
