"""``zennet bench peers``: what a long-lived Zenoh peer keeps of peers that came and went.

The soak kills an agent every 30 s, and every process that stays sees a peer go (SIGKILL, no
goodbye) and a new one come. This benchmark isolates that from the control loop. A long-lived
*host* peer process listens on loopback as the launcher's seed does; it publishes 100 samples a
second, serves a queryable, holds a liveliness token, and subscribes to the peers' outputs and
their liveliness (with history, as the recorder does). Then short-lived peer processes start one
after the other; each connects, declares, publishes 100 samples a second for ``PEER_LIFE_S``, and
is SIGKILLed. Two kinds of short-lived peer, each against its own fresh host, in one run:

- ``bare``: a liveliness token and a publisher;
- ``agent``: what an agent declares (:func:`agents.agent.main`): besides those, subscribers to a
  start key, to the host's output (a neighbour) and to its own second neighbour's, a liveliness
  subscriber on the host's token (the launcher's), a second publisher (telemetry), and a query of
  the host's queryable at start (the clock exchange).

Reported per kind: the host's anonymous resident memory (RssAnon of /proc/<pid>/status) after
every ``BATCH`` peers, the least-squares growth per peer after the first batch (the warm-up) and
over the second half of the peers alone (does it level off?), and how many samples the host
heard from each peer (every peer must have been heard, or the number means nothing). Every
process runs on the run's allocator (:func:`agents.memory.allocator_env`). No designer, no MCAP,
no Rerun: only Zenoh.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

#: how long each short-lived peer publishes before it is SIGKILLed
PEER_LIFE_S = 1.5
#: RssAnon is read after every BATCH peers
BATCH = 10
#: the key space of this benchmark (its own run id: it shares nothing with a run)
PREFIX = "zennet-bench-peers"
#: the kinds of short-lived peer, each against its own host
KINDS = ("bare", "agent")


def _noop(_sample) -> None:
    pass


def host(seed_port: int) -> None:
    """The long-lived peer: declares, prints "up", publishes until stdin closes, then prints the
    samples heard per peer as JSON."""
    import threading

    from zennet.session import loopback, open_session

    heard: dict[str, int] = {}
    lock = threading.Lock()

    def on_sample(sample) -> None:
        who = str(sample.key_expr).rsplit("/", 1)[-1]
        with lock:
            heard[who] = heard.get(who, 0) + 1

    stop = threading.Event()
    with open_session(loopback(seed_port, seed_port)) as session:
        decl = [session.declare_subscriber(f"{PREFIX}/out/*", on_sample),
                session.liveliness().declare_subscriber(f"{PREFIX}/alive/*", _noop, history=True),
                session.declare_queryable(f"{PREFIX}/clock", lambda q: q.reply(f"{PREFIX}/clock", b"0.0")),
                session.liveliness().declare_token(f"{PREFIX}/host")]
        pub = session.declare_publisher(f"{PREFIX}/host-out")

        def publish() -> None:
            while not stop.wait(0.01):
                pub.put(b"x" * 200)

        t = threading.Thread(target=publish, daemon=True)
        t.start()
        print("up", flush=True)
        sys.stdin.read()  # the parent closes it when done
        stop.set()
        t.join()
        for d in (*decl, pub):
            d.undeclare()
    with lock:
        print(json.dumps(heard), flush=True)


def peer(seed_port: int, index: int, kind: str) -> None:
    """One short-lived peer of ``kind``: connect to the host, declare, publish until killed."""
    from zennet.session import loopback, open_session

    with open_session(loopback(0, seed_port)) as session:
        held = [session.liveliness().declare_token(f"{PREFIX}/alive/{index}")]
        pub = session.declare_publisher(f"{PREFIX}/out/{index}")
        if kind == "agent":
            held += [session.declare_subscriber(f"{PREFIX}/start", _noop),
                     session.declare_subscriber(f"{PREFIX}/host-out", _noop),
                     session.declare_subscriber(f"{PREFIX}/out/{index + 1}", _noop),
                     session.liveliness().declare_subscriber(f"{PREFIX}/host", _noop),
                     session.declare_publisher(f"{PREFIX}/telemetry/{index}")]
            for _ in session.get(f"{PREFIX}/clock", timeout=1.0):
                pass
        print("up", flush=True)
        while True:
            pub.put(b"x" * 200)
            time.sleep(0.01)


def _fit(points: list[tuple[float, float]]) -> float | None:
    """Least-squares slope of (peers gone, KiB), or None with fewer than 2 points."""
    if len(points) < 2:
        return None
    import numpy as np

    return float(np.polyfit([p[0] for p in points], [p[1] for p in points], 1)[0])


def _one_kind(kind: str, n: int, batch: int, env: dict, say) -> dict:
    """A fresh host, ``n`` short-lived peers of ``kind`` against it, RssAnon every ``batch``."""
    from agents.memory import rss_kib
    from zennet.session import free_port

    seed = free_port()
    cmd = [sys.executable, "-m", "agents.bench.peers"]
    exits: list[int] = []
    with subprocess.Popen([*cmd, "--host", str(seed)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          text=True, env=env) as hostp:
        try:
            if hostp.stdout.readline().strip() != "up":
                raise RuntimeError(f"the host peer did not start (exit code {hostp.poll()})")
            rss: list[tuple[int, float | None]] = [(0, rss_kib(hostp.pid, "RssAnon"))]
            for k in range(n):
                with subprocess.Popen([*cmd, "--peer", str(seed), str(k), "--kind", kind], stdout=subprocess.PIPE,
                                      text=True, env=env) as p:
                    up = p.stdout.readline().strip() == "up"
                    if up:
                        time.sleep(PEER_LIFE_S)
                    p.send_signal(signal.SIGKILL)
                if not up:
                    raise RuntimeError(f"{kind} peer {k} did not start (exit code {p.returncode})")
                exits.append(p.returncode)
                time.sleep(1.0)  # its links close; the next one comes
                if (k + 1) % batch == 0 or k + 1 == n:
                    rss.append((k + 1, rss_kib(hostp.pid, "RssAnon")))
                    if rss[-1][1] is None:
                        raise RuntimeError(f"the host peer is gone after {k + 1} {kind} peers (exit code {hostp.poll()})")
                    say(f"  {kind}: {k + 1:4d} peers gone, the host's RssAnon {rss[-1][1]:.0f} KiB")
            out, _ = hostp.communicate("", timeout=30)
            heard = json.loads(out.strip().splitlines()[-1])
        finally:
            if hostp.poll() is None:
                hostp.kill()
    pts = [(float(k), v) for k, v in rss if k >= batch and v is not None]
    counts = [heard.get(str(k), 0) for k in range(n)]
    return {"rss_anon_kib": rss, "growth_kib_per_peer": _fit(pts),
            # the second half of the peers alone: levelling off shows as a smaller slope here
            "growth_kib_per_peer_second_half": _fit([p for p in pts if p[0] >= n / 2]),
            "samples_per_peer": {"min": min(counts), "max": max(counts)}, "every_peer_heard": min(counts) > 0,
            "killed": all(code == -signal.SIGKILL for code in exits)}


def bench_peers(quick: bool, say, peers: int | None = None, batch: int = BATCH) -> dict:
    """``peers`` short-lived peers of each kind (default 120, ``quick`` 30), RssAnon every ``batch``."""
    from agents.bench.machine import machine
    from agents.memory import allocator_env

    n = peers or (3 * BATCH if quick else 12 * BATCH)
    alloc_env, alloc = allocator_env()
    env = {**os.environ, **alloc_env}
    say(f"machine: {machine()}")
    say(f"peers: for each kind ({', '.join(KINDS)}), a fresh host and {n} short-lived Zenoh peers, one after "
        f"the other, each SIGKILLed after {PEER_LIFE_S:g} s; allocator {alloc}")
    kinds = {kind: _one_kind(kind, n, batch, env, say) for kind in KINDS}
    result = {"suite": "peers", "quick": quick, "machine": machine(), "allocator": alloc, "peers": n,
              "peer_life_s": PEER_LIFE_S, "kinds": kinds,
              "every_peer_heard": all(k["every_peer_heard"] for k in kinds.values()),
              "killed": all(k["killed"] for k in kinds.values())}

    def kib(v):
        return "n/a" if v is None else f"{v:+.2f}"

    for kind, r in kinds.items():
        say(f"{kind}: after the first {batch} peers {kib(r['growth_kib_per_peer'])} KiB of the host's RssAnon per "
            f"peer that came and went (second half of the peers {kib(r['growth_kib_per_peer_second_half'])}); "
            f"samples heard per peer {r['samples_per_peer']['min']} to {r['samples_per_peer']['max']}")
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.bench.peers")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--host", type=int, metavar="SEED_PORT")
    g.add_argument("--peer", nargs=2, type=int, metavar=("SEED_PORT", "INDEX"))
    p.add_argument("--kind", choices=KINDS, default="bare")
    args = p.parse_args(argv)
    if args.host is not None:
        host(args.host)
    else:
        peer(*args.peer, args.kind)
    return 0


if __name__ == "__main__":
    sys.exit(main())
