"""Open, locked and limited-slip differentials (rig.track.diff; seed 000 Fig 2) and `rig diff plot`."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rig.cli import main
from rig.errors import ConfigError
from rig.track import Differential, DiffSplit, differential_from_mapping
from rig.track.diff import (
    DIFFERENTIALS,
    LimitedSlipDifferential,
    LockedDifferential,
    OpenDifferential,
    bias_envelope,
    plot_bias_diagram,
)


def test_open_splits_equally_and_never_locks():
    d = OpenDifferential()
    s = d.split(300.0, 120.0)
    assert (s.t_left_n_m, s.t_right_n_m, s.locked) == (150.0, 150.0, False)
    s = d.split(np.array([300.0, -80.0]), np.array([1e4, -5.0]))
    np.testing.assert_array_equal(s.t_left_n_m, [150.0, -40.0])
    np.testing.assert_array_equal(s.t_right_n_m, [150.0, -40.0])
    assert not s.locked.any()


def test_locked_always_transfers_the_locking_torque():
    d = LockedDifferential()
    for drive, need in ((300.0, 120.0), (10.0, -900.0), (-200.0, 50.0), (0.0, 400.0)):
        s = d.split(drive, need)
        assert s.locked and s.t_left_n_m - s.t_right_n_m == pytest.approx(need)
        assert s.t_left_n_m + s.t_right_n_m == pytest.approx(drive)


@pytest.mark.parametrize("tbr", [1.5, 2.0, 3.0])
def test_lsd_locked_below_threshold_split_at_bias_ratio_above(tbr):
    d = LimitedSlipDifferential(bias_ratio=tbr)
    drive = 400.0
    threshold = (tbr - 1) / (tbr + 1) * drive
    for need in (0.0, 0.3 * threshold, -0.99 * threshold, threshold):
        s = d.split(drive, need)
        assert s.locked
        assert s.t_left_n_m - s.t_right_n_m == pytest.approx(need, abs=1e-12)
        assert s.t_left_n_m + s.t_right_n_m == pytest.approx(drive)
    for need in (1.01 * threshold, 3 * threshold, -5 * threshold):
        s = d.split(drive, need)
        assert not s.locked
        high, low = max(s.t_left_n_m, s.t_right_n_m), min(s.t_left_n_m, s.t_right_n_m)
        assert high / low == pytest.approx(tbr, rel=1e-12)
        assert math.copysign(1.0, s.t_left_n_m - s.t_right_n_m) == math.copysign(1.0, need)
        assert s.t_left_n_m + s.t_right_n_m == pytest.approx(drive)


def test_lsd_coast_is_symmetric_and_preload_adds_capacity():
    d = LimitedSlipDifferential(bias_ratio=2.0, preload_n_m=40.0)
    cap = 40.0 + drive_fraction(2.0) * 300.0
    assert d.capacity_n_m(-300.0) == pytest.approx(cap) == pytest.approx(d.capacity_n_m(300.0))
    s = d.split(-300.0, cap)
    assert s.locked and s.t_left_n_m - s.t_right_n_m == pytest.approx(cap)
    s = d.split(-300.0, -(cap + 1.0))
    assert not s.locked and s.t_left_n_m - s.t_right_n_m == pytest.approx(-cap)
    s = d.split(0.0, 25.0)  # preload alone holds a torque difference with no drive torque
    assert s.locked and (s.t_left_n_m, s.t_right_n_m) == (12.5, -12.5)


def drive_fraction(tbr: float) -> float:
    return (tbr - 1) / (tbr + 1)


def test_lsd_reproduces_its_bias_envelope_over_a_grid():
    """Every (drive, locking) pair: locked iff |locking| <= capacity, and T_high/T_low never above TBR."""
    tbr = 2.5
    d = LimitedSlipDifferential(bias_ratio=tbr)
    drive, need = np.meshgrid(np.linspace(10.0, 1000.0, 60), np.linspace(-1500.0, 1500.0, 81))
    s = d.split(drive, need)
    cap = drive_fraction(tbr) * drive
    np.testing.assert_array_equal(s.locked, np.abs(need) <= cap)
    high = np.maximum(s.t_left_n_m, s.t_right_n_m)
    low = np.minimum(s.t_left_n_m, s.t_right_n_m)
    ratio = high / low
    assert ratio.max() == pytest.approx(tbr, rel=1e-12) and np.all(ratio <= tbr * (1 + 1e-12))
    np.testing.assert_allclose(ratio[~s.locked], tbr, rtol=1e-12)
    np.testing.assert_allclose(s.t_left_n_m + s.t_right_n_m, drive, rtol=1e-14)
    env = bias_envelope(d, np.array([50.0, 500.0]))
    np.testing.assert_allclose(env.ratio, tbr, rtol=1e-12)
    np.testing.assert_allclose(env.capacity_n_m, drive_fraction(tbr) * np.array([50.0, 500.0]))
    scalar = d.split(float(drive[5, 7]), float(need[5, 7]))
    assert scalar.t_left_n_m == s.t_left_n_m[5, 7] and scalar.locked == s.locked[5, 7]


def _spin(diff: Differential, drive: float, resist_l: float, resist_r: float, steps: int = 200):
    """Two wheels (inertia J) driven through ``diff`` against road torques; explicit Euler, 1 ms.

    The locking torque that keeps the speeds equal: J w_l' = T_l - R_l = J w_r' = T_r - R_r, so
    T_l - T_r = R_l - R_r; each wheel integrates its own net torque from the split.
    """
    inertia, dt = 0.3, 1e-3
    w = np.array([40.0, 40.0])
    locked = []
    for _ in range(steps):
        s = diff.split(drive, resist_l - resist_r)
        w = w + np.array([s.t_left_n_m - resist_l, s.t_right_n_m - resist_r]) / inertia * dt
        locked.append(s.locked)
    return w, locked


def test_lsd_keeps_wheel_speeds_equal_until_the_threshold():
    d = LimitedSlipDifferential(bias_ratio=2.0)  # capacity = 400 / 3 = 133.3 N m at 400 N m drive
    w, locked = _spin(d, 400.0, resist_l=200.0, resist_r=100.0)  # needs 100 N m: inside the envelope
    assert all(locked) and w[0] == pytest.approx(w[1], abs=1e-12) and w[0] > 40.0
    w, locked = _spin(d, 400.0, resist_l=300.0, resist_r=50.0)  # needs 250 N m: outside the envelope
    assert not any(locked) and w[1] > w[0]
    w_open, _ = _spin(OpenDifferential(), 400.0, resist_l=200.0, resist_r=100.0)
    assert w_open[1] > w_open[0]  # an open diff lets the lightly loaded wheel run away


@pytest.mark.parametrize(
    ("raw", "match"),
    [
        ({"kind": "lsd", "bias_ratio": 0.5}, r"car\.yaml: driveline\.differential\.bias_ratio: must be >= 1"),
        ({"kind": "lsd", "bias_ratio": float("nan")}, r"bias_ratio: expected a finite number"),
        ({"kind": "lsd"}, r"bias_ratio: missing required key for kind lsd"),
        ({"kind": "lsd", "bias_ratio": 2, "preload_n_m": -1}, r"preload_n_m: must be >= 0"),
        ({"kind": "lsd", "bias_ratio": 2, "ramp": 45}, r"differential\.ramp: unknown key"),
        ({"kind": "torsen"}, r"differential\.kind: expected one of open, locked, lsd"),
        ({"kind": "open", "bias_ratio": 2}, r"bias_ratio: only valid for kind lsd"),
        ([1, 2], r"differential: expected a mapping"),
    ],
)
def test_differential_from_mapping_errors(raw, match):
    with pytest.raises(ConfigError, match=match) as err:
        differential_from_mapping(raw, "car.yaml")
    assert "\n" not in str(err.value)


def test_differential_from_mapping_ok_and_constructor_checks():
    assert differential_from_mapping({"kind": "lsd", "bias_ratio": 2.5, "preload_n_m": 20}, "c.yaml") == (
        LimitedSlipDifferential(2.5, 20.0)
    )
    assert differential_from_mapping({"kind": "locked"}, "c.yaml") == LockedDifferential()
    with pytest.raises(
        ConfigError, match=r"^unknown differential kind 'spool'; valid kinds: open, locked, lsd$"
    ):
        DIFFERENTIALS.get("spool")
    with pytest.raises(ConfigError, match="bias_ratio: must be >= 1"):
        LimitedSlipDifferential(bias_ratio=0.9)


def test_bias_diagram_plot_and_cli(tmp_path, capsys):
    png = plot_bias_diagram(LimitedSlipDifferential(bias_ratio=2.0, preload_n_m=30.0), tmp_path / "bias.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["diff", "plot", "--bias-ratio", "3", "-o", str(tmp_path / "c.png")]) == 0
    assert "locked while |T_left - T_right| <= 500 N m" in capsys.readouterr().out
    assert main(["diff", "plot", "--bias-ratio", "0.5", "-o", str(tmp_path / "d.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rig: error: ") and "bias_ratio: must be >= 1" in err and err.count("\n") == 1


def test_each_kind_is_a_registered_class_with_its_own_parameters():
    assert DIFFERENTIALS.names() == ("open", "locked", "lsd")
    for kind, cls in DIFFERENTIALS.items():
        assert issubclass(cls, Differential) and cls.kind == kind
    assert differential_from_mapping({"kind": "open"}, "c.yaml") == OpenDifferential()
    assert isinstance(
        differential_from_mapping({"kind": "lsd", "bias_ratio": 2}, "c.yaml"), LimitedSlipDifferential
    )
    assert set(LimitedSlipDifferential.PARAMS) == {"bias_ratio", "preload_n_m"}
    assert OpenDifferential.PARAMS == LockedDifferential.PARAMS == {}
    # the degenerate kinds at the edges of the clutch law: no drive torque, no locking torque
    assert not OpenDifferential().split(0.0, 0.0).locked and not OpenDifferential().split(100.0, 0.0).locked
    assert LockedDifferential().capacity_n_m(0.0) == math.inf
    assert LockedDifferential().split(0.0, 50.0) == DiffSplit(25.0, -25.0, True)
    locked = LockedDifferential().split(np.array([0.0, 10.0]), np.array([50.0, -5.0]))
    np.testing.assert_array_equal(locked.t_left_n_m - locked.t_right_n_m, [50.0, -5.0])
    assert locked.locked.all()
    assert (OpenDifferential().transfer_fraction, LockedDifferential().transfer_fraction) == (0.0, math.inf)


def test_diff_plot_cli_kinds(tmp_path, capsys):
    assert main(["diff", "plot", "--kind", "open", "--bias-ratio", "3", "-o", str(tmp_path / "o.png")]) == 0
    assert capsys.readouterr().out.startswith(
        "open: TBR 1, preload 0 N m; locked while |T_left - T_right| <= 0 N m"
    )
    assert main(["diff", "plot", "--kind", "spool", "-o", str(tmp_path / "s.png")]) == 2
    err = capsys.readouterr().err
    assert err == "rig: error: --kind: unknown differential kind 'spool'; valid kinds: open, locked, lsd\n"
