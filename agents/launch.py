"""``zennet launch``: start the agent processes of a scenario, barrier, t0, wait, verify.

The launcher writes the run directory (scenario.toml, design.json), starts one ``agents.agent``
process per agent (never forked after Zenoh is open: plain subprocesses), joins the mesh itself,
waits until every agent's liveliness token is visible (cold starts of many processes on two cores
take seconds), then publishes t0 a little in the future and waits for the agents to finish.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from agents.scenario import Scenario
from zennet import keys
from zennet.session import free_port, install_signal_handlers, open_session

START_MARGIN = 0.5  # seconds between the barrier and t0


def load_run_scenario(rundir: Path) -> Scenario:
    """The run's scenario: scenario.toml with the launch's command-line overrides applied."""
    from agents.scenario import apply_overrides, load

    path = rundir / "overrides.json"
    overrides = json.loads(path.read_text()) if path.exists() else {}
    return apply_overrides(load(rundir / "scenario.toml"), overrides)


def launch(scenario: Scenario, rundir: Path, design_doc: dict, say, overrides: dict | None = None,
           barrier_timeout: float = 60.0) -> dict:
    install_signal_handlers()
    rundir.mkdir(parents=True, exist_ok=True)
    (rundir / "scenario.toml").write_text(scenario.source)
    (rundir / "overrides.json").write_text(json.dumps(overrides or {}) + "\n")
    (rundir / "design.json").write_text(json.dumps(design_doc, indent=2) + "\n")
    run_id = rundir.name.replace(".", "_")
    n = scenario.graph.n
    seed_port = free_port()
    procs: dict[int, subprocess.Popen] = {}
    info = {"run_id": run_id, "agents": n, "exit_codes": {}}
    with open_session(scenario.network.session_config(seed_port, seed_port)) as session:
        try:
            for i in range(n):
                procs[i] = subprocess.Popen(
                    [sys.executable, "-m", "agents.agent", "--rundir", str(rundir), "--id", str(i),
                     "--port", str(free_port()), "--seed-port", str(seed_port), "--run-id", run_id],
                    stdout=subprocess.DEVNULL, stderr=open(rundir / f"agent-{i}.log", "w"))
            start = time.monotonic()
            alive: set[int] = set()
            while len(alive) < n:
                if time.monotonic() - start > barrier_timeout:
                    raise TimeoutError(f"only {len(alive)}/{n} agents came alive within {barrier_timeout} s "
                                       f"(see {rundir}/agent-*.log)")
                for reply in session.liveliness().get(keys.all_alive(run_id), timeout=0.5):
                    if reply.ok is not None:
                        alive.add(int(str(reply.ok.key_expr).rsplit("/", 1)[-1]))
                dead = [i for i, p in procs.items() if p.poll() is not None]
                if dead:
                    raise RuntimeError(f"agent(s) {dead} exited during start-up (see {rundir}/agent-*.log)")
                say(f"  agents alive: {len(alive)}/{n}")
            info["barrier_seconds"] = time.monotonic() - start
            t0 = time.monotonic() + START_MARGIN
            info["t0_monotonic"] = t0
            payload = json.dumps({"t0": t0}).encode()
            for _ in range(5):  # repeated: a subscriber that matched late still gets it
                session.put(keys.start(run_id), payload)
                time.sleep(0.05)
            say(f"all {n} agents alive after {info['barrier_seconds']:.1f} s; t0 in {START_MARGIN} s")
            end = t0 + scenario.run.duration
            while any(p.poll() is None for p in procs.values()):
                remaining = end - time.monotonic()
                say(f"  run time {max(0.0, min(scenario.run.duration, time.monotonic() - t0)):.1f}"
                    f"/{scenario.run.duration:g} s")
                if remaining < -30.0:
                    raise TimeoutError("agents did not finish 30 s after the run's end")
                time.sleep(0.5)
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.terminate()
            for i, p in procs.items():
                try:
                    info["exit_codes"][i] = p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    info["exit_codes"][i] = p.wait()
    return info
