"""Shared fixtures."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

# Hypothesis: derandomized by default, so that a failure in CI reproduces anywhere with the same
# examples; HYPOTHESIS_PROFILE=explore draws new examples on every run (and keeps a database).
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

from designer.distributed_lqr import design_chapter3
from tests.thesis import thesis_spec


@pytest.fixture(scope="session")
def thesis_design():
    """The full Table 3.3 run on the ring of five (a few seconds)."""
    spec = thesis_spec()
    return spec, design_chapter3(spec)


_REPORT: list[str] = []


def report_line(text: str) -> None:
    """A measured figure to show in the test run's summary (median/p99 of a transport test...)."""
    _REPORT.append(text)


def pytest_terminal_summary(terminalreporter):
    if _REPORT:
        terminalreporter.section("measured")
        for line in _REPORT:
            terminalreporter.write_line(line)
