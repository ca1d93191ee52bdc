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


def pids_with_args(*parts: str) -> list[int]:
    """PIDs of the processes whose command line contains every one of ``parts`` (Linux /proc)."""
    from pathlib import Path

    out = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if all(p in cmd for p in parts):
            out.append(int(proc.name))
    return out


def wait_for(predicate, timeout: float, step: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return False
