"""`rig modes`, `rig frf`, `rig rootlocus`: output formats, and agreement with the library."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from rig.cli import main
from rig.model import build_model, load_car
from rig.model.frf import frf

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"
FSAE = str(CARS / "fsae.yaml")


def _json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    return json.loads(out)


def test_modes_json(capsys):
    data = _json(capsys, ["modes", FSAE, "--json"])
    names = [m["name"] for m in data["modes"]]
    assert names[:3] == ["heave", "pitch", "roll"] and len(names) == 7
    heave = data["modes"][0]
    assert set(heave) >= {"name", "fn_hz", "fn_undamped_hz", "fd_hz", "zeta", "overdamped", "shape"}
    assert heave["fn_undamped_hz"] == pytest.approx(3.31, rel=0.01)
    assert heave["shape"]["z_s"] == pytest.approx(1.0) and not heave["overdamped"]
    # rig modal's names: fn_hz is the pole's |lambda| / 2 pi, fd_hz its imaginary part / 2 pi
    re, im = heave["poles"][0]
    assert heave["fn_hz"] == pytest.approx(np.hypot(re, im) / (2 * np.pi), rel=1e-12)
    assert heave["fd_hz"] == pytest.approx(abs(im) / (2 * np.pi), rel=1e-12)


def test_modes_show_an_overdamped_mode_as_overdamped(capsys):
    """The Champcar's roll mode has two real poles (the damping ratio formula gives a pseudo-zeta > 1)."""
    car = str(CARS / "champcar_street.yaml")
    roll = next(m for m in _json(capsys, ["modes", car, "--json"])["modes"] if m["name"] == "roll")
    assert roll["overdamped"] and roll["fd_hz"] == 0 and roll["zeta"] > 1
    assert all(im == 0 for _, im in roll["poles"])
    (p1, _), (p2, _) = roll["poles"]
    assert roll["fn_hz"] == pytest.approx(np.sqrt(p1 * p2) / (2 * np.pi), rel=1e-12)
    assert main(["modes", car]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("roll "))
    assert "overdamped" in line and f"{roll['zeta']:.3f}" not in line


def test_modes_text_and_kinds(capsys):
    assert main(["modes", str(CARS / "champcar_street.yaml"), "--kind", "quarter"]) == 0
    out = capsys.readouterr().out
    assert "heave" in out and "wheel_hop_fl" in out
    data = _json(capsys, ["modes", str(CARS / "bounce_pitch_2dof.yaml"), "--json"])
    assert data["kind"] == "bounce_pitch" and len(data["modes"]) == 2


def test_frf_json_matches_library(capsys):
    data = _json(
        capsys,
        [
            "frf",
            FSAE,
            "--input",
            "pitch",
            "--output",
            "theta_p",
            "--fmin",
            "0.5",
            "--fmax",
            "20",
            "--n",
            "50",
            "--json",
        ],
    )
    f = np.array(data["f_hz"])
    h = frf(build_model(load_car(FSAE)), f, inputs=["pitch"], outputs=["theta_p"])[0, 0]
    assert np.allclose(np.array(data["re"]) + 1j * np.array(data["im"]), h, rtol=1e-12, atol=0)
    assert data["peak"]["mag"] == pytest.approx(np.abs(h).max())


@pytest.mark.parametrize("inp", ["heave", "pitch", "roll", "FL", "FR", "RL", "RR", "f_aero_front"])
def test_frf_every_named_input(capsys, inp):
    assert main(["frf", FSAE, "--input", inp, "--output", "acc_front", "--n", "5"]) == 0
    assert "peak |H|" in capsys.readouterr().out


def test_frf_csv_and_plot(tmp_path, capsys):
    out_csv = tmp_path / "h.csv"
    assert (
        main(["frf", FSAE, "--input", "heave", "--output", "f_cp_fl", "--n", "30", "--csv", str(out_csv)])
        == 0
    )
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == 30 and set(rows[0]) == {"f_hz", "re", "im", "mag", "phase_deg"}
    png = tmp_path / "h.png"
    assert main(["frf", FSAE, "--input", "heave", "--output", "z_s", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()


def test_frf_bad_names_exit_2(capsys):
    assert main(["frf", FSAE, "--input", "bounce", "--output", "z_s"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "FRF input 'bounce': unknown; valid: heave, pitch, roll, FL" in err
    assert main(["frf", FSAE, "--input", "heave", "--output", "z_ss"]) == 2
    assert "output 'z_ss': unknown (did you mean 'z_s'?)" in capsys.readouterr().err
    assert main(["frf", FSAE, "--input", "heave", "--output", "z_s", "--fmin", "5", "--fmax", "1"]) == 2
    assert "--fmin/--fmax" in capsys.readouterr().err


def test_rootlocus_json_and_plot(tmp_path, capsys):
    png = tmp_path / "rl.png"
    data = _json(
        capsys,
        [
            "rootlocus",
            str(CARS / "champcar_street.yaml"),
            "--corner",
            "front",
            "--kind",
            "quarter",
            "--c-min",
            "0",
            "--c-max",
            "20000",
            "--n",
            "21",
            "--json",
            "--plot",
            str(png),
        ],
    )
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert len(data["c_n_s_per_m"]) == 21 and np.array(data["poles_re"]).shape == (21, 4)
    assert data["nominal_c_n_s_per_m"] == 8581.0
    zeta = data["modes"]["heave"]["zeta"]
    assert zeta[0] < 0.05 and max(zeta) == pytest.approx(0.2, abs=0.02) and zeta[-1] < max(zeta)
    assert main(["rootlocus", FSAE, "--corner", "rear"]) == 0
    assert "damping ratio vs rear damper coefficient" in capsys.readouterr().out
