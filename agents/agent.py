"""One agent process of a live run: plant + delayed control law + soft real-time loop + MCAP.

    python -m agents.agent --rundir RUN --id I [--port P] --seed-port S --run-id R

Reads RUN/scenario.toml and RUN/design.json, joins the run's Zenoh mesh, announces itself
(liveliness) once it has estimated its clock's offset from the launcher's reference clock, waits for the launcher's start time t0 and then ticks at t_k = t0 + k T (absolute
deadlines, no busy wait). Each tick it publishes its output y_k = C x_k, reads the neighbours'
delayed outputs through delay lines and its own from its own history, computes
    u_k = -F0 x_k + F1' y_i(t_k - tau_ii) - G' z_k + v_i,  z_k = sum_j (y_i(t_k - tau_ij) - y_j(t_k - tau_ij))
((3.58), (4.5), (5.9) on outputs: F1 = F1' C, G = G' C), and integrates its plant exactly (zero-order
hold) over the real elapsed time to the next tick (an overrun is counted and integrated over).
A restarted agent (``--segment S``) rejoins a running run: t0 from the launcher's queryable, its plant
from its last recorded state (its earlier processes' MCAPs, recovered), at the next tick ahead; its
neighbours resume using it as soon as its samples arrive. If the launcher's liveliness token disappears (killed launcher) the agent stops within a tick and
finishes its files. Every tick goes to RUN/agent-<i>.mcap with the samples used (sender, seq, sample time, age,
target, value) and the tick timing. With ``[run] phase_stagger`` the agent's ticks are shifted by
stagger * i / N of a period. About every 20 ms it also publishes a small telemetry message (input,
delay ages) for the live Rerun view (agents.viewer), which no control law reads. Its report
(RUN/agent-<i>.json) holds the counters per link, the CPU seconds and its own memory every 5 s
(:mod:`agents.memory`: RSS and the live C heap, freed heap returned to the OS first).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from agents.designs import load_design
from agents.memory import MemoryMonitor
from agents.recording import McapRecorder, segment_name
from agents.simulate import link_delay_models
from agents.launch import StartSignal, load_run_scenario
from designer import graphs
from designer.discretize import ZohPlant
from zennet import codec, delay_models, jsonbytes, keys
from zennet.clock import RunClock, measure_offset, offset_with_retry
from zennet.delay_line import TIME_EPS, DelayLine, Used
from zennet.receiver import Receiver
from zennet.session import (StopRequest, add_port_arguments, declare_reliable_publisher, install_signal_handlers,
                            open_session)


def output_law(law, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F1', G') with F1 = F1' C and G = G' C: the law acting on published outputs."""
    out = []
    for mat in (law.F1, law.G):
        sol, *_ = np.linalg.lstsq(c.T, mat.T, rcond=None)
        if np.max(np.abs(sol.T @ c - mat), initial=0.0) > 1e-9 * max(1.0, np.abs(mat).max(initial=0.0)):
            raise ValueError("the control law uses more than the published output y = C x")
        out.append(sol.T)
    return out[0], out[1]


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
    return p.parse_args(argv)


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


