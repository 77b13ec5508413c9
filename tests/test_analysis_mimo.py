"""Multi-input H1 (Bendat & Piersol): a seven-post session with independent random inputs at the four corners.

The nominal Champcar (configs/cars/champcar_street.yaml) is simulated by rig.model under four
independent band-limited random wheelpan motions (rig.analysis.synth.excitation per corner, seeds
1-4, white velocity 30 mm/s RMS, 0.3-22 Hz), sampled at the DBC rate and written as MCAP with the
car attached. The analysis must take the multi-input path and recover the analytic per-corner FRFs
(rig.model.frf inputs FL/FR/RL/RR) as partial FRFs, and the analytic heave FRF as the response to
the equivalent heave input (the sum of the four partials).
"""

from pathlib import Path

import numpy as np
import pytest

from rig.analysis.frf import FrfOptions, estimate_mimo_frf, inputs_fully_coherent
from rig.analysis.pipeline import ProcessOptions, analyse_session
from rig.analysis.reader import read_session
from rig.analysis.synth import excitation, simulate_roles, write_session
from rig.model import build_model, load_car
from rig.model.frf import frf as model_frf

CAR = Path(__file__).resolve().parents[1] / "configs" / "cars" / "champcar_street.yaml"
OPTIONS = ProcessOptions(frf=FrfOptions(nperseg=4096), plots=False, exports=False)
CORNERS = ("fl", "fr", "rl", "rr")
DT_S = 0.001
STEP = 5
DURATION_S = 240.0


@pytest.fixture(scope="module")
def model():
    return build_model(load_car(CAR), "full7")


@pytest.fixture(scope="module")
def analysis(model, tmp_path_factory: pytest.TempPathFactory):
    car = model.car
    n = round(DURATION_S / DT_S)
    u = np.zeros((len(model.input_names), n))
    for k, c in enumerate(CORNERS):
        exc = excitation(c, n, DT_S, car=car, seed=k + 1)
        for name in (f"zr_{c}", f"vr_{c}"):
            u[model.input_index(name)] = exc[name]
    roles = simulate_roles(model, u, DT_S, static_loads_n=model.static_corner_loads_n())
    path = write_session(
        tmp_path_factory.mktemp("mimo") / "corners.mcap",
        {r: v[::STEP] for r, v in roles.items()},
        metadata={"car_name": car.name, "plan_name": "random_corners"},
        attachments={"car.yaml": CAR.read_bytes()},
    )
    return analyse_session(read_session(path), OPTIONS)


# FRF name -> (model output, derivative order of that output).
ANALYTIC = {
    "heave": ("z_s", 0),
    "pitch": ("theta_p", 0),
    "roll": ("theta_r", 0),
    "sprung_fl": ("acc_fl", 2),
    "unsprung_rr": ("z_u_rr", 0),
    "cp_load_rl": ("f_cp_rl", 0),
    "damper_vel_fr": ("damper_v_fr", 1),
}


