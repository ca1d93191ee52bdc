"""The soundness guard, tested by injecting what it guards against: a certificate that is unsound
on purpose, and a design that contradicts the exact analysis. Each must be an internal error
(SoundnessError, exit code 3 on the command line), never a result."""

from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path

import numpy as np
import pytest

from designer import delay_bound, delay_lmis, graphs
from designer.delay_lqr import Chapter4Spec, design_chapter4
from designer.errors import SoundnessError
from designer.lmi import LmiCheck, Verdict
from tests.thesis import double_integrator_2d

# the module (designer.delay_lqr, the name, is the public function)
delay_lqr_module = importlib.import_module("designer.delay_lqr")

ROOT = Path(__file__).resolve().parents[2]
GKC_A0, GKC_A1 = [[-2.0, 0.0], [0.0, -0.9]], [[-1.0, 0.0], [-1.0, -1.0]]


@pytest.fixture
def unsound_lmis(monkeypatch):
    """Every appendix-B LMI certifies every delay, the margin included."""
    monkeypatch.setattr(delay_lmis.DelayLmi, "check",
                        lambda self, tau: LmiCheck(Verdict.FEASIBLE, 1.0, "optimal", 0.0))


def test_an_lmi_that_certifies_the_exact_margin_is_an_internal_error(unsound_lmis):
    with pytest.raises(SoundnessError, match="exact delay margin"):
        delay_bound(GKC_A0, GKC_A1, "discretized")


def test_the_guard_passes_a_sound_lmi():
    assert 6.05 < delay_bound(GKC_A0, GKC_A1, "discretized").tau < 6.17258


def test_the_command_line_exits_3_with_one_line(unsound_lmis, tmp_path, capsys):
    from agents.cli import main

    out = tmp_path / "design.json"
    assert main(["design", str(ROOT / "configs" / "ch3_ring5.toml"), "-o", str(out), "-q"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error (please report)" in err[0] and "exact delay margin" in err[0]
    assert not out.exists()


def test_a_chapter_4_design_whose_guarantee_the_exact_margin_contradicts(monkeypatch):
    # The designed loop's analysis, with its exact margin moved below the theorem's tau = 0.1 s.
    real = delay_lqr_module.network_delay_bounds

    def contradicted(*args, **kwargs):
        res = real(*args, **kwargs)
        return dataclasses.replace(res, exact=dataclasses.replace(res.exact, tau=0.05))

    monkeypatch.setattr(delay_lqr_module, "network_delay_bounds", contradicted)
    A, B = double_integrator_2d()
    spec = Chapter4Spec("delay_dependent_fixed", A, B, np.kron([[1.0, 1.0]], np.eye(2)), 10 * np.eye(4),
                        np.eye(2), graphs.laplacian("ring", 5), topology="ring", tau=0.1)
    with pytest.raises(SoundnessError, match="exact delay margin of the designed loop is 0.05"):
        design_chapter4(spec)