def main(argv=None) -> int:
    args = parse_args(argv)
    install_signal_handlers()
    rundir = Path(args.rundir)
    scenario = load_run_scenario(rundir)
    design = load_design(rundir / "design.json", scenario)
    i, run = args.id, args.run_id
    law = design.law()
    a, b, c = scenario.agent.A, scenario.agent.B, scenario.agent.C
    f1_out, g_out = output_law(law, c)
    uses_own = bool(np.any(f1_out))  # F1 != 0: the law reads the agent's own delayed output
    offset = np.zeros(b.shape[1]) if law.offsets is None else np.asarray(law.offsets[i], float)
    rate = scenario.run.rate_hz
    period = 1.0 / rate
    duration = scenario.run.duration
    neighbours = graphs.neighbours(scenario.graph.laplacian, i)
    fixed_tau = design.design_tau
    interpolate = scenario.delay.interpolation == "linear"
    stale_after = scenario.delay.stale_after or 10 * period

    per_link = link_delay_models(scenario, duration) if scenario.delay.per_link else None

    def line_for(j: int) -> DelayLine:
        if fixed_tau is not None:  # chapter 5: the designed delay
            delay = delay_models.FixedDelay(fixed_tau)
        else:  # the same realisation as the reference simulator's
            delay = per_link[(i, j)] if per_link else scenario.delay.model(duration)
        return DelayLine(delay, interpolate=interpolate, stale_after=stale_after,
                         stale_policy=scenario.delay.stale_policy,
                         loss=scenario.delay.loss if j != i else 0.0, seed=scenario.run.seed * 7919 + i * 101 + j)

    lines = {j: line_for(j) for j in neighbours}
    missing = {j: 0 for j in neighbours}  # ticks whose z_i lacked neighbour j's term
    own_line = line_for(i)  # the agent's own history, fed every tick, read at each link's delay
    x_init = scenario.run.initial_states(scenario.graph.n, a.shape[0], scenario.agent.positions)
    x = x_init[i].copy()
    # the history x_j(theta) = x_j(0) for theta < 0 (the thesis's convention, and the simulator's):
    # every agent knows the initial states from the scenario, so no sample is needed for it
    y_hist = {j: tuple(float(v) for v in c @ x_init[j]) for j in [*neighbours, i]}
    plant = ZohPlant(a, b)
    signal = StartSignal()
    clock_box: list[RunClock] = []

    receiver = Receiver(run, lines, lambda: clock_box[0].now() if clock_box else None, dim=c.shape[0])
    lock = receiver.lock

    net = scenario.network.session_config(args.port, args.seed_port)
    stats = {"ticks": 0, "late_ticks": 0, "max_overrun_s": 0.0, "stopped": None}
    phase = scenario.run.phase(i, scenario.graph.n)
    every = telemetry_every(rate)
    pos = list(scenario.agent.positions)
    cpu0 = None
    memory = MemoryMonitor().start()  # own memory every 5 s, freed C heap returned (the soak's evidence)
    with open_session(net) as session:
        start_subs = signal.declare(session, run)
        subs = [session.declare_subscriber(keys.output(run, j), receiver) for j in neighbours]
        pub = declare_reliable_publisher(session, keys.output(run, i))
        tele = session.declare_publisher(keys.telemetry(run, i))
        recorder = token = stop = None
        try:
            # the launcher's reference clock: run time is the same on every host up to the estimate's bound
            try:
                est = offset_with_retry(session, run, RunClock(t0=0.0, offset=args.clock_skew),
                                        attempts=max(1, int(args.start_timeout / 4.2)))
            except TimeoutError:
                print(f"agent {i}: no reference clock from the launcher within {args.start_timeout} s", file=sys.stderr)
                return 3
            stats["clock_offset_s"], stats["clock_error_bound_s"] = est.offset, est.error_bound
            token = session.liveliness().declare_token(keys.alive(run, i))
            if not signal.wait(session, run, args.start_timeout):
                print(f"agent {i}: no start from the launcher within {args.start_timeout} s", file=sys.stderr)
                return 3
            est = _calmer_estimate(session, run, args.clock_skew, est)
            stats["clock_offset_s"], stats["clock_error_bound_s"] = est.offset, est.error_bound
            clock = RunClock(t0=signal.t0, offset=args.clock_skew + est.offset)
            k_first = 0
            if args.segment > 0:  # rejoin: the plant goes on from its last recorded state, at the next tick
                x, k_first = _resume_point(rundir, i, x, clock.now(), period, phase)
                stats["rejoined_at_tick"] = k_first
            # from here on SIGTERM/SIGINT end the loop between two ticks, never inside a write of the
            # MCAP (a SystemExit there finished files whose index missed a chunk: seen in CI)
            stop = StopRequest().install()
            recorder = McapRecorder(rundir / segment_name(i, args.segment, "mcap"), "live", run, [i], scenario.source,
                                    design.document, clock="run clock: seconds since t0 on CLOCK_MONOTONIC")
            _warm_up(plant, x, b.shape[1], period, codec.Sample(run, i, 0, 0.0, 0, tuple(c @ x), 0.0))
            clock_box.append(clock)
            cpu0 = time.process_time()  # the run's CPU, from t0 on
            steps = int(round(duration * rate))
            t_prev = k_first * period + phase
            u = np.zeros(b.shape[1])
            for k in range(k_first, steps + 1):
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
                t = deadline
                if k > k_first:  # integrate the plant over the real elapsed step (ZOH of the last input)
                    x = plant.step(x, u, t - t_prev)
                t_prev = t
                y = c @ x
                sample = codec.Sample(run, i, k, t, k, tuple(float(v) for v in y), clock.now())
                pub.put(codec.encode(sample))
                own_line.push(sample, t)
                used = []
                z = np.zeros(c.shape[0])
                with lock:
                    for j in neighbours:
                        uj = _or_history(lines[j].value_at(t), t, y_hist[j])
                        # own output at the same delayed time as the neighbour's: z_i of (3.56)
                        mine = _or_history(own_line.value_at(t, tau=uj.target, prune=False), t, y_hist[i])
                        if uj.value is not None and mine.value is not None:
                            z += np.asarray(mine.value) - np.asarray(uj.value)
                        else:  # no usable sample (a dropped stale link, nothing arrived): the term is left out
                            missing[j] += 1
                        for who, got in ((j, uj), (i, mine)):
                            if got.value is not None:
                                used.append(_used_record(who, got, t, j))
                own_d = _or_history(own_line.value_at(t, prune=False), t, y_hist[i])
                if own_d.value is not None and uses_own:
                    used.append(_used_record(i, own_d, t, "own"))
                u = -law.F0 @ x - g_out @ z + offset
                if own_d.value is not None:
                    u = u + f1_out @ np.asarray(own_d.value)
                try:
                    recorder.tick(i, k, t, x, u, z, used,
                                  timing={"deadline": deadline, "wake": wake, "late": bool(late)})
                except OSError as exc:  # a full disk: stop; what is on disk stays readable (recovery)
                    stats["stopped"] = f"recording failed: {exc.strerror or exc}"
                    print(f"agent {i}: cannot write {recorder.path.name} ({exc.strerror or exc}); stopping at tick {k}",
                          file=sys.stderr)
                    break
                stats["ticks"] += 1
                if k % every == 0:
                    ages = {str(e["sender"]): e["age"] for e in used if e["sender"] != i}
                    tele.put(jsonbytes.dumps({"agent": i, "k": k, "t": t, "p": x[pos].tolist(), "u": u.tolist(),
                                              "ages": ages, "late_ticks": stats["late_ticks"]}))
        finally:
            if recorder is not None:
                try:
                    recorder.close()
                except OSError as exc:
                    print(f"agent {i}: cannot finish {recorder.path.name} ({exc.strerror or exc}); "
                          "zennet replay recovers it up to its last complete chunk", file=sys.stderr)
            for s in subs:
                s.undeclare()
            for s in start_subs:
                s.undeclare()
            pub.undeclare()
            tele.undeclare()
            if token is not None:
                token.undeclare()
            stats["cpu_seconds"] = None if cpu0 is None else time.process_time() - cpu0
            memory.stop()
            report = {"id": i, **stats, "memory": memory.summary(), "drops": dict(receiver.drops),
                      "links": {str(j): {**lines[j].counters, "missing": missing[j]} for j in neighbours}}
            try:
                (rundir / segment_name(i, args.segment, "json")).write_text(json.dumps(report))
            except OSError as exc:
                print(f"agent {i}: cannot write its counters ({exc.strerror or exc})", file=sys.stderr)
                return 4
    if stats["stopped"] and stats["stopped"].startswith("recording failed"):
        return 4
    return 0 if stop is None or stop.exit_code is None else stop.exit_code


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


