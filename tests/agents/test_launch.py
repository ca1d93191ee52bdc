"""End to end on loopback with real Zenoh: agent processes, barrier, MCAP, verification."""

import json
from pathlib import Path

import pytest

from agents.cli import main
from agents.recording import read_run
from tests.conftest import report_line

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "ch3_ring5.toml"


@pytest.fixture(scope="module")
def ring_design(tmp_path_factory):
    out = tmp_path_factory.mktemp("design") / "design.json"
    text = CONFIG.read_text().replace('methods = ["implicit", "discretized", "descriptor", "exact"]',
                                      'methods = ["exact"]')
    cfg = out.parent / "ring.toml"
    cfg.write_text(text)
    assert main(["design", str(cfg), "-o", str(out), "-q"]) == 0
    return out


def test_thesis_ring_converges_and_verifies(tmp_path, ring_design):
    run = tmp_path / "run"
    code = main(["launch", str(CONFIG), "-o", str(run), "--design", str(ring_design), "--duration", "7", "-q"])
    report = json.loads((run / "report.json").read_text())
    report_line(f"live ring of 5 @200 Hz, tau 0.14 s: fidelity {report['fidelity_deviation']:.4f} of the spread, "
                f"late ticks {report['late_ticks']}, delay error p99 {report['delay_error_ms']['p99']:.3f} ms, "
                f"settling {report['settling_time']}")
    assert code == 0 and report["verified"], report["checks"]
    assert report["converged"]
    assert report["max_abs_du"] == 0.0 and report["max_rel_dx"] <= 1e-12  # re-execution is exact
    assert report["early_uses"] == 0 and report["lost_samples"] == 0
    for i in range(5):
        rec = read_run(run / f"agent-{i}.mcap")
        assert rec.metadata["kind"] == "live" and len(rec.t[i]) == 7 * 200 + 1


def test_excess_delay_does_not_converge_and_the_report_says_so(tmp_path, ring_design):
    run = tmp_path / "run"
    main(["launch", str(CONFIG), "-o", str(run), "--design", str(ring_design), "--duration", "7", "--tau", "0.22",
          "-q"])
    report = json.loads((run / "report.json").read_text())
    assert report["converged"] is False
    assert report["checks"]["control_law"] and report["checks"]["causality"] and report["checks"]["integrity"]


def test_agent_process_exits_within_a_second_of_sigterm(tmp_path, ring_design):
    import subprocess
    import sys

    from tests.processes import seconds_to_exit_after_sigterm
    from zennet.session import free_port

    (tmp_path / "scenario.toml").write_text(CONFIG.read_text())
    (tmp_path / "design.json").write_text(ring_design.read_text())
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "agents.agent", "--rundir", str(tmp_path), "--id", "0",
                             "--port", str(port), "--seed-port", str(port), "--run-id", "t"], cwd=ROOT)
    elapsed = seconds_to_exit_after_sigterm(proc, settle=4.0)  # up, subscribed, waiting for the start
    report_line(f"agent exit after SIGTERM: {elapsed * 1e3:.0f} ms")
    assert elapsed < 1.0
    assert json.loads((tmp_path / "agent-0.json").read_text())["ticks"] == 0  # its report was still written
