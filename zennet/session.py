"""Zenoh sessions: the embedded loopback default, overrides for several hosts, clean shutdown.

Embedded default (no router, no multicast): each process is a Zenoh *peer* that listens on its own
port on 127.0.0.1 and connects to a seed peer; gossip spreads the other peers, multicast scouting
is off, and connection retries are fast. It needs nothing but ``lo``.

For several machines a :class:`NetworkConfig` gives the mode (``peer`` | ``client``), ``listen``
and ``connect`` endpoints, or a raw Zenoh config file (JSON5); ``zennet router`` starts a Zenoh
router from the eclipse-zenoh wheel itself.

Sessions are context managers, and :func:`install_signal_handlers` turns SIGTERM/SIGINT into
SystemExit, so that subscribers and sessions are always undeclared and closed (a callback
subscriber left open can hang the interpreter at exit). A process that writes files turns them
into a :class:`StopRequest` its loop checks instead, so that no write is cut in the middle.
"""

from __future__ import annotations

import json
import os
import signal
import socket
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator

import zenoh

MODES = ("peer", "client", "router")


@dataclass(frozen=True)
class NetworkConfig:
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config_file: str | None = None
    extra: dict = field(default_factory=dict)  # further "path": value pairs for the Zenoh config

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"network mode must be one of {', '.join(MODES)}, got {self.mode!r}")


def loopback(port: int = 0, seed_port: int | None = None) -> NetworkConfig:
    """The embedded default: listen on 127.0.0.1:port, connect to the seed on 127.0.0.1:seed_port.

    ``port`` 0 (every process but the seed): the kernel picks a free port when Zenoh binds, and
    gossip advertises the bound one. A port picked beforehand (:func:`free_port`) can be taken in
    between, by another socket or an outgoing connection's ephemeral port ("Address already in use")."""
    connect = () if seed_port is None or seed_port == port else (f"tcp/127.0.0.1:{seed_port}",)
    return NetworkConfig("peer", (f"tcp/127.0.0.1:{port}",), connect)


def zenoh_config(net: NetworkConfig) -> zenoh.Config:
    if net.config_file:
        cfg = zenoh.Config.from_file(net.config_file)
    else:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", json.dumps(net.mode))
        cfg.insert_json5("listen/endpoints", json.dumps(list(net.listen)))
        cfg.insert_json5("connect/endpoints", json.dumps(list(net.connect)))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("scouting/gossip/enabled", "true")
        cfg.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 1.5}))
    for path, value in net.extra.items():
        cfg.insert_json5(path, json.dumps(value))
    return cfg


#: Zenoh's runtimes (rx, tx, acc, net, app: five thread pools by default) handed over to one
#: worker thread, which lowers a bare agent's CPU per tick (``zennet bench emulation``'s floor
#: row; docs/benchmarks.md). For processes that only publish,
#: subscribe and ask short queries (the agents): a launcher serving files from a queryable while
#: it asks for others' stops getting replies on one thread.
ONE_RUNTIME_THREAD = ("(rx: (handover: app), acc: (handover: app), net: (handover: app), tx: (handover: app), "
                      "app: (worker_threads: 1))")


def use_one_runtime_thread() -> None:
    """Run this process's Zenoh on one runtime thread (:data:`ONE_RUNTIME_THREAD`), unless the
    environment sets ``ZENOH_RUNTIME`` already. Call it before the first session is opened: Zenoh
    reads the variable once."""
    os.environ.setdefault("ZENOH_RUNTIME", ONE_RUNTIME_THREAD)


@contextmanager
def open_session(net: NetworkConfig) -> Iterator[zenoh.Session]:
    session = zenoh.open(zenoh_config(net))
    try:
        yield session
    finally:
        session.close()


def install_signal_handlers() -> None:
    """SIGTERM and SIGINT raise SystemExit, so every ``with`` block and ``finally`` runs."""

    def handler(signum, _frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


class StopRequest:
    """SIGTERM and SIGINT as a request instead of an exception, from :meth:`install` until
    :meth:`restore`: for a process that writes a file, so that no SystemExit lands in the middle of
    a write (an MCAP writer interrupted between a chunk and its index finishes a file whose summary
    does not match its chunks). Its loop checks :meth:`is_set` between writes and ends there."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict = {}

    def _handler(self, signum, _frame) -> None:
        self.signum = signum

    def install(self) -> "StopRequest":
        self._old = {s: signal.signal(s, self._handler) for s in (signal.SIGTERM, signal.SIGINT)}
        return self

    def restore(self) -> None:
        """The handlers from before :meth:`install` again (a request already made is kept)."""
        for s, old in self._old.items():
            signal.signal(s, old)
        self._old = {}

    def is_set(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str | None:
        """The signal's name (``SIGTERM``); None: no request."""
        return None if self.signum is None else signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int | None:
        """128 + the signal's number, as a shell reports a process ended by it; None: no request."""
        return None if self.signum is None else 128 + self.signum


def add_port_arguments(parser) -> None:
    """``--port`` (this process's listen port on 127.0.0.1, default 0: the kernel's pick, see
    :func:`loopback`) and ``--seed-port`` (required): the embedded network of a run's processes."""
    parser.add_argument("--port", type=int, default=0,
                        help="listen port on 127.0.0.1 (embedded network); 0, the default: any free port")
    parser.add_argument("--seed-port", type=int, required=True)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now, for the seed a process binds at once; others
    listen on port 0 instead (see :func:`loopback`)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def declare_reliable_publisher(session: zenoh.Session, key: str):
    """A publisher with reliable delivery and blocking congestion control: nothing is dropped
    silently, a slow reader slows the writer."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE)
