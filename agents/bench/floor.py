"""The CPU floor of a live agent: a bare Python Zenoh agent, for ``zennet bench emulation``.

N processes in a ring at RATE Hz. Each tick an agent publishes one ~200-byte orjson sample through
an eclipse-zenoh peer session (the run's embedded loopback network, :func:`zennet.session.loopback`)
and receives its two neighbours' samples in a callback; one more process subscribes to every
output, as the recorder does. Nothing else: no control law, no delay line, no file. Each agent
reports its CPU time per tick (user + system of the whole process, from its first tick to its
last), the measure a zennet agent reports as ``cpu_seconds``.

    python -m agents.bench.floor agent I N RATE DURATION SEED_PORT T0
"""

from __future__ import annotations

import json
import subprocess
import sys
import time


def agent(i: int, n: int, rate: float, duration: float, seed_port: int, t0: float) -> dict:
    import orjson

    from zennet.session import loopback, open_session

    got: dict[int, dict] = {}

    def on_sample(sample) -> None:
        doc = orjson.loads(sample.payload.to_bytes())
        got[doc["sender"]] = doc

    with open_session(loopback(0, seed_port)) as session:
        subs = [session.declare_subscriber(f"floor/agent/{j}/y", on_sample) for j in sorted({(i - 1) % n, (i + 1) % n})]
        pub = session.declare_publisher(f"floor/agent/{i}/y")
        while time.time() < t0:
            time.sleep(0.01)
        period, steps, late = 1.0 / rate, int(round(duration * rate)), 0
        start, cpu0 = time.monotonic(), time.process_time()
        for k in range(steps):
            wait = start + k * period - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            elif -wait > period / 2:
                late += 1
            pub.put(orjson.dumps({"v": 1, "run": "floor", "sender": i, "seq": k, "t": k * period, "tick": k,
                                  "y": [1.2345678, 2.3456789, 3.4567891, 4.5678912], "sent": time.monotonic()}))
        cpu = time.process_time() - cpu0
        for s in subs:
            s.undeclare()
        pub.undeclare()
    return {"agent": i, "cpu_per_tick_ms": 1e3 * cpu / steps, "late": late, "ticks": steps, "heard": len(got)}


def listener(seed_port: int, until: float) -> dict:
    from zennet.session import loopback, open_session

    count = [0]

    def on_sample(_sample) -> None:
        count[0] += 1

    with open_session(loopback(seed_port, seed_port)) as session:
        sub = session.declare_subscriber("floor/agent/*/y", on_sample)
        while time.time() < until:
            time.sleep(0.05)
        sub.undeclare()
    return {"listener_samples": count[0]}


def run_floor(n: int, rate: float, duration: float, start_in: float = 4.0) -> dict:
    """The floor at N agents and RATE Hz: the median CPU per tick over the agents, late ticks."""
    from zennet.session import free_port

    seed = free_port()
    t0 = time.time() + start_in
    cmd = [sys.executable, "-m", "agents.bench.floor"]
    procs = [subprocess.Popen(cmd + ["listener", str(seed), repr(t0 + duration + 1.0)], stdout=subprocess.PIPE,
                              text=True)]
    time.sleep(0.5)
    procs += [subprocess.Popen(cmd + ["agent", str(i), str(n), repr(rate), repr(duration), str(seed), repr(t0)],
                               stdout=subprocess.PIPE, text=True) for i in range(n)]
    outs = [json.loads(p.communicate(timeout=duration + 60)[0].strip().splitlines()[-1]) for p in procs]
    agents = [o for o in outs if "agent" in o]
    cpu = sorted(o["cpu_per_tick_ms"] for o in agents)
    return {"agents": n, "rate_hz": rate, "duration_s": duration, "cpu_per_tick_ms": cpu[len(cpu) // 2],
            "cpu_per_tick_ms_all": cpu, "late_ticks": sum(o["late"] for o in agents),
            "ticks": sum(o["ticks"] for o in agents), "listener_samples": outs[0]["listener_samples"]}


def main(argv: list[str]) -> int:
    from zennet.session import use_one_runtime_thread

    use_one_runtime_thread()  # as the agents run (agents.agent), so that the ratio compares like with like
    kind = argv[0]
    if kind == "agent":
        i, n, rate, duration, seed, t0 = int(argv[1]), int(argv[2]), float(argv[3]), float(argv[4]), int(argv[5]), \
            float(argv[6])
        print(json.dumps(agent(i, n, rate, duration, seed, t0)), flush=True)
    else:
        print(json.dumps(listener(int(argv[1]), float(argv[2]))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
