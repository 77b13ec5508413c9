"""rig import: each format reproduces the channels (values and time base) that generated it; the
imported session reads like a rig session (rig.analysis.reader); resampling against closed forms."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rig.analysis.reader import read_session
from rig.errors import ConfigError
from rig.io import formats, import_log, load_map, to_uniform
from rig.io.formats import FORMATS, ImportFormat, SourceLog, format_for
from rig.io.replay import load_frames, write_log
from rig.io.units import G0

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
DBC = ROOT / "dbc" / "fsae_daq.dbc"
CAN_MAP = ROOT / "configs" / "maps" / "fsae_daq.yaml"
MOTEC_MAP = ROOT / "configs" / "maps" / "fsae_motec.yaml"


@pytest.fixture(scope="module")
def gen(load_script):
    return load_script("make_sample_logs")


@pytest.fixture(scope="module")
def hammer(gen):
    return gen.make_test("hammer", seed=0)


def _truth_si(mapping, role: str, raw: np.ndarray, unit: str | None = None) -> np.ndarray:
    """The MAP's conversion done independently: SI = sign * (raw - offset) * factor."""
    spec = mapping.channels[role]
    factor = {"g": G0, "mm": 1e-3, "deg/s": np.pi / 180}[unit or spec.unit]
    return spec.sign * (raw - spec.offset) * factor


def _check(
    session_path: Path,
    mapping,
    truth: dict[str, tuple[np.ndarray, np.ndarray]],
    *,
    atol_raw: float,
    units: dict[str, str] | None = None,
) -> int:
    """Every mapped role equals the generating samples at their own times (t = k / rate from t = 0)."""
    session = read_session(session_path)
    assert sorted(session.channels) == sorted(mapping.channels)
    checked = 0
    for role, spec in mapping.channels.items():
        ch = session.channels[role]
        unit = (units or {}).get(role)
        t_true, raw = truth[spec.channel]
        k = (t_true - ch.t0_s) / ch.dt_s
        inside = (k >= -1e-9) & (k <= ch.n - 1 + 1e-9)
        assert np.allclose(k[inside], np.round(k[inside]), atol=1e-6), role  # samples sit on the grid
        got = ch.values[np.round(k[inside]).astype(int)]
        want = _truth_si(mapping, role, raw[inside], unit)
        scale = abs(
            _truth_si(mapping, role, np.array([1.0]), unit)[0]
            - _truth_si(mapping, role, np.array([0.0]), unit)[0]
        )
        np.testing.assert_allclose(got, want, rtol=0, atol=atol_raw * scale, err_msg=role)
        assert inside.sum() >= t_true.size - 2
        checked += int(inside.sum())
    return checked


