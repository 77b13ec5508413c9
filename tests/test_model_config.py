"""Car YAML loading and validation: each bad-config class gives one line naming file and key; CLI exit 2."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rig.cli import main
from rig.errors import ConfigError
from rig.model import ELEMENTS, build_model, car_from_dict, car_to_dict, load_car, save_car

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"
ALL_CARS = sorted(CARS.glob("*.yaml"))


def _raw(name: str) -> dict:
    return yaml.safe_load((CARS / f"{name}.yaml").read_text())


@pytest.mark.parametrize("path", ALL_CARS, ids=lambda p: p.stem)
def test_every_shipped_car_loads_and_builds_every_kind(path):
    car = load_car(path)
    assert car.name == path.stem
    for kind in car.kinds:
        model = build_model(car, kind)
        assert model.M.shape == (model.n_dof, model.n_dof)
        assert len(model.output_names) == model.Oq.shape[0]


def test_champcar_values_come_from_seed_002_table_1():
    car = load_car(CARS / "champcar_street.yaml")
    assert car.front.wheel_rate_n_per_m == 251174 and car.rear.wheel_rate_n_per_m == 97533
    assert (car.front.tyre_k_n_per_m, car.rear.tyre_k_n_per_m) == (315234, 332747)
    assert (car.sprung_kg, car.front.unsprung_kg, car.rear.unsprung_kg) == (690, 35, 40)
    assert (car.pitch_inertia_kg_m2, car.roll_inertia_kg_m2, car.a_m, car.b_m) == (520, 25, 1.7, 1.4)


def _files_resolved(obj, base: Path):
    """``obj`` with every ``file:`` value resolved against ``base`` (where a car file's references point)."""
    if isinstance(obj, dict):
        return {
            k: str((base / v).resolve()) if k == "file" else _files_resolved(v, base) for k, v in obj.items()
        }
    if isinstance(obj, list):
        return [_files_resolved(v, base) for v in obj]
    return obj


def test_round_trip_through_save_car(tmp_path):
    """Every shipped car saved elsewhere loads back equal; its ``file:`` references still point at the same
    files (they are relative to the car file, so they move with it)."""
    for path in ALL_CARS:
        car = load_car(path)
        out = tmp_path / path.name
        save_car(car, out, header="written by a test")
        again = load_car(out)
        assert _files_resolved(car_to_dict(again), tmp_path) == _files_resolved(car_to_dict(car), CARS)
        assert out.read_text().startswith("# written by a test\n")


@pytest.mark.parametrize("path", ALL_CARS, ids=lambda p: p.stem)
def test_save_car_keeps_every_section_in_its_order(tmp_path, path):
    """load -> correct -> save keeps every top-level section of the input in the input's order (the track
    sections ``vehicle``, ``driveline``, ``tires``, ignored by the ride model, with their values; a
    zero ``arb``); the writer adds at most the default actuators and sensors and a correction's
    ``elements``."""
    raw = _raw(path.stem)
    car = load_car(path)
    changed = dataclasses.replace(
        car.with_corner("rear", damper_n_s_per_m=1.5 * car.rear.damper_n_s_per_m),
        elements=({"type": "tyre_damping", "name": "extra_c", "corner": "front", "c_n_s_per_m": 50.0},),
    )
    out = tmp_path / "out" / "car_corrected.yaml"
    out.parent.mkdir()
    save_car(changed, out)
    written = yaml.safe_load(out.read_text())
    assert [k for k in written if k in raw] == list(raw)
    assert set(written) - set(raw) <= {"actuators", "sensors", "elements"}
    for key in ("vehicle", "driveline"):
        assert written.get(key) == raw.get(key)
    for axle, spec in raw.get("tires", {}).items():
        assert (out.parent / written["tires"][axle]["file"]).resolve() == (CARS / spec["file"]).resolve()
    assert written["elements"][-1]["name"] == "extra_c"
    rear = written["corners" if "corners" in written else "corner"]
    rear = rear.get("rear", rear)
    raw_rear = raw["corners"]["rear"] if "corners" in raw else raw["corner"]
    assert rear["damper_n_s_per_m"] == 1.5 * raw_rear["damper_n_s_per_m"]


def test_saved_fsae_sections_order_and_tyre_file(tmp_path):
    """The FSAE car's sections come out in the file's order with the added ``sensors`` and ``elements``
    after ``actuators``; saved next to a copy of configs/, its tyre file is written relative to the new
    file (``../configs/tires/...``), and absolute when the two share only the root directory."""
    tree = tmp_path / "configs"
    (tree / "cars").mkdir(parents=True)
    (tree / "tires").mkdir()
    (tree / "cars" / "fsae.yaml").write_text((CARS / "fsae.yaml").read_text())
    (tree / "tires" / "fsae_10in.yaml").write_text((CARS.parent / "tires" / "fsae_10in.yaml").read_text())
    car = load_car(tree / "cars" / "fsae.yaml")
    car = dataclasses.replace(
        car, elements=({"type": "friction", "name": "f", "corner": "rear", "force_n": 9.0},)
    )
    out = tmp_path / "out" / "car_corrected.yaml"
    out.parent.mkdir()
    save_car(car, out)
    written = yaml.safe_load(out.read_text())
    assert list(written) == [
        "name", "description", "kind", "mass", "geometry", "corners", "arb", "actuators", "sensors",
        "elements", "vehicle", "driveline", "tires",
    ]  # fmt: skip
    assert written["tires"] == {"front": {"file": "../configs/tires/fsae_10in.yaml"}} | {
        "rear": {"file": "../configs/tires/fsae_10in.yaml"}
    }
    save_car(load_car(out), tree / "cars" / "again.yaml")
    again = yaml.safe_load((tree / "cars" / "again.yaml").read_text())
    assert again["tires"]["front"] == {"file": "../tires/fsae_10in.yaml"}
    elsewhere = load_car(CARS / "fsae.yaml")
    save_car(elsewhere, out)
    tyre = yaml.safe_load(out.read_text())["tires"]["front"]["file"]
    assert Path(tyre).is_absolute() == (tmp_path.parts[1] != CARS.parts[1])
    assert (out.parent / tyre).resolve() == (CARS.parent / "tires" / "fsae_10in.yaml").resolve()


def test_corrected_fsae_car_still_loads_for_rig_track(tmp_path):
    """The track model reads a saved FSAE car (all three track sections, the tyre file found)."""
    from rig.track.vehicle import load_vehicle

    car = load_car(CARS / "fsae.yaml")
    out = tmp_path / "deep" / "car_corrected.yaml"
    out.parent.mkdir()
    save_car(car.with_corner("front", spring_n_per_m=1.1 * car.front.spring_n_per_m), out)
    vehicle = load_vehicle(out)
    reference = load_vehicle(CARS / "fsae.yaml")
    assert vehicle.car.front.spring_n_per_m == pytest.approx(1.1 * reference.car.front.spring_n_per_m)
    assert vehicle.tire_front == reference.tire_front and vehicle.differential == reference.differential
    assert vehicle.yaw_inertia_kg_m2 == reference.yaw_inertia_kg_m2 == 110.0


def _write(tmp_path: Path, data) -> Path:
    p = tmp_path / "car.yaml"
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return p


def _mutate(name: str, path: tuple, value=None, delete: bool = False, rename: str | None = None) -> dict:
    data = _raw(name)
    node = data
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    elif rename:
        node[rename] = node.pop(path[-1])
    else:
        node[path[-1]] = value
    return data


BAD = [
    (
        "missing",
        _mutate("fsae", ("corners", "front", "spring_n_per_m"), delete=True),
        "corners.front.spring_n_per_m: missing required key",
    ),
    (
        "unknown",
        _mutate("fsae", ("corners", "front", "spring_n_per_m"), rename="sprng_n_per_m"),
        "corners.front.sprng_n_per_m: unknown key (did you mean 'spring_n_per_m'?)",
    ),
    (
        "unknown_top",
        _mutate("fsae", ("geometry",), rename="geometri"),
        "geometri: unknown key (did you mean 'geometry'?)",
    ),
    ("non_number", _mutate("fsae", ("mass", "sprung_kg"), "heavy"), "mass.sprung_kg: expected a number"),
    ("bool", _mutate("fsae", ("mass", "sprung_kg"), True), "mass.sprung_kg: expected a number"),
    (
        "nan",
        _mutate("fsae", ("corners", "rear", "tyre_k_n_per_m"), math.nan),
        "corners.rear.tyre_k_n_per_m: expected a finite number",
    ),
    (
        "inf",
        _mutate("fsae", ("geometry", "track_front_m"), math.inf),
        "geometry.track_front_m: expected a finite",
    ),
    (
        "negative",
        _mutate("fsae", ("corners", "front", "damper_n_s_per_m"), -10.0),
        "corners.front.damper_n_s_per_m: must be >= 0, got -10.0",
    ),
    (
        "zero",
        _mutate("fsae", ("corners", "rear", "unsprung_kg"), 0),
        "corners.rear.unsprung_kg: must be > 0, got 0",
    ),
    (
        "zero_mr",
        _mutate("champcar_street", ("corners", "rear", "motion_ratio"), 0.0),
        "corners.rear.motion_ratio: must be > 0",
    ),
    (
        "bad_kind",
        _mutate("fsae", ("kind",), ["full7", "ful7"]),
        "kind: unknown model kind 'ful7' (did you mean",
    ),
    ("section_type", _mutate("fsae", ("corners",), [1, 2]), "corners: expected a mapping, got list"),
    (
        "bad_element",
        _mutate("fsae", ("elements",), [{"type": "bumpstop", "corner": "fl"}]),
        "elements[0].type: unknown element type 'bumpstop' (did you mean 'bump_stop'?); valid types: ",
    ),
    (
        "element_param",
        _mutate("fsae", ("elements",), [{"type": "bump_stop", "corner": "fl", "gap_m": 0.01, "rate": 1e5}]),
        "elements[0].rate: unknown key (did you mean 'rate_n_per_m'?)",
    ),
    (
        "truth_element",
        _mutate("fsae", ("truth",), {"elements": [{"type": "friction", "corner": "xx", "force_n": 50}]}),
        "truth.elements[0].corner: expected fl, fr, rl, rr, front, rear, all",
    ),
    (
        "actuators",
        _mutate("fsae", ("actuators",), {"a": {"x_m": 0, "y_m": 0}}),
        "actuators: expected exactly 3",
    ),
    (
        "quarter_missing",
        _mutate("passenger_quarter", ("corner", "tyre_k_n_per_m"), delete=True),
        "corner.tyre_k_n_per_m: missing required key",
    ),
]


@pytest.mark.parametrize(("case", "data", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_config_library_error(tmp_path, case, data, message):
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        load_car(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ")
    assert message in text
    assert "\n" not in text


@pytest.mark.parametrize(("case", "data", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_config_cli_exit_2_one_line(tmp_path, capsys, case, data, message):
    path = _write(tmp_path, data)
    assert main(["modes", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"rig: error: {path}: ")
    assert message in err


def test_malformed_yaml_and_missing_file(tmp_path, capsys):
    path = _write(tmp_path, "mass: {sprung_kg: 200\ngeometry: [")
    with pytest.raises(ConfigError, match=r"car\.yaml: malformed YAML: line \d+ column \d+"):
        load_car(path)
    assert main(["frf", str(path), "--input", "heave", "--output", "z_s"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert main(["rootlocus", str(tmp_path / "nope.yaml"), "--corner", "front"]) == 2
    err = capsys.readouterr().err
    assert "nope.yaml: cannot read car file" in err and err.count("\n") == 1


def test_cli_subprocess_exit_code(tmp_path):
    path = _write(tmp_path, _mutate("fsae", ("mass", "sprung_kg"), -5))
    proc = subprocess.run(
        [sys.executable, "-m", "rig", "modes", str(path)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    assert proc.stderr == f"rig: error: {path}: mass.sprung_kg: must be > 0, got -5\n"


def test_kind_restrictions():
    car = load_car(CARS / "bounce_pitch_2dof.yaml")
    assert car.kinds == ("bounce_pitch",) and not car.front.has_wheel
    with pytest.raises(ConfigError, match="supports bounce_pitch, not 'full7'"):
        build_model(car, "full7")
    # a car that only supports bounce_pitch may omit tyres; one that supports full7 must not
    data = _raw("bounce_pitch_2dof")
    data["kind"] = ["bounce_pitch", "full7"]
    with pytest.raises(ConfigError, match=r"mass\.roll_inertia_kg_m2: missing required key"):
        car_from_dict(data, "x.yaml")


def test_truth_section_kept_raw_and_elements_normalised():
    data = _raw("fsae")
    data["truth"] = {
        "elements": [{"type": "bump_stop", "corner": "front", "gap_m": 0.01, "rate_n_per_m": 2e5}],
        "sensors": {"acc_sprung_fl": {"gain": 1.02, "noise_rms": 0.05}},
        "seed": 3,
    }
    car = car_from_dict(data, "fsae.yaml")
    assert car.truth["sensors"]["acc_sprung_fl"]["gain"] == 1.02 and car.truth["seed"] == 3
    assert car.truth["elements"][0]["rate_n_per_m"] == 2e5
    nominal = build_model(car)
    real = build_model(car, include_truth=True)
    assert nominal.is_linear and [e.name for e in real.nonlinear] == ["bump_stop_fl", "bump_stop_fr"]
    assert set(ELEMENTS) >= {"bump_stop", "bilinear_damper", "friction", "heave_spring"}
