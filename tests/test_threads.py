"""One BLAS/OpenMP thread where processes share the cores: time-domain sweeps and Dask sweep workers."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from rig.core.procs import one_thread_each
from rig.model import load_car
from rig.study import sweep
from rig.study.distributed import _one_thread
from rig.study.params import parse_vary

CAR = "configs/cars/champcar_street.yaml"


def _blas_threads() -> set[int]:
    return {pool["num_threads"] for pool in threadpool_info() if pool["user_api"] in ("blas", "openmp")}


def test_one_thread_each_caps_and_restores():
    if not _blas_threads():
        pytest.skip("no BLAS or OpenMP thread pool is loaded in this interpreter")
    before = _blas_threads()
    with one_thread_each():
        assert _blas_threads() == {1}
    assert _blas_threads() == before


def test_time_domain_sweep_runs_on_one_thread(monkeypatch):
    seen: list[set[int]] = []
    real = sweep.simulate

    def spy(*args, **kwargs):
        seen.append(_blas_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(sweep, "simulate", spy)
    car = load_car(CAR)
    param = parse_vary(car, "rear_damping=4000:6000:2")
    options = sweep.SweepOptions(method="time", duration_s=0.2, f_max_hz=5.0)
    out = sweep.evaluate_time(car, [param.path], np.array([[4000.0], [6000.0]]), options)
    assert out.shape == (2, len(options.metrics)) and np.all(np.isfinite(out))
    assert seen and all(s <= {1} for s in seen)


def test_a_dask_task_runs_on_one_thread():
    assert _one_thread(_blas_threads) <= {1}