def test_candump_import_reproduces_the_channels(tmp_path: Path, gen, hammer) -> None:
    log = tmp_path / "hammer.log"
    log.write_text("\n".join(gen.candump_lines(hammer, seed=0)) + "\n")
    out = tmp_path / "hammer.mcap"
    result = import_log(log, map_path=CAN_MAP, output=out, dbc=DBC)
    mapping = load_map(CAN_MAP)
    assert result.rate_hz == 500.0 and result.t0_s == 0.0 and result.warnings == ()
    methods = {r: v["method"] for r, v in result.roles.items()}
    assert {methods[f"acc_unsprung_{c}"] for c in ["fl", "fr", "rl", "rr"]} == {"on-grid"}
    assert methods["gyro_pitch"] == methods["damper_rr"] == "linear"
    # values exact (DBC-quantised samples, JSON floats) at the samples' own times
    n = _check(out, mapping, hammer.channels, atol_raw=1e-9)
    assert n >= 4 * 5000 + 11 * 2500 - 15  # every sample but a grid edge
    session = read_session(out)
    meta = session.metadata
    assert meta["source"] == "rig import (candump)"
    assert json.loads(meta["import.resample"])["acc_sprung_fl"]["method"] == "linear"
    # time zero = the first frame, 0.11 ms (its bus latency) after the first sample instant
    assert abs(int(meta["import.time_zero_ns"]) / 1e9 - gen.T_START_S) < 2e-4
    assert {"car.yaml", "fsae_daq.dbc", "map.yaml"} <= set(session.attachments)
    # the MAP's chassis accelerometer locations become the attached car's sensor points
    sensors = yaml.safe_load(session.attachments["car.yaml"])["sensors"]
    assert sensors["rl"] == {"x_m": -0.719, "y_m": 0.6} and "truth" not in yaml.safe_load(
        session.attachments["car.yaml"]
    )
    assert len(load_frames(out)) == result.raw_frames == len(log.read_text().splitlines())
    # each imported signal's schema (read by the mcap library's own reader) names its unit as a field,
    # its rig role and the log's own channel it came from
    from mcap.reader import make_reader

    with out.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    props = {}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        if channel.topic != "/can/raw":
            props.update(json.loads(schema.data)["properties"])
    by_role = {p["role"]: p for p in props.values() if "role" in p}
    assert set(by_role) == set(mapping.channels)
    for role, entry in mapping.channels.items():
        assert by_role[role]["source_name"] == entry.channel, role
        assert by_role[role]["unit"] in ("m/s^2", "m", "rad/s", "N", "rad"), (role, by_role[role])
    assert by_role["acc_unsprung_fl"]["unit"] == "m/s^2"


def test_sample_data_is_what_the_script_makes(tmp_path: Path, gen) -> None:
    """tests/data is regenerated byte for byte by scripts/make_sample_logs.py from the current model and
    car (configs/cars/fsae.yaml); if the car or model changes, run the script again."""
    sizes = gen.write_all(tmp_path)
    for name, size in sizes.items():
        assert size < 2 * 1024 * 1024
        assert (tmp_path / name).read_bytes() == (DATA / name).read_bytes(), (
            f"tests/data/{name} is stale: run python scripts/make_sample_logs.py"
        )


def test_python_can_formats_import_like_candump(tmp_path: Path) -> None:
    frames = [m for m in load_frames(DATA / "fsae_hammer.log") if m.timestamp - 1_778_925_600.0 < 1.0]
    ref = None
    for suffix in (".log", ".asc", ".blf", ".trc", ".csv"):
        path = tmp_path / f"h{suffix}"
        write_log(frames, path)
        out = tmp_path / f"h{suffix}.mcap"
        import_log(path, map_path=CAN_MAP, output=out, dbc=DBC)
        session = read_session(out)
        values = {r: c.values for r, c in session.channels.items()}
        if ref is None:
            ref = values
            continue
        assert values.keys() == ref.keys()
        for role in ref:
            n = min(values[role].size, ref[role].size)
            assert abs(values[role].size - ref[role].size) <= 1, (suffix, role)
            np.testing.assert_allclose(
                values[role][:n], ref[role][:n], rtol=0, atol=1e-9, err_msg=f"{suffix} {role}"
            )


def test_motec_import_reproduces_the_channels(tmp_path: Path, gen, hammer) -> None:
    csv = tmp_path / "hammer_motec.csv"
    csv.write_text(gen.motec_text(hammer, venue="Workshop", worksheet="hammer"))
    t, cols = gen.motec_table(hammer)
    out = tmp_path / "m.mcap"
    result = import_log(csv, map_path=MOTEC_MAP, output=out)
    assert result.format == "motec" and result.rate_hz == 250.0 and result.n_samples == t.size
    session = read_session(out)
    assert session.metadata["start_time_utc"].startswith("2026-05-16T10:00:00")
    assert json.loads(session.metadata["import.header"])["Venue"] == "Workshop"
    truth = {name: (t, cols[name]) for name in cols}
    # printed with 4 decimals (g) and 3 (mm, deg/s): half a last digit
    _check(out, load_map(MOTEC_MAP), truth, atol_raw=0.5e-3 + 1e-9)


