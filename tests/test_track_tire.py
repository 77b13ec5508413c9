"""Tyre models (rig.track.tire), the Magic Formula fit (rig.track.tirefit) and `rig tire` (issue 9)."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rig.cli import main
from rig.errors import ConfigError
from rig.track import LinearTire, PacejkaTire, Tire, load_tire
from rig.track.tire import save_tire, tire_from_mapping
from rig.track.tirefit import fit_tire, read_tire_csv, tire_data

ROOT = Path(__file__).resolve().parents[1]
FSAE_TIRE = ROOT / "configs" / "tires" / "fsae_10in.yaml"
SAMPLE = ROOT / "tests" / "data" / "tire_sample.csv"
NOISE_N = 15.0  # the generator's force noise (scripts/make_tire_sample.py)


@pytest.fixture(scope="module")
def tire() -> PacejkaTire:
    return load_tire(FSAE_TIRE)


@pytest.fixture(scope="module")
def sample_fit():
    data = read_tire_csv(SAMPLE)
    return data, fit_tire(data)


def _magic(x, b, c, d, e):
    return d * math.sin(c * math.atan(b * x - e * (b * x - math.atan(b * x))))


# --- Magic Formula against values computed by hand from the YAML's coefficients -------------------------


def test_pacejka_lateral_hand_computed(tire):
    # Fz = fz0 = 700 N (dfz = 0), no camber: C 1.45, D = 1.8 * 700, K = 55 * 700 * sin(2 atan(1/2)) = 30800.
    c, d, k, e = 1.45, 1260.0, 30800.0, 0.1
    b = k / (c * d)
    for alpha in (0.02, 0.1, 0.25):
        expected = _magic(-alpha, b, c, d, e)  # the book's slip angle is minus ours
        assert tire.forces(alpha, 0.0, 700.0) == (0.0, pytest.approx(expected, rel=1e-12))
    assert tire.forces(0.1, 0.0, 700.0)[1] == pytest.approx(-1254.3514, abs=1e-3)


def test_pacejka_lateral_load_and_camber_hand_computed(tire):
    fz, gamma, alpha = 1050.0, 0.03, 0.06
    dfz = 0.5
    d = (1.8 - 0.12 * dfz) * (1 - 4.0 * gamma**2) * fz
    k = 55.0 * 700.0 * math.sin(2 * math.atan(fz / (2.0 * 700.0))) * (1 - 0.6 * gamma)
    e = 0.1 - 0.3 * dfz
    sv = fz * 0.8 * gamma
    expected = _magic(-alpha, k / (1.45 * d), 1.45, d, e) + sv
    assert tire.forces(alpha, 0.0, fz, gamma)[1] == pytest.approx(expected, rel=1e-12)


def test_pacejka_longitudinal_hand_computed(tire):
    c, d, k, e = 1.6, 1.9 * 700.0, 35.0 * 700.0, 0.2
    for kappa in (0.01, 0.05, 0.2, -0.1):
        assert tire.forces(0.0, kappa, 700.0)[0] == pytest.approx(
            _magic(kappa, k / (c * d), c, d, e), rel=1e-12
        )


def test_sign_conventions(tire):
    fx, fy = tire.forces(0.05, 0.0, 700.0)
    assert fy < 0 and fx == 0.0  # force opposes a leftward slip
    assert tire.forces(0.0, 0.05, 700.0)[0] > 0  # driving
    assert tire.forces(0.0, -0.05, 700.0)[0] < 0  # braking
    assert tire.forces(0.0, 0.0, 700.0, 0.05)[1] == pytest.approx(0.8 * 0.05 * 700.0)  # camber thrust to +y
    assert isinstance(tire, Tire) and isinstance(LinearTire(20.0, 15.0), Tire)


@pytest.mark.parametrize("fz", [150.0, 700.0, 1400.0])
def test_small_slip_slope_is_the_cornering_stiffness(tire, fz):
    h = 1e-6
    slope_y = -(tire.forces(h, 0.0, fz)[1] - tire.forces(-h, 0.0, fz)[1]) / (2 * h)
    closed = 55.0 * 700.0 * math.sin(2 * math.atan(fz / (2.0 * 700.0)))
    assert tire.cornering_stiffness_n_per_rad(fz) == pytest.approx(closed, rel=1e-12)
    assert slope_y == pytest.approx(closed, rel=1e-6)
    slope_x = (tire.forces(0.0, h, fz)[0] - tire.forces(0.0, -h, fz)[0]) / (2 * h)
    dfz = (fz - 700.0) / 700.0
    assert tire.longitudinal_stiffness_n(fz) == pytest.approx(fz * 35.0, rel=1e-12)
    assert slope_x == pytest.approx(fz * (35.0 + 0.0 * dfz), rel=1e-6)


def test_combined_slip_follows_the_cosine_weighting(tire):
    # G_yk = cos(rcy1 atan(B_yk kappa)), B_yk = rby1 cos(atan(rby2 alpha)) (rhy1 = 0): Fy falls with |kappa|.
    alpha, fz = 0.06, 700.0
    kappa = np.array([0.0, 0.02, 0.05, 0.1, 0.2])
    fy = tire.forces(alpha, kappa, fz)[1]
    g = np.cos(np.arctan(10.0 * math.cos(math.atan(8.0 * alpha)) * kappa))
    np.testing.assert_allclose(fy / fy[0], g, rtol=1e-12)
    assert np.all(np.diff(np.abs(fy)) < 0)
    np.testing.assert_allclose(tire.forces(alpha, -kappa, fz)[1], fy, rtol=1e-12)
    # G_xa = cos(rcx1 atan(B_xa alpha)), B_xa = rbx1 cos(atan(rbx2 kappa)): Fx falls with |alpha|.
    alphas = np.array([0.0, 0.03, 0.08])
    fx = tire.forces(alphas, 0.08, fz)[0]
    g = np.cos(np.arctan(12.0 * math.cos(math.atan(10.0 * 0.08)) * alphas))
    np.testing.assert_allclose(fx / fx[0], g, rtol=1e-12)


def test_lift_off_gives_zero_forces(tire):
    for model in (tire, LinearTire(20.0, 15.0, mu=1.5)):
        assert model.forces(0.1, 0.1, 0.0) == (0.0, 0.0)
        assert model.forces(0.1, 0.1, -50.0, 0.02) == (0.0, 0.0)
        fx, fy = model.forces(np.full(3, 0.1), 0.1, np.array([-10.0, 0.0, 500.0]))
        assert np.all(fx[:2] == 0) and np.all(fy[:2] == 0) and fy[2] < 0 and fx[2] > 0
        assert model.cornering_stiffness_n_per_rad(-5.0) == 0.0


def test_scalar_and_array_paths_agree(tire):
    rng = np.random.default_rng(3)
    a, k = rng.uniform(-0.3, 0.3, 50), rng.uniform(-0.3, 0.3, 50)
    fz, g = rng.uniform(-100, 2000, 50), rng.uniform(-0.05, 0.05, 50)
    fx, fy = tire.forces(a, k, fz, g)
    scalar = np.array([tire.forces(*map(float, v)) for v in zip(a, k, fz, g, strict=True)])
    np.testing.assert_allclose(scalar[:, 0], fx, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(scalar[:, 1], fy, rtol=1e-13, atol=1e-9)
    assert np.shape(tire.forces(a.reshape(5, 10), 0.0, 700.0)[1]) == (5, 10)


def test_linear_tire_load_sensitivity_and_friction_circle():
    lin = LinearTire(20.0, 15.0, mu=1.5)
    assert lin.forces(0.001, 0.0, 800.0) == (0.0, pytest.approx(-20.0 * 800.0 * 0.001))
    assert (
        lin.cornering_stiffness_n_per_rad(800.0) == 16000.0 and lin.longitudinal_stiffness_n(800.0) == 12000.0
    )
    fx, fy = lin.forces(0.3, 0.2, 800.0)
    assert math.hypot(fx, fy) == pytest.approx(1.5 * 800.0) and fx / fy == pytest.approx(
        15 * 0.2 / (-20 * 0.3)
    )
    fx, fy = lin.forces(np.array([0.3, 0.001]), 0.2, 800.0)
    assert np.hypot(fx, fy)[0] == pytest.approx(1200.0) and np.hypot(fx, fy)[1] <= 1200.0
    unbounded = LinearTire(20.0, 15.0)
    assert unbounded.forces(1.0, 0.0, 800.0)[1] == pytest.approx(-16000.0)
    with pytest.raises(ConfigError, match="c_alpha_n_per_rad_per_n"):
        LinearTire(-1.0, 15.0)


def test_yaml_round_trip(tire, tmp_path):
    out = tmp_path / "t.yaml"
    save_tire(tire, out, header="round trip")
    again = load_tire(out)
    assert again == tire and out.read_text().startswith("# round trip\n")


def _raw() -> dict:
    return load_tire(FSAE_TIRE).to_mapping()


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda r: r["lateral"].update(pcy9=1.0), r"bad\.yaml: lateral\.pcy9: unknown key"),
        (lambda r: r["lateral"].update(pdy1=float("nan")), r"lateral\.pdy1: expected a finite number"),
        (lambda r: r["lateral"].update(pcy1=2.5), r"lateral\.pcy1: shape factor C must be in \(0, 2\]"),
        (lambda r: r["lateral"].update(pdy1=-1.2), r"lateral\.pdy1: must be > 0"),
        (lambda r: r["lateral"].update(pdy2=-0.7), r"lateral\.pdy2: peak friction pdy1 \+ pdy2"),
        (lambda r: r["longitudinal"].update(pex1=1.5), r"longitudinal\.pex1: curvature factor E"),
        (lambda r: r["combined"].update(rcy1=0.0), r"combined\.rcy1: shape factor"),
        (lambda r: r["lateral"].pop("pky1"), r"lateral\.pky1: missing required coefficient"),
        (lambda r: r["lateral"].update(pky2="two"), r"lateral\.pky2: expected a number, got str"),
        (lambda r: r.pop("combined"), r"combined: required when a longitudinal section"),
        (lambda r: r.update(fz0_n=0), r"fz0_n: nominal load must be > 0"),
        (lambda r: r.update(extra=1), r"extra: unknown key"),
    ],
)
def test_bad_tire_yaml_one_line_errors(tmp_path, edit, match):
    import yaml

    raw = _raw()
    edit(raw)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))  # NaN is written as .nan
    with pytest.raises(ConfigError, match=match) as err:
        load_tire(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_malformed_and_missing_yaml(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("lateral: [1, 2\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml: malformed YAML: line"):
        load_tire(bad)
    with pytest.raises(ConfigError, match="cannot read tyre file"):
        load_tire(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="expected a mapping of tyre coefficients"):
        tire_from_mapping([1, 2], "x.yaml")


# --- the fit ----------------------------------------------------------------------------------------------


def test_sample_csv_is_reproducible_and_synthetic(tire):
    spec = importlib.util.spec_from_file_location(
        "make_tire_sample", ROOT / "scripts" / "make_tire_sample.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = SAMPLE.read_text()
    assert module.make_sample(tire) == text
    assert text.startswith("# SYNTHETIC") and SAMPLE.stat().st_size < 200_000


def test_fit_recovers_known_coefficients(tire, sample_fit):
    """Tolerance: each coefficient within 3 of its own standard errors of the truth.

    The noise is white Gaussian with constant sigma and the model is exact, so the Jacobian errors are the
    right scale; with 23 coefficients, P(all within 3 sigma) ~ 0.997^23 ~ 0.94 for a random seed (the seed is
    fixed; its worst is 2.4 sigma). Derived quantities that matter to the vehicle are checked in percent.
    """
    _, fit = sample_fit
    assert fit.success and fit.n_points == 1066 and not fit.at_bound
    sections = {
        f.name: s
        for s in ("lateral", "longitudinal", "combined")
        for f in dataclasses.fields(type(getattr(tire, s)))
    }
    z = []
    for name, value, se in zip(fit.params, fit.values, fit.std_errors, strict=True):
        true = getattr(getattr(tire, sections[name]), name)
        assert abs(value - true) <= 3 * se, f"{name}: fitted {value:.5g} +- {se:.2g}, true {true:.5g}"
        z.append((value - true) / se)
    assert max(abs(v) for v in z) < 3
    # the residuals are the noise: RMS within 5 % of sigma (chi-square with ~1000 dof: +-2.2 % at 1 sigma)
    assert fit.rms_fy_n == pytest.approx(NOISE_N, rel=0.05) and fit.rms_fx_n == pytest.approx(
        NOISE_N, rel=0.05
    )
    assert fit.r2_fy > 0.999 and fit.r2_fx > 0.999
    loads = np.array([250.0, 450.0, 700.0, 950.0, 1200.0])
    np.testing.assert_allclose(fit.tire.peak_mu_y(loads), tire.peak_mu_y(loads), rtol=0.01)
    np.testing.assert_allclose(
        fit.tire.cornering_stiffness_n_per_rad(loads), tire.cornering_stiffness_n_per_rad(loads), rtol=0.02
    )
    np.testing.assert_allclose(
        fit.tire.longitudinal_stiffness_n(loads), tire.longitudinal_stiffness_n(loads), rtol=0.02
    )
    report = fit.report_markdown()
    assert "| pdy1 |" in report and "R^2" in report


def test_lateral_only_fit_from_data_driven_start(tire):
    """Pure side slip, zero camber, no Fx, no initial coefficients: the start comes from the data."""
    data = read_tire_csv(SAMPLE)
    keep = (data.slip_ratio == 0) & (data.camber_rad == 0)
    sub = tire_data(data.slip_angle_rad[keep], data.fz_n[keep], data.fy_n[keep], source="subset")
    fit = fit_tire(sub)
    assert fit.tire.longitudinal is None and fit.tire.fz0_n == 700.0
    assert fit.params == ("pcy1", "pdy1", "pdy2", "pey1", "pey2", "pky1", "pky2", "phy1", "pvy1")
    for name in ("pcy1", "pdy1", "pdy2", "pky1", "pky2"):
        value, se = fit.coefficient(name)
        assert abs(value - getattr(tire.lateral, name)) <= 3 * se, name
    assert fit.rms_fy_n == pytest.approx(NOISE_N, rel=0.1)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("slip_angle_rad,fy_n\n" + "0.1,5\n" * 12, r"line 1: missing column 'fz_n'"),
        (
            "slip_angle_rad,fz_n,fy_n\n" + "0.1,700,-50\n" * 11 + "0.1,abc,-50\n",
            r"line 13: column fz_n: expected",
        ),
        (
            "# c\nslip_angle_rad,fz_n,fy_n\n0.1,700,nan\n" + "0.1,700,-50\n" * 11,
            r"line 3: column fy_n: .*finite",
        ),
        (
            "slip_angle_rad,fz_n,fy_n\n" + "0.1,700,-50\n" * 11 + "0.1,700\n",
            r"line 13: missing value for column",
        ),
        ("slip_angle_rad,fz_n,fy_n\n0.1,700,-50\n", r"at least 10 data rows"),
        ("slip_angle_rad,fz_n,fy_n,fx_n\n" + "0.1,700,-50,3\n" * 12, r"fx_n needs a slip_ratio"),
    ],
)
def test_bad_csv_one_line_errors(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match) as err:
        read_tire_csv(path)
    assert "\n" not in str(err.value) and "bad.csv" in str(err.value)


def test_csv_degree_columns(tmp_path):
    path = tmp_path / "deg.csv"  # spreadsheet export: BOM and CRLF line ends
    rows = "".join(f"{a},700,{-100 * a},1\r\n" for a in range(12))
    path.write_bytes(b"\xef\xbb\xbf" + f"slip_angle_deg,fz_n,fy_n,camber_deg\r\n{rows}".encode())
    data = read_tire_csv(path)
    assert data.slip_angle_rad[3] == pytest.approx(math.radians(3))
    assert data.camber_rad[0] == pytest.approx(math.radians(1)) and data.fy_n[11] == -1100.0


# --- CLI ----------------------------------------------------------------------------------------------------


def test_cli_fit_writes_loadable_yaml_report_and_plot(tmp_path, capsys):
    data = read_tire_csv(SAMPLE)
    keep = (data.slip_ratio == 0) & (data.camber_rad == 0)
    csv_path = tmp_path / "lateral.csv"
    rows = zip(data.slip_angle_rad[keep], data.fz_n[keep], data.fy_n[keep], strict=True)
    csv_path.write_text(
        "slip_angle_rad,fz_n,fy_n\n" + "".join(f"{a:.17g},{f:.17g},{y:.17g}\n" for a, f, y in rows)
    )
    out = tmp_path / "fitted.yaml"
    code = main(
        [
            "tire",
            "fit",
            str(csv_path),
            "-o",
            str(out),
            "--report",
            str(tmp_path / "rep"),
            "--initial",
            str(FSAE_TIRE),
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "| pky1 |" in printed and f"wrote {out}" in printed
    fitted = load_tire(out)
    assert (
        fitted.name == "fitted" and fitted.longitudinal == load_tire(FSAE_TIRE).longitudinal
    )  # kept from initial
    assert "RMS residual" in (tmp_path / "rep" / "fit_report.md").read_text()
    png = tmp_path / "rep" / "fy_surface.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["tire", "plot", str(out), "-o", str(tmp_path / "s.png"), "--data", str(csv_path)]) == 0


def test_cli_bad_inputs_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("slip_angle_rad,fy_n\n0,0\n")
    assert main(["tire", "fit", str(bad), "-o", str(tmp_path / "x.yaml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rig: error: ") and "missing column 'fz_n'" in err and err.count("\n") == 1
    assert main(["tire", "fit", str(SAMPLE), "-o", str(tmp_path / "nodir" / "x.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    yaml_bad = tmp_path / "t.yaml"
    yaml_bad.write_text("fz0_n: 700\nlateral: {pcy1: 3.0, pdy1: 1.5, pky1: 50, pky2: 2}\n")
    proc = subprocess.run(
        [sys.executable, "-m", "rig", "tire", "plot", str(yaml_bad), "-o", str(tmp_path / "p.png")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("rig: error: ") and "lateral.pcy1: shape factor C" in proc.stderr
