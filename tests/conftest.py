"""Shared fixtures."""

from __future__ import annotations

import pytest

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
