"""Lab formats: a LabVIEW .lvm in the layout LabVIEW writes, a .tdms from npTDMS's writer and an .mf4 from
asammdf's writer read back with the names, units, rate and start time their headers state."""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from rig.errors import SessionReadError
from rig.io.formats import format_for

RATE = 5000.0
START = datetime(2026, 12, 17, 9, 30, 15, 250000, tzinfo=UTC)
START_NS = int(START.replace(microsecond=0).timestamp()) * 10**9 + 250_000_000


def _signals(n: int = 2000) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    t = np.arange(n) / RATE
    return t, {
        "LVDT_Body_L": 3.0 * np.sin(2 * np.pi * 1.5 * t),
        "LVDT_Body_R": -2.0 * np.cos(2 * np.pi * 1.7 * t),
        "LVDT_Wheel_L": 0.5 * np.sin(2 * np.pi * 12.0 * t),
    }


def _write_lvm(path: Path, t: np.ndarray, sig: dict[str, np.ndarray], *, x_columns: str = "One",
               segments: int = 1) -> None:
    """The layout of LabVIEW's Write To Measurement File (NI tutorial 4139): file header, then per segment
    a channel header (Multi_Headings: one value per channel) and the data with one X column and Comment
    (``X_Columns No``: the X cells are left empty under the same column row)."""
    names = list(sig)
    tab = "\t"
    lines = [
        "LabVIEW Measurement\t",
        "Writer_Version\t2",
        "Reader_Version\t2",
        "Separator\tTab",
        "Decimal_Separator\t.",
        "Multi_Headings\tYes",
        f"X_Columns\t{x_columns}",
        "Time_Pref\tRelative",
        "Operator\tlab",
        "Date\t2026/12/17",
        "Time\t09:30:15.2500000000000000",
        "***End_of_Header***\t",
        "\t",
    ]
    n = t.size // segments
    for s in range(segments):
        rows = slice(s * n, (s + 1) * n)
        lines += [
            f"Channels\t{len(names)}\t" + tab * (len(names) - 1),
            "Samples\t" + tab.join([str(n)] * len(names)) + tab,
            "Date\t" + tab.join(["2026/12/17"] * len(names)) + tab,
            "Time\t" + tab.join(["09:30:15.2500000000000000"] * len(names)) + tab,
            "Y_Unit_Label\t" + tab.join(["mm"] * len(names)) + tab,
            "X_Dimension\t" + tab.join(["Time"] * len(names)) + tab,
            "X0\t" + tab.join([f"{t[rows][0]:.16E}"] * len(names)) + tab,
            "Delta_X\t" + tab.join([f"{1 / RATE:.6E}"] * len(names)) + tab,
            "***End_of_Header***\t",
            "X_Value\t" + tab.join(names) + "\tComment",
        ]
        for k in range(rows.start, rows.stop):
            cells = [f"{t[k]:.6f}" if x_columns == "One" else ""] + [f"{sig[c][k]:.6f}" for c in names]
            lines.append(tab.join(cells) + ("\tfirst" if k == 0 else ""))
        lines.append("\t" if s < segments - 1 else "")
    path.write_text("\r\n".join(lines[:-1]) + "\r\n")


@pytest.mark.parametrize(("x_columns", "segments"), [("One", 1), ("One", 2), ("No", 1)])
def test_lvm_names_units_rate_and_start_from_its_headers(
    tmp_path: Path, x_columns: str, segments: int
) -> None:
    t, sig = _signals()
    path = tmp_path / "drop.lvm"
    _write_lvm(path, t, sig, x_columns=x_columns, segments=segments)
    cls = format_for(path)
    assert cls.name == "lvm"
    log = cls(path).read()
    assert sorted(log.channels) == sorted(sig)
    assert log.t_zero_ns == START_NS
    assert log.header["Multi_Headings"] == "Yes"
    for name, values in sig.items():
        ch = log.channels[name]
        assert ch.unit == "mm"
        assert ch.t_s.size == t.size
        np.testing.assert_allclose(np.diff(ch.t_s), 1 / RATE, rtol=1e-4)
        np.testing.assert_allclose(ch.values, values, atol=1e-6)
    assert not log.warnings


