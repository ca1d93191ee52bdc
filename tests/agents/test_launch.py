"""End to end on loopback with real Zenoh: agent processes, barrier, MCAP, verification."""

import json
from pathlib import Path

import numpy as np
import pytest

from agents.cli import main
from agents.recording import read_run
from tests.conftest import report_line

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "ch3_ring5.toml"


def test_thesis_ring_converges_and_verifies(ring_run):
    run, code = ring_run
    report = json.loads((run / "report.json").read_text())
    report_line(f"live ring of 5 @200 Hz, tau 0.14 s: fidelity {report['fidelity_deviation']:.4f} of the spread, "
                f"late ticks {report['late_ticks']}, delay error p99 {report['delay_error_ms']['p99']:.3f} ms, "
                f"settling {report['settling_time']}")
    assert code == 0 and report["verified"], report["checks"]
    assert report["converged"]
    assert report["max_abs_du"] == 0.0 and report["max_rel_dx"] <= 1e-12  # re-execution is exact
    # every sample came in time, so the run is its exact sampled-data model, to the last bit
    assert report["checks"]["sampled_data"] is True and report["sampled_data_deviation"] <= 1e-12
    assert report["early_uses"] == 0 and report["lost_samples"] == 0
    for i in range(5):
        rec = read_run(run / f"agent-{i}.mcap")
        assert rec.metadata["kind"] == "live" and len(rec.t[i]) == 7 * 200 + 1
        own = json.loads((run / f"agent-{i}.json").read_text())["memory"]["samples"]  # every 5 s, start and end
        assert len(own) >= 3 and all(s[1] > 50 * 1024 for s in own)  # an agent's RSS is above 50 MiB
    assert report["checks"]["complete"] and report["losses"] == {}
    assert json.loads((run / "recorder.json").read_text())["memory"]["samples"]


def test_wire_log_holds_every_sample_as_sent(ring_run):
    from agents.recording import MessageScan
    from agents.verify import wire_log
    from zennet import codec

    run, _ = ring_run
    log = wire_log(run)
    assert not log.recovered and log.samples == 5 * (7 * 200 + 1) and (log.latency_ms >= 0).all()
    raw = {(d["sender"], d["seq"]): d for _, schema, _, d in MessageScan(run / "wire.mcap")
           if schema == "zennet.WireSample" and d["seq"] in (0, 700, 1400)}
    for i in range(5):
        rec = read_run(run / f"agent-{i}.mcap")
        for k in (0, 700, 1400):
            w, row = raw[(i, k)], log.find(i, k)
            s = codec.decode(w["payload"].encode())
            assert s.t == rec.t[i][k] and list(s.y) == rec.x[i][k].tolist()  # C = I: y is the state
            assert w["receive"] >= w["stamp"] >= s.t  # received after sent after sampled
            assert log.ok[i][row] and log.t[i][row] == s.t and log.y[i][row].tolist() == list(s.y)  # as decoded
    kinds = [(e["agent"], e["kind"]) for e in log.events]
    assert sorted(a for a, k in kinds if k == "alive") == list(range(5))
    assert sorted(a for a, k in kinds if k == "finished") == list(range(5)) and all(k != "lost" for _, k in kinds)
    report = json.loads((run / "report.json").read_text())
    report_line(f"wire latency (publish -> recorder) p50/p99 {report['wire']['latency_ms']['p50']:.2f}/"
                f"{report['wire']['latency_ms']['p99']:.2f} ms")


