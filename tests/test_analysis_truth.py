"""Summaries and plots that tell the truth (issue 19 item 3): FRF peaks only in the band the plan drove,
none for an FRF without coherent content, untrusted lines grey, phase unwrapped, units on Nyquist axes.

Sessions: the nominal car (rig.model, full7) driven by a plan rendered by the controller's own plan code
(rig.controller.plans), recorded through the sensor chain and written by the session writer
(rig.analysis.synth), with the plan attached as the logger attaches it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from rig.analysis.band import COHERENT_FRACTION, plan_range_hz
from rig.analysis.pipeline import Analysis, analyse_session, modal_form_unit
from rig.analysis.reader import read_session
from rig.analysis.report import GROUPS, UNTRUSTED_GREY, group_figure, nyquist_figure, unwrapped_phase_deg
from rig.analysis.report import markdown as report_markdown
from rig.analysis.synth import recorded_roles, write_session
from rig.controller.plans import geometry_from_car, load_plan
from rig.core.corners import CORNERS
from rig.core.sensors import Imperfection
from rig.model import build_model, load_car

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "champcar_street.yaml"
SMOKE = ROOT / "configs" / "tests" / "smoke.yaml"
SWEEP_1_6 = """\
name: sweep_1_6
test_id: 9
ramp_in_s: 1.0
ramp_out_s: 1.0
wheelpan:
  - type: swept_sine
    mode: heave
    f_start_hz: 1.0
    f_stop_hz: 6.0
    v_peak_m_per_s: 0.05
    sweep: log
    sweep_s: 40.0
    lead_s: 1.0
    tail_s: 1.0
