"""Fault campaign on loopback with real processes: each case states what must happen and what the
report must say."""

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from agents.cli import main
from agents.recording import read_run
from tests.agents.test_launch import CONFIG, ROOT, _launch_process, _wait_until_ticking
from tests.conftest import report_line
from tests.processes import pids_with_args, wait_for


def test_killed_launcher_the_agents_stop_within_seconds_and_keep_their_files(tmp_path, ring_design):
    run = tmp_path / "run"
    proc = _launch_process(run, ring_design, "--duration", "60")
    _wait_until_ticking(run, 2.0)
    agents = {i: pids_with_args("agents.agent", str(run), f"--id {i} ") for i in range(5)}
    recorder = pids_with_args("agents.recorder", str(run))
    viewer = pids_with_args("agents.viewer", str(run))
    assert all(len(p) == 1 for p in agents.values()) and len(recorder) == 1 and len(viewer) == 1
    killed = time.monotonic()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    gone = wait_for(lambda: not any(os.path.exists(f"/proc/{p[0]}") and _running(p[0]) for p in agents.values()),
                    timeout=10, step=0.02)
    elapsed = time.monotonic() - killed
    assert gone, "agents still running 10 s after the launcher died"
    report_line(f"killed launcher: every agent stopped {elapsed:.2f} s later")
    # 0.7-0.8 s on an idle 2-core machine (the liveliness loss, then one tick); 5 s for a loaded CI
    assert elapsed < LOADED_CI_S, f"the agents took {elapsed:.2f} s to stop after the launcher died"
    assert wait_for(lambda: not _running(recorder[0]), timeout=10), "the recorder outlived the launcher"
    assert wait_for(lambda: not _running(viewer[0]), timeout=10), "the viewer outlived the launcher"
    for i in range(5):
        rec = read_run(run / f"agent-{i}.mcap")
        assert not rec.recovered and len(rec.t[i]) > 200  # finished properly, after some ticks
        counters = json.loads((run / f"agent-{i}.json").read_text())
        assert counters["stopped"] == "launcher lost" and counters["ticks"] == len(rec.t[i])
    assert not read_run(run / "agent-0.mcap").recovered
    # the run can still be verified afterwards: what was recorded is consistent, and incomplete
    assert main(["replay", str(run), "--verify"]) == 1
    report = json.loads((run / "report.json").read_text())
    assert report["checks"]["control_law"] and report["checks"]["integrity"] and not report["checks"]["complete"]
    assert {v["stopped"] for v in report["losses"].values()} == {"launcher lost"}


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1][0]
    except (OSError, IndexError):
        return False
    return state not in "ZX"  # a zombie has exited (its parent, the launcher, is gone)


def _run_with_killed(tmp_path: Path, design: Path, module: str) -> tuple[Path, dict]:
    """A 6 s launch whose one ``module`` process (agents.recorder, agents.viewer) is SIGKILLed 2 s
    into the run; the run directory and its report."""
    run = tmp_path / "run"
    proc = _launch_process(run, design, "--duration", "6")
    _wait_until_ticking(run, 2.0)
    pids = pids_with_args(module, str(run))
    assert len(pids) == 1
    os.kill(pids[0], signal.SIGKILL)
    proc.communicate(timeout=120)
    return run, json.loads((run / "report.json").read_text())


def test_killed_recorder_leaves_the_agents_files_complete(tmp_path, ring_design):
    run, report = _run_with_killed(tmp_path, ring_design, "agents.recorder")
    assert report["checks"]["complete"] and report["checks"]["control_law"] and report["checks"]["fidelity"]
    assert report["launch"]["recorder_exit_code"] == -signal.SIGKILL
    wire = report["wire"]
    assert wire["recovered"] and wire["used_but_not_on_wire"] > 0  # the wire log stops at the kill ...
    assert not report["checks"]["integrity"] and not report["verified"]  # ... and the report says so
    for i in range(5):
        assert len(read_run(run / f"agent-{i}.mcap").t[i]) == 6 * 200 + 1


def test_killed_viewer_costs_the_live_view_only(tmp_path, ring_design):
    run, report = _run_with_killed(tmp_path, ring_design, "agents.viewer")
    assert report["verified"], report["checks"]  # the wire log and every check are untouched
    assert report["wire"]["used_but_not_on_wire"] == 0 and not report["wire"]["recovered"]
    assert report["launch"]["viewer_exit_code"] == -signal.SIGKILL and report["launch"]["recorder_exit_code"] == 0
    assert main(["replay", str(run), "--rerun", "save"]) == 0  # the view, rebuilt from the MCAP files
    assert (run / "replay.rrd").stat().st_size > 0


