"""Progress callbacks and wall-time bookkeeping of the design pipelines (no terminal, no files)."""

from __future__ import annotations

import time
from typing import Any, Callable

#: a sink for progress messages; lines starting with two spaces are fine-grained steps
Progress = Callable[[str], None]


def quiet(_message: str) -> None:
    """The default progress sink: says nothing."""


def timed(timings: dict[str, float], key: str, fn: Callable[[], Any]) -> Any:
    """fn(), its wall time stored as timings[key] (seconds)."""
    start = time.perf_counter()
    out = fn()
    timings[key] = time.perf_counter() - start
    return out
