"""A transport probe: one process that publishes samples at a rate and reads its neighbours through
delay lines, as an agent will, recording latency and the applied delay error. Tests and
``zennet bench network`` start several of them on loopback.

    python -m agents.bench.probe --run R --id 0 [--port P] --seed-port S --neighbours 1,2 \\
        --rate 200 --duration 3 --t0 T0 --tau 0.1 --out probe-0.json

``--t0`` is the start on CLOCK_MONOTONIC, shared by every process on one machine. The JSON written
at exit (also after SIGTERM) holds per-link counters, the decode drops by cause, latency and
delay-error samples.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from zennet import codec, keys
from zennet.clock import RunClock, offset_with_retry, serve_clock
from zennet.delay_line import DelayLine
from zennet import delay_models
from zennet.receiver import Receiver
from zennet.session import add_port_arguments, declare_reliable_publisher, install_signal_handlers, loopback, open_session

#: how long a probe waits after its last tick for its neighbours' last samples
DRAIN_S = 1.0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m agents.bench.probe")
    p.add_argument("--run", required=True)
    p.add_argument("--id", type=int, required=True)
    add_port_arguments(p)
    p.add_argument("--neighbours", default="")
    p.add_argument("--rate", type=float, default=200.0)
    p.add_argument("--duration", type=float, default=3.0)
    p.add_argument("--t0", type=float, required=True, help="start time on CLOCK_MONOTONIC")
    p.add_argument("--delay", default='{"kind": "fixed", "tau": 0.1}',
                   help='the [delay] section as JSON, e.g. {"kind": "uniform", "low": 0.05, "high": 0.15, "hold": 0.05}')
    p.add_argument("--interpolate", action="store_true")
    p.add_argument("--sync-clock", action="store_true",
                   help="probe 0 serves the reference clock; the others measure their offset to it")
    p.add_argument("--out", required=True)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    install_signal_handlers()
    neighbours = [int(x) for x in args.neighbours.split(",") if x.strip()]
    spec = json.loads(args.delay)
    delay = delay_models.build(spec.pop("kind"), spec, horizon=args.duration + 10.0)
    period = 1.0 / args.rate
    clock = RunClock(t0=args.t0)  # --t0 is on the reference clock (probe 0's), as is the run time
    lines = {j: DelayLine(delay, interpolate=args.interpolate, stale_after=10 * period) for j in neighbours}
    latency: dict[int, list[float]] = {j: [] for j in neighbours}
    seqs: dict[int, list[int]] = {j: [] for j in neighbours}

    def accepted(s: codec.Sample, now: float) -> None:
        latency[s.sender].append(now - s.sent)
        seqs[s.sender].append(s.seq)

    clock_box = [clock]
    receiver = Receiver(args.run, lines, lambda: clock_box[0].now(), on_accept=accepted)
    lock = receiver.lock  # guards the delay lines between Zenoh's thread and the tick loop
    first: int | None = None
    stats = {"id": args.id, "published": 0, "ticks": 0, "late_ticks": 0, "errors_ms": [], "unusable": 0}

    try:
        with open_session(loopback(args.port, args.seed_port)) as session:
            queryable = None
            if args.sync_clock and args.id == 0:
                queryable = serve_clock(session, args.run, RunClock(t0=0.0))  # raw reference time
            elif args.sync_clock:
                est = offset_with_retry(session, args.run, RunClock(t0=0.0))
                clock = RunClock(t0=args.t0, offset=est.offset)
                clock_box[0] = clock
                stats["clock_offset_s"], stats["clock_error_bound_s"] = est.offset, est.error_bound
            subs = [session.declare_subscriber(keys.output(args.run, j), receiver) for j in neighbours]
            token = session.liveliness().declare_token(keys.alive(args.run, args.id))
            pub = declare_reliable_publisher(session, keys.output(args.run, args.id))
            try:
                steps = int(round(args.duration * args.rate))
                # a late joiner starts at the next tick, never replays the ticks it missed
                first = max(0, int(math.floor(clock.now() / period)) + 1)
                for k in range(first, steps + 1):
                    t_k = k * period
                    wait = clock.to_local(t_k) - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                    elif wait < -period:
                        stats["late_ticks"] += 1
                    now = clock.now()
                    pub.put(codec.encode(codec.Sample(args.run, args.id, k, t_k, k, (math.sin(t_k), t_k), now)))
                    stats["published"] += 1
                    stats["ticks"] += 1
                    with lock:
                        for line in lines.values():
                            used = line.value_at(t_k)
                            if used.sample is None:
                                stats["unusable"] += 1
                            elif t_k > delay.tau_max + 0.05:  # after the start-up transient
                                stats["errors_ms"].append(1e3 * abs(used.age - used.target))
                _drain(lambda: all(seqs[j] and seqs[j][-1] >= steps for j in neighbours), lock)
            finally:
                for s in subs:
                    s.undeclare()
                pub.undeclare()
                token.undeclare()
                if queryable is not None:
                    queryable.undeclare()
    finally:
        with lock:
            report = {**stats, "drops": dict(receiver.drops), "first_tick": first,
                      "links": {str(j): {**lines[j].counters, "latency_s": latency[j], "seqs": seqs[j],
                                         "gaps": _gaps(seqs[j])} for j in neighbours}}
        Path(args.out).write_text(json.dumps(report))
    return 0


def _drain(done, lock, timeout: float = DRAIN_S) -> None:
    """After the last tick: wait (at most ``timeout``) until ``done()``, every neighbour's last
    sample received. A neighbour a few ticks behind (a loaded machine) still has samples in
    flight, and leaving at once would count them as lost."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with lock:
            if done():
                return
        time.sleep(0.005)