def _live(tmp_path: Path, design: Path, text: str | None = None, duration: float = 5.0, **options) -> dict:
    """One live run (launch + verify, in-process launcher) of the ring scenario, edited by ``text``."""
    from agents.designs import load_design
    from agents.launch import LaunchOptions, launch
    from agents.scenario import apply_overrides, parse
    from agents.verify import verify

    scenario = apply_overrides(parse(text or CONFIG.read_text(), base_dir=CONFIG.parent), {"duration": duration})
    run = tmp_path / "run"
    info = launch(scenario, run, load_design(design, scenario).document, lambda _m: None, {"duration": duration},
                  LaunchOptions(rerun="off", **options))
    assert "viewer_exit_code" not in info and not (run / "viewer.json").exists()  # --rerun off: no viewer
    return {**verify(run), "launch": info, "rundir": run}


#: the margin a loaded 2-core CI machine needs on a promise of "within a second or two"
LOADED_CI_S = 5.0
#: samples per link a receiver may stop before receiving: 100 ms at 200 Hz (a loaded 2-core machine
#: can leave 5 to 7 in flight on a link at the end)
IN_FLIGHT_AT_END = 20


@pytest.mark.parametrize("loss", [0.01, 0.05, 0.20])
def test_seeded_message_loss_is_counted_and_held_over(tmp_path, ring_design, loss):
    text = CONFIG.read_text().replace("per_link = false", f"per_link = false\nloss = {loss}")
    report = _live(tmp_path, ring_design, text)
    run = report["rundir"]
    counters = {i: json.loads((run / f"agent-{i}.json").read_text()) for i in range(5)}
    received = lost = 0
    for i in range(5):
        for j, link in counters[i]["links"].items():
            received += link["received"]
            lost += link["lost"]
            # every sample the neighbour published reached this receiver, kept or lost, except the
            # last few still in flight when the receiver stopped (15 of 10 010 missed on a loaded run)
            short = counters[int(j)]["ticks"] - link["received"] - link["lost"]
            assert short <= IN_FLIGHT_AT_END, f"link {j} -> {i}: {short} samples never arrived (at most {IN_FLIGHT_AT_END})"
    n = received + lost
    assert report["lost_samples"] == lost  # every arrival was either kept or lost, and the report says so
    sigma = (loss * (1 - loss) / n) ** 0.5
    assert abs(lost / n - loss) < 5 * sigma  # the seeded draw is the asked-for probability
    # a lost sample is replaced by the last one kept (hold): the law, plant and causality still check out,
    # the run converges, and the deviation from the loss-free reference grows with the loss
    checks = report["checks"]
    assert checks["control_law"] and checks["plant"] and checks["causality"] and checks["integrity"]
    assert report["delay_error_ms"]["max"] > 0  # an older sample stood in
    report_line(f"loss {100 * loss:g} %: lost {lost}/{n} arrivals, fidelity {report['fidelity_deviation']:.4f}, "
                f"delay error p99/max {report['delay_error_ms']['p99']:.1f}/{report['delay_error_ms']['max']:.1f} ms")


def test_a_neighbour_whose_clock_runs_50_ms_fast_is_corrected_by_the_offset_estimate(tmp_path, ring_design):
    report = _live(tmp_path, ring_design, clock_skew={2: 0.05})
    run = report["rundir"]
    agent2 = json.loads((run / "agent-2.json").read_text())
    assert agent2["clock_offset_s"] == pytest.approx(-0.05, abs=agent2["clock_error_bound_s"] + 1e-4)
    for i in (1, 3):  # its neighbours see nothing from the future: the skew was estimated away
        assert json.loads((run / f"agent-{i}.json").read_text())["links"]["2"]["ahead"] == 0
    assert report["verified"] and report["delay_error_ms"]["max"] < 1e-6  # ms: float round-off
    report_line(f"agent 2's clock 50 ms fast: estimated offset {1e3 * agent2['clock_offset_s']:.3f} ms "
                f"(bound {1e3 * agent2['clock_error_bound_s']:.3f} ms), delay error max {report['delay_error_ms']['max']:.1e} ms")