"""
# Noisy body accelerometers, the left ones 1 ms late: roll (left minus right) on a pure heave input is
# the heave response times the skew plus noise, coherent only near the heave resonance.
SKEWED = {
    f"acc_sprung_{c}": Imperfection(noise_sd=0.07, latency_s=0.001 if c in ("fl", "rl") else 0.0)
    for c in CORNERS
}


def _plan_session(
    path: Path, plan_path: Path, *, attach_plan: bool = True, imperfections: Mapping[str, Imperfection] = {}
) -> Path:
    car = load_car(CAR)
    model = build_model(car, "full7")
    traj = load_plan(plan_path, geometry=geometry_from_car(car)).render(1000.0)
    u = np.zeros((len(model.input_names), traj.t_s.size))
    for i, c in enumerate(CORNERS):
        u[model.input_index(f"zr_{c}")] = traj.position_m[i]
        u[model.input_index(f"vr_{c}")] = traj.velocity_m_per_s[i]
    roles = recorded_roles(model, u, 0.001, imperfections=imperfections)
    attachments = {"car.yaml": CAR.read_bytes()}
    if attach_plan:
        attachments["plan.yaml"] = plan_path.read_bytes()
    return write_session(path, roles, metadata={"car_name": car.name}, attachments=attachments)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> Analysis:
    path = _plan_session(tmp_path_factory.mktemp("smoke") / "smoke.mcap", SMOKE, imperfections=SKEWED)
    return analyse_session(read_session(path))


@pytest.fixture(scope="module")
def sweep_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("plan") / "sweep_1_6.yaml"
    path.write_text(SWEEP_1_6)
    return path


@pytest.fixture(scope="module")
def skewed(tmp_path_factory: pytest.TempPathFactory, sweep_plan: Path) -> Analysis:
    path = _plan_session(tmp_path_factory.mktemp("skewed") / "skewed.mcap", sweep_plan, imperfections=SKEWED)
    return analyse_session(read_session(path))


def _band(a: Analysis) -> np.ndarray:
    f = a.frfs.f_hz
    lo, hi = a.summary.frf.band_hz
    return (f >= lo) & (f <= hi)


def test_smoke_plan_summary_reports_no_peak_above_the_band_it_drove(smoke: Analysis) -> None:
    s = smoke.summary
    df = s.frf.df_hz
    assert s.frf.driven_band_source == "plan"
    assert s.frf.driven_band_hz == pytest.approx((0.5, 6.0 + 2 * df))
    f = smoke.frfs.f_hz
    trusted = _band(smoke) & (smoke.coherence["roll"] >= s.frf.coherence_min)
    # the largest trusted roll line lies above the driven band: a search over the analysis band finds it
    assert f[trusted][np.argmax(np.abs(smoke.shown["roll"][trusted]))] > 6.0 + 2 * df
    peaks = {n: v.peak_f_hz for n, v in s.frfs.items() if np.isfinite(v.peak_f_hz)}
    assert {"heave", "pitch", "roll"} <= set(peaks)
    assert all(1.0 - 2 * df <= p <= 6.0 + 2 * df for p in peaks.values()), peaks
    assert "driven band 0.50-" in report_markdown(smoke, [])


def test_frf_with_coherent_lines_only_near_one_peak_reports_no_coherent_content(skewed: Analysis) -> None:
    s = skewed.summary
    roll, heave = s.frfs["roll"], s.frfs["heave"]
    # some roll lines pass the coherence threshold (an analysis-band search finds a peak there) ...
    assert 0 < roll.lines_trusted_driven < COHERENT_FRACTION * roll.lines_driven
    # ... but too few: no peak, said as such
    assert not roll.coherent and np.isnan(roll.peak_f_hz) and np.isnan(roll.peak_magnitude)
    assert heave.coherent and 3.0 < heave.peak_f_hz < 5.0
    assert any(n.startswith("no coherent content") and n.endswith(": roll") for n in s.notes)
    assert "| roll | rad/m | no coherent content | - |" in report_markdown(skewed, [])
    assert s.to_json()["frfs"]["roll"]["coherent"] is False


def test_driven_band_comes_from_the_input_psd_without_a_plan(tmp_path: Path, sweep_plan: Path) -> None:
    path = _plan_session(tmp_path / "noplan.mcap", sweep_plan, attach_plan=False)
    s = analyse_session(read_session(path)).summary
    assert s.frf.driven_band_source == "input_psd"
    lo, hi = s.frf.driven_band_hz
    # the sweep's top (5.5-6 Hz in its last 2 s, then the fade) is under the Hann taper of the last Welch
    # block or past it: the input's PSD there is below 1 % of its peak, and the band says so
    assert 0.5 <= lo <= 1.0 and 5.0 <= hi <= 6.0 + 2 * s.frf.df_hz
    assert all(lo <= v.peak_f_hz <= hi for v in s.frfs.values() if np.isfinite(v.peak_f_hz))


def test_plan_range_from_sweeps_and_dwells_and_none_for_other_signals() -> None:
    assert plan_range_hz(SWEEP_1_6.encode(), "wheelpan") == (1.0, 6.0)
    two = (
        b"wheelpan:\n- {type: sine_dwell, frequency_hz: 8}\n"
        b"- {type: swept_sine, f_start_hz: 3, f_stop_hz: 2}\n"
    )
    assert plan_range_hz(two, "wheelpan") == (2.0, 8.0)
    mixed = b"wheelpan:\n- {type: sine_dwell, frequency_hz: 8}\n- {type: replay, file: d.csv}\n"
    assert plan_range_hz(mixed, "wheelpan") is None
    assert plan_range_hz(SWEEP_1_6.encode(), "aero") is None
    assert plan_range_hz(b"[unclosed", "wheelpan") is None and plan_range_hz(None, "wheelpan") is None


def _line(ax, gid: str):
    return next(line for line in ax.get_lines() if line.get_gid() == gid)


def test_group_plot_draws_lines_below_the_coherence_threshold_grey(skewed: Analysis) -> None:
    fig = group_figure(skewed, "body", GROUPS["body"])
    assert fig is not None
    ax_m, ax_p, _ = fig.axes
    band = _band(skewed)
    c_min = skewed.summary.frf.coherence_min
    for name in ("heave", "roll"):
        low = band & (skewed.coherence[name] < c_min)
        for ax in (ax_m, ax_p):
            grey, solid = _line(ax, f"{name}:untrusted"), _line(ax, name)
            assert grey.get_color() == UNTRUSTED_GREY
            assert np.isfinite(grey.get_ydata()).sum() == low[band].sum()
            assert np.isfinite(solid.get_ydata()).sum() == (band & ~low)[band].sum()
    assert (band & (skewed.coherence["roll"] < c_min)).sum() > 0
    hi = skewed.summary.frf.driven_band_hz[1]
    spans = [p.get_x() for p in ax_m.patches if p.get_gid() == "undriven"]
    assert sorted(spans) == pytest.approx([0.5, hi])


def test_phase_is_unwrapped_over_the_trusted_lines() -> None:
    f = np.linspace(0.0, 20.0, 401)
    h = np.exp(-2j * np.pi * f * 0.2)  # a 0.2 s delay: -72 deg/Hz, -1440 deg at 20 Hz
    trusted = np.ones(f.size, bool)
    trusted[100:120] = False
    h_noisy = np.where(trusted, h, h * np.exp(1.0j))
    phase = unwrapped_phase_deg(h_noisy, trusted)
    np.testing.assert_allclose(phase[trusted], -72.0 * f[trusted], atol=1e-9)
    assert np.all(np.abs(phase[~trusted] - (-72.0 * f[~trusted])) < 180.0)


def test_group_plot_phase_has_no_wrap_jumps_on_trusted_lines(skewed: Analysis) -> None:
    fig = group_figure(skewed, "body", GROUPS["body"])
    y = _line(fig.axes[1], "heave").get_ydata()
    y = y[np.isfinite(y)]
    assert np.max(np.abs(np.diff(y))) < 90.0


def test_nyquist_axes_carry_the_fitted_frf_unit(skewed: Analysis) -> None:
    ax = nyquist_figure(skewed, "heave", "viscous").axes[0]
    assert ax.get_xlabel() == "Re H ((m/s)/(m/s^2))" and ax.get_ylabel() == "Im H ((m/s)/(m/s^2))"
    ax = nyquist_figure(skewed, "heave", "hysteretic").axes[0]
    assert ax.get_xlabel() == "Re H (m/(m/s^2))"
    pitch = next(s for s in skewed.specs if s.name == "pitch")
    assert modal_form_unit(pitch, "displacement", "viscous") == "(rad/s)/m"
    assert modal_form_unit(pitch, "displacement", "hysteretic") == "rad/m"
