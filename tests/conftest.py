"""Test-run settings: under pytest-xdist each worker (and every process it starts) keeps one BLAS thread,
so two workers on two cores do not oversubscribe them (rig.core.procs.one_thread_each, field notes).
``load_script``: a module of scripts/ (the sample-data generators) loaded by file name; ``bridge``: a
private loopback bridge process for one test.

A suite started in the background of a non-interactive shell inherits SIGINT ignored, and so would every
process a test starts (Python then installs no KeyboardInterrupt handler, and a SIGINT'd session runs to
the end): the tests that stop processes with SIGINT, as Ctrl-C does, get it delivered as from a terminal."""

import importlib.util
import os
import signal
import sys
from pathlib import Path
from types import ModuleType

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def _load_script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def load_script():
    """``load_script("make_sample_logs")``: that script as a module."""
    return _load_script


@pytest.fixture
def bridge():
    """A real ``rig bus serve`` process on a free 127.0.0.1 port, no token; its ``ws://`` channel."""
    from rig.can.bus import free_port, start_bridge
    from rig.can.options import remote_channel
    from rig.core.procs import stop_process

    port = free_port()
    proc = start_bridge(port)
    yield remote_channel(port)
    stop_process(proc)

if os.environ.get("PYTEST_XDIST_WORKER"):
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
