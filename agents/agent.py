"""One agent process of a live run: plant + delayed control law + soft real-time loop + MCAP.

    python -m agents.agent --rundir RUN --id I [--port P] --seed-port S --run-id R

Reads RUN/scenario.toml and RUN/design.json, joins the run's Zenoh mesh, announces itself
(liveliness) once it has estimated its clock's offset from the launcher's reference clock, waits
for the launcher's start time t0 and then ticks at t_k = t0 + k T (absolute deadlines, no busy
wait). Each tick (:meth:`Agent.advance`, :meth:`Agent.control`) it publishes its output
y_k = C x_k, reads the neighbours' delayed outputs through delay lines and its own from its own
history, and computes u_k with the law's one step (:meth:`designer.laws.LinearDelayLaw.input`):
    u_k = -F0 x_k + F1' y_i(t_k - tau_ii) - G' z_k + v_i,  z_k = sum_j (y_i(t_k - tau_ij) - y_j(t_k - tau_ij))
((3.58), (4.5), (5.9) on outputs: F1 = F1' C, G = G' C). The plant is integrated exactly (zero-order
hold of the last input) from one tick to the next. ``[run] clock`` says which time a tick has:
``deadline`` (the default) its deadline, whatever the load, so a late tick changes nothing in the
dynamics and the run is the sampled-data model; ``wall`` the time the agent woke, so the last input
holds over a late tick's real elapsed time and its sample is stamped then. Late ticks are counted
either way.

A restarted agent (``--segment S``) rejoins a running run: t0 from the launcher's queryable, its
plant from its last recorded state, at the next tick ahead; its neighbours resume using it as soon
as its samples arrive. If the launcher's liveliness token disappears (killed launcher) the agent
stops within a tick and finishes its files. Every tick goes to RUN/agent-<i>.mcap with the samples
used (sender, seq, sample time, age, target, value) and the tick timing. With ``[run]
phase_stagger`` the agent's ticks are shifted by stagger * i / N of a period. About every 20 ms it
also publishes a small telemetry message (position, input, delay ages) for the live Rerun view
(agents.viewer), which no control law reads. Its report (RUN/agent-<i>.json) holds the counters
per link, the CPU seconds and its own memory every 5 s (:mod:`agents.memory`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Callable

import numpy as np
import zenoh

from agents.designs import load_design
from agents.launch import StartSignal, load_run_scenario
from agents.memory import MemoryMonitor
from agents.recording import AGENT_HOLD_BYTES, McapRecorder, segment_name, tick_doc, tick_topic
from agents.simulate import link_delays
from designer import graphs
from designer.discretize import ZohPlant
from designer.laws import LinearDelayLaw
from zennet import codec, jsonbytes, keys
from zennet.clock import RunClock, measure_offset, offset_with_retry
from zennet.delay_line import TIME_EPS, DelayLine, Used
from zennet.receiver import Receiver
from zennet.session import (StopRequest, add_port_arguments, declare_reliable_publisher, install_signal_handlers,
                            open_session, use_one_runtime_thread)


#: samples each neighbour's subscriber keeps until the tick takes them in (20 s at 200 Hz)
RING = 4096


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m agents.agent")
    p.add_argument("--rundir", required=True)
    p.add_argument("--id", type=int, required=True)
    add_port_arguments(p)
    p.add_argument("--run-id", required=True)
    p.add_argument("--start-timeout", type=float, default=60.0)
    p.add_argument("--segment", type=int, default=0,
                   help="restart count: a restarted agent rejoins the running run (files agent-<i>.r<S>.*)")
    p.add_argument("--clock-skew", type=float, default=0.0,
                   help="fault injection: this agent's local clock runs SKEW seconds ahead")
    p.add_argument("--stall", default=None, metavar="SECONDS:EVERY",
                   help="fault injection: sleep SECONDS inside every EVERY-th tick (a slow agent)")
    p.add_argument("--delay-offset", type=float, default=0.0, metavar="SECONDS",
                   help="fault injection: every delay line of this agent holds its target delay plus SECONDS")
    return p.parse_args(argv)


@dataclass
class Agent:
    """One agent's loop state and its tick, apart from the network and the files: what the tick
    reads (its delay lines, fed by the receiver) and what it computes (the sample it publishes,
    the input it applies, the samples it used)."""

    i: int
    run: str
    law: LinearDelayLaw  # on outputs (:meth:`LinearDelayLaw.on_outputs`)
    plant: ZohPlant
    c: np.ndarray
    x: np.ndarray
    lines: dict[int, DelayLine]  # neighbour j -> its delay line
    own_line: DelayLine  # the agent's own output history, read at each link's delay
    y_hist: dict[int, tuple[float, ...]]  # y_j(0): the history before t - tau reaches 0
    offset: np.ndarray
    u: np.ndarray = None
    t_prev: float | None = None
    missing: dict[int, int] = field(default_factory=dict)  # ticks whose z_i lacked neighbour j's term

    def __post_init__(self) -> None:
        self.u = np.zeros(self.offset.shape) if self.u is None else self.u
        self.missing = {j: 0 for j in self.lines}

    def advance(self, k: int, t: float, now: Callable[[], float]) -> codec.Sample:
        """Integrate the plant to t (zero-order hold of the last input) and sample y = C x."""
        if self.t_prev is not None:
            self.x = self.plant.step(self.x, self.u, t - self.t_prev)
        self.t_prev = t
        sample = codec.Sample(self.run, self.i, k, t, k, tuple((self.c @ self.x).tolist()), now())
        self.own_line.push(sample, t)
        return sample

    def sample_counts(self) -> tuple[int, int]:
        """(late, lost) samples so far over the agent's links, as its delay lines count them."""
        return (sum(line.counters["late"] for line in self.lines.values()),
                sum(line.counters["lost"] for line in self.lines.values()))

    def control(self, t: float) -> tuple[np.ndarray, list[float], list[tuple]]:
        """(u, z, the samples used as (sender, :class:`Used`, role)) at t from the delay lines.
        z is summed in Python floats, term by term as numpy would (the same doubles), and the own
        history is read once per distinct delay: the tick runs in a cold cache, where each numpy
        call on a 4-vector costs microseconds."""
        i, used, own = self.i, [], {}
        z = [0.0] * self.c.shape[0]
        for j, line in self.lines.items():
            uj = _or_history(line.value_at(t), t, self.y_hist[j])
            mine = own.get(uj.target)
            if mine is None:  # own output at the same delayed time as the neighbour's: z_i of (3.56)
                mine = own[uj.target] = _or_history(self.own_line.value_at(t, tau=uj.target, prune=False), t,
                                                    self.y_hist[i])
            if uj.value is not None and mine.value is not None:
                z = [acc + (m - v) for acc, m, v in zip(z, mine.value, uj.value)]
            else:  # no usable sample (a dropped stale link, nothing arrived): the term is left out
                self.missing[j] += 1
            for who, got in ((j, uj), (i, mine)):
                if got.value is not None:
                    used.append((who, got, j))
        own_d = None
        if self.law.uses_own:
            got = _or_history(self.own_line.value_at(t, prune=False), t, self.y_hist[i])
            if got.value is not None:
                used.append((i, got, "own"))
                own_d = np.asarray(got.value)
        self.u = self.law.input(self.x, np.array(z), own_d, self.offset)
        return self.u, z, used