def test_replays_of_live_and_simulated_runs_have_one_rerun_layout(ring_run, ring_design, tmp_path):
    import subprocess
    import sys

    from agents import rerun_view as rv

    run, _ = ring_run
    sim = tmp_path / "sim"
    assert main(["simulate", str(CONFIG), "-o", str(sim), "--design", str(ring_design), "--duration", "7", "-q",
                 "--no-figures"]) == 0
    assert main(["replay", str(sim), "--rerun", "save"]) == 0
    assert main(["replay", str(run), "--rerun", "save", "--reference"]) == 0
    live, simulated = rv.entity_rows(run / "replay.rrd"), rv.entity_rows(sim / "replay.rrd")
    per_agent = {e for e in live if e.split("/")[-1].isdigit() or "/delay_age/" in e and "lines" not in e}
    assert set(live) - {"/events"} == set(simulated) - {"/events"}
    assert {live[e] for e in live if e.startswith(("/world/agent/", "/plots/input/"))} == {7 * 50 + 1}  # 50 Hz
    assert len([e for e in per_agent if e.startswith("/plots/delay_age/")]) == 10  # one per directed link
    # the live view (the viewer process's run.rrd): the same entities, decimated the same way
    streamed = rv.entity_rows(run / "run.rrd")
    assert set(streamed) - {"/events"} == set(live) - {"/events"}
    assert all(abs(streamed[e] - live[e]) <= 2 for e in live if e.startswith(("/world/agent", "/plots/input"))), streamed
    assert {"/design", "/world/path/0"} <= rv.static_entities(run / "run.rrd")
    # the values, read back from the live file against agent 2's own MCAP at the same ticks
    rec = read_run(run / "agent-2.mcap")

    def ticks(times):  # the logged tick at each time (Rerun keeps whole nanoseconds)
        ks = np.abs(rec.t[2][None, :] - np.asarray(times)[:, None]).argmin(axis=1)
        assert np.max(np.abs(rec.t[2][ks] - times)) < 1e-8
        return ks

    times, pos = rv.entity_values(run / "run.rrd", "world/agent/2", "Points2D:positions")
    np.testing.assert_allclose(np.array(pos)[:, 0], rec.x[2][ticks(times)][:, :2], rtol=1e-6, atol=1e-6)  # float32
    times, u = rv.entity_values(run / "run.rrd", "plots/input/2/u1", "Scalars:scalars")
    np.testing.assert_allclose(np.array(u)[:, 0], rec.u[2][ticks(times), 1], rtol=1e-9, atol=1e-12)
    _, ages = rv.entity_values(run / "run.rrd", "plots/delay_age/2/3", "Scalars:scalars")
    assert {a[0] for a in ages} == {140.0}  # the applied delay, in ms, as the agents used it
    assert "/world/reference/0" in rv.static_entities(run / "replay.rrd")  # --reference: the reference's paths
    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(run / "run.rrd")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]  # the footer was written once the viewer ended


def test_excess_delay_does_not_converge_and_the_report_says_so(tmp_path, ring_design):
    run = tmp_path / "run"
    main(["launch", str(CONFIG), "-o", str(run), "--design", str(ring_design), "--duration", "7", "--tau", "0.22",
          "-q"])
    report = json.loads((run / "report.json").read_text())
    assert report["converged"] is False
    assert report["checks"]["control_law"] and report["checks"]["causality"] and report["checks"]["integrity"]


def test_agent_process_exits_promptly_after_sigterm(tmp_path, ring_design):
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
    # well under a second on an idle machine; 3 s leaves a loaded 2-core CI its margin
    assert elapsed < 3.0, f"the agent took {elapsed:.2f} s to exit after SIGTERM"
    assert json.loads((tmp_path / "agent-0.json").read_text())["ticks"] == 0  # its report was still written


def _launch_process(run: Path, ring_design: Path, *extra: str, config: Path = CONFIG):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "agents.cli", "launch", str(config), "-o", str(run),
                             "--design", str(ring_design), "-q", *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_until_ticking(run: Path, seconds: float) -> None:
    from tests.processes import wait_for

    assert wait_for(lambda: (run / "launch.json").exists() or all(
        (run / f"agent-{i}.mcap").exists() for i in range(5)), 90), "the run did not start"
    import time

    time.sleep(seconds)