def test_lvm_multi_x_columns_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "multi.lvm"
    path.write_text("LabVIEW Measurement\t\nX_Columns\tMulti\n***End_of_Header***\t\n\t\nChannels\t1\t\n"
                    "***End_of_Header***\t\nX_Value\tA\n0\t1\n")
    with pytest.raises(SessionReadError, match=r"multi\.lvm: X_Columns Multi .* not supported"):
        format_for(path)(path).read()


def test_tdms_from_nptdms_writer(tmp_path: Path) -> None:
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    t, sig = _signals()
    path = tmp_path / "drop.tdms"
    start = np.datetime64(START.replace(tzinfo=None), "ns")
    with TdmsWriter(str(path)) as writer:
        objects = [RootObject(properties={"name": "drop test"}), GroupObject("LVDT")]
        objects += [
            ChannelObject("LVDT", name, values, properties={
                "unit_string": "mm", "wf_increment": 1 / RATE, "wf_start_offset": 0.0,
                "wf_start_time": start, "wf_samples": values.size})
            for name, values in sig.items()
        ]
        writer.write_segment(objects)
    cls = format_for(path)
    assert cls.name == "tdms"
    log = cls(path).read()
    assert sorted(log.channels) == sorted(f"LVDT.{n}" for n in sig)
    assert log.t_zero_ns == START_NS
    assert log.channel("LVDT_Body_R", where="test").name == "LVDT.LVDT_Body_R"
    for name, values in sig.items():
        ch = log.channels[f"LVDT.{name}"]
        assert ch.unit == "mm"
        np.testing.assert_allclose(ch.t_s, t, atol=1e-12)
        np.testing.assert_array_equal(ch.values, values)


def test_mdf_from_asammdf_writer(tmp_path: Path) -> None:
    from asammdf import MDF, Signal

    t, sig = _signals()
    path = tmp_path / "drop.mf4"
    mdf = MDF(version="4.10")
    mdf.start_time = START
    mdf.append([Signal(values, t, name=name, unit="mm") for name, values in sig.items()])
    mdf.save(str(path), overwrite=True)
    mdf.close()
    cls = format_for(path)
    assert cls.name == "mdf"
    log = cls(path).read()
    assert sorted(log.channels) == sorted(sig)
    assert log.t_zero_ns == START_NS
    for name, values in sig.items():
        ch = log.channels[name]
        assert ch.unit == "mm"
        np.testing.assert_allclose(ch.t_s, t, atol=1e-12)
        np.testing.assert_allclose(ch.values, values)


def test_mdf_without_asammdf_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """asammdf is the optional extra rig[mdf]; without it an MDF import is one line naming it."""
    from rig.errors import ConfigError

    path = tmp_path / "x.mf4"
    path.write_bytes(b"MDF     4.10    ")
    monkeypatch.setitem(sys.modules, "asammdf", None)
    needs = r"x\.mf4: reading ASAM MDF needs asammdf: pip install 'rig\[mdf\]'"
    with pytest.raises(ConfigError, match=needs):
        format_for(path, "mdf")(path).read()


def test_unreadable_lab_files_give_one_line_errors(tmp_path: Path) -> None:
    lvm = tmp_path / "empty.lvm"
    lvm.write_text("LabVIEW Measurement\t\nWriter_Version\t2\n***End_of_Header***\t\n")
    with pytest.raises(SessionReadError, match=r"empty\.lvm: (not a readable LabVIEW \.lvm|no data segment)"):
        format_for(lvm)(lvm).read()
    tdms = tmp_path / "junk.tdms"
    tdms.write_bytes(b"not a tdms file at all")
    with pytest.raises(SessionReadError, match=r"junk\.tdms: not a readable TDMS file"):
        format_for(tdms)(tdms).read()
