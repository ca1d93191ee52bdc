"""What the run's two listening processes share: the recorder (:mod:`agents.recorder`, the wire
log) and the viewer (:mod:`agents.viewer`, the live Rerun view).

Each opens its own Zenoh session, subscribes, and lets the Zenoh callbacks only enqueue
``(kind, key, payload, receive time)``; its main thread handles the queue until SIGTERM or SIGINT
(sent by the launcher after the agents end; taken as a :class:`zennet.session.StopRequest`, so
that no write is cut in the middle) or until the launcher's liveliness token is gone (a killed
launcher would leave it running forever), then handles what had already arrived.
"""

from __future__ import annotations

import argparse
import queue
from typing import Callable, Iterable

from agents.launch import StartSignal
from zennet.clock import RunClock

#: how long the main thread waits for an item before it calls ``idle`` and looks at the launcher
POLL_S = 0.2


def parse_args(prog: str, argv=None, rerun_default: str | None = None) -> argparse.Namespace:
    """``--rundir --port --seed-port --run-id`` (and ``--rerun`` when ``rerun_default`` is given)."""
    from zennet.session import add_port_arguments

    p = argparse.ArgumentParser(prog=prog)
    p.add_argument("--rundir", required=True)
    add_port_arguments(p)
    p.add_argument("--run-id", required=True)
    if rerun_default is not None:
        p.add_argument("--rerun", default=rerun_default, help="save | spawn | connect=URL")
    return p.parse_args(argv)


class Inbox:
    """The queue between the Zenoh callbacks and the main thread; items carry the receive time on
    the run clock (None before t0 is known)."""

    def __init__(self, signal: StartSignal) -> None:
        self.signal = signal
        self._queue: queue.SimpleQueue = queue.SimpleQueue()

    def now(self) -> float | None:
        t0 = self.signal.t0
        return None if t0 is None else RunClock(t0=t0).now()

    def callback(self, kind: str) -> Callable:
        """A Zenoh subscriber callback that enqueues ``(kind, key, payload bytes, receive time)``."""
        def put(sample) -> None:
            self._queue.put((kind, str(sample.key_expr), sample.payload.to_bytes(), self.now()))
        return put

    def on_alive(self, sample) -> None:
        """Liveliness callback: ``("event", key, b"alive" | b"lost", receive time)``."""
        import zenoh

        what = b"alive" if sample.kind == zenoh.SampleKind.PUT else b"lost"
        self._queue.put(("event", str(sample.key_expr), what, self.now()))

    def serve(self, handle: Callable, stops: Iterable, idle: Callable[[], None] | None = None) -> None:
        """Hand each item to ``handle`` until one of ``stops`` is set (anything with ``is_set()``:
        the launcher gone, a :class:`zennet.session.StopRequest`), then every item that had
        already arrived. An exception from ``handle`` ends it at once, nothing more handled."""
        while not any(s.is_set() for s in stops):
            try:
                item = self._queue.get(timeout=POLL_S)
            except queue.Empty:
                if idle is not None:
                    idle()
                continue
            handle(item)
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            handle(item)


def listen(net, run: str, inbox: Inbox, data_key: str, kind: str, token_key: str, handle: Callable,
           stop, idle: Callable[[], None] | None = None) -> None:
    """The listening process's session: t0 and the launcher's liveliness (``inbox.signal``),
    ``data_key`` as ``kind`` items, the agents' liveliness as events, its own liveliness token
    ``token_key`` (the launcher's barrier waits for it); :meth:`Inbox.serve` until the launcher is
    gone or ``stop`` is set; everything undeclared and the session closed after, also on an error."""
    from zennet import keys
    from zennet.session import open_session

    with open_session(net) as session:
        subs = [*inbox.signal.declare(session, run),
                session.declare_subscriber(data_key, inbox.callback(kind)),
                session.liveliness().declare_subscriber(keys.all_alive(run), inbox.on_alive, history=True)]
        token = session.liveliness().declare_token(token_key)
        try:
            inbox.serve(handle, (inbox.signal.launcher_gone, stop), idle=idle)
        finally:
            token.undeclare()
            for s in subs:
                s.undeclare()


def liveliness_event(key: str, data: bytes, received: float | None, end: float) -> tuple[int, float, str]:
    """(agent, run time, kind) of a liveliness event: the time is -1 before t0 (the start-up
    barrier); a "lost" at or after ``end``, the run's last tick, is "finished" (the normal end)."""
    agent = int(key.rsplit("/", 1)[-1])
    t = -1.0 if received is None else received
    what = data.decode()
    if what == "lost" and t >= end:
        what = "finished"
    return agent, t, what
