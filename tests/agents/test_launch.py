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


@pytest.fixture(scope="module")
def ring_run(tmp_path_factory, ring_design):
    """One live run of the thesis ring (7 s), shared by the tests that read it."""
    run = tmp_path_factory.mktemp("live") / "run"
    code = main(["launch", str(CONFIG), "-o", str(run), "--design", str(ring_design), "--duration", "7", "-q"])
    return run, code


def test_thesis_ring_converges_and_verifies(ring_run):
    run, code = ring_run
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
    assert report["checks"]["complete"] and report["losses"] == {}


def test_wire_log_holds_every_sample_as_sent(ring_run):
    from agents.verify import wire_log
    from zennet import codec

    run, _ = ring_run
    samples, events, recovered = wire_log(run)
    assert not recovered and len(samples) == 5 * (7 * 200 + 1)
    for i in range(5):
        rec = read_run(run / f"agent-{i}.mcap")
        for k in (0, 700, 1400):
            w = samples[(i, k)]
            s = codec.decode(w["payload"].encode())
            assert s.t == rec.t[i][k] and list(s.y) == rec.x[i][k].tolist()  # C = I: y is the state
            assert w["receive"] >= w["stamp"] >= s.t  # received after sent after sampled
    kinds = [(e["agent"], e["kind"]) for e in events]
    assert sorted(a for a, k in kinds if k == "alive") == list(range(5))
    assert sorted(a for a, k in kinds if k == "finished") == list(range(5)) and all(k != "lost" for _, k in kinds)
    report = json.loads((run / "report.json").read_text())
    report_line(f"wire latency (publish -> recorder) p50/p99 {report['wire']['latency_ms']['p50']:.2f}/"
                f"{report['wire']['latency_ms']['p99']:.2f} ms")


def test_replays_of_live_and_simulated_runs_have_one_rerun_layout(ring_run, ring_design, tmp_path):
    from agents import rerun_view as rv

    run, _ = ring_run
    sim = tmp_path / "sim"
    assert main(["simulate", str(CONFIG), "-o", str(sim), "--design", str(ring_design), "--duration", "7", "-q",
                 "--no-figures"]) == 0
    assert main(["replay", str(sim), "--rerun", "save"]) == 0
    assert main(["replay", str(run), "--rerun", "save"]) == 0
    live, simulated = rv.entity_rows(run / "replay.rrd"), rv.entity_rows(sim / "replay.rrd")
    assert live == simulated
    assert len(live) == 5 + 5 * 2 + 10 and set(live.values()) == {7 * 50 + 1}  # 50 Hz over 7 s
    # the recorder's live view: the same entities (plus events), decimated the same way
    streamed = rv.entity_rows(run / "run.rrd")
    assert set(streamed) == set(live)
    assert all(abs(streamed[e] - live[e]) <= 2 for e in live), streamed  # telemetry sent at the same 50 Hz
    assert rv.static_entities(run / "run.rrd") == {"/design"}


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
