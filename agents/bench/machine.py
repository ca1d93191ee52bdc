"""The machine a benchmark ran on, for every bench report."""

from __future__ import annotations

import os
import platform


def machine() -> dict:
    """CPU count, load average, Python and architecture."""
    return {"cpus": os.cpu_count(), "load_avg": os.getloadavg(), "python": platform.python_version(),
            "machine": platform.machine()}
