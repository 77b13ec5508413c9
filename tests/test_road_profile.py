"""Measured road profiles: the profile CSV, the ``road_profile`` wheelpan signal (rear = front a wheelbase
over speed later), IRI against the golden car's closed-form sine response, and the ISO 8608 class of
roads generated here with a known Gd(n0)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from rig.analysis.road import golden_car_matrices, iri_m_per_km, iso8608_class, iso8608_fit, road_report
from rig.cli import main
from rig.controller.plans import plan_from_mapping
from rig.controller.profile import read_profile
from rig.errors import ConfigError, PlanError

V_IRI = 80.0 / 3.6


def write_profile(path, x, left, right, *, header=("distance", "left", "right"), comments=()):
    """A profilometer-style CSV export: comment lines, a header row, one row per sample."""
    with path.open("w", newline="") as f:
        for line in comments:
            f.write(f"# {line}\n")
        w = csv.writer(f)
        w.writerow(header)
        for row in zip(x, left, right, strict=True):
            w.writerow([f"{v:.9g}" for v in row])
    return path


def golden_car_sine_iri(amplitude_m: float, wavelength_m: float, baselength_m: float = 0.25) -> float:
    """Closed-form IRI (m/km) of z = A sin(2 pi x / lambda), written out from the scalar golden-car equations
    (Sayers 1995): with the slope u as input, zs (s^2 + c s + k2) = (c s + k2) zu and
    mu s^2 zu + (c s + k2)(zu - zs) + k1 zu = k1 u. The 250 mm moving average scales the slope amplitude
    by sinc(B / lambda); the mean of |a cos| is 2 a / pi."""
    k1, k2, c, mu = 653.0, 63.3, 6.0, 0.15
    s = 2j * math.pi * V_IRI / wavelength_m
    p, q = s * s + c * s + k2, c * s + k2
    zu = k1 / (mu * s * s + q - q * q / p + k1)
    gain = abs(q / p * zu - zu)
    slope_amp = amplitude_m * 2 * math.pi / wavelength_m * abs(np.sinc(baselength_m / wavelength_m))
    return 1000.0 * 2.0 / math.pi * gain * slope_amp


def iso_road(
    gd_n0_m3: float, *, seed: int, dx_m: float = 0.05, n: int = 2**16
) -> tuple[np.ndarray, np.ndarray]:
    """A road with the one-sided PSD Gd(n0) (n / 0.1)^-2 by inverse FFT with random phases: amplitude
    sqrt(2 G dn) per line, so the variance is sum G dn."""
    rng = np.random.default_rng(seed)
    freq = np.fft.rfftfreq(n, dx_m)
    g = np.zeros_like(freq)
    g[1:] = gd_n0_m3 * (freq[1:] / 0.1) ** -2
    spectrum = np.sqrt(2 * g * freq[1]) * np.exp(1j * rng.uniform(0, 2 * np.pi, freq.size)) * n / 2
    return np.arange(n) * dx_m, np.fft.irfft(spectrum, n)


# Sayers' published state-transition coefficients of the golden car (World Bank Technical Paper 46, Sayers,
# Gillespie and Paterson 1986, IRI coefficient table; the same numbers as Sayers 1995, TRR 1501), for
# sample intervals of 250 mm and 50 mm, as many public IRI programs carry them.
PUBLISHED_ST_PR = {
    0.25: (
        [
            [0.9966071, 1.091514e-2, -2.083274e-3, 3.190145e-4],
            [-0.5563044, 0.9438768, -0.8324718, 5.064701e-2],
            [2.153176e-2, 2.126763e-3, 0.7508714, 8.221888e-3],
            [3.335013, 0.3376467, -39.12762, 0.4347564],
        ],
        [5.476107e-3, 1.388776, 0.2275968, 35.79262],
    ),
    0.05: (
        [
            [0.9998452, 2.235208e-3, 1.062545e-4, 1.476399e-5],
            [-0.1352583, 0.9870245, 7.098568e-2, 1.292695e-2],
            [1.030173e-3, 9.842664e-5, 0.9882941, 2.143501e-3],
            [0.8983268, 8.617964e-2, -10.2297, 0.9031446],
        ],
        [4.858894e-5, 6.427258e-2, 1.067582e-2, 9.331372],
    ),
}


@pytest.mark.parametrize("dx_m", sorted(PUBLISHED_ST_PR))
def test_golden_car_matrices_match_sayers_published_table(dx_m):
    st, pr = golden_car_matrices(dx_m)
    want_st, want_pr = PUBLISHED_ST_PR[dx_m]
    np.testing.assert_allclose(st, want_st, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(pr, want_pr, rtol=1e-4, atol=1e-7)


def test_iri_matches_sayers_algorithm_with_the_published_coefficients():
    """Sayers' loop written out here with the published 250 mm table (k = 1: no averaging needed at
    250 mm spacing) on a seeded rough road."""
    x, z = iso_road(256e-6, seed=7, dx_m=0.25, n=4000)
    st, pr = (np.asarray(a) for a in PUBLISHED_ST_PR[0.25])
    s0 = (z[44] - z[0]) / 11.0
    state = np.array([s0, 0.0, s0, 0.0])
    total = 0.0
    for i in range(z.size - 1):
        state = st @ state + pr * (z[i + 1] - z[i]) / 0.25
        total += abs(state[0] - state[2])
    assert iri_m_per_km(x, z) == pytest.approx(1000 * total / (z.size - 1), rel=1e-4)


@pytest.mark.parametrize("wavelength_m", [1.0, 2.5, 8.0, 20.0])
def test_iri_of_a_sine_is_the_golden_cars_closed_form(wavelength_m):
    x = np.arange(0.0, 3000.0, 0.05)
    z = 0.002 * np.sin(2 * np.pi * x / wavelength_m)
    assert iri_m_per_km(x, z) == pytest.approx(golden_car_sine_iri(0.002, wavelength_m), rel=0.005)


def test_iri_of_a_grade_is_zero_and_irregular_sampling_is_resampled():
    x = np.arange(0.0, 200.0, 0.25)
    assert iri_m_per_km(x, 0.03 * x + 1.5) == pytest.approx(0.0, abs=1e-9)
    xi = np.sort(np.concatenate([x, x[:-1] + 0.1]))
    z = 0.002 * np.sin(2 * np.pi * x / 8.0)
    zi = 0.002 * np.sin(2 * np.pi * xi / 8.0)
    assert iri_m_per_km(xi, zi) == pytest.approx(iri_m_per_km(x, z), rel=0.05)


def test_iri_refuses_a_profile_shorter_than_the_11_m_start():
    with pytest.raises(ConfigError, match="at least 11 m"):
        iri_m_per_km(np.arange(0, 5, 0.25), np.zeros(20))


@pytest.mark.parametrize(
    ("gd_n0", "road_class", "seed"), [(64e-6, "B", 1), (1024e-6, "D", 2), (16e-6, "A", 3)]
)
def test_iso8608_class_of_a_generated_road(gd_n0, road_class, seed):
    x, z = iso_road(gd_n0, seed=seed)
    fit = iso8608_fit(x, z)
    assert fit.road_class == road_class
    assert fit.gd_n0_m3 == pytest.approx(gd_n0, rel=0.1)
    assert fit.waviness_free == pytest.approx(2.0, abs=0.1)
    assert fit.n_min_per_m < 0.02 and fit.n_max_per_m > 2.0


def test_iso8608_fit_refuses_a_profile_too_short_for_three_bands():
    x = np.arange(0.0, 12.0, 0.25)
    with pytest.raises(ConfigError, match=r"needs 3 third-octave bands .* resolves [0-2]$"):
        iso8608_fit(x, 0.001 * np.sin(x))


@pytest.mark.parametrize(
    ("gd", "name"),
    [(16e-6, "A"), (31e-6, "A"), (33e-6, "B"), (127e-6, "B"), (129e-6, "C"), (1e-9, "A"), (1.0, "H")],
)
def test_iso8608_class_limits_are_a_factor_two_about_the_geometric_means(gd, name):
    assert iso8608_class(gd) == name


def test_profile_csv_in_feet_and_inches(tmp_path):
    x = np.arange(0.0, 100.0, 0.5)
    path = write_profile(
        tmp_path / "p.csv",
        x,
        np.sin(x),
        -np.sin(x),
        header=("Distance (ft)", "Left Elev (in)", "Right Elev (in)"),
        comments=("ProVAL export", "Sample interval 0.5 ft"),
    )
    p = read_profile(
        path,
        distance="Distance (ft)",
        left="Left Elev (in)",
        right="Right Elev (in)",
        distance_units="ft",
        elevation_units="in",
    )
    np.testing.assert_allclose(p.distance_m, x * 0.3048, rtol=1e-9)
    np.testing.assert_allclose(p.left_m, np.sin(x) * 0.0254, atol=1e-9)
    np.testing.assert_allclose(p.right_m, -np.sin(x) * 0.0254, atol=1e-9)


@pytest.mark.parametrize(
    ("rows", "kwargs", "match"),
    [
        ([("distance", "left"), ("0", "1")], {}, "missing right"),
        ([("distance", "left", "right"), ("0", "1", "1"), ("0", "1", "1")], {}, "must increase, data row 2"),
        ([("distance", "left", "right"), ("0", "x", "1"), ("1", "1", "1")], {}, "non-numeric"),
        ([("distance", "left", "right"), ("0", "1", "1")], {}, ">= 2 rows"),
        ([("distance", "left", "right"), ("0", "1", "1")], {"elevation_units": "cm"}, "elevation_units 'cm'"),
    ],
)
def test_bad_profile_files_are_one_line_errors(tmp_path, rows, kwargs, match):
    path = tmp_path / "bad.csv"
    with path.open("w", newline="") as f:
        csv.writer(f).writerows(rows)
    with pytest.raises(ConfigError, match=match):
        read_profile(path, **kwargs)


def _plan(tmp_path, **signal):
    spec = {"type": "road_profile", "file": "road.csv", "speed_m_per_s": 10.0, **signal}
    return plan_from_mapping(
        {"wheelbase_m": 2.5, "ramp_in_s": 0.0, "ramp_out_s": 0.0, "wheelpan": [spec]},
        source=str(tmp_path / "plan.yaml"),
    )


def test_road_profile_plan_drives_the_rear_a_wheelbase_over_speed_later(tmp_path):
    x = np.arange(0.0, 60.0, 0.02)
    left, right = 0.004 * np.sin(2 * np.pi * x / 3.0), 0.003 * np.cos(2 * np.pi * x / 5.0)
    write_profile(tmp_path / "road.csv", x, 1e3 * left, 1e3 * right)
    plan = _plan(tmp_path, elevation_units="mm", detrend="none", start_m=5.0, length_m=50.0)
    assert plan.duration_s == pytest.approx(5.0)
    traj = plan.render(500.0)
    t = traj.t_s
    xf = 5.0 + 10.0 * t
    np.testing.assert_allclose(traj.position_m[0], 0.004 * np.sin(2 * np.pi * xf / 3.0), atol=2e-6)
    np.testing.assert_allclose(traj.position_m[1], 0.003 * np.cos(2 * np.pi * xf / 5.0), atol=2e-6)
    np.testing.assert_allclose(
        traj.velocity_m_per_s[0], 10.0 * 0.004 * 2 * np.pi / 3.0 * np.cos(2 * np.pi * xf / 3.0), atol=2e-4
    )
    lag = round(2.5 / 10.0 * 500.0)
    np.testing.assert_allclose(traj.position_m[2, lag:], traj.position_m[0, :-lag], atol=1e-12)
    np.testing.assert_allclose(traj.position_m[3, lag:], traj.position_m[1, :-lag], atol=1e-12)
    np.testing.assert_allclose(traj.velocity_m_per_s[2, lag:], traj.velocity_m_per_s[0, :-lag], atol=1e-12)


def test_road_profile_detrend_removes_the_grade(tmp_path):
    x = np.arange(0.0, 40.0, 0.05)
    bumps = 0.002 * np.sin(2 * np.pi * x / 2.0)
    write_profile(tmp_path / "road.csv", x, 0.05 * x + 100.0 + bumps, 0.05 * x + 100.0 + bumps)
    traj = _plan(tmp_path).render(200.0)
    assert np.abs(traj.position_m).max() < 0.0025


def test_road_profile_f_max_keeps_the_long_waves_and_removes_the_short(tmp_path):
    x = np.arange(0.0, 120.0, 0.02)
    long_wave = 0.004 * np.sin(2 * np.pi * x / 10.0)
    write_profile(tmp_path / "road.csv", x, long_wave + 0.001 * np.sin(2 * np.pi * x / 0.2), long_wave)
    plan = _plan(tmp_path, detrend="none", f_max_hz=10.0, start_m=20.0, length_m=80.0)
    traj = plan.render(1000.0)
    want = 0.004 * np.sin(2 * np.pi * (20.0 + 10.0 * traj.t_s) / 10.0)
    # 1 Hz passes a 4th-order 10 Hz Butterworth twice with gain 1 - 1e-8; 50 Hz with (1/5)^8 = 2.6e-6
    np.testing.assert_allclose(traj.position_m[0], want, atol=2e-5)
    np.testing.assert_allclose(traj.position_m[1], want, atol=2e-5)


def test_road_profile_f_min_removes_a_hill(tmp_path):
    x = np.arange(0.0, 400.0, 0.05)
    ride = 0.003 * np.sin(2 * np.pi * x / 4.0)
    hill = 0.5 * np.sin(2 * np.pi * x / 400.0)
    write_profile(tmp_path / "road.csv", x, ride + hill, ride + hill)
    traj = _plan(tmp_path, detrend="none", f_min_hz=0.5, start_m=100.0, length_m=200.0).render(500.0)
    want = 0.003 * np.sin(2 * np.pi * (100.0 + 10.0 * traj.t_s) / 4.0)
    # 0.025 Hz through a 0.5 Hz 4th-order high pass twice: gain (0.05)^8; 2.5 Hz: 1 - 2.6e-6
    np.testing.assert_allclose(traj.position_m[0], want, atol=5e-5)


@pytest.mark.parametrize(
    ("signal", "match"),
    [
        ({"file": "missing.csv"}, r"plan\.wheelpan\[0\]\.file: .*cannot read road profile"),
        ({"start_m": 30.0, "length_m": 20.0}, r"plan\.wheelpan\[0\]\.start_m: window 30\.\.50 m"),
        ({"left_column": "L"}, r"plan\.wheelpan\[0\]\.file: .*missing L"),
        ({"f_min_hz": 2.0, "f_max_hz": 1.0}, r"plan\.wheelpan\[0\]\.f_max_hz: must exceed f_min_hz=2, got 1"),
        ({"f_max_hz": 30.0}, r"plan\.wheelpan\[0\]\.f_max_hz: 30 Hz at 10 m/s is above .* 1 cycles/m"),
    ],
)
def test_bad_road_profile_plans_name_the_key(tmp_path, signal, match):
    x = np.arange(0.0, 40.0, 0.5)
    write_profile(tmp_path / "road.csv", x, 0 * x, 0 * x)
    with pytest.raises(PlanError, match=match):
        _plan(tmp_path, **signal)


def test_rig_road_prints_class_and_iri(tmp_path, capsys):
    x, left = iso_road(256e-6, seed=4, n=2**15)
    _, right = iso_road(256e-6, seed=5, n=2**15)
    path = write_profile(tmp_path / "road.csv", x, 1e3 * left, 1e3 * right)
    assert main(["road", str(path), "--elevation-units", "mm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["road_class"] == "C"
    assert out["left"]["iso8608"]["road_class"] == "C"
    expected = road_report(read_profile(path, elevation_units="mm"))
    assert out["mean_iri_m_per_km"] == pytest.approx(expected.mean_iri_m_per_km)
    assert main(["road", str(path), "--elevation-units", "mm"]) == 0
    text = capsys.readouterr().out
    assert "ISO 8608 class C" in text and "mean IRI" in text
    assert main(["road", str(tmp_path / "none.csv")]) == 2
    assert "cannot read road profile" in capsys.readouterr().err
