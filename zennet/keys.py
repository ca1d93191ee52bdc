"""The key space of a run: ``zennet/<run_id>/...``. Agents subscribe to their neighbours only."""

from __future__ import annotations

PREFIX = "zennet"


def _check(run_id: str) -> str:
    if not run_id or any(c in run_id for c in "/*$?#"):
        raise ValueError(f"run id {run_id!r} must be non-empty and free of '/', '*', '$', '?', '#'")
    return run_id


def output(run_id: str, agent: int) -> str:
    """Output samples y_i of agent i."""
    return f"{PREFIX}/{_check(run_id)}/agent/{agent}/y"


def all_outputs(run_id: str) -> str:
    return f"{PREFIX}/{_check(run_id)}/agent/*/y"


def alive(run_id: str, agent: int) -> str:
    """Liveliness token of agent i (start-up barrier, crash detection)."""
    return f"{PREFIX}/{_check(run_id)}/alive/{agent}"


def all_alive(run_id: str) -> str:
    return f"{PREFIX}/{_check(run_id)}/alive/*"


def start(run_id: str) -> str:
    """The launcher's start message (t0 on the run clock)."""
    return f"{PREFIX}/{_check(run_id)}/start"


def clock(run_id: str) -> str:
    """The reference clock's queryable (offset estimates across machines)."""
    return f"{PREFIX}/{_check(run_id)}/clock"


def run_prefix(run_id: str) -> str:
    return f"{PREFIX}/{_check(run_id)}/**"


def telemetry(run_id: str, agent: int) -> str:
    """Decimated telemetry of agent i (input, delay ages) for live views; not used by any law."""
    return f"{PREFIX}/{_check(run_id)}/agent/{agent}/telemetry"


def all_telemetry(run_id: str) -> str:
    return f"{PREFIX}/{_check(run_id)}/agent/*/telemetry"


def recorder_alive(run_id: str) -> str:
    """Liveliness token of the run's recorder (the launcher waits for it too)."""
    return f"{PREFIX}/{_check(run_id)}/recorder"


def viewer_alive(run_id: str) -> str:
    """Liveliness token of the run's live-view process (the launcher waits for it when it runs one)."""
    return f"{PREFIX}/{_check(run_id)}/viewer"


def launcher_alive(run_id: str) -> str:
    """Liveliness token of the launcher that published t0: agents stop when it disappears."""
    return f"{PREFIX}/{_check(run_id)}/launcher"


def run_files(run_id: str, launcher: str, name: str = "**") -> str:
    """A launcher's served run files (``name`` = a file name or ``manifest``; ``launcher="*"``:
    every launcher's), collected by the primary launcher at the end of a split run."""
    return f"{PREFIX}/{_check(run_id)}/files/{launcher}/{name}"
