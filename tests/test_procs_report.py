"""The human summary `rig session` prints (its --json form is tested with the smoke session)."""

from pathlib import Path

from rig.cli.procs import session_report


def test_session_report_lists_frf_peaks_and_marks_missing_values() -> None:
    summary = {
        "plan": "heave_sweep",
        "car": "champcar_street",
        "duration_s": 124.0,
        "wall_s": 130.0,
        "mcap": "out/session.mcap",
        "logger": {"frames": 1000, "lost": 0, "corrupt": 0},
        "car_summary": {"pacing": {"lateness_p50_s": 2e-5, "lateness_p99_s": 1e-3, "overruns": 3}},
        "analysis": {
            "frfs": {
                "heave": {"peak_magnitude": 2.03, "unit": "m/m", "peak_f_hz": 3.93, "gap_db": 0.02},
                "roll": {"peak_magnitude": None, "unit": "rad/m", "peak_f_hz": None, "gap_db": None},
            }
        },
    }
    text = session_report(summary, Path("out"))
    lines = text.splitlines()
    assert lines[0] == "session heave_sweep on champcar_street: 124.0 s of plan in 130.0 s wall"
    assert "lost 0" in lines[1] and "p99 1.00 ms" in lines[1]
    heave = next(line for line in lines if line.startswith("heave"))
    assert heave.split() == ["heave", "2.03", "m/m", "3.93", "0.02"]
    roll = next(line for line in lines if line.startswith("roll"))
    assert roll.split() == ["roll", "-", "rad/m", "-", "-"]
    assert lines[-2] == f"report: {Path('out') / 'analysis' / 'report.md'}"