@dataclass(frozen=True)
class _Shifted:
    """A delay schedule plus a constant: the fault of a link whose target delay is off."""

    base: Callable[[float], float]
    offset: float

    def __call__(self, t: float) -> float:
        return self.base(t) + self.offset


def build_agent(rundir: Path, i: int, run: str, delay_offset: float = 0.0):
    """(scenario, the Agent of agent i) from the run directory's scenario.toml and design.json."""
    scenario = load_run_scenario(rundir)
    design = load_design(rundir / "design.json", scenario)
    a, b, c = scenario.agent.A, scenario.agent.B, scenario.agent.C
    law = design.law().on_outputs(c)
    period = 1.0 / scenario.run.rate_hz
    neighbours = graphs.neighbours(scenario.graph.laplacian, i)
    delays = link_delays(scenario, design.design_tau)  # the reference simulator's realisation
    d = scenario.delay

    def line_for(j: int) -> DelayLine:
        delay = delays(i, j)
        if delay_offset:  # fault injection: a systematic error on every link's target delay
            delay = _Shifted(delay, delay_offset)
        return DelayLine(delay, interpolate=d.interpolation == "linear", stale_after=d.stale_after or 10 * period,
                         polled=True,
                         stale_policy=d.stale_policy, loss=d.loss if j != i else 0.0,
                         seed=scenario.run.seed * 7919 + i * 101 + j)

    x_init = scenario.run.initial_states(scenario.graph.n, a.shape[0], scenario.agent.positions)
    # the history x_j(theta) = x_j(0) for theta < 0 (the thesis's convention, and the simulator's):
    # every agent knows the initial states from the scenario, so no sample is needed for it
    y_hist = {j: tuple(float(v) for v in c @ x_init[j]) for j in [*neighbours, i]}
    agent = Agent(i, run, law, ZohPlant(a, b), c, x_init[i].copy(), {j: line_for(j) for j in neighbours},
                  line_for(i), y_hist, law.offset(i))
    return scenario, design, agent