def _analytic(model, f, spec, out: str, order: int, inp: str) -> np.ndarray:
    jw = 2j * np.pi * f
    h = model_frf(model, f, inputs=[inp], outputs=[out])[0, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return h * jw ** (spec.shown_output_order - order) / jw**spec.shown_input_order


def _errors(h: np.ndarray, ref: np.ndarray, ok: np.ndarray) -> tuple[float, float]:
    return (
        float(np.max(np.abs(np.abs(h[ok]) / np.abs(ref[ok]) - 1))),
        float(np.max(np.degrees(np.abs(np.angle(h[ok] / ref[ok]))))),
    )


def test_independent_corners_take_the_multi_input_path(analysis) -> None:
    s = analysis.summary
    assert s.estimator == "mimo_h1" and s.mimo.estimator == "mimo_h1"
    m = s.mimo
    assert m.inputs == tuple(f"wheelpan_{c}" for c in CORNERS)
    # Independent inputs: pair coherence about 1/n_averages (~0.01), well-conditioned everywhere.
    assert m.input_pair_coherence_median_min < 0.1
    assert m.lines_excluded == 0 and m.condition_median_in_band < 3
    assert any("multi-input H1" in n for n in s.notes)


def test_mimo_block_of_the_summary_json(analysis) -> None:
    """summary.json ``mimo``: the documented keys, a partial FRF per FRF and input (no label), no NaN."""
    import json

    data = analysis.summary.to_json()
    json.dumps(data, allow_nan=False)
    assert data["estimator"] == "mimo_h1"
    mimo = data["mimo"]
    assert list(mimo) == [
        "estimator", "inputs", "dependent_inputs", "equivalent_inputs", "input_pair_coherence_median_min",
        "cond_max", "lines_in_band", "lines_excluded", "condition_median_in_band", "partial_frfs",
    ]  # fmt: skip
    assert mimo["inputs"] == [f"wheelpan_{c}" for c in CORNERS] and mimo["dependent_inputs"] == {}
    assert len(mimo["equivalent_inputs"]["heave"]) == 4
    partial = mimo["partial_frfs"]["heave"]
    assert list(partial) == [f"wheelpan_{c}" for c in CORNERS]
    assert list(partial["wheelpan_fl"]) == [
        "unit", "peak_f_hz", "peak_magnitude", "gap_db", "coherence_mean_in_band", "lines_trusted",
        "lines_driven", "lines_trusted_driven", "coherent",
    ]  # fmt: skip
    assert "label" in data["frfs"]["heave"] and data["frfs"]["heave"]["label"].endswith("(multi-input H1)")


def test_partial_frfs_equal_the_analytic_per_corner_frfs(model, analysis) -> None:
    """Direct paths (the body FRFs against every corner, each corner FRF against its own wheelpan)
    within 3 % and 3 degrees wherever the multiple coherence > 0.95 (0.5-20 Hz).

    Exceptions, each measured (240 s, 4096-sample blocks, 43 averages): damper velocity per own
    wheelpan up to 3.9 %, held to 6 %; cross paths (a corner's FRF against another corner's wheelpan,
    through the body: a small share of that output, and B&P's partial-FRF random error grows with
    |output| / |that input's share| at a given multiple coherence) up to 7.7 % / 4.0 degrees, held to
    10 % / 5 degrees. Lines the 0.049 Hz resolution cannot resolve are left out as in
    test_analysis_session (Hann smoothing biases H1 in proportion to the curvature of ln|H| across
    +-2 lines, ``|ln|H(f+2df)| + ln|H(f-2df)| - 2 ln|H(f)|| > 0.02``), at most 15 % of the lines."""
    f = analysis.frfs.f_hz
    specs = {s.name: s for s in analysis.specs}
    band = (f >= 0.5) & (f <= 20.0)
    checked = exempt = 0
    for name, (out, order) in ANALYTIC.items():
        for c in CORNERS:
            h = analysis.partials[name][f"wheelpan_{c}"]
            ref = _analytic(model, f, specs[name], out, order, c.upper())
            log_mag = np.log(np.abs(ref))
            curvature = np.zeros_like(f)
            curvature[2:-2] = np.abs(log_mag[4:] + log_mag[:-4] - 2 * log_mag[2:-2])
            coh = analysis.frfs.coherence[analysis.frfs.index(specs[name].channel, f"wheelpan_{c}")]
            ok = band & (coh > 0.95)
            assert ok.sum() > 320, (name, c)
            smooth = ok & (curvature <= 0.02)
            mag, phase = _errors(h, ref, smooth)
            direct = name in ("heave", "pitch", "roll") or name.endswith(f"_{c}")
            tol = ((0.06 if name.startswith("damper_vel") else 0.03), 3.0) if direct else (0.10, 5.0)
            assert mag < tol[0] and phase < tol[1], (name, c, mag, phase)
            checked += int(ok.sum())
            exempt += int((ok & ~smooth).sum())
    assert exempt < 0.15 * checked, (exempt, checked)


def test_equivalent_heave_frf_equals_the_analytic_heave_frf(model, analysis) -> None:
    """heave / equivalent heave input = sum of the four partials = rig.model.frf's ``heave`` FRF
    within 3 % / 3 degrees (measured 0.5 % / 0.5 deg), pitch and roll per unit road pitch and roll
    likewise (0.7 % / 0.5 deg, 1.2 % / 0.9 deg), and the gap to the model (compared on the same
    axes) is small (< 0.05 dB; measured 0.011-0.017 dB)."""
    f = analysis.frfs.f_hz
    specs = {s.name: s for s in analysis.specs}
    band = (f >= 0.5) & (f <= 20.0)
    weights = analysis.summary.mimo.equivalent_inputs
    for name in ("heave", "pitch", "roll"):
        ref = _analytic(model, f, specs[name], ANALYTIC[name][0], 0, name)
        ok = band & (analysis.coherence[name] > 0.95)
        assert ok.sum() > 320, name
        mag, phase = _errors(analysis.shown[name], ref, ok)
        assert mag < 0.03 and phase < 3.0, (name, mag, phase)
        summed = sum(
            analysis.partials[name][f"wheelpan_{c}"] * w for c, w in zip(CORNERS, weights[name], strict=True)
        )
        np.testing.assert_allclose(summed[ok], analysis.shown[name][ok], rtol=1e-9)
        assert analysis.summary.frfs[name].gap_db < 0.05, name
    assert specs["pitch"].unit == "rad/rad" and specs["heave"].unit == "m/m"
    assert abs(analysis.shown["heave"][np.argmin(np.abs(f - 0.6))]) == pytest.approx(1.0, abs=0.05)


def test_collinear_inputs_are_excluded_line_by_line() -> None:
    """Two inputs that are copies of each other (plus 1e-4 independent noise) give a singular input
    matrix: every line is excluded (NaN FRF, coherence 0) instead of a noise-amplified inverse."""
    rng = np.random.default_rng(3)
    a = rng.standard_normal(20000)
    x = np.stack([a, a + 1e-4 * rng.standard_normal(a.size)])
    y = np.convolve(a, [0.5, 0.3, 0.2], mode="same")[None]
    est = estimate_mimo_frf(x, y, 200.0, options=FrfOptions(nperseg=512, differentiate_input=0))
    assert not est.valid.any() and np.isnan(est.frfs.h1).all()
    assert np.all(est.multiple_coherence == 0) and np.all(est.condition > 1e4)


def test_coherent_inputs_keep_the_single_input_path() -> None:
    """Four wheelpans moving together (a heave sweep, with 1e-6 m DBC-like quantisation noise) are
    fully coherent (the single-input path of seed 002 applies); independent ones are not."""
    rng = np.random.default_rng(5)
    a = np.cumsum(rng.standard_normal(20000)) * 1e-4
    same = np.stack([a + 1e-6 * rng.standard_normal(a.size) for _ in CORNERS])
    indep = np.cumsum(rng.standard_normal((4, a.size)), axis=-1) * 1e-4
    for x, expected in ((same, True), (indep, False)):
        est = estimate_mimo_frf(x, x[:1], 200.0, options=FrfOptions(nperseg=1024))
        verdict, low = inputs_fully_coherent(est.input_coherence, est.frfs.f_hz, band_hz=(0.5, 20.0))
        assert verdict is expected, low


def test_road_with_delayed_rear_takes_the_reduced_rank_path(model, tmp_path) -> None:
    """An ISO 8608 class B road at 20 m/s (the shipped random_road plan's road, 40 s): the rear
    wheelpans replay the front ones one wheelbase / speed later, so the four inputs have rank 2 and
    the full multi-input H1 is singular on every line. The analysis keeps fl and fr, expresses rl
    and rr through their measured transfer, and each FRF is per unit front input with the rear
    following. Reference, independent of the estimated transfer: the analytic corner FRFs combined
    with the exact delay, ``H_F + H_R exp(-j w L / V)``, where the coherence > 0.95 and the FRF is
    resolvable (as in the test above), 0.5-20 Hz: median magnitude error < 2 % (measured 0.4-1.2 %),
    worst line < 9 % and 6 degrees (measured 4.7-7.1 %, 3.1-4.5 degrees, next to the wheelbase
    filter's notches, where the 15 averages of a 40 s record and the 0.145 s delay inside each
    10 s Hann block bias the measured transfer most)."""
    from rig.controller.plans import geometry_from_car, plan_from_mapping

    car = model.car
    speed = 20.0
    road = {
        "type": "iso8608_road", "road_class": "B", "speed_m_per_s": speed, "duration_s": 40.0,
        "f_min_hz": 0.5, "f_max_hz": 25.0, "seed": 8608, "components": 2000,
    }
    plan = plan_from_mapping(
        {"name": "road", "ramp_in_s": 1.0, "ramp_out_s": 1.0, "wheelpan": [road]},
        source="road.yaml", geometry=geometry_from_car(car),
    )
    traj = plan.render(1.0 / DT_S)
    u = np.zeros((len(model.input_names), traj.position_m.shape[-1]))
    for k, c in enumerate(CORNERS):
        u[model.input_index(f"zr_{c}")] = traj.position_m[k]
        u[model.input_index(f"vr_{c}")] = traj.velocity_m_per_s[k]
    roles = simulate_roles(model, u, DT_S, static_loads_n=model.static_corner_loads_n())
    path = write_session(
        tmp_path / "road.mcap",
        {r: v[::STEP] for r, v in roles.items()},
        metadata={"car_name": car.name, "plan_name": "road"},
        attachments={"car.yaml": CAR.read_bytes()},
    )
    a = analyse_session(read_session(path), ProcessOptions(plots=False, exports=False))
    m = a.summary.mimo
    assert m.inputs == ("wheelpan_fl", "wheelpan_fr")
    assert set(m.dependent_inputs) == {"wheelpan_rl", "wheelpan_rr"}
    assert min(m.dependent_inputs.values()) > 0.99
    assert any(n.startswith("reduced rank") for n in a.summary.notes)
    f = a.frfs.f_hz
    delay = np.exp(-2j * np.pi * f * car.wheelbase_m / speed)
    specs = {s.name: s for s in a.specs}
    band = (f >= 0.5) & (f <= 20.0)
    # FRF name -> (model output, order, front input weights per unit shown input)
    cases = {
        "heave": ("z_s", 0, {"FL": 1.0, "FR": 1.0}),
        "unsprung_fl": ("z_u_fl", 0, {"FL": 1.0}),
        "damper_vel_rl": ("damper_v_rl", 1, {"FL": 1.0}),
        "cp_load_rr": ("f_cp_rr", 0, {"FR": 1.0}),
    }
    for name, (out, order, front) in cases.items():
        ref = sum(
            w * (_analytic(model, f, specs[name], out, order, c) + delay * _analytic(
                model, f, specs[name], out, order, "R" + c[1]))
            for c, w in front.items()
        )
        log_mag = np.log(np.abs(ref))
        curvature = np.zeros_like(f)
        curvature[2:-2] = np.abs(log_mag[4:] + log_mag[:-4] - 2 * log_mag[2:-2])
        ok = band & (a.coherence[name] > 0.95) & (curvature <= 0.02)
        assert ok.sum() > 0.4 * band.sum(), (name, int(ok.sum()))  # the wheelbase filter has notches
        mag, phase = _errors(a.shown[name], ref, ok)
        median = float(np.median(np.abs(np.abs(a.shown[name][ok]) / np.abs(ref[ok]) - 1)))
        assert median < 0.02 and mag < 0.09 and phase < 6.0, (name, median, mag, phase)
        assert a.summary.frfs[name].gap_db < 0.2, name
