"""Processes: stopping a child (SIGINT, then SIGTERM, then SIGKILL), children that die with their parent,
a process's own loop (a flag set by SIGINT or SIGTERM that the loop polls), and one thread per numerical
library in processes that share the cores with others."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from types import FrameType
from typing import Any

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> Callable[[], None] | None:
    """A ``preexec_fn`` for ``subprocess.Popen``: the child gets ``sig`` when its parent dies, even by
    SIGKILL (Linux ``prctl(PR_SET_PDEATHSIG)``); a child whose parent died before the call kills itself.
    None where there is no prctl (not Linux): such children outlive a killed parent.

    The signal comes when the *thread* that started the child ends, so start children from a thread
    that outlives them (the main thread). SIGTERM lets each of rig's processes stop as on Ctrl-C (the
    logger closes its file); libc is looked up here, in the parent, not between fork and exec."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    parent = os.getpid()

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)

    return preexec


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
