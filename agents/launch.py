"""``zennet launch``: start the agent processes of a scenario, barrier, t0, wait, verify.

The launcher writes the run directory (scenario.toml, overrides.json, design.json), starts one
``agents.agent`` process per local agent, the recorder (``agents.recorder``: wire.mcap) and,
unless ``--rerun off``, the viewer (``agents.viewer``: the live Rerun view) as plain subprocesses,
never forked after Zenoh is open; joins the mesh itself, waits until every agent's liveliness
token (and the recorder's and viewer's) is visible (cold starts of many processes on two cores
take seconds), then publishes t0 a little in the future and waits for the agents to finish,
showing progress (alive, run time, late ticks). An agent that dies mid-run is noted (exit code, run time) and the others go on.
Ctrl-C or SIGTERM stops every process cleanly; their files stay readable.

Across machines (``--only-agents``): every launcher starts its own agents and waits for all N;
the primary one (the one that runs the recorder) publishes t0, the others (``join``) wait for it.
At the end the primary collects the other launchers' agent files into its run directory
(:mod:`agents.collect`), so that the whole run verifies there.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from agents import rerun_view
from agents.memory import AllocatorError, allocator_env
from agents.scenario import Scenario
from designer.errors import ZennetError
from zennet import keys
from zennet.clock import RunClock, serve_clock
from zennet.session import free_port, install_signal_handlers, open_session

START_MARGIN = 0.5  # seconds between the barrier and t0
STOP_GRACE = 5.0  # seconds an agent has to exit after SIGTERM


class LaunchError(ZennetError, RuntimeError):
    """The run could not start or finish (names the log to read)."""

    label = "launch failed"
    exit_code = 1


def start_payload(t0: float) -> bytes:
    """The start message: t0 on the launcher's monotonic clock."""
    return json.dumps({"t0": t0}).encode()


def read_start(data: bytes) -> float | None:
    """t0 from a start message (None for anything else)."""
    try:
        return float(json.loads(data)["t0"])
    except (ValueError, KeyError, TypeError):
        return None


class StartSignal:
    """The launcher's side of a run as its other processes see it: t0 (from the start message or,
    for a late or restarted process, the launcher's queryable) and the launcher's liveliness (a
    killed launcher: stop cleanly rather than run on unwatched)."""

    def __init__(self) -> None:
        self.t0: float | None = None
        self.started = threading.Event()
        self.launcher_gone = threading.Event()

    def _on_start(self, sample) -> None:
        t0 = read_start(sample.payload.to_bytes())
        if t0 is not None and not self.started.is_set():
            self.t0 = t0
            self.started.set()

    def _on_launcher(self, sample) -> None:
        import zenoh

        if sample.kind == zenoh.SampleKind.DELETE:
            self.launcher_gone.set()

    def declare(self, session, run_id: str) -> list:
        """The subscribers (undeclare them when done)."""
        return [session.declare_subscriber(keys.start(run_id), self._on_start),
                session.liveliness().declare_subscriber(keys.launcher_alive(run_id), self._on_launcher)]

    def wait(self, session, run_id: str, timeout: float) -> bool:
        """Until t0 is known (asking the launcher's queryable every half second), or ``timeout``."""
        give_up = time.monotonic() + timeout
        while not self.started.wait(0.5):
            for reply in session.get(keys.start(run_id), timeout=0.5):
                if reply.ok is not None:
                    self._on_start(reply.ok)
            if time.monotonic() > give_up:
                return self.started.is_set()
        return True


def load_run_scenario(rundir: Path) -> Scenario:
    """The run's scenario: scenario.toml with the launch's command-line overrides applied."""
    from agents.scenario import apply_overrides, load

    path = rundir / "overrides.json"
    overrides = json.loads(path.read_text()) if path.exists() else {}
    return apply_overrides(load(rundir / "scenario.toml"), overrides)


