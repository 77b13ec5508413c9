"""Stopping processes: a child (SIGINT, then SIGTERM, then SIGKILL) and a process's own loop (a flag set
by SIGINT or SIGTERM that the loop polls)."""

from __future__ import annotations

import os
import signal
import subprocess
from types import FrameType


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
