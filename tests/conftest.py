"""Test-run settings: under pytest-xdist each worker (and every process it starts) keeps one BLAS thread,
so two workers on two cores do not oversubscribe them (rig.core.procs.one_thread_each, field notes)."""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