def main(argv=None) -> int:
    args = parse_args(argv)
    install_signal_handlers()
    use_one_runtime_thread()
    rundir = Path(args.rundir)
    scenario, design, agent = build_agent(rundir, args.id, args.run_id, args.delay_offset)
    i, run = args.id, args.run_id
    clock_box: list[RunClock] = []
    receiver = Receiver(run, agent.lines, lambda: clock_box[0].now() if clock_box else None,
                        dim=agent.c.shape[0])
    stats = {"ticks": 0, "late_ticks": 0, "max_overrun_s": 0.0, "stopped": None, "run_clock": scenario.run.clock}
    memory = MemoryMonitor().start()  # own memory every 5 s, freed C heap returned (the soak's evidence)
    signal, stop, recorder, cpu0 = StartSignal(), None, None, None
    with open_session(scenario.network.session_config(args.port, args.seed_port)) as session:
        declared = _Declared(session, run, i, signal, receiver, list(agent.lines))
        try:
            clock = _join(session, args, signal, declared, stats)
            if clock is None:
                return 3
            if args.segment > 0:  # rejoin: the plant goes on from its last recorded state, at the next tick
                agent.x, k_first = _resume_point(rundir, i, agent.x, clock.now(), 1.0 / scenario.run.rate_hz,
                                                 scenario.run.phase(i, scenario.graph.n))
                stats["rejoined_at_tick"] = k_first
            else:
                k_first = 0
            # from here on SIGTERM/SIGINT end the loop between two ticks, never inside a write of the
            # MCAP (a SystemExit there finishes a file whose index misses a chunk)
            stop = StopRequest().install()
            recorder = McapRecorder(rundir / segment_name(i, args.segment, "mcap"), "live", run, [i],
                                    scenario.source, design.document,
                                    clock="run clock: seconds since t0 on CLOCK_MONOTONIC", hold_bytes=AGENT_HOLD_BYTES)
            _warm_up(agent, 1.0 / scenario.run.rate_hz, run)
            clock_box.append(clock)
            cpu0 = time.process_time()  # the run's CPU, from t0 on
            _loop(agent, scenario, clock, k_first, declared, receiver, recorder, signal, stop, stats,
                  _stall(args.stall))
        finally:
            stats["cpu_seconds"] = None if cpu0 is None else time.process_time() - cpu0
            code = _finish(rundir, args, agent, receiver, recorder, declared, memory, stats)
    if code:
        return code
    return 0 if stop is None or stop.exit_code is None else stop.exit_code


class _Declared:
    """The agent's Zenoh entities: start signal, neighbour subscribers, output and telemetry publishers,
    and (once the clock is known) its liveliness token."""

    def __init__(self, session, run: str, i: int, signal: StartSignal, receiver: Receiver, neighbours: list[int]):
        self.start = signal.declare(session, run)
        # polled at every tick (Receiver.drain): no Python runs on Zenoh's thread, nothing to lock.
        # A ring keeps the newest RING samples if the agent stops reading (a stall, the wait to
        # rejoin): a full FIFO would block Zenoh's one thread, and with it the agent's own queries.
        self.subs = {j: session.declare_subscriber(keys.output(run, j), zenoh.handlers.RingChannel(RING))
                     for j in neighbours}
        self.pub = declare_reliable_publisher(session, keys.output(run, i))
        self.tele = session.declare_publisher(keys.telemetry(run, i))
        self.token = None

    def undeclare(self) -> None:
        for entity in [*self.subs.values(), *self.start, self.pub, self.tele] + ([self.token] if self.token else []):
            entity.undeclare()


