"""A fast subset of scripts/diagnose_battery.py through the real ``rig import`` and ``rig diagnose`` CLI:
sessions of the independent truth simulator (tests/truthsim) with a hidden effect, asserting what the
diagnosis already gets right (the full battery is the script: minutes, not a test)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "diagnose_battery.py"


@pytest.fixture(scope="module")
def battery(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("battery")
    proc = subprocess.run(
        [
            sys.executable,
            str(SCRIPT),
            "--cases",
            "heave_spring_rear,clean_fsae",
            "--sessions",
            "heave,pitch",
            "--duration-s",
            "16",
            "-o",
            str(out),
            "--markdown",
            str(out / "table.md"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    report["table"] = (out / "table.md").read_text()
    return report


def case(report: dict, name: str) -> dict:
    return next(c for c in report["cases"] if c["case"] == name)


def test_rear_heave_spring_is_named_first_within_5_percent_and_round_trips(battery: dict) -> None:
    c = case(battery, "heave_spring_rear")
    assert c["error"] is None
    assert c["named"][0] == "heave_spring_rear"
    assert c["right_first"] and not c["spurious"]
    (row,) = c["fitted_vs_hidden"]
    assert row["hidden"] == 25000.0
    assert abs(row["rel_error"]) < 0.05
    assert c["excess_before_db"] > 0.2
    assert c["excess_removed"] > 0.8
    assert c["round_trip_named"] == []


def test_clean_car_names_nothing(battery: dict) -> None:
    c = case(battery, "clean_fsae")
    assert c["error"] is None
    assert c["named"] == [] and c["right_first"]


def test_summary_and_table(battery: dict) -> None:
    s = battery["summary"]
    assert s["right_first"] == "2/2" and s["spurious_names_total"] == 0
    assert s["round_trips_clean"] == "1/1"
    assert "heave_spring_rear" in battery["table"] and "Right first 2/2" in battery["table"]
    assert battery["cases"][0]["sessions"] == ["heave", "pitch"]
