"""The human summary `rig session` prints (its --json form is tested with the smoke session), and the JSON
of the typed session summary."""

import json
import math
from pathlib import Path

from rig.analysis.results import AnalysisSummary, FrfSettings, FrfSummary, ReadSummary
from rig.can.codec import FrameTotals
from rig.car.daemon import DaemonSummary, FaultEvent
from rig.cli.procs import session_report
from rig.controller.streamer import StreamResult
from rig.core.pacing import LatenessStats
from rig.session import Failure, SessionSummary

NAN = float("nan")
PACING = LatenessStats(steps=124_000, p50_s=2e-5, p99_s=1e-3, max_s=4e-3, overruns=3, skipped_steps=0)
CAR = DaemonSummary(
    steps=124_000,
    pacing=PACING,
    sim_minus_wall_min_s=-2e-4,
    frames_sent=900_000,
    frames_received=620_000,
    malformed_frames=0,
    state="stopped",
    faults=(FaultEvent("watchdog", 12.5, "no command for 0.4 s"),),
    unmodelled_roles=("gyro_yaw",),
    scheduling="nice-5",
)
CONTROLLER = StreamResult(
    plan="heave_sweep", completed=True, reason="completed", samples_sent=24_800, total_samples=24_800,
    pacing=PACING,
)  # fmt: skip


def _frf(peak: float, unit: str, f_hz: float, gap: float) -> FrfSummary:
    return FrfSummary(
        label=None, unit=unit, peak_f_hz=f_hz, peak_magnitude=peak, gap_db=gap, coherence_mean_in_band=0.99,
        lines_trusted=400, lines_driven=390, lines_trusted_driven=390 if peak == peak else 0,
        coherent=peak == peak,
    )  # fmt: skip


def _analysis() -> AnalysisSummary:
    read = ReadSummary(
        path="out/session.mcap", file_bytes=10, bytes_read=10, truncated=False, read_error="", roles=(),
        messages={}, frames=1000, lost=0, logger_lost=0, duration_s=124.0, metadata={}, attachments=(),
    )  # fmt: skip
    return AnalysisSummary(
        session=read,
        car="champcar_street",
        reference_input="wheelpan_fl",
        input_quantity="displacement",
        fs_hz=200.0,
        frf=FrfSettings(
            nperseg=4096, n_averages=20, df_hz=0.05, overlap=0.75, window="hann", band_hz=(0.5, 20.0)
        ),
        estimator="h1",
        frfs={"heave": _frf(2.03, "m/m", 3.93, 0.02), "roll": _frf(NAN, "rad/m", NAN, NAN)},
        modal_table=(),
        circle_fits={},
        half_power={},
        decay_fits={},
        theory_modes=(),
        notes=(),
    )


def _summary(**changes) -> SessionSummary:
    fields = {
        "plan": "heave_sweep",
        "car": "champcar_street",
        "duration_s": 124.0,
        "wall_s": 130.0,
        "mcap": "out/session.mcap",
        "exit_codes": {"controller": 0, "car": 0, "logger": 0, "bridge": 0},
        "controller": CONTROLLER,
        "car_summary": CAR,
        "logger": FrameTotals(frames=1000, lost=0, corrupt=0, unknown=0),
        "problems": (),
        "samples": 24_800,
        "analysis": _analysis(),
    }
    return SessionSummary(**{**fields, **changes})


def test_session_report_lists_frf_peaks_and_marks_missing_values() -> None:
    text = session_report(_summary(), Path("out"))
    lines = text.splitlines()
    assert lines[0] == "session heave_sweep on champcar_street: 124.0 s of plan in 130.0 s wall"
    assert "lost 0" in lines[1] and "p99 1.00 ms" in lines[1]
    heave = next(line for line in lines if line.startswith("heave"))
    assert heave.split() == ["heave", "2.03", "m/m", "3.93", "0.02"]
    roll = next(line for line in lines if line.startswith("roll"))
    assert roll.split() == ["roll", "-", "rad/m", "-", "-", "no", "coherent", "content"]
    assert lines[-2] == f"report: {Path('out') / 'analysis' / 'report.md'} and report.html"