def _gaps(seq: list[int]) -> int:
    """Sequence numbers missing between the first and the last one received."""
    return 0 if not seq else (seq[-1] - seq[0] + 1) - len(seq)


if __name__ == "__main__":
    sys.exit(main())


def run_probes(neighbours: dict[int, list[int]], workdir: Path, rate: float = 200.0, duration: float = 3.0,
               delay: dict | None = None, interpolate: bool = True, start_delay: float = 2.0,
               run_id: str = "probe", kill: dict[int, float] | None = None, join: dict[int, float] | None = None,
               sync_clock: bool = False, timeout: float = 60.0) -> dict[int, dict]:
    """Start one probe process per key of ``neighbours`` on loopback and collect their reports.

    ``kill`` maps a probe id to the run time at which it is sent SIGKILL (its report is then absent);
    ``join`` maps a probe id to the run time at which it is started (a late joiner).
    """
    import signal as _signal
    import subprocess

    from zennet.session import free_port

    workdir.mkdir(parents=True, exist_ok=True)
    # the seed peer is this process's, bound at once (as the launcher's): every probe listens on
    # port 0 and connects to it, so no port is picked before the process that binds it starts,
    # and a killed probe takes no seed with it
    seed = free_port()
    with open_session(loopback(seed, seed)):
        t0 = time.monotonic() + start_delay + 0.15 * len(neighbours)
        procs = {}
        for i, nb in sorted(neighbours.items(), key=lambda kv: (join or {}).get(kv[0], -1.0)):
            if join and i in join:
                time.sleep(max(0.0, t0 + join[i] - time.monotonic()))
            cmd = [sys.executable, "-m", "agents.bench.probe", "--run", run_id, "--id", str(i), "--port", "0",
                   "--seed-port", str(seed), "--neighbours", ",".join(map(str, nb)), "--rate", str(rate),
                   "--duration", str(duration), "--t0", repr(t0),
                   "--delay", json.dumps(delay or {"kind": "fixed", "tau": 0.1}),
                   "--out", str(workdir / f"probe-{i}.json")] + (["--interpolate"] if interpolate else []) \
                + (["--sync-clock"] if sync_clock else [])
            procs[i] = subprocess.Popen(cmd)
        for i, at in (kill or {}).items():
            time.sleep(max(0.0, t0 + at - time.monotonic()))
            procs[i].send_signal(_signal.SIGKILL)
        deadline = time.monotonic() + timeout + start_delay + duration
        for p in procs.values():
            try:
                p.wait(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        out = {}
        for i in neighbours:
            f = workdir / f"probe-{i}.json"
            if f.exists():
                out[i] = json.loads(f.read_text())
        return out