def test_sigkilled_agent_is_marked_stale_and_its_losses_reported(tmp_path, ring_design):
    import os
    import signal

    from tests.processes import pids_with_args

    run = tmp_path / "run"
    proc = _launch_process(run, ring_design, "--duration", "8")
    _wait_until_ticking(run, 3.0)
    victims = pids_with_args("agents.agent", str(run), "--id 2 ")
    assert len(victims) == 1
    os.kill(victims[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err  # ran to the end, not verified
    report = json.loads((run / "report.json").read_text())
    launch = report["launch"]
    assert launch["died"]["2"]["exit_code"] == -signal.SIGKILL
    loss = report["losses"]["2"]
    expected = 8 * 200 + 1
    assert set(report["losses"]) == {"2"}  # the others ran every tick
    assert loss["file"] == "truncated, recovered" and not loss["counters_written"]
    assert 0 < loss["ticks_logged"] < expected and loss["ticks_expected"] == expected
    rec = read_run(run / "agent-2.mcap")
    assert rec.recovered and len(rec.t[2]) == loss["ticks_logged"]
    # its neighbours (1 and 3 on the ring) went on holding its last sample, marked stale
    stale_by_link = {i: json.loads((run / f"agent-{i}.json").read_text())["links"]["2"]["stale"] for i in (1, 3)}
    assert loss["stale_reads_by_neighbours"] > 0 and all(v > 0 for v in stale_by_link.values())
    assert loss["stale_reads_by_neighbours"] == sum(stale_by_link.values())
    # what its own log lost (the last chunk) the wire log still holds: integrity holds
    assert loss["samples_used_by_others_only_in_wire_log"] > 0
    checks = report["checks"]
    assert checks["control_law"] and checks["plant"] and checks["causality"] and checks["integrity"]
    assert not checks["complete"] and not report["verified"]
    # an incomplete run cannot be compared with its model: not judged (null), never failed
    assert checks["fidelity"] is None and checks["sampled_data"] is None
    from agents.cli import verdict_text

    assert verdict_text(report) == "False (failed: complete; not judged: fidelity, sampled_data)"
    events = [(e["agent"], e["kind"]) for e in report["wire"]["events"]]
    assert (2, "lost") in events
    report_line(f"kill -9 of agent 2 at ~3 s of 8: {loss['ticks_logged']}/{expected} ticks recovered from its "
                f"MCAP, {loss['samples_used_by_others_only_in_wire_log']} used samples only in wire.mcap, "
                f"{loss['stale_reads_by_neighbours']} stale reads by its neighbours")


def test_ctrl_c_stops_everyone_and_keeps_the_files_readable(tmp_path, ring_design):
    import signal

    run = tmp_path / "run"
    proc = _launch_process(run, ring_design, "--duration", "30")
    _wait_until_ticking(run, 2.0)
    proc.send_signal(signal.SIGINT)  # the launcher; a terminal's Ctrl-C also reaches the agents
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    report = json.loads((run / "report.json").read_text())
    assert report["launch"]["interrupted"] and not report["checks"]["complete"]
    for i in range(5):
        rec = read_run(run / f"agent-{i}.mcap")
        assert not rec.recovered and 0 < len(rec.t[i]) < 30 * 200  # finished files, cut short in time
        assert json.loads((run / f"agent-{i}.json").read_text())["ticks"] == len(rec.t[i])
    assert report["checks"]["control_law"] and report["checks"]["integrity"]


def test_chapter5_case_b_live_reaches_the_square_with_staggered_phases(tmp_path):
    import numpy as np

    text = (ROOT / "configs" / "ch5_square4_caseB.toml").read_text().replace(
        "max_evaluations = 3000", "max_evaluations = 200").replace(
        "initial_spread = 10.0", "initial_spread = 10.0\nphase_stagger = 0.5")
    cfg = tmp_path / "caseB.toml"
    cfg.write_text(text)
    run = tmp_path / "run"
    code = main(["launch", str(cfg), "-o", str(run), "--duration", "10", "-q"])
    report = json.loads((run / "report.json").read_text())
    assert code == 0 and report["verified"], report["checks"]
    square = np.array([[3, 3], [-3, 3], [-3, -3], [3, -3]], float)
    final = []
    for i in range(4):
        rec = read_run(run / f"agent-{i}.mcap")
        assert rec.t[i][0] == pytest.approx(0.5 * i / 4 / 200)  # its phase: i/N of half a period
        final.append(rec.x[i][-1][[0, 2]])  # state [x, vx, y, vy]
    assert np.max(np.abs(np.array(final) - square)) < 0.1 and report["converged"]
    report_line(f"live chapter 5 Case B (4 agents, staggered): fidelity {report['fidelity_deviation']:.4f}, "
                f"final distance to the square {np.max(np.abs(np.array(final) - square)):.4f}")


def test_a_run_split_across_two_launchers_through_a_router_verifies(tmp_path, ring_design):
    """Two launchers as on two machines: a router, agents 0-1 with the primary (recorder, t0),
    agents 2-4 with a joining launcher; the primary collects the other's files and verifies the run."""
    import subprocess
    import sys

    from zennet.session import free_port

    port = free_port()
    router = subprocess.Popen([sys.executable, "-m", "agents.cli", "router", "--listen", f"tcp/127.0.0.1:{port}"],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in router.stdout.readline()
        common = ["--network", f"tcp/127.0.0.1:{port}", "--run-id", "split", "--duration", "5"]
        a = _launch_process(tmp_path / "host-a", ring_design, "--only-agents", "0,1", *common)
        b = _launch_process(tmp_path / "host-b", ring_design, "--only-agents", "2,3,4", "--join", *common)
        out_b, err_b = b.communicate(timeout=120)
        out_a, err_a = a.communicate(timeout=120)
        assert a.returncode == 0 and b.returncode == 0, (err_a, err_b)
    finally:
        router.terminate()
        router.wait(timeout=10)
    merged = tmp_path / "host-a"
    assert not (tmp_path / "host-b" / "wire.mcap").exists()  # one recorder per run
    assert "collected by the primary launcher" in out_b
    for i in (2, 3, 4):  # the primary collected host b's files, byte for byte, and verified the whole run
        for ext in ("mcap", "json", "log"):
            assert (merged / f"agent-{i}.{ext}").read_bytes() == (tmp_path / "host-b" / f"agent-{i}.{ext}").read_bytes()
    launch_a = json.loads((merged / "launch.json").read_text())
    assert launch_a["collected"]["agents"] == [2, 3, 4] and launch_a["collected"]["rejected"] == {}
    report = json.loads((merged / "report.json").read_text())
    assert report["verified"] and report["wire"]["samples"] == 5 * (5 * 200 + 1)
    assert main(["replay", str(merged), "--verify"]) == 0  # and again from the files alone
