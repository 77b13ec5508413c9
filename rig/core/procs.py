"""Processes: stopping a child (SIGINT, then SIGTERM, then SIGKILL), a process's own loop (a flag set by
SIGINT or SIGTERM that the loop polls), and one thread per numerical library in processes that share the
cores with others."""

from __future__ import annotations

import os
import signal
import subprocess
from types import FrameType
from typing import Any


def stop_process(proc: subprocess.Popen, *, timeout_s: float = 5.0, group: bool = False) -> int:
    """Stop a child: SIGINT, then SIGTERM, then SIGKILL, each after ``timeout_s``; its exit code.

    ``group``: the child leads its own process group (``start_new_session=True``) and the SIGKILL goes to
    the whole group, so nothing it started outlives it.
    """
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        try:
            if group and sig == signal.SIGKILL:
                os.killpg(proc.pid, sig)
            else:
                proc.send_signal(sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            continue
    return proc.wait()


def one_thread_each() -> Any:
    """Cap the BLAS and OpenMP thread pools loaded in this process at one thread (threadpoolctl), now and
    until the returned limiter is restored (it is also a context manager). For the processes of a session
    and the workers of a sweep: two processes each running a multi-threaded BLAS on two cores spend their
    time switching threads (field notes: a time-domain setup took 0.18 s against 0.045 s with one thread).
    Call it after numpy and scipy are imported: threadpoolctl limits the libraries loaded so far."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


class StopFlag:
    """True once SIGINT or SIGTERM arrived; a process's loop polls it (install from the main thread)."""

    def __init__(self) -> None:
        self.stopped = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.stopped = True

    def __call__(self) -> bool:
        return self.stopped