def test_session_report_says_when_the_analysis_failed_or_the_car_wrote_nothing() -> None:
    text = session_report(
        _summary(analysis=Failure("ValueError: no data"), car_summary=None, logger=Failure("EOFError: cut")),
        Path("out"),
    )
    lines = text.splitlines()
    assert lines[1].startswith("frames ?; car step lateness p50 0.00 ms")  # never "frames 0" for a cut file
    assert lines[2] == "logger statistics unavailable: EOFError: cut"
    assert lines[-2] == "analysis failed: ValueError: no data"
    assert not any(line.startswith("heave") for line in lines)


def _no_nan(obj) -> None:
    """json.dumps with allow_nan=False raises on NaN or inf anywhere."""
    json.dumps(obj, allow_nan=False)


def test_session_summary_json_has_the_summary_file_keys_and_no_nan() -> None:
    data = _summary().to_json()
    _no_nan(data)
    assert list(data) == [
        "plan", "car", "duration_s", "wall_s", "mcap", "exit_codes", "controller", "car_summary", "logger",
        "problems", "samples", "analysis",
    ]  # fmt: skip
    assert data["controller"] == {
        "plan": "heave_sweep", "completed": True, "reason": "completed", "samples_sent": 24_800,
        "total_samples": 24_800,
        "pacing": {"steps": 124_000, "lateness_p50_s": 2e-5, "lateness_p99_s": 1e-3, "lateness_max_s": 4e-3,
                   "overruns": 3, "skipped_steps": 0},
    }  # fmt: skip
    car = data["car_summary"]
    assert car["faults"] == [{"fault": "watchdog", "t_s": 12.5, "detail": "no command for 0.4 s"}]
    assert car["scheduling"] == "nice-5" and car["unmodelled_roles"] == ["gyro_yaw"]
    assert car["pacing"] == data["controller"]["pacing"]
    assert data["logger"] == {"frames": 1000, "lost": 0, "corrupt": 0, "unknown": 0}
    assert data["analysis"]["frfs"]["roll"] == {
        "unit": "rad/m", "peak_f_hz": None, "peak_magnitude": None, "gap_db": None,
        "coherence_mean_in_band": 0.99, "lines_trusted": 400, "lines_driven": 390, "lines_trusted_driven": 0,
        "coherent": False,
    }  # fmt: skip
    frf = data["analysis"]["frf"]
    assert "coherence_min" not in frf and frf["band_hz"] == [0.5, 20.0]
    assert "analysis" not in _summary(analysis=None).to_json()
    failed = _summary(analysis=Failure("ValueError: no data"), logger=Failure("EOFError: cut")).to_json()
    assert failed["analysis"] == {"error": "ValueError: no data"}
    assert failed["logger"] == {"error": "EOFError: cut"}


def test_process_results_round_trip_through_their_json() -> None:
    """What rig session reads back from the car's summary file and the controller's exit line is what
    they wrote; a NaN drift of the daemon would not be valid JSON, so it must not occur in these."""
    for result in (CAR, CONTROLLER, PACING, FrameTotals(frames=5, lost=1, corrupt=2, unknown=3)):
        text = json.dumps(result.to_json(), allow_nan=False)
        assert type(result).from_json(json.loads(text)) == result
    no_pacing = StreamResult(plan="p", completed=False, reason="estop", samples_sent=3, total_samples=9)
    assert StreamResult.from_json(json.loads(json.dumps(no_pacing.to_json()))) == no_pacing
    assert no_pacing.exit_code == 3 and CONTROLLER.exit_code == 0
    assert math.isnan(_summary().frfs["roll"].peak_f_hz) and _summary(analysis=None).frfs == {}
