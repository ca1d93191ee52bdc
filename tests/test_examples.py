"""Every script in examples/ runs as a user runs it, and prints what it says it computes."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("script,expected", [
    ("design_thesis_ring.py", "Phi = [0.6736 0.6736]"),
    ("own_agent.py", "exact delay margin"),
    ("delay_system.py", "exact delay margin 6.17258 s"),
    ("launch_from_python.py", "verified True"),
])
def test_example_runs(script, expected, tmp_path):
    args = [sys.executable, str(ROOT / "examples" / script)] + ([str(tmp_path / "run")] if "launch" in script else [])
    out = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=240)
    assert out.returncode == 0, out.stderr[-2000:]
    assert expected in out.stdout, out.stdout
