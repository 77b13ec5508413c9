"""rig iterate building blocks (no sessions): bands, inverse, alignment, target reading, bad input."""

from __future__ import annotations

import time

import numpy as np
import pytest

from rig.cli import main
from rig.errors import RigError
from rig.io.session import Uniform, write_uniform
from rig.iterate import load_target, parse_channels
from rig.iterate.report import band_limit, band_psd, third_octave_bands
from rig.iterate.runner import estimate_offset, fractional_shift
from rig.iterate.twr import tikhonov_inverse

FS = 200.0


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    """A 3 s 'car log' session with four damper channels and one accelerometer (no wheelpans)."""
    rng = np.random.default_rng(1)
    n = round(3 * FS)
    values = {f"damper_{c}": 1e-3 * rng.standard_normal(n) for c in ("fl", "fr", "rl", "rr")}
    values["acc_sprung_front"] = rng.standard_normal(n)
    path = tmp_path_factory.mktemp("iterate_units") / "log.mcap"
    write_uniform(
        path,
        Uniform(1 / FS, 0, values, {}),
        t_zero_ns=time.time_ns(),
        metadata={"source": "test"},
        attachments={},
    )
    return path


def test_third_octave_bands_are_the_iec_nominal_series():
    centres = third_octave_bands(0.5, 20.0)[1]
    nominal = [0.5, 0.63, 0.8, 1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20]
    assert np.allclose(centres, nominal, rtol=0.02)  # exact 10^(k/10) vs rounded nominal values


def test_band_psd_of_white_noise_is_flat():
    """White noise of variance s^2 has the one-sided PSD 2 s^2 / fs in every band."""
    x = np.random.default_rng(0).standard_normal((1, round(600 * FS)))
    p = band_psd(x, FS, nperseg=4096)
    assert np.allclose(p, 2 / FS, rtol=0.25)
    assert abs(np.mean(p) * FS / 2 - 1) < 0.03


def test_tikhonov_inverse_tends_to_the_inverse_and_bounds_weak_directions():
    rng = np.random.default_rng(2)
    h = (rng.standard_normal((4, 4, 3)) + 1j * rng.standard_normal((4, 4, 3))).astype(complex)
    inv = tikhonov_inverse(h, reg=1e-6)
    for k in range(3):
        assert np.allclose(inv[:, :, k], np.linalg.inv(h[:, :, k]), rtol=1e-6, atol=1e-6)
    # a rank-one H: the regularised inverse stays bounded by 1 / (2 lambda)
    u = rng.standard_normal((4, 1))
    h1 = np.repeat((u @ u.T)[:, :, None], 2, axis=2).astype(complex)
    inv1 = tikhonov_inverse(h1, reg=0.1)
    sigma = np.linalg.norm(h1[:, :, 0], 2)
    assert np.linalg.norm(inv1[:, :, 0], 2) <= 1 / (2 * 0.1 * sigma) + 1e-9


def test_estimate_offset_recovers_integer_and_fractional_lag():
    rng = np.random.default_rng(3)
    n = 1200
    x = band_limit(rng.standard_normal((4, n)), FS, (0.5, 25.0))
    true_lag = 37.3
    rec = np.zeros((4, n + 200))
    rec[:, :n] = x
    rec = fractional_shift(rec, -true_lag)  # rec[k] = x(k - 37.3)
    lag, frac = estimate_offset(x, rec, FS)
    assert abs(lag + frac - true_lag) < 0.01


def test_channels_are_roles_case_insensitive():
    assert parse_channels("damper_FL, acc_sprung_front") == ("damper_fl", "acc_sprung_front")
    assert parse_channels(None) == ("damper_fl", "damper_fr", "damper_rl", "damper_rr")


@pytest.mark.parametrize(
    ("channels", "kwargs", "match"),
    [
        ("damper_xx", {}, r"unknown channel 'damper_xx' \(valid: "),
        ("damper_fl,acc_unsprung_fl", {}, r"target has no channel acc_unsprung_fl \(has: "),
        ("damper_fl", {"min_duration_s": 4.0}, r"target too short: 3\.00 s of damper_fl \(need >= 4 s\)"),
    ],
)
def test_bad_targets_give_one_line_errors(short_log, channels, kwargs, match):
    with pytest.raises(RigError, match=match) as err:
        load_target(short_log, channels, margin_s=10.0, **kwargs)
    assert "\n" not in str(err.value)


def test_target_is_read_by_role_with_mean_removed(short_log):
    target = load_target(short_log, "damper_fl,acc_sprung_front", margin_s=10.0)
    assert target.channels == ("damper_fl", "acc_sprung_front")
    assert target.values.shape == (2, 600) and target.fs_hz == pytest.approx(FS)
    assert np.allclose(target.values.mean(axis=-1), 0.0, atol=1e-12)
    assert target.wheelpan_m is None


