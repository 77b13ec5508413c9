"""A half-car drop test with displacement sensors only (LVDTs on the body and the wheels, a LabVIEW .lvm at
5 kHz) from scripts/make_lab_drop.py, an independent generator (closed-form free response of its own
4-DoF matrices, no rig.model): ``rig import`` + ``rig modal --json`` give heave, roll and wheel hop within
3 % of the generator's modes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rig.analysis.output_only import derive_acceleration
from rig.cli import main
from rig.errors import ConfigError
from rig.io import import_log, load_map

LANDING_S = 0.5 + (2 * 0.01 / 9.80665) ** 0.5
"""Touchdown of the default drop: released at 0.5 s from 10 mm."""


@pytest.fixture(scope="module")
def gen(load_script):
    return load_script("make_lab_drop")


@pytest.fixture(scope="module")
def session(gen, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("drop")
    t, signals = gen.drop_signals()
    gen.write_lvm(out / "drop.lvm", t, signals)
    gen.write_map(out / "drop_map.yaml")
    import_log(out / "drop.lvm", map_path=out / "drop_map.yaml", output=out / "drop.mcap")
    return out / "drop.mcap"


def test_generator_free_response_obeys_its_equations(gen) -> None:
    """The closed form solves M q'' + C q' + K q = 0 (second differences) from the state [q0, v0]."""
    car = gen.HalfCar()
    mass, damping, stiffness = car.matrices()
    dt = 1e-5
    t = np.arange(2000) * dt
    q0, v0 = np.array([0.02, 0.015, 0.004, -0.002]), np.array([-0.4, 0.1, -0.4, -0.3])
    q = car.free_response(np.concatenate([q0, v0]), t)
    np.testing.assert_allclose(q[:, 0], q0, atol=1e-12)
    qd = np.gradient(q, dt, axis=1, edge_order=2)
    np.testing.assert_allclose(qd[:, 0], v0, rtol=1e-3)
    qdd = (q[:, 2:] - 2 * q[:, 1:-1] + q[:, :-2]) / dt**2
    residual = mass @ qdd + damping @ qd[:, 1:-1] + stiffness @ q[:, 1:-1]
    assert np.max(np.abs(residual[:, 5:-5])) < 1e-4 * np.max(np.abs(stiffness @ q))


def test_derived_acceleration_of_a_sine_is_minus_w2_times_it() -> None:
    fs = 5000.0
    t = np.arange(20000) / fs
    f = 20.0
    x = 1e-3 * np.sin(2 * np.pi * f * t)
    a = derive_acceleration(x, fs, cutoff_hz=0.2 * fs)
    w = 2 * np.pi * f
    np.testing.assert_allclose(a[200:-200], -(w**2) * x[200:-200], rtol=2e-3, atol=1e-3 * w**2 * 1e-3)


def test_displacement_roles_are_accepted_in_maps_with_length_units(tmp_path: Path) -> None:
    good = tmp_path / "m.yaml"
    good.write_text("channels:\n  disp_road_rl: {channel: Laser, unit: mm}\n  disp_unsprung_fr: Wheel\n")
    assert set(load_map(good).channels) == {"disp_road_rl", "disp_unsprung_fr"}
    bad = tmp_path / "bad.yaml"
    bad.write_text("channels:\n  disp_sprung_fl: {channel: Body, unit: g}\n")
    mapping = load_map(bad)
    assert mapping.channels["disp_sprung_fl"].unit == "g"
    from rig.io.units import si_factor

    with pytest.raises(ConfigError, match=r"unit 'g' measures acceleration; role disp_sprung_fl needs len"):
        si_factor("g", "disp_sprung_fl", where="x")


def test_modal_of_a_displacement_only_drop_gives_heave_roll_and_hop_within_3_percent(
    gen, session: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["modal", str(session), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    truth = {m["name"]: m for m in gen.HalfCar().modes()}
    measured = {r["mode"]: r for r in out["modal_table"] if r["fn_measured_hz"]}
    for name in ("heave", "roll"):
        fn = measured[name]["fn_measured_hz"][0]
        assert abs(fn / truth[name]["fn_hz"] - 1) < 0.03, (name, fn, truth[name])
        assert abs(measured[name]["zeta"][0] / truth[name]["zeta"] - 1) < 0.1, name
    hops = [r for name, r in measured.items() if name.startswith("wheel_hop")]
    assert hops
    hop_truth = [m["fn_hz"] for name, m in truth.items() if name.startswith("wheel_hop")]
    for r in hops:
        fn = r["fn_measured_hz"][0]
        assert min(abs(fn / f - 1) for f in hop_truth) < 0.03, (r["mode"], fn, hop_truth)
    (event,) = out["output_only"]["drop_events_s"]
    assert LANDING_S <= event <= LANDING_S + 0.03
    poles = out["output_only"]["drop_hop_poles"] + out["output_only"]["drop_body_poles"]
    assert any(abs(p["fn_hz"] / truth["heave"]["fn_hz"] - 1) < 0.03 for p in poles)
    notes = " ".join(out["notes"])
    assert "drops" in notes and "road" not in notes and "wheelbase" not in notes


def test_event_time_given_by_the_user(session: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Events at the times the user gives (the largest response near each), not the detected one only."""
    assert main(["modal", str(session), "--json", "--event-time", "0.55", "--event-time", "2.5"]) == 0
    out = json.loads(capsys.readouterr().out)
    events = out["output_only"]["drop_events_s"]
    assert len(events) == 2 and LANDING_S <= events[0] <= LANDING_S + 0.03 and 2.45 <= events[1] <= 2.75
    assert main(["modal", str(session), "--event-time", "9.5"]) == 2
    assert "--event-time 9.5 s is outside the data (0 .. 3.9998 s)" in capsys.readouterr().err


def test_wheel_lvdts_mapped_as_damper_travel_are_named_at_import_and_in_modal(
    gen, session: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The mistake the issue met: wheel LVDTs mapped as damper_<c>. Import warns and names the disp
    roles; ``rig modal`` refuses with the same hint instead of a bare 'no input channels'."""
    lvm = session.parent / "drop.lvm"
    wheels = {name: role for name, role in gen.CHANNELS.items() if role.startswith("disp_unsprung_")}
    wrong = tmp_path / "wrong_map.yaml"
    lines = ["channels:"] + [
        f"  {role.replace('disp_unsprung_', 'damper_')}: {{channel: {name}, unit: mm}}"
        for name, role in wheels.items()
    ]
    wrong.write_text("\n".join(lines) + "\n")
    result = import_log(lvm, map_path=wrong, output=tmp_path / "wrong.mcap")
    (warning,) = [w for w in result.warnings if "only damper travel is mapped" in w]
    assert "disp_unsprung_<c>" in warning and "LVDT" in warning
    assert main(["modal", str(tmp_path / "wrong.mcap")]) == 2
    err = capsys.readouterr().err
    assert "map a wheel or body LVDT as disp_unsprung_<c>" in err and len(err.strip().splitlines()) == 1
    assert not [
        w
        for w in import_log(
            lvm, map_path=session.parent / "drop_map.yaml", output=tmp_path / "ok.mcap"
        ).warnings
        if "damper" in w
    ]
