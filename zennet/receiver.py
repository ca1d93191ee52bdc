"""The receiving half of a link set: decode, count drops by cause, route into delay lines.

Agents poll it at every tick (:meth:`Receiver.drain`); probes use it as their Zenoh subscriber
callback. It never raises: every rejected message is counted in :attr:`drops`.
"""

from __future__ import annotations

import threading
from typing import Callable

from zennet import codec, keys
from zennet.codec import Sample
from zennet.delay_line import DelayLine


class Receiver:
    """Routes samples into the delay lines: as a Zenoh callback (``__call__``, any thread: it takes
    :attr:`lock`), or polled (:meth:`drain`, from the reading thread itself, which then needs no
    lock and no Python code runs on Zenoh's threads)."""

    def __init__(self, run_id: str, lines: dict[int, DelayLine], now: Callable[[], float | None],
                 dim: int | None = None, on_accept: Callable[[Sample, float], None] | None = None) -> None:
        self.run_id, self.lines, self.now, self.dim = run_id, lines, now, dim
        self.on_accept = on_accept
        self._keys = {j: keys.output(run_id, j) for j in lines}  # the key each sender must publish on
        self.lock = threading.Lock()  # also guards the delay lines against the reading thread
        self.drops: dict[str, int] = {}

    def _drop(self, kind: str) -> None:
        with self.lock:
            self.drops[kind] = self.drops.get(kind, 0) + 1

    def _decode(self, data: bytes) -> Sample | None:
        try:
            return codec.decode(data, run=self.run_id, dim=self.dim)
        except codec.CodecError as exc:
            self._drop(exc.kind)
            return None

    def __call__(self, zsample) -> None:
        now = self.now()
        if now is None:  # before the run clock exists
            self._drop("before_start")
            return
        s = self._decode(zsample.payload.to_bytes())
        if s is None:
            return
        line = self.lines.get(s.sender)
        if line is None:
            self._drop("wrong_sender")
            return
        if str(zsample.key_expr) != self._keys[s.sender]:
            self._drop("wrong_key")  # a sample claiming another sender than its key
            return
        with self.lock:
            if line.push(s, now) and self.on_accept is not None:
                self.on_accept(s, now)

    def drain(self, subscribers: dict[int, object]) -> None:
        """Take in what each channel subscriber holds (sender j -> the subscriber of j's key alone),
        each stamped with the time it is taken in: the reader polls just before it reads. (One
        stamp for the whole drain would date a sample that arrives during it before its own
        sample time, and count it ``ahead``.)"""
        for j, sub in subscribers.items():
            while (zsample := sub.try_recv()) is not None:
                now = self.now()
                s = self._decode(zsample.payload.to_bytes())
                if s is None:
                    continue
                if s.sender != j:
                    self._drop("wrong_key")  # a sample claiming another sender than its key
                    continue
                if self.lines[j].push(s, now) and self.on_accept is not None:
                    self.on_accept(s, now)