@dataclass(frozen=True)
class LaunchOptions:
    rerun: str = "save"  # the viewer's Rerun sink: off (no viewer) | save | spawn | connect=URL
    only_agents: tuple[int, ...] | None = None  # None: all agents on this machine
    join: bool = False  # another launcher publishes t0 (and runs the recorder)
    run_id: str | None = None  # required across machines: the same on every launcher
    barrier_timeout: float = 60.0
    recorder: bool = True
    env: dict = field(default_factory=dict)
    clock_skew: dict = field(default_factory=dict)  # fault injection: {agent: seconds its clock runs ahead}
    stall: dict = field(default_factory=dict)  # fault injection: {agent: "SECONDS:EVERY"}, a slow agent
    delay_offset: dict = field(default_factory=dict)  # fault injection: {agent: seconds added to its targets}
    restart: bool = False  # restart an agent that dies mid-run (it rejoins; the replay marks the gap)


def _start_agent(rundir: Path, i: int, segment: int, seed_port: int, run_id: str,
                 opts: LaunchOptions) -> subprocess.Popen:
    from agents.recording import segment_name

    faults = ["--stall", opts.stall[i]] if i in opts.stall else []
    faults += ["--delay-offset", repr(float(opts.delay_offset[i]))] if i in opts.delay_offset else []
    return _spawn(["agents.agent", "--rundir", str(rundir), "--id", str(i),
                   "--seed-port", str(seed_port), "--run-id", run_id, "--segment", str(segment),
                   "--clock-skew", repr(float(opts.clock_skew.get(i, 0.0))), *faults],
                  rundir / segment_name(i, segment, "log"), opts.env)


def _spawn(args: list[str], log: Path, env: dict) -> subprocess.Popen:
    import os

    return subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.DEVNULL, stderr=open(log, "w"),
                            env={**os.environ, **env} if env else None)


def _prepare(scenario: Scenario, rundir: Path, design_doc: dict, overrides: dict | None) -> None:
    """The run directory: scenario.toml (with its data files), overrides.json, design.json."""
    from agents.files import write_json, write_text

    rundir.mkdir(parents=True, exist_ok=True)
    write_text(rundir / "scenario.toml", scenario.source)
    scenario.copy_data_files(rundir)  # a delay trace, a Zenoh config: the agents read them there
    write_json(rundir / "overrides.json", overrides or {})
    write_json(rundir / "design.json", design_doc)


def _publish_t0(session, run_id: str, subs: list) -> float:
    """t0 a little in the future, sent (and served to late joiners and restarted agents)."""
    t0 = time.monotonic() + START_MARGIN
    payload = start_payload(t0)
    subs.append(session.declare_queryable(keys.start(run_id), lambda q: q.reply(keys.start(run_id), payload)))
    for _ in range(5):  # repeated: a subscriber that matched late still gets it
        session.put(keys.start(run_id), payload)
        time.sleep(0.05)
    return t0


def _late_counter(late: dict[int, int]):
    """The telemetry subscriber's callback: each agent's late ticks, for the progress line."""
    def on_telemetry(sample) -> None:
        try:
            doc = json.loads(sample.payload.to_bytes())
            late[int(doc["agent"])] = int(doc["late_ticks"])
        except (ValueError, KeyError, TypeError):
            pass
    return on_telemetry