def test_plain_csv_import_reproduces_the_channels(tmp_path: Path, hammer) -> None:
    t, acc = hammer.channels["Unsprung_Accel.UnsprungAccRL"]
    t2, pot = hammer.channels["Damper_Pots.DamperPotRL"]
    pot_on_t = np.interp(t, t2, pot)
    rows = ["time,acc rl,pot rl", "s,g,mm"] + [
        f"{a:.6f},{b:.6f},{c:.6f}" for a, b, c in zip(t, acc, pot_on_t, strict=True)
    ]
    csv = tmp_path / "plain.csv"
    csv.write_text("\n".join(rows) + "\n")
    map_file = tmp_path / "plain.yaml"
    map_file.write_text(
        "channels:\n"
        "  acc_unsprung_rl: {channel: acc rl, sign: 1, offset: 1.0}\n"
        "  damper_rl: {channel: pot rl, unit: mm, sign: -1, offset: 70.0}\n"
    )
    out = tmp_path / "p.mcap"
    result = import_log(csv, map_path=map_file, output=out)
    assert result.format == "csv" and result.rate_hz == 500.0 and result.n_samples == t.size
    assert result.roles["acc_unsprung_rl"]["unit"] == "g"  # from the units row
    truth = {"acc rl": (t, acc), "pot rl": (t, pot_on_t)}
    _check(out, load_map(map_file), truth, atol_raw=0.5e-6 + 1e-12, units={"acc_unsprung_rl": "g"})


def test_a_quarter_car_log_with_sensor_locations_attaches_a_loadable_car(tmp_path: Path) -> None:
    """A quarter-car-only file has one body point: the MAP's sprung locations do not go into its car.yaml
    (a ``sensors:`` section would make the attached car unloadable)."""
    from rig.analysis.pipeline import nominal_car
    from rig.analysis.reader import read_session

    t = np.arange(0, 2.0, 0.005)
    rows = ["time,acc body", "s,g"] + [f"{a:.4f},{0.01 * np.sin(20 * a):.6f}" for a in t]
    csv = tmp_path / "quarter.csv"
    csv.write_text("\n".join(rows) + "\n")
    map_file = tmp_path / "quarter.yaml"
    map_file.write_text(
        "channels:\n  acc_sprung_fl: {channel: acc body, sign: 1, location: {x_m: 0.0, y_m: 0.0}}\n"
    )
    out = tmp_path / "q.mcap"
    import_log(csv, map_path=map_file, output=out, car=ROOT / "configs/cars/passenger_quarter.yaml")
    car = nominal_car(read_session(out))
    assert car is not None and car.quarter_only and car.name == "passenger_quarter"


def test_resampling_against_closed_forms() -> None:
    rng = np.random.default_rng(3)
    t500 = np.arange(2500) / 500.0
    t100 = np.arange(500) / 100.0
    jitter = 1e-4 * rng.random(t500.size)  # frame latency, below a quarter period
    f = 7.0
    series = {
        "acc_unsprung_fl": (t500 + jitter, np.sin(2 * np.pi * f * t500)),
        "damper_fl": (t100, np.cos(2 * np.pi * 0.5 * t100)),
    }
    up = to_uniform(series)
    assert up.dt_s == 1 / 500 and up.methods["acc_unsprung_fl"]["method"] == "on-grid"
    np.testing.assert_array_equal(up.values["acc_unsprung_fl"], np.sin(2 * np.pi * f * t500[: up.n]))
    assert up.methods["damper_fl"]["method"] == "linear"
    np.testing.assert_allclose(
        up.values["damper_fl"][::5],
        np.cos(2 * np.pi * 0.5 * t100[: up.values["damper_fl"][::5].size]),
        atol=1e-12,
    )
    down = to_uniform(series, rate_hz=250.0)
    assert down.methods["acc_unsprung_fl"]["method"] == "polyphase"
    assert (down.methods["acc_unsprung_fl"]["up"], down.methods["acc_unsprung_fl"]["down"]) == (1, 2)
    inner = slice(50, -50)  # away from the FIR's start-up at the edges
    err = down.values["acc_unsprung_fl"][inner] - np.sin(2 * np.pi * f * down.t_s[inner])
    assert np.max(np.abs(err)) < 2e-3  # passband ripple of resample_poly's Kaiser FIR at 7 Hz of 125 Hz
    # a tone above the new Nyquist is removed (anti-aliasing), not folded down
    alias = {"acc_unsprung_fl": (t500, np.sin(2 * np.pi * 200.0 * t500)), "damper_fl": series["damper_fl"]}
    assert np.max(np.abs(to_uniform(alias, rate_hz=250.0).values["acc_unsprung_fl"][inner])) < 0.02
    gap = {"acc_unsprung_fl": (np.delete(t500, [100, 101, 102]), np.delete(t500, [100, 101, 102]))}
    filled = to_uniform(gap)
    assert filled.methods["acc_unsprung_fl"]["filled"] == 3
    np.testing.assert_allclose(filled.values["acc_unsprung_fl"], filled.t_s, atol=1e-12)


