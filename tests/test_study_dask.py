"""Dask runs of the sweeps equal the serial runs (skipped without dask.distributed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from rig.model import car_from_dict, car_to_dict, load_car  # noqa: E402
from rig.study import SweepOptions, parse_input, parse_vary, run_sweep  # noqa: E402

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"


@pytest.fixture(scope="module")
def cluster():
    """A loopback scheduler with two in-process workers (threads: quick to start)."""
    with distributed.LocalCluster(
        host="127.0.0.1", protocol="tcp://", processes=False, n_workers=2, threads_per_worker=1,
        dashboard_address=None,
    ) as c:  # fmt: skip
        yield c


def test_linear_sweep_on_a_scheduler_equals_serial(cluster):
    car = load_car(CARS / "champcar_street.yaml")
    params = [parse_vary(car, "front_damping=2000:16000:15"), parse_vary(car, "rear_damping=2000:14000:13")]
    opts = SweepOptions(
        input=parse_input("ISO8608:B:20"), metrics=("peak_heave", "cplv_front", "cplv_rear"), chunk=40
    )
    serial = run_sweep(car, params, opts)
    seen = []
    remote = run_sweep(
        car, params, opts, scheduler=cluster.scheduler_address, progress=lambda d, t: seen.append(d)
    )
    assert remote.scheduler.startswith("dask tcp://127.0.0.1:")
    np.testing.assert_array_equal(remote.metrics, serial.metrics)
    assert seen[-1] == 195 and sorted(seen) == seen and len(seen) == 5


def test_time_domain_sweep_on_dask_equals_serial(cluster):
    car = load_car(CARS / "champcar_street.yaml")
    tree = car_to_dict(car)
    tree["elements"] = [
        {"type": "bilinear_damper", "corner": "all", "bump_n_s_per_m": 800.0, "rebound_n_s_per_m": 2400.0}
    ]
    nl = car_from_dict(tree, "nl.yaml")
    params = [parse_vary(nl, "rear_damping=3000:9000:3"), parse_vary(nl, "front_damping=6000,9000")]
    opts = SweepOptions(metrics=("peak_heave", "peak_pitch", "cplv_rear"), duration_s=1.0, chunk=2)
    serial = run_sweep(nl, params, opts)
    remote = run_sweep(nl, params, opts, scheduler=cluster.scheduler_address)
    assert serial.method == remote.method == "time"
    np.testing.assert_array_equal(remote.metrics, serial.metrics)


def test_bad_scheduler_address_is_a_one_line_error():
    from rig.errors import ConfigError

    car = load_car(CARS / "champcar_street.yaml")
    with pytest.raises(ConfigError, match="expected tcp://HOST:PORT"):
        run_sweep(
            car, [parse_vary(car, "front_damping=2000:3000:2")], SweepOptions(), scheduler="127.0.0.1:1"
        )
