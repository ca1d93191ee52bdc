"""``zennet bench peers``: what a long-lived Zenoh peer keeps of peers that came and went.

The soak kills an agent every 30 s, and every process that stays sees a peer go (SIGKILL, no
goodbye) and a new one come. This benchmark isolates that from the control loop: this process
opens a Zenoh peer session on loopback (as the launcher does) with one subscriber and one
liveliness subscriber, then starts ``--peers`` short-lived peer processes one after the other;
each connects, declares a liveliness token and publishes 100 samples a second for
``PEER_LIFE_S``, and is SIGKILLed. Reported: this process's anonymous resident memory (RssAnon,
/proc/self/status) after each ``BATCH`` peers, the least-squares growth per peer after the first
batch (the warm-up), and how many samples arrived from each peer (every peer must have been
heard, or the number means nothing). No designer, no MCAP, no Rerun: only Zenoh.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import threading
import time

#: how long each short-lived peer publishes before it is SIGKILLed
PEER_LIFE_S = 1.5
#: RssAnon is read after every BATCH peers
BATCH = 10
#: the key space of this benchmark (its own run id: it shares nothing with a run)
PREFIX = "zennet-bench-peers"


def peer(seed_port: int, index: int) -> None:
    """One short-lived peer: connect to the seed, declare a token, publish until killed."""
    from zennet.session import loopback, open_session

    with open_session(loopback(0, seed_port)) as session:
        token = session.liveliness().declare_token(f"{PREFIX}/alive/{index}")  # noqa: F841 (held until killed)
        pub = session.declare_publisher(f"{PREFIX}/out/{index}")
        print("up", flush=True)
        while True:
            pub.put(b"x" * 200)
            time.sleep(0.01)


def bench_peers(quick: bool, say, peers: int | None = None, batch: int = BATCH) -> dict:
    """``peers`` short-lived peers (default 120, ``quick`` 30), RssAnon read after every ``batch``."""
    from agents.bench import _machine
    from agents.memory import allocator, rss_kib
    from zennet.session import free_port, loopback, open_session

    n = peers or (3 * BATCH if quick else 12 * BATCH)
    say(f"machine: {_machine()}")
    say(f"peers: {n} short-lived Zenoh peers, one after the other, each SIGKILLed after {PEER_LIFE_S:g} s")
    heard: dict[str, int] = {}
    lock = threading.Lock()

    def on_sample(sample) -> None:
        who = str(sample.key_expr).rsplit("/", 1)[-1]
        with lock:
            heard[who] = heard.get(who, 0) + 1

    seed = free_port()
    rss: list[tuple[int, float | None]] = [(0, rss_kib(field="RssAnon"))]
    exits = []
    with open_session(loopback(seed, seed)) as session:
        sub = session.declare_subscriber(f"{PREFIX}/out/*", on_sample)
        alive = session.liveliness().declare_subscriber(f"{PREFIX}/alive/*", lambda _s: None)
        for k in range(n):
            p = subprocess.Popen([sys.executable, "-m", "agents.bench_peers", "--peer", str(seed), str(k)],
                                 stdout=subprocess.PIPE, text=True)
            if p.stdout.readline().strip() != "up":
                p.kill()
                p.wait()
                raise RuntimeError(f"peer {k} did not start (exit code {p.returncode})")
            time.sleep(PEER_LIFE_S)
            p.send_signal(signal.SIGKILL)
            exits.append(p.wait())
            time.sleep(1.0)  # its links close; the next one comes
            if (k + 1) % batch == 0:
                rss.append((k + 1, rss_kib(field="RssAnon")))
                say(f"  {k + 1:4d} peers gone: RssAnon {rss[-1][1]:.0f} KiB")
        sub.undeclare()
        alive.undeclare()
    pts = [(float(k), v) for k, v in rss if k >= batch and v is not None]
    per_peer = None
    if len(pts) >= 2:
        import numpy as np

        per_peer = float(np.polyfit([p[0] for p in pts], [p[1] for p in pts], 1)[0])
    counts = [heard.get(str(k), 0) for k in range(n)]
    result = {"suite": "peers", "quick": quick, "machine": _machine(), "allocator": allocator(), "peers": n,
              "peer_life_s": PEER_LIFE_S,
              "rss_anon_kib": rss, "growth_kib_per_peer": per_peer,
              "samples_per_peer": {"min": min(counts), "max": max(counts)}, "every_peer_heard": min(counts) > 0,
              "killed": all(code == -signal.SIGKILL for code in exits)}
    say(f"growth after the first {batch} peers ({result['allocator']}): "
        + ("n/a" if per_peer is None else f"{per_peer:+.2f} KiB of RssAnon per peer that came and went")
        + f"; samples heard per peer {min(counts)} to {max(counts)}")
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.bench_peers")
    p.add_argument("--peer", nargs=2, type=int, metavar=("SEED_PORT", "INDEX"), required=True)
    args = p.parse_args(argv)
    peer(*args.peer)
    return 0


if __name__ == "__main__":
    sys.exit(main())
