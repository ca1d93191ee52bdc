"""Shared fixtures."""

from __future__ import annotations

import pytest

from designer.design import design_chapter3
from tests.thesis import thesis_spec


@pytest.fixture(scope="session")
def thesis_design():
    """The full Table 3.3 run on the ring of five (a few seconds)."""
    spec = thesis_spec()
    return spec, design_chapter3(spec)
