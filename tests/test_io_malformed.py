"""Malformed inputs to rig import: one clear line naming the file and line (or the MAP channel), never a
traceback; a warning and a partial session where continuing is sensible, exit 2 where it is not."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rig.analysis.reader import read_session
from rig.cli import main
from rig.errors import ConfigError
from rig.io.mapping import parse_map

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
DBC = ROOT / "dbc" / "fsae_daq.dbc"
CAN_MAP = ROOT / "configs" / "maps" / "fsae_daq.yaml"
LINES = 2000  # about 1.1 s of the hammer log


def _head() -> list[str]:
    return (DATA / "fsae_hammer.log").read_text().splitlines()[:LINES]


class Run:
    """What one ``rig import`` printed and returned."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def _import(
    log: Path,
    tmp_path: Path,
    map_path: Path = CAN_MAP,
    *,
    capsys: pytest.CaptureFixture[str],
    process: bool = False,
) -> tuple[Run, Path]:
    """``rig import`` through the CLI entry point (in this process, or a real one with ``process``)."""
    out = tmp_path / "out.mcap"
    argv = ["import", str(log), "--dbc", str(DBC), "--map", str(map_path), "-o", str(out)]
    if process:
        done = subprocess.run(
            [sys.executable, "-m", "rig", *argv], capture_output=True, text=True, timeout=120, cwd=ROOT
        )
        result = Run(done.returncode, done.stdout, done.stderr)
    else:
        code = main(argv)
        captured = capsys.readouterr()
        result = Run(code, captured.out, captured.err)
    assert "Traceback" not in result.stderr
    return result, out


def _local_map(tmp_path: Path, old: str, new: str) -> Path:
    """configs/maps/fsae_daq.yaml with one edit (and its car path made absolute)."""
    text = CAN_MAP.read_text().replace(
        "car: ../cars/fsae.yaml", f"car: {ROOT / 'configs' / 'cars' / 'fsae.yaml'}"
    )
    i = text.index(old)
    path = tmp_path / "map.yaml"
    path.write_text(text[:i] + new + text[i + len(old) :])
    return path


def _warnings(result: subprocess.CompletedProcess[str]) -> list[str]:
    return [line for line in result.stderr.splitlines() if line.startswith("rig: warning: ")]


def test_truncated_last_line_warns_and_keeps_the_rest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = _head()
    t_last = float(lines[-1][1 : lines[-1].index(")")])
    frame = f"({t_last + 1e-4:.6f}) can0 18FF1000#0DFE0EFEF0010402"  # an 8-byte Unsprung_Accel frame
    log = tmp_path / "cut.log"
    for cut, reason in ((frame[:-11], "bad hex data '0DFE0'"), (frame[:-12], "2 of 8 data bytes")):
        log.write_text("\n".join([*lines, cut]))  # no newline at the end: the logger was stopped mid-line
        result, out = _import(log, tmp_path, capsys=capsys)
        assert result.returncode == 0, result.stderr
        assert _warnings(result) == [
            f"rig: warning: {log}:{LINES + 1}: truncated last line (no newline) ignored: {reason}"
        ]
        assert read_session(out).channels["acc_unsprung_fl"].n > 500
    log.write_text("\n".join([*lines, frame]))  # complete, just no newline: kept
    result, _out = _import(log, tmp_path, capsys=capsys)
    assert result.returncode == 0 and _warnings(result) == []