def _join(session, args, signal: StartSignal, declared: _Declared, stats: dict) -> RunClock | None:
    """The run clock: the offset from the launcher's reference clock, liveliness, t0 (None: timed out)."""
    i, run = args.id, args.run_id
    try:  # the launcher's reference clock: run time is the same on every host up to the estimate's bound
        est = offset_with_retry(session, run, RunClock(t0=0.0, offset=args.clock_skew),
                                attempts=max(1, int(args.start_timeout / 4.2)))
    except TimeoutError:
        print(f"agent {i}: no reference clock from the launcher within {args.start_timeout} s", file=sys.stderr)
        return None
    stats["clock_offset_s"], stats["clock_error_bound_s"] = est.offset, est.error_bound
    declared.token = session.liveliness().declare_token(keys.alive(run, i))
    if not signal.wait(session, run, args.start_timeout):
        print(f"agent {i}: no start from the launcher within {args.start_timeout} s", file=sys.stderr)
        return None
    est = _calmer_estimate(session, run, args.clock_skew, est)
    stats["clock_offset_s"], stats["clock_error_bound_s"] = est.offset, est.error_bound
    return RunClock(t0=signal.t0, offset=args.clock_skew + est.offset)


def _loop(agent: Agent, scenario, clock: RunClock, k_first: int, declared: _Declared, receiver: Receiver,
          recorder: McapRecorder, signal: StartSignal, stop: StopRequest, stats: dict, stall) -> None:
    """The ticks from k_first to the end of the run, or until asked to stop. The tick's record is
    made when its batch is written (:meth:`McapFile.flush`), in a warm cache."""
    rate, i, topic = scenario.run.rate_hz, agent.i, tick_topic(agent.i)
    period, phase = 1.0 / rate, scenario.run.phase(i, scenario.graph.n)
    wall = scenario.run.clock == "wall"
    every, pos = telemetry_every(rate), list(scenario.agent.positions)
    for k in range(k_first, int(round(scenario.run.duration * rate)) + 1):
        if stop.is_set():
            stats["stopped"] = stop.name  # asked to (the launcher at the end, Ctrl-C)
            break
        if signal.launcher_gone.is_set():  # nobody would stop us or collect the run: end cleanly
            stats["stopped"] = "launcher lost"
            print(f"agent {i}: the launcher is gone (liveliness); stopping at tick {k}", file=sys.stderr)
            break
        deadline = k * period + phase
        wait = clock.to_local(deadline) - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        wake = clock.now()
        late = wake - deadline > 0.5 * period
        if late:
            stats["late_ticks"] += 1
            stats["max_overrun_s"] = max(stats["max_overrun_s"], wake - deadline)
        if stall is not None:
            stall(k)
        t = wake if wall and k > k_first else deadline
        sample = agent.advance(k, t, clock.now)
        declared.pub.put(codec.encode(sample))
        receiver.drain(declared.subs)
        u, z, used = agent.control(t)
        late_samples, lost = agent.sample_counts()
        try:
            recorder.write(topic, partial(_tick_doc, i, k, t, agent.x, u, z, used,
                                          (deadline, wake, late, late_samples, lost)), t, sequence=k)
        except OSError as exc:  # a full disk: stop; what is on disk stays readable (recovery)
            stats["stopped"] = f"recording failed: {exc.strerror or exc}"
            print(f"agent {i}: cannot write {recorder.path.name} ({exc.strerror or exc}); stopping at tick {k}",
                  file=sys.stderr)
            break
        stats["ticks"] += 1
        if k % every == 0:
            ages = {str(who): got.age for who, got, _ in used if who != i}
            stale = [who for who, got, _ in used if got.stale and who != i]
            declared.tele.put(jsonbytes.dumps({"agent": i, "k": k, "t": t, "p": agent.x[pos].tolist(),
                                               "u": u.tolist(), "ages": ages, "late_ticks": stats["late_ticks"],
                                               "late": late_samples, "lost": lost, "stale": stale}))


def _finish(rundir: Path, args, agent: Agent, receiver: Receiver, recorder, declared: _Declared,
            memory: MemoryMonitor, stats: dict) -> int:
    """Finish the MCAP, undeclare, write the counters (agent-<i>.json); a non-zero code on failure."""
    i = args.id
    code = 4 if stats["stopped"] and stats["stopped"].startswith("recording failed") else 0
    if recorder is not None:
        try:
            recorder.close()
        except OSError as exc:
            print(f"agent {i}: cannot finish {recorder.path.name} ({exc.strerror or exc}); "
                  "zennet replay recovers it up to its last complete chunk", file=sys.stderr)
    declared.undeclare()
    memory.stop()
    report = {"id": i, **stats, "memory": memory.summary(), "drops": dict(receiver.drops),
              "links": {str(j): {**agent.lines[j].counters, "missing": agent.missing[j]} for j in agent.lines}}
    try:
        (rundir / segment_name(i, args.segment, "json")).write_text(json.dumps(report))
    except OSError as exc:
        print(f"agent {i}: cannot write its counters ({exc.strerror or exc})", file=sys.stderr)
        return 4
    return code