def test_a_target_at_another_rate_is_resampled_through_the_anti_alias_filter(tmp_path):
    """A 1 kHz log read at the 200 Hz drive rate: a 5 Hz tone comes through (amplitude within 1 %, phase
    kept); a 150 Hz tone, which picking every fifth sample would fold onto 50 Hz at full amplitude, does
    not (the error is measured against the 5 Hz tone alone)."""
    fs = 1000.0
    t = np.arange(round(4 * fs)) / fs
    tone = 1e-3 * np.sin(2 * np.pi * 5.0 * t)
    values = {"damper_fl": tone + 1e-3 * np.sin(2 * np.pi * 150.0 * t)}
    path = tmp_path / "fast.mcap"
    write_uniform(path, Uniform(1 / fs, 0, values, {}), t_zero_ns=time.time_ns(), metadata={}, attachments={})
    target = load_target(path, "damper_fl", fs_hz=FS, window_s=(0.0, 4.0))
    assert target.fs_hz == FS and target.values.shape == (1, round(4 * FS))
    tt = target.t0_s + np.arange(target.values.shape[-1]) / FS
    inner = (tt > 0.5) & (tt < 3.5)  # away from the filter's ends
    ref = 1e-3 * np.sin(2 * np.pi * 5.0 * tt[inner])
    err = target.values[0, inner] - ref
    assert np.sqrt(np.mean(err**2)) < 0.01 * np.sqrt(np.mean(ref**2))


def test_cli_user_errors_exit_2_with_one_line(short_log, tmp_path, capsys):
    code = main(
        [
            "iterate",
            str(short_log),
            "--car",
            "configs/cars/fsae.yaml",
            "--mode",
            "time",
            "--channels",
            "dampr_fl",
            "-o",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("rig: error: --channels: unknown channel 'dampr_fl'")


def test_in_process_dbc_quantisation_equals_a_codec_round_trip():
    """The in-process runner quantises as encode + decode through rig.can.Codec would (no frames)."""
    from rig.iterate import InProcessRunner

    runner = InProcessRunner(car="configs/cars/fsae.yaml", rig=None, channels=("damper_fl",))
    rng = np.random.default_rng(4)
    cases = [
        ("CarDamperF", "DamperFL", 0.0, 0.01),
        ("CarLoadF", "LoadFL", 1000.0, 2000.0),  # includes saturation at -1000 N
        ("CarAccSprungF", "AccSprungFL", 0.0, 5.0),
        ("RigWheelpanCmdFL", "Position", 0.0, 0.01),
        ("RigWheelpanCmdFL", "Velocity", 0.0, 0.5),
    ]
    for message, sig, mean, sd in cases:
        data = [s.name for s in runner.codec.db.get_message_by_name(message).signals]
        for value in mean + sd * rng.standard_normal(50):
            values = {s: 0.0 for s in data if s not in ("Counter", "Checksum", "SampleIdx")}
            values[sig] = float(value)
            decoded = runner.codec.decode(runner.codec.encode(message, values)).values[sig]
            assert runner._dbc(message, sig, float(value)) == pytest.approx(decoded, abs=1e-12)


def test_drives_play_through_a_command_buffer_unless_the_rig_has_one(tmp_path):
    """A rig file without a command buffer (the default rig) is copied with one; a rig file that has
    one, or a zero request, is used as it is."""
    from rig.core.rigspec import load_rig_file
    from rig.iterate.core import buffered_rig

    lines: list[str] = []
    path = buffered_rig(None, tmp_path, 0.25, lines.append)
    assert path == str(tmp_path / "rig_iterate.yaml") and "0.25 s command buffer" in lines[0]
    assert load_rig_file(path).rig.command_buffer_s == 0.25
    own = tmp_path / "own.yaml"
    own.write_text("rig:\n  command_buffer_s: 0.1\n  wheelpan: {stroke_m: 0.02}\n")
    assert buffered_rig(str(own), tmp_path / "b", 0.25, lines.append) == str(own)
    assert buffered_rig(None, tmp_path / "c", 0.0, lines.append) is None
    plain = tmp_path / "plain.yaml"
    plain.write_text("rig:\n  wheelpan: {stroke_m: 0.02}\n")
    copy = load_rig_file(buffered_rig(str(plain), tmp_path / "d", 0.25, lines.append)).rig
    assert copy.command_buffer_s == 0.25 and copy.wheelpan.stroke_m == 0.02