def _warm_up(plant: ZohPlant, x: np.ndarray, m: int, period: float, sample) -> None:
    """Before t0: the first-call costs (the step's matrix exponential, the encoder) off the clock."""
    plant.step(x, np.zeros(m), period)
    codec.encode(sample)
    jsonbytes.dumps({"warm": x.tolist()})


def telemetry_every(rate_hz: float, view_hz: float = 50.0) -> int:
    """Ticks between telemetry messages: about ``view_hz`` of them per second."""
    return max(1, int(round(rate_hz / view_hz)))


def _or_history(got: Used, t: float, y0: tuple[float, ...]) -> Used:
    """Before t - tau reaches 0 the delayed output is the initial one, x(theta) = x(0)."""
    if got.value is None and t - got.target < -TIME_EPS:
        return Used(y0, None, got.target, got.target, False)
    return got


def _used_record(sender: int, got: Used, t: float, role) -> dict:
    """One entry of the tick's ``used`` list (seq null: the initial-state history)."""
    s = got.sample
    return {"sender": sender, "seq": None if s is None else s.seq,
            "sample_time": (t - got.target) if s is None else s.t, "age": got.age, "target": got.target,
            "value": list(got.value), "stale": bool(got.stale), "for": role}


if __name__ == "__main__":
    sys.exit(main())
