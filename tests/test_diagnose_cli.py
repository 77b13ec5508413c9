"""``rig diagnose`` end to end: MCAP sessions of the shipped walkthrough truth car, the nominal car, the
outputs (corrected YAML loads and carries the fitted heave spring, JSON, report), one real process."""

import json
import subprocess
import sys

from rig.diagnose.synthetic import write_truth_session
from rig.model import load_car
from tests._html import check_self_contained

EXAMPLE = "configs/cars/examples/fsae_hidden_heave_spring.yaml"


def test_cli_names_hidden_heave_spring(tmp_path):
    truth = load_car(EXAMPLE)
    paths = [
        str(write_truth_session(tmp_path / f"{k}.mcap", truth, k, duration_s=16.0, seed=i))
        for i, k in enumerate(("heave", "pitch"))
    ]
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rig",
            "diagnose",
            *paths,
            "--model",
            "configs/cars/fsae.yaml",
            "-o",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["named"][0] == "heave_spring_rear"
    fitted = result["steps"][0]["winner"]["values"][0]
    assert abs(fitted - 25000.0) <= 0.15 * 25000.0
    final = result["final_effects"][0]
    assert final["effect"] == "heave_spring_rear" and abs(final["values"][0] - 25000.0) <= 0.15 * 25000.0
    assert final["std"][0] > 0 and final["params"] == ["rate_n_per_m"] and final["units"] == ["N/m"]
    corrected = load_car(out / "car_corrected.yaml")
    assert any(e["type"] == "heave_spring" and e["axle"] == "rear" for e in corrected.elements)
    assert corrected.truth is None
    assert (out / "report.md").read_text().startswith("# Diagnosis: missing effect(s): heave_spring_rear")
    # report.html: the tables and the overlay of each step (measured, nominal, corrected) of each session
    html = check_self_contained(out / "report.html", out / "report.md")
    overlays = {(out / f"overlay_{k}.png").read_bytes() for k in (0, 1)}
    assert len(html.images) == 2 and set(html.images) == overlays
    assert str(out / "report.html") in result["files"]
    # the round trip, as a user runs it: the same sessions against the written car name nothing more; the
    # text output's first line is the verdict
    args = ["--model", str(out / "car_corrected.yaml"), "-o", str(tmp_path / "again"), "--no-plots"]
    again = subprocess.run(
        [sys.executable, "-m", "rig", "diagnose", *paths, *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert again.returncode == 0, again.stderr
    lines = again.stdout.splitlines()
    assert lines[0] == "no significant missing effect", again.stdout
    assert lines[-1].startswith("complex gap ") and "excess over the noise floor" in lines[-1]


def test_cli_bad_model_path_is_one_line_error(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rig",
            "diagnose",
            str(tmp_path / "x.mcap"),
            "--model",
            str(tmp_path / "no.yaml"),
            "-o",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2 and proc.stderr.startswith("rig: error:") and "Traceback" not in proc.stderr
