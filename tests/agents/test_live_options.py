"""Scenario options in one short live run each, verified: linear interpolation, the drop policy,
per-link and time-varying delays, --agents and --rate, explicit initial states."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from agents.cli import main
from agents.recording import read_run
from agents.verify import _interpolation_holds
from tests.agents.test_faults import _live
from tests.agents.test_launch import CONFIG, _launch_process, _wait_until_ticking
from tests.processes import pids_with_args

pytestmark = pytest.mark.slow
BASE = CONFIG.read_text()


def edit(**delay) -> str:
    """The ring scenario with these [delay] keys added or replaced."""
    lines = [line for line in BASE.splitlines() if line.split("=")[0].strip() not in delay]
    at = lines.index(next(line for line in lines if line.startswith("[delay]"))) + 1
    return "\n".join(lines[:at] + [f"{k} = {json.dumps(v)}" for k, v in delay.items()] + lines[at:]) + "\n"


def verified(report: dict) -> None:
    failed = {k: v for k, v in report["checks"].items() if v is False}
    assert report["verified"] and not failed, (failed, report.get("losses"))


def test_linear_interpolation_verifies_with_non_empty_checks(tmp_path, ring_design):
    # 0.1425 s is 28.5 ticks at 200 Hz: every read falls half-way between two samples (at 0.14 s,
    # a whole number of ticks, linear reads coincide with held ones)
    text = edit(interpolation="linear").replace("tau = 0.14\n", "tau = 0.1425\n")
    report = _live(tmp_path, ring_design, text, duration=3.0)
    verified(report)
    assert report["delay_error_ms"]["max"] < 1e-6  # interpolated: the target delay, exactly
    rec = read_run(report["rundir"] / "agent-1.mcap")
    sender = read_run(report["rundir"] / "agent-2.mcap")
    logs = {"t": sender.t[2], "x": sender.x[2], "row": {int(k): r for r, k in enumerate(sender.tick[2])}}
    c = np.eye(4)
    reads = [(t, u) for t, used in zip(rec.t[1], rec.used[1]) for u in used if u["sender"] == 2 and "later_seq" in u]
    assert len(reads) > 300  # most reads interpolate: causality and integrity judge them
    for t, u in reads[::50]:  # the value is the line between the two logged outputs at t - target
        a, b = c @ logs["x"][logs["row"][u["seq"]]], c @ logs["x"][logs["row"][u["later_seq"]]]
        w = (t - u["target"] - u["sample_time"]) / (u["later_time"] - u["sample_time"])
        np.testing.assert_allclose(u["value"], a + w * (b - a), rtol=1e-12, atol=1e-12)
        assert u["sample_time"] <= t - u["target"] + 1e-9 <= u["later_time"] + 2e-9
    t, u = reads[100]  # and verification's check is able to fail
    theta = float(t) - u["target"]
    assert _interpolation_holds(c, logs, logs["row"][u["seq"]], u, theta)
    assert not _interpolation_holds(c, logs, logs["row"][u["seq"]], {**u, "value": [v + 1e-6 for v in u["value"]]},
                                    theta)
    assert not _interpolation_holds(c, logs, logs["row"][u["seq"]], u, theta + 0.005)  # a tick off


def test_the_drop_policy_leaves_a_dead_neighbour_out_and_the_law_still_re_executes(tmp_path, ring_design):
    cfg = tmp_path / "drop.toml"
    cfg.write_text(edit(stale_policy="drop"))
    run = tmp_path / "run"
    proc = _launch_process(run, ring_design, "--duration", "5", config=cfg)
    _wait_until_ticking(run, 1.5)
    (victim,) = pids_with_args("agents.agent", str(run), "--id 2 ")
    os.kill(victim, signal.SIGKILL)
    proc.communicate(timeout=120)
    report = json.loads((run / "report.json").read_text())
    checks = report["checks"]
    assert checks["control_law"] and checks["plant"] and checks["causality"] and checks["integrity"]
    rec = read_run(run / "agent-1.mcap")
    last = rec.used[1][-1]
    assert 2 not in {u["sender"] for u in last if u["for"] != "own"} or all(
        u["value"] is None for u in last if u["sender"] == 2)  # the dead link's term is left out


@pytest.mark.parametrize("delay", [
    {"per_link": True},
    {"kind": "uniform", "low": 0.05, "high": 0.15, "hold": 0.05, "seed": 4},
    {"kind": "sinusoid", "mean": 0.1, "amplitude": 0.05, "omega": 1.0},
    {"kind": "uniform", "low": 0.05, "high": 0.15, "hold": 0.05, "seed": 4, "per_link": True},
    {"kind": "sinusoid", "mean": 0.1, "amplitude": 0.05, "omega": 1.0, "interpolation": "linear"},
], ids=["per_link", "uniform", "sinusoid", "uniform_per_link", "sinusoid_linear"])
def test_delay_kinds_run_live_and_verify(tmp_path, ring_design, delay):
    text = edit(**delay)
    if "kind" in delay:
        text = text.replace("tau = 0.14\n", "")
    report = _live(tmp_path, ring_design, text, duration=3.0)
    verified(report)
    # hold: the latest sample at or before t - tau, so the delay error is under one period (5 ms)
    # when tau(t) is not a whole number of ticks; linear: the target delay exactly
    limit = 1e-6 if delay.get("interpolation") == "linear" or "kind" not in delay else 5.0
    assert report["delay_error_ms"]["max"] < limit
    if "kind" in delay and limit > 1:
        assert report["delay_error_ms"]["max"] > 1.0  # the schedule did vary between ticks


def test_agents_and_rate_flags_run_live_and_verify(tmp_path):
    run = tmp_path / "run"
    assert main(["launch", str(CONFIG), "-o", str(run), "--agents", "6", "--rate", "100", "--duration", "3",
                 "--rerun", "off", "-q"]) == 0
    report = json.loads((run / "report.json").read_text())
    verified(report)
    assert sorted(p.name for p in run.glob("agent-*.mcap")) == [f"agent-{i}.mcap" for i in range(6)]
    rec = read_run(run / "agent-5.mcap")
    np.testing.assert_allclose(np.diff(rec.t[5]), 0.01, atol=1e-12)  # 100 Hz ticks
    assert len(rec.t[5]) == 301


def test_explicit_initial_states_are_the_first_logged_states(tmp_path, ring_design):
    rows = [[4.0, 0.0, 0.0, 0.0], [1.0, 3.0, 0.0, 0.0], [-3.0, 2.0, 0.5, 0.0], [-3.0, -2.0, 0.0, -0.5],
            [1.0, -3.0, 0.0, 0.0]]
    text = BASE.replace('initial = "random"', f"initial = {json.dumps(rows)}")
    report = _live(tmp_path, ring_design, text, duration=3.0)
    verified(report)
    for i, row in enumerate(rows):
        np.testing.assert_array_equal(read_run(report["rundir"] / f"agent-{i}.mcap").x[i][0], row)
