"""Fixtures shared by the agents tests: the thesis ring's design, and one live run of it."""

from pathlib import Path

import pytest

from agents.cli import main

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "ch3_ring5.toml"


@pytest.fixture(scope="session")
def ring_design(tmp_path_factory):
    out = tmp_path_factory.mktemp("design") / "design.json"
    text = CONFIG.read_text().replace('methods = ["implicit", "discretized", "descriptor", "exact"]',
                                      'methods = ["exact"]')
    cfg = out.parent / "ring.toml"
    cfg.write_text(text)
    assert main(["design", str(cfg), "-o", str(out), "-q"]) == 0
    return out


@pytest.fixture(scope="session")
def ring_run(tmp_path_factory, ring_design):
    """One live run of the thesis ring (7 s), shared by the tests that read it."""
    run = tmp_path_factory.mktemp("live") / "run"
    code = main(["launch", str(CONFIG), "-o", str(run), "--design", str(ring_design), "--duration", "7", "-q"])
    return run, code