def test_bad_hex_warns_and_skips_the_frame(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = _head()
    k = next(i for i, line in enumerate(lines) if "18FF1000#" in line and i > 100)
    ident, data = lines[k].split("#")
    lines[k] = f"{ident}#{data[:4]}ZZ{data[6:]}"
    log = tmp_path / "hex.log"
    log.write_text("\n".join(lines) + "\n")
    result, out = _import(log, tmp_path, capsys=capsys)
    assert result.returncode == 0, result.stderr
    warnings = _warnings(result)
    assert warnings[0] == f"rig: warning: {log}:{k + 1}: bad hex data '{data[:4]}ZZ{data[6:]}'; frame skipped"
    # the lost Unsprung_Accel sample is filled and said
    assert any("1 missing sample(s) filled by linear interpolation" in w for w in warnings)
    assert read_session(out).channels["acc_unsprung_fl"].n > 500


def test_unknown_id_warns_once_per_id(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = _head()
    t = lines[10].split(")")[0] + ")"
    lines[10:10] = [f"{t} can0 7FF#0011223344556677", f"{t} can0 1ABCDEF0#00"]
    lines.insert(500, f"{lines[500].split(')')[0]}) can0 7FF#00")
    log = tmp_path / "unknown.log"
    log.write_text("\n".join(lines) + "\n")
    result, _out = _import(log, tmp_path, capsys=capsys)
    assert result.returncode == 0, result.stderr
    assert _warnings(result) == [
        f"rig: warning: {log}:11: id 0x7FF (standard) not in fsae_daq.dbc; 2 frame(s) with this id ignored",
        f"rig: warning: {log}:12: id 0x1ABCDEF0 (extended) not in fsae_daq.dbc; "
        "1 frame(s) with this id ignored",
    ]


def test_time_going_backwards_is_fatal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lines = _head()
    t_prev = float(lines[299][1 : lines[299].index(")")])
    lines[300] = f"({t_prev - 0.5:.6f})" + lines[300][lines[300].index(")") + 1 :]
    log = tmp_path / "back.log"
    log.write_text("\n".join(lines) + "\n")
    result, out = _import(log, tmp_path, capsys=capsys, process=True)
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"rig: error: {log}:301: time goes backwards: {t_prev - 0.5:.6f} s after {t_prev:.6f} s at {log}:300"
    )
    assert not out.exists()


def test_mapped_channel_missing_is_fatal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    map_file = _local_map(tmp_path, "Unsprung_Accel.UnsprungAccRR", "Unsprung_Accel.UnsprungAccRRX")
    log = tmp_path / "ok.log"
    log.write_text("\n".join(_head()) + "\n")
    result, _out = _import(log, tmp_path, map_file, capsys=capsys, process=True)
    assert result.returncode == 2
    line = result.stderr.strip()
    assert line.startswith(
        f"rig: error: {map_file}: channels.acc_unsprung_rr: mapped channel "
        f"'Unsprung_Accel.UnsprungAccRRX' not in {log}; channels: "
    )
    assert "Unsprung_Accel.UnsprungAccRR," in line and len(result.stderr.splitlines()) == 1


def test_unknown_unit_is_fatal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    map_file = _local_map(tmp_path, "unit: mm", "unit: thou")
    log = tmp_path / "ok.log"
    log.write_text("\n".join(_head()) + "\n")
    result, _out = _import(log, tmp_path, map_file, capsys=capsys)
    assert result.returncode == 2
    assert result.stderr.startswith(
        f"rig: error: {map_file}: channels.damper_fl (Damper_Pots.DamperPotFL): "
        f"unknown unit 'thou'; known units: "
    )
    assert len(result.stderr.splitlines()) == 1


def test_csv_problems(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "p.csv"
    map_file = tmp_path / "m.yaml"
    map_file.write_text("channels:\n  acc_unsprung_fl: {channel: a, unit: g}\n")
    csv.write_text("time,a\ns,g\n0.0,1\n0.002,2\n0.004,x\n0.006,4\n0.008,5\n0.01")
    result, out = _import(csv, tmp_path, map_file, capsys=capsys)
    assert result.returncode == 0, result.stderr
    assert _warnings(result) == [
        f"rig: warning: {csv}:5: column 'a': 'x' is not a number; row skipped",
        f"rig: warning: {csv}:8: truncated last line (1 of 2 cells) ignored",
        "rig: warning: a (acc_unsprung_fl): 1 missing sample(s) filled by linear interpolation",
    ]
    assert read_session(out).channels["acc_unsprung_fl"].n == 5
    csv.write_text("time,a\n0.0,1\n0.002,2\n0.001,3\n")
    result, _out = _import(csv, tmp_path, map_file, capsys=capsys)
    assert result.returncode == 2
    assert (
        result.stderr.strip() == f"rig: error: {csv}:4: time goes backwards: 0.001 s after 0.002 s on line 3"
    )
    csv.write_text("time,a\n0.0,1\n0.002,2\n")
    map_file.write_text("channels:\n  acc_unsprung_fl: {channel: a, unit: mm}\n")
    result, _out = _import(csv, tmp_path, map_file, capsys=capsys)
    assert result.returncode == 2
    assert result.stderr == (
        f"rig: error: {map_file}: channels.acc_unsprung_fl (a): unit 'mm' measures length; "
        "role acc_unsprung_fl needs acceleration (m/s^2)\n"
    )
    map_file.write_text("channels:\n  acc_unsprung_fl: {channel: a}\n")
    result, _out = _import(csv, tmp_path, map_file, capsys=capsys)
    assert result.returncode == 2
    assert "channel 'a' of" in result.stderr and "states no unit; give 'unit'" in result.stderr


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "channels: {acc_unsprung_xx: {channel: a}}",
            r"unknown role 'acc_unsprung_xx'; did you mean \['acc_unsprung_",
        ),
        (
            "channels: {acc_unsprung_fl: {channel: a, sign: 2}}",
            r"channels.acc_unsprung_fl.sign: expected \+1 or -1",
        ),
        ("channels: {acc_unsprung_fl: {channel: a, scale: 2}}", r"unknown keys \['scale'\]"),
        ("channels: {acc_unsprung_fl: {channel: a, location: {x: 1}}}", r"location: expected \{x_m"),
        ("rate: 5\nchannels: {acc_unsprung_fl: a}", r"unknown keys \['rate'\]"),
        ("channels: []", "channels: expected a non-empty mapping"),
    ],
)
def test_map_errors_name_the_key(text: str, match: str) -> None:
    import yaml

    with pytest.raises(ConfigError, match=match):
        parse_map(yaml.safe_load(text), path="m.yaml")