def _stall(spec: str | None) -> Callable[[int], None] | None:
    """Fault injection: ``SECONDS:EVERY`` sleeps SECONDS inside every EVERY-th tick."""
    if spec is None:
        return None
    seconds, every = spec.split(":")
    seconds, every = float(seconds), int(every)

    def stall(k: int) -> None:
        if k > 0 and k % every == 0:
            time.sleep(seconds)
    return stall


def _calmer_estimate(session, run: str, skew: float, est):
    """The clock offset measured again between the start signal and t0 (START_MARGIN, 0.5 s),
    when the start-up burst of the run's processes (imports, connections) is over; the estimate
    with the smaller error bound is kept. Measured: one taken during the burst had a 0.94 ms bound
    and was 0.75 ms off, more than a loopback hop, and the neighbours saw its samples "ahead".
    At most 8 queries of 20 ms each."""
    try:
        again = measure_offset(session, run, RunClock(t0=0.0, offset=skew), exchanges=8, timeout=0.02)
    except TimeoutError:
        return est
    return again if again.error_bound < est.error_bound else est


def _resume_point(rundir: Path, i: int, x0: np.ndarray, now: float, period: float,
                  phase: float) -> tuple[np.ndarray, int]:
    """The last state recorded by this agent's earlier processes (recovered if they were killed),
    and the first tick still ahead (half a second of margin for start-up). Only the newest
    file's last chunks are read (:func:`agents.recording.last_tick`): decoding every earlier tick
    took tens of seconds in the soak, under load, and the gap grew by as much."""
    from agents.recording import last_tick

    doc = last_tick(rundir, i)
    x = x0 if doc is None else np.asarray(doc["x"], float)
    return x, int(np.ceil((now + 0.5 - phase) / period))


def _warm_up(agent: Agent, period: float, run: str) -> None:
    """Before t0: the first-call costs (the step's matrix exponential, the encoder) off the clock."""
    agent.plant.step(agent.x, agent.u, period)
    codec.encode(codec.Sample(run, agent.i, 0, 0.0, 0, tuple(agent.c @ agent.x), 0.0))
    jsonbytes.dumps({"warm": agent.x.tolist()})


def telemetry_every(rate_hz: float, view_hz: float = 50.0) -> int:
    """Ticks between telemetry messages: about ``view_hz`` of them per second."""
    return max(1, int(round(rate_hz / view_hz)))


def _or_history(got: Used, t: float, y0: tuple[float, ...]) -> Used:
    """Before t - tau reaches 0 the delayed output is the initial one, x(theta) = x(0)."""
    if got.value is None and t - got.target < -TIME_EPS:
        return Used(y0, None, got.target, got.target, False)
    return got


def _tick_doc(i: int, k: int, t: float, x, u, z, used: list[tuple], timing: tuple) -> dict:
    """The ``/agent/<i>/tick`` message of one tick (:func:`agents.recording.tick_doc`)."""
    deadline, wake, late, late_samples, lost = timing
    return tick_doc(i, k, t, x, u, z, [_used_record(who, got, t, role) for who, got, role in used],
                    {"deadline": deadline, "wake": wake, "late": bool(late), "late_samples": late_samples,
                     "lost_samples": lost})


def _used_record(sender: int, got: Used, t: float, role) -> dict:
    """One entry of the tick's ``used`` list (seq null: the initial-state history; an interpolated
    read also names its later sample)."""
    s = got.sample
    doc = {"sender": sender, "seq": None if s is None else s.seq,
           "sample_time": (t - got.target) if s is None else s.t, "age": got.age, "target": got.target,
           "value": got.value, "stale": bool(got.stale), "for": role}
    if got.later is not None:  # interpolated ("linear"): the later sample, for verification
        doc["later_seq"], doc["later_time"] = got.later.seq, got.later.t
    return doc


if __name__ == "__main__":
    sys.exit(main())