def launch(scenario: Scenario, rundir: Path, design_doc: dict, say, overrides: dict | None = None,
           options: LaunchOptions | None = None) -> dict:
    opts = options or LaunchOptions()
    try:  # the agents and the recorder run for the whole run: on jemalloc where the system has it
        alloc_env, alloc = allocator_env()
    except AllocatorError as exc:
        raise LaunchError(str(exc)) from None
    opts = replace(opts, env={**alloc_env, **opts.env})
    install_signal_handlers()
    _prepare(scenario, rundir, design_doc, overrides)
    run_id = opts.run_id or rundir.name.replace(".", "_")
    n = scenario.graph.n
    local = list(range(n)) if opts.only_agents is None else list(opts.only_agents)
    seed_port = free_port()
    procs: dict[int, subprocess.Popen] = {}
    info: dict = {"run_id": run_id, "agents": n, "local_agents": local, "exit_codes": {}, "died": {},
                  "interrupted": False, "allocator": alloc}
    late: dict[int, int] = {}
    server = token = None
    listeners: dict[str, subprocess.Popen] = {}  # the recorder, and the viewer unless --rerun off
    with open_session(scenario.network.session_config(seed_port, seed_port)) as session:
        subs = [session.declare_subscriber(keys.all_telemetry(run_id), _late_counter(late))]
        if not opts.join:  # the run's reference clock (t0 is on it); agents estimate their offsets from it
            subs.append(serve_clock(session, run_id, RunClock(t0=0.0)))
        try:
            def start_agent(i: int, segment: int = 0) -> subprocess.Popen:
                return _start_agent(rundir, i, segment, seed_port, run_id, opts)

            for i in local:
                procs[i] = start_agent(i)
            if opts.recorder and not opts.join:
                listeners = _start_listeners(rundir, seed_port, run_id, opts)
            info["barrier_seconds"] = _barrier(session, run_id, n, procs, listeners, rundir, opts, say)
            if opts.join:
                from agents.collect import FileServer

                server = FileServer(session, run_id, rundir, local)
                say(f"all {n} agents alive after {info['barrier_seconds']:.1f} s; waiting for t0 from the primary launcher")
                start_signal = StartSignal()  # a joining launcher learns t0 like its agents do
                subs.extend(start_signal.declare(session, run_id))
                if not start_signal.wait(session, run_id, opts.barrier_timeout):
                    raise LaunchError(f"no t0 from the primary launcher within {opts.barrier_timeout} s")
                t0 = start_signal.t0
            else:
                token = session.liveliness().declare_token(keys.launcher_alive(run_id))
                t0 = _publish_t0(session, run_id, subs)
                say(f"all {n} agents alive after {info['barrier_seconds']:.1f} s; t0 in {START_MARGIN} s")
            info["t0_monotonic"] = t0
            _wait(procs, t0, scenario.run.duration, late, info, say, start_agent if opts.restart else None)
            _gather(session, run_id, rundir, server, local, n, info, say)
        except SystemExit:
            info["interrupted"] = True
            say("interrupted: stopping every process (their files are kept)")
        finally:
            _stop(procs.values(), info, procs)
            if listeners:
                _stop(listeners.values(), {"exit_codes": {}}, listeners)
                for name, p in listeners.items():
                    info[f"{name}_exit_code"] = p.returncode
            for sub in subs:
                sub.undeclare()
            if server is not None:
                server.close()
            if token is not None:
                token.undeclare()
    return info


def _gather(session, run_id: str, rundir: Path, server, local: list[int], n: int, info: dict, say) -> None:
    """After the run: a joining launcher serves its agents' files; the primary of a split run collects them."""
    if server is not None:
        info["collected_by_primary"] = _serve_until_collected(session, run_id, server, say)
    elif len(local) < n:  # a split run: the joining launchers' agents' files, into this run directory
        from agents.collect import collect

        info["collected"] = collect(session, run_id, rundir, set(range(n)) - set(local), say)


def _serve_until_collected(session, run_id: str, server, say) -> bool:
    """A joining launcher, its agents ended: serve their files until the primary launcher has taken
    them and is gone (it ends after collecting), or ``SERVE_TIMEOUT_S``. True if they were taken."""
    from agents.collect import SERVE_TIMEOUT_S

    server.ready()
    give_up = time.monotonic() + SERVE_TIMEOUT_S
    while time.monotonic() < give_up:
        primary_alive = any(r.ok is not None for r in
                            session.liveliness().get(keys.launcher_alive(run_id), timeout=0.5))
        if not primary_alive:
            return server.served.is_set()
        say("  serving this host's agent files until the primary launcher has collected them")
        time.sleep(0.5)
    return server.served.is_set()


def _start_listeners(rundir: Path, seed_port: int, run_id: str, opts: LaunchOptions) -> dict[str, subprocess.Popen]:
    """The recorder (wire.mcap) and, unless ``--rerun off``, the viewer (the live Rerun view, on
    :func:`rerun_view.sdk_env`), by name."""
    common = ["--rundir", str(rundir), "--seed-port", str(seed_port), "--run-id", run_id]
    out = {"recorder": _spawn(["agents.recorder", *common], rundir / "recorder.log",
                              opts.env)}
    if rerun_view.parse_mode(opts.rerun).kind != "off":
        out["viewer"] = _spawn(["agents.viewer", *common, "--rerun", opts.rerun],
                               rundir / "viewer.log", {**rerun_view.sdk_env(), **opts.env})
    return out


