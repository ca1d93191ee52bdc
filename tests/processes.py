"""Helpers for tests that run real processes."""

from __future__ import annotations

import signal
import subprocess
import time


def seconds_to_exit_after_sigterm(proc: subprocess.Popen, settle: float) -> float:
    """Let ``proc`` run for ``settle`` seconds, send SIGTERM, and return how long it took to exit."""
    time.sleep(settle)
    start = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=10)
    return time.monotonic() - start