def test_format_registry_and_sniffing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert format_for(DATA / "fsae_hammer_motec.csv").name == "motec"
    assert format_for(DATA / "fsae_hammer.log").name == "candump"
    pc = tmp_path / "frames.csv"
    write_log(load_frames(DATA / "fsae_hammer.log")[:10], pc)
    assert format_for(pc).name == "python-can"
    plain = tmp_path / "plain.csv"
    plain.write_text("time,x\n0,1\n")
    assert format_for(plain).name == "csv"
    assert format_for(tmp_path / "x.asc").name == "python-can"
    with pytest.raises(
        ConfigError,
        match=r"^unknown import format 'aim'; valid formats: candump, motec, python-can, csv, lvm, tdms, "
        r"mdf$",
    ):
        format_for(tmp_path / "run.csv", "aim")
    with pytest.raises(ConfigError, match=r"no import format for suffix '\.xrk'"):
        format_for(tmp_path / "run.xrk")

    class Dummy(ImportFormat):
        name = "dummy-test"
        suffixes = (".dummy",)
        description = "test"

        def _read(self) -> SourceLog:
            return SourceLog(path=str(self.path), format=self.name, channels={})

    extended = copy.deepcopy(FORMATS)  # the module's table stays as it is for the other tests
    extended.register(Dummy)
    monkeypatch.setattr(formats, "FORMATS", extended)
    assert format_for(tmp_path / "a.dummy") is Dummy
    assert format_for(tmp_path / "b.csv", "dummy-test") is Dummy


def test_cli_import_prints_a_summary(tmp_path: Path) -> None:
    out = tmp_path / "b.mcap"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "rig",
            "import",
            str(DATA / "fsae_bump_motec.csv"),
            "--map",
            str(MOTEC_MAP),
            "-o",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["format"] == "motec" and summary["samples"] == 2500 and len(summary["roles"]) == 15
    assert "rig import:" in result.stderr
    session = read_session(out)
    # the bump run: the heave bump at 15 m (1.25 s at 12 m/s) lifts the front dampers first
    d = session.channels["damper_fl"]
    k_peak = int(np.argmax(d.values))
    assert 1.2 < d.t0_s + k_peak * d.dt_s < 1.5


def test_import_help_names_every_format_and_suffix(capsys: pytest.CaptureFixture[str]) -> None:
    """``rig import --help`` spells out the registry's formats and suffixes (it loads none of them)."""
    from rig.cli import main
    from rig.cli.io import IMPORT_FORMATS, IMPORT_SUFFIXES

    assert IMPORT_FORMATS.split(", ") == list(FORMATS.names())
    assert set(IMPORT_SUFFIXES.split()) == {s for cls in FORMATS.values() for s in cls.suffixes}
    with pytest.raises(SystemExit):
        main(["import", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert IMPORT_SUFFIXES in text and IMPORT_FORMATS in text