def test_a_delay_burst_beyond_the_margin_is_reported(tmp_path, ring_design):
    """tau rises from 0.14 s to 0.30 s (above the exact margin 0.204 s) for half a second, at
    |dtau/dt| = 0.5: the report counts the ticks that ran beyond the margin; the run recovers."""
    burst = tmp_path / "cfg"
    burst.mkdir()
    (burst / "burst.csv").write_text("t,tau\n0,0.14\n1.0,0.14\n1.32,0.30\n1.82,0.30\n2.14,0.14\n60,0.14\n")
    text = CONFIG.read_text().replace('kind = "fixed"                   # fixed | sinusoid | uniform | trace\ntau = 0.14',
                                      'kind = "trace"\nfile = "burst.csv"')
    assert 'file = "burst.csv"' in text
    (burst / "s.toml").write_text(text)
    from agents.designs import load_design
    from agents.launch import LaunchOptions, launch
    from agents.scenario import apply_overrides, load
    from agents.verify import verify

    scenario = apply_overrides(load(burst / "s.toml"), {"duration": 6.0})
    run = tmp_path / "run"
    launch(scenario, run, load_design(ring_design, scenario).document, lambda _m: None, {"duration": 6.0},
           LaunchOptions(rerun="off"))
    assert (run / "burst.csv").exists()  # the trace travels with the run
    report = verify(run)
    beyond = report["beyond_margin"]
    margin = report["exact_margin"]
    # independent count: the ticks whose target delay exceeds the margin, from the trace itself
    import numpy as np

    t = np.arange(6 * 200 + 1) / 200
    tau = np.interp(t, [0, 1.0, 1.32, 1.82, 2.14, 60], [0.14, 0.14, 0.30, 0.30, 0.14, 0.14])
    assert beyond["ticks"] == int(np.sum(tau > margin)) and beyond["max_target"] == pytest.approx(0.30)
    assert beyond["first_t"] == pytest.approx(t[tau > margin][0]) and beyond["last_t"] == pytest.approx(t[tau > margin][-1])
    assert report["checks"]["causality"] and report["checks"]["control_law"] and report["verified"]
    report_line(f"delay burst to 0.30 s: {beyond['ticks']} ticks beyond the exact margin {margin:.4f} s "
                f"({beyond['first_t']:.3f}-{beyond['last_t']:.3f} s), fidelity {report['fidelity_deviation']:.4f}, "
                f"converged {report['converged']}")