_LISTENER_KEYS = {"recorder": keys.recorder_alive, "viewer": keys.viewer_alive}


def _barrier(session, run_id: str, n: int, procs: dict, listeners: dict, rundir: Path, opts: LaunchOptions,
             say) -> float:
    """Until every local agent and every listener (recorder, viewer) has its liveliness token."""
    start = time.monotonic()
    alive: set[int] = set()
    waiting = set(listeners)
    while len(alive) < n or waiting:
        if time.monotonic() - start > opts.barrier_timeout:
            missing = [f"{n - len(alive)} of {n} agents"] * (len(alive) < n) + [f"the {w}" for w in sorted(waiting)]
            raise LaunchError(f"{' and '.join(missing)} did not come alive within {opts.barrier_timeout} s "
                              f"(see {rundir}/*.log)")
        for reply in session.liveliness().get(keys.all_alive(run_id), timeout=0.5):
            if reply.ok is not None:
                alive.add(int(str(reply.ok.key_expr).rsplit("/", 1)[-1]))
        for name in sorted(waiting):
            if any(r.ok is not None for r in session.liveliness().get(_LISTENER_KEYS[name](run_id), timeout=0.5)):
                waiting.discard(name)
        dead = [i for i, p in procs.items() if p.poll() is not None]
        if dead:
            raise LaunchError(f"agent(s) {dead} exited during start-up (see {rundir}/agent-*.log)")
        for name, p in listeners.items():
            if p.poll() is not None:
                raise LaunchError(f"the {name} exited during start-up (see {rundir}/{name}.log)")
        say(f"  agents alive: {len(alive)}/{n}" + "".join(f", waiting for the {w}" for w in sorted(waiting)))
    return time.monotonic() - start


def _wait(procs: dict, t0: float, duration: float, late: dict, info: dict, say, restart=None) -> None:
    """Until every local agent has exited; deaths mid-run are noted (and with ``restart`` the agent
    is started again to rejoin), the others go on."""
    end = t0 + duration
    segments = {i: 0 for i in procs}
    info.setdefault("restarts", [])
    while any(p.poll() is None for p in procs.values()):
        now = time.monotonic()
        for i, p in list(procs.items()):
            code = p.poll()
            if code is not None and i not in info["died"] and code != 0:
                info["died"][i] = {"exit_code": code, "run_time": now - t0}
                say(f"agent {i} died (exit code {code}) at run time {now - t0:.2f} s; the others go on")
                if restart is not None and now < end - 1.0:
                    segments[i] += 1
                    procs[i] = restart(i, segments[i])
                    info["restarts"].append({"agent": i, "segment": segments[i], "run_time": now - t0,
                                             "exit_code": code})
                    del info["died"][i]
                    say(f"agent {i} restarted (segment {segments[i]})")
        alive = sum(p.poll() is None for p in procs.values())
        say(f"  run time {max(0.0, min(duration, now - t0)):.1f}/{duration:g} s, agents running {alive}/{len(procs)}, "
            f"late ticks {sum(late.values())}")
        if now > end + 30.0:
            raise LaunchError("agents did not finish 30 s after the run's end")
        time.sleep(0.25)
    for i, p in procs.items():
        if p.returncode not in (0, None) and i not in info["died"]:
            info["died"][i] = {"exit_code": p.returncode, "run_time": None}


def _stop(procs, info: dict, named: dict) -> None:
    """SIGTERM what still runs, SIGKILL after ``STOP_GRACE``; exit codes into info."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for key, p in named.items():
        try:
            info["exit_codes"][key] = p.wait(timeout=STOP_GRACE)
        except subprocess.TimeoutExpired:
            p.kill()
            info["exit_codes"][key] = p.wait()

