"""Car YAML values that overflow or underflow (1e300, 1e-300) in every ride section: one line naming
the key and exit 2, through the real CLI, never a traceback or NaN in ``--json`` output."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rig.cli import main

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"
RIDE = ("mass", "geometry", "corners", "arb", "actuators", "sensors", "elements", "corner")


def _leaves(obj: object, path: tuple = ()) -> list[tuple]:
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in _leaves(v, (*path, k))]
    if isinstance(obj, list):
        return [p for i, v in enumerate(obj) for p in _leaves(v, (*path, i))]
    if isinstance(obj, int | float) and not isinstance(obj, bool):
        return [path]
    return []


def _with(car: dict, path: tuple, value: float) -> dict:
    out = copy.deepcopy(car)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


def _key(path: tuple) -> str:
    text = ""
    for k in path:
        text += f"[{k}]" if isinstance(k, int) else (f".{k}" if text else str(k))
    return text


def _no_nan(text: str) -> None:
    def refuse(name: str) -> None:
        raise AssertionError(f"{name} in JSON output")

    json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("car_file", ["champcar_street.yaml", "examples/fsae_hidden_heave_spring.yaml"])
@pytest.mark.parametrize("value", [1e300, 1e-300, -1e300])
def test_every_ride_value_out_of_range_names_its_key(
    car_file: str, value: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = yaml.safe_load((CARS / car_file).read_text())
    paths = [p for p in _leaves(base) if p[0] in RIDE]
    assert len(paths) > 20
    bad = tmp_path / "car.yaml"
    for path in paths:
        bad.write_text(yaml.safe_dump(_with(base, path, value)))
        frf = ["frf", str(bad), "--input", "heave", "--output", "z_s", "--json", "--n", "8"]
        for argv in (["modes", str(bad), "--json"], frf):
            rc = main(argv)
            out, err = capsys.readouterr()
            assert rc == 2, f"{_key(path)}={value}: exit {rc}, {out[:200]}"
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("rig: error: "), err
            assert _key(path) in lines[0] and ("out of range" in lines[0] or "must be" in lines[0]), lines[0]


def test_a_real_process_gets_one_line_and_exit_2(tmp_path: Path) -> None:
    base = yaml.safe_load((CARS / "champcar_street.yaml").read_text())
    bad = tmp_path / "car.yaml"
    bad.write_text(yaml.safe_dump(_with(base, ("corners", "front", "spring_n_per_m"), 1e300)))
    r = subprocess.run([sys.executable, "-m", "rig", "modes", str(bad), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == (
        f"rig: error: {bad}: corners.front.spring_n_per_m: out of range: magnitude 0.001 to 1e+10 N/m, "
        "got 1e+300\n"
    )


def test_json_output_of_a_sane_car_has_no_nan(capsys: pytest.CaptureFixture[str]) -> None:
    car = str(CARS / "champcar_street.yaml")
    frf = ["frf", car, "--input", "heave", "--output", "z_s", "--json", "--n", "16"]
    for argv in (["modes", car, "--json"], frf):
        assert main(argv) == 0
        _no_nan(capsys.readouterr().out)


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["frf", "{car}", "--input", "heave", "--output", "z_s", "--fmin", "nan", "--json"],
         "argument --fmin: expected a finite number, got 'nan'"),
        (["frf", "{car}", "--input", "heave", "--output", "z_s", "--fmax", "1e999", "--json"],
         "argument --fmax: expected a finite number, got '1e999'"),
        (["frf", "{car}", "--input", "heave", "--output", "z_s", "--fmax", "1e300", "--json"],
         "--fmin/--fmax: expected 0 <= fmin < fmax <= 100000 Hz"),
        (["rootlocus", "{car}", "--corner", "front", "--c-max", "1e300", "--json"],
         "--c-min/--c-max: expected 0 <= c-min < c-max <= 1e+08 N s/m"),
        (["process", "x.mcap", "-o", "out", "--overlap", "inf"],
         "argument --overlap: expected a finite number"),
    ],
)
def test_non_finite_and_absurd_options_are_refused(argv: list[str], text: str) -> None:
    """Through a real process: exit 2, nothing on stdout, the option named on stderr, no traceback."""
    car = str(CARS / "champcar_street.yaml")
    r = subprocess.run([sys.executable, "-m", "rig", *(a.format(car=car) for a in argv)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr
    assert text in r.stderr.strip().splitlines()[-1]