def test_a_killed_agent_restarted_mid_run_rejoins_and_the_replay_marks_the_gap(tmp_path, ring_design):
    run = tmp_path / "run"
    # 14 s: the restarted process takes its start-up again (imports, clock, t0: 5-6 s measured on a
    # loaded 2-core machine) before it rejoins, and the neighbours must use it for a while after
    duration = 14
    proc = _launch_process(run, ring_design, "--duration", str(duration), "--restart-dead")
    _wait_until_ticking(run, 2.5)
    victim = pids_with_args("agents.agent", str(run), "--id 2 ")
    assert len(victim) == 1
    os.kill(victim[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    report = json.loads((run / "report.json").read_text())
    restarts = report["launch"]["restarts"]
    assert [r["agent"] for r in restarts] == [2] and restarts[0]["exit_code"] == -signal.SIGKILL
    assert (run / "agent-2.r1.mcap").exists() and (run / "agent-2.r1.json").exists()
    (gap,) = report["gaps"]
    assert gap["agent"] == 2 and gap["ticks_missing"] > 0 and gap["to_t"] > gap["from_t"]
    loss = report["losses"]["2"]
    expected = duration * 200 + 1
    assert loss["ticks_logged"] + gap["ticks_missing"] == expected  # every tick is logged or in the gap
    assert loss["segments"] == 2 and set(report["losses"]) == {"2"}
    # across the gap, where the plant check cannot integrate: the new process starts from the last
    # state the killed one recorded (its file recovered to the last chunk), bit for bit, later on
    before, after = read_run(run / "agent-2.mcap"), read_run(run / "agent-2.r1.mcap")
    np.testing.assert_array_equal(after.x[2][0], before.x[2][-1])
    assert after.tick[2][0] > before.tick[2][-1] + 1 and after.t[2][0] > before.t[2][-1]
    assert after.tick[2][0] - before.tick[2][-1] - 1 == gap["ticks_missing"]
    # its neighbours held it (stale) during the gap, then used its new samples again
    for i in (1, 3):
        rec = read_run(run / f"agent-{i}.mcap")
        after = [u for t, used in zip(rec.t[i], rec.used[i]) if t > gap["to_t"] + 0.5 for u in used
                 if u["sender"] == 2]
        assert after and all(not u["stale"] for u in after) and max(u["seq"] for u in after) > gap["to_t"] * 200
    checks = report["checks"]
    assert checks["control_law"] and checks["plant"] and checks["causality"] and checks["integrity"]
    assert not checks["complete"] and not report["verified"]
    report_line(f"kill -9 + restart of agent 2: gap {gap['from_t']:.2f}-{gap['to_t']:.2f} s "
                f"({gap['ticks_missing']} ticks), rejoined; converged {report['converged']}")


def test_a_full_disk_stops_recording_with_a_clear_error_and_keeps_the_files_readable(tmp_path, ring_design):
    import subprocess

    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(disk)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        run = disk / "run"
        proc = _launch_process(run, ring_design, "--duration", "10")
        out, err = proc.communicate(timeout=180)
        assert proc.returncode != 0
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        assert len(lines) == 1 and "No space left on device" in lines[0] and "Traceback" not in err, err
        assert "cannot write " + str(run) in lines[0]  # it names the file
        ticks = []
        for i in range(5):
            log = (run / f"agent-{i}.log").read_text() if (run / f"agent-{i}.log").exists() else ""
            assert "Traceback" not in log, log
            if (run / f"agent-{i}.mcap").exists():
                rec = read_run(run / f"agent-{i}.mcap")  # readable, whatever point the disk filled at
                ticks.append(len(rec.t.get(i, [])))
        assert ticks and max(ticks) > 0 and all(t < 10 * 200 + 1 for t in ticks)
        # (the agents' own one-line messages went to their logs on the same full disk)
        report_line(f"full disk (600 KiB): launch stopped with one line ({lines[0][:60]}...), MCAPs readable with "
                    f"{ticks} ticks")
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_a_delay_off_by_one_tick_is_caught_against_the_sampled_data_model(tmp_path, ring_design):
    """Every agent's delay lines hold tau + T: a systematic error of one tick. It stays within 2 % of
    the spread from the continuous loop and from the sampled-data model alike (what a 2 % tolerance
    lets through); the round-off comparison with the sampled-data model catches it."""
    report = _live(tmp_path, ring_design, delay_offset={i: 1 / 200 for i in range(5)})
    assert report["continuous_deviation"] < 0.02  # 2 % of the continuous loop would let it through
    assert report["late_samples"] == 0 and report["lost_samples"] == 0  # judged: every sample in time
    assert report["checks"]["sampled_data"] is False and report["sampled_data_deviation"] > 1e-6
    assert report["fidelity_deviation"] < 0.02  # what 2 % lets through, against either reference
    assert not report["verified"]
    report_line(f"delay off by one tick: {report['continuous_deviation']:.4f} from the continuous loop "
                f"(2 % passes), fidelity {report['fidelity_deviation']:.4f} against the sampled-data model "
                f"(tolerance 0.02), state deviation {report['sampled_data_deviation']:.2e} (tolerance 1e-9)")


def test_a_slow_agent_changes_the_trajectory_on_the_wall_clock_and_not_on_the_deadline_clock(tmp_path, ring_design):
    """Agent 2 sleeps 20 ms in every 50th tick. On the deadline clock its late ticks change nothing:
    the run is still its exact sampled-data model. On the wall clock its plant runs over the real
    elapsed time and its samples carry their wake times: the trajectory moves, and the run still
    re-executes exactly from what it logged."""
    stall = {2: "0.02:50"}
    deadline = _live(tmp_path / "deadline", ring_design, stall=stall)
    assert deadline["run_clock"] == "deadline" and deadline["late_ticks"] >= 5  # the stalls were late ticks
    assert deadline["checks"]["sampled_data"] is True and deadline["sampled_data_deviation"] == 0.0
    wall_text = CONFIG.read_text().replace("[run]", '[run]\nclock = "wall"')
    wall = _live(tmp_path / "wall", ring_design, wall_text, stall=stall)
    assert wall["run_clock"] == "wall" and wall["late_ticks"] >= 5
    assert wall["checks"]["sampled_data"] is None  # a wall clock is not the sampled-data model
    assert wall["fidelity_deviation"] > 1e-6  # the stalls moved the trajectory
    assert wall["max_abs_du"] == 0.0 and wall["max_rel_dx"] <= 1e-9  # still re-executed exactly
    assert all(wall["checks"][k] for k in ("control_law", "plant", "causality", "integrity", "complete"))
    rec = read_run(wall["rundir"] / "agent-2.mcap")
    steps = np.diff(rec.t[2])
    assert steps.max() > 0.02 > 0.005 + 1e-3  # a stalled tick: the step it held its input over
    report_line(f"slow agent (20 ms every 50 ticks): deadline clock {deadline['late_ticks']} late ticks, model deviation "
                f"0; wall clock {wall['late_ticks']} late ticks, fidelity {wall['fidelity_deviation']:.2e}, "
                f"longest step {1e3 * steps.max():.1f} ms")
