"""The receiving half of a link set: decode, count drops by cause, route into delay lines.

Used as the Zenoh subscriber callback of every process that reads neighbours (agents, probes).
It never raises into Zenoh's thread: every rejected message is counted in :attr:`drops`.
"""

from __future__ import annotations

import threading
from typing import Callable

from zennet import codec, keys
from zennet.codec import Sample
from zennet.delay_line import DelayLine


class Receiver:
    def __init__(self, run_id: str, lines: dict[int, DelayLine], now: Callable[[], float | None],
                 dim: int | None = None, on_accept: Callable[[Sample, float], None] | None = None) -> None:
        self.run_id, self.lines, self.now, self.dim = run_id, lines, now, dim
        self.on_accept = on_accept
        self.lock = threading.Lock()  # also guards the delay lines against the reading thread
        self.drops: dict[str, int] = {}

    def _drop(self, kind: str) -> None:
        with self.lock:
            self.drops[kind] = self.drops.get(kind, 0) + 1

    def __call__(self, zsample) -> None:
        now = self.now()
        if now is None:  # before the run clock exists
            self._drop("before_start")
            return
        try:
            s = codec.decode(zsample.payload.to_bytes(), run=self.run_id, dim=self.dim)
        except codec.CodecError as exc:
            self._drop(exc.kind)
            return
        line = self.lines.get(s.sender)
        if line is None:
            self._drop("wrong_sender")
            return
        if str(zsample.key_expr) != keys.output(self.run_id, s.sender):
            self._drop("wrong_key")  # a sample claiming another sender than its key
            return
        with self.lock:
            if line.push(s, now) and self.on_accept is not None:
                self.on_accept(s, now)
