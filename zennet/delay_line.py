"""Receiver-side delay line of one link j -> i: samples by sample time, read at t - tau(t).

``value_at(t)`` returns the neighbour's output at the delayed time theta = t - tau(t): the latest
sample with sample time <= theta ("hold"), or the linear interpolation between it and the next
one when that has arrived ("linear"). The age actually used is reported with it, so the applied
delay error |age - tau| can be measured. The design compensates the real network latency: a sample
is only ever used once its scheduled time has come, never earlier than its target delay.

Events, all counted in :attr:`DelayLine.counters`:
- ``late``: a sample arrived after the time it was due: its latency exceeded the target delay, or
  a read already needed it (a hold read at a delayed time at or after its sample time; a linear
  read that found no later sample and held); until it came, an older sample was used. A
  ``polled`` line (an agent's) counts the second kind only;
- ``lost``: dropped by the injected, seeded ``loss`` probability;
- ``out_of_order``: a sequence number or sample time that does not increase (duplicates, rollbacks);
- ``future``: a sample time more than ``MAX_FUTURE`` ahead of its receive time, rejected (a
  hostile or broken timestamp would otherwise block every later sample as out of order);
- ``ahead``: accepted samples stamped after their receive time: the sender's clock runs ahead of
  the receiver's (an offset the clock estimate should remove);
- ``stale``: reads while the neighbour has been silent for longer than ``stale_after``; the
  policy holds the last value or drops the link (value None).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

from zennet.codec import Sample

POLICIES = ("hold", "drop")
#: seconds a sample time may lie ahead of its receive time before it is rejected as ``future``
MAX_FUTURE = 1.0
#: sample times and t - tau are sums of float periods: a sample due exactly at t - tau may compare
#: a few ulps late. Times this close count as equal (1 ns; nothing is used more than 1 ns early).
TIME_EPS = 1e-9
#: discarded samples are dropped from the lists' heads once there are more than this many
COMPACT_AT = 1024


class Used(NamedTuple):
    """What one read gives (a named tuple: several are made on every tick)."""

    value: tuple[float, ...] | None  # None: nothing usable (no sample yet, or a dropped stale link)
    sample: Sample | None  # the sample used (for "linear": the earlier of the two)
    age: float | None  # t - (sample time actually used)
    target: float  # tau(t)
    stale: bool
    later: Sample | None = None  # "linear": the later of the two samples interpolated


@dataclass
class DelayLine:
    delay: Callable[[float], float]
    interpolate: bool = False
    stale_after: float = 0.05
    stale_policy: str = "hold"
    capacity: int = 4096
    loss: float = 0.0
    seed: int = 0
    #: the reader takes samples in just before each read (an agent's tick): a receive time is
    #: then a read's time, up to a period after the arrival, and a sample is late only when an
    #: earlier read needed it (the latency rule would count the ones first needed right then)
    polled: bool = False
    counters: dict = field(default_factory=lambda: {"received": 0, "late": 0, "lost": 0,
                                                     "out_of_order": 0, "future": 0, "ahead": 0, "stale": 0})

    def __post_init__(self) -> None:
        if self.stale_policy not in POLICIES:
            raise ValueError(f"stale_policy must be one of {', '.join(POLICIES)}")
        if not 0 <= self.loss < 1:
            raise ValueError("loss must be a probability in [0, 1)")
        self._rng = np.random.default_rng(self.seed)
        # lists, read from _start on: bisect and indexing in C (a deque's middle is a walk, and an
        # agent's own history, read at every link's delay, is never pruned); compacted now and then
        self._times: list[float] = []
        self._samples: list[Sample] = []
        self._start = 0
        self._last_seq = -1
        self._last_recv: float | None = None
        self._max_theta = -np.inf  # the latest delayed time read so far
        self._held = False  # a linear read had to hold: the next sample to arrive was needed

    def push(self, sample: Sample, recv_time: float) -> bool:
        """Store an arrived sample (False when dropped: injected loss or out of order)."""
        if self.loss and self._rng.random() < self.loss:
            self.counters["lost"] += 1
            return False
        if not sample.t - recv_time <= MAX_FUTURE:
            self.counters["future"] += 1
            return False
        if sample.seq <= self._last_seq or (self._times and sample.t <= self._times[-1]):
            self.counters["out_of_order"] += 1
            return False
        if sample.t > recv_time + TIME_EPS:
            self.counters["ahead"] += 1
        self._last_seq = sample.seq
        self._last_recv = recv_time
        self.counters["received"] += 1
        needed = sample.t <= self._max_theta + TIME_EPS or self._held
        self._held = False
        if needed or (not self.polled and recv_time - sample.t > self.delay(recv_time)):
            self.counters["late"] += 1
        self._times.append(sample.t)
        self._samples.append(sample)
        excess = len(self._times) - self._start - self.capacity
        if excess > 0:
            self._discard_to(self._start + excess)
        return True

    def _discard_to(self, start: int) -> int:
        """Discard the samples before index ``start``; returns the shift of the indices (non-zero
        when the lists were compacted)."""
        if start > COMPACT_AT and 2 * start > len(self._times):
            del self._times[:start]
            del self._samples[:start]
            self._start = 0
            return start
        self._start = start
        return 0

    def value_at(self, t: float, tau: float | None = None, prune: bool = True) -> Used:
        """The output at t - tau (tau = the line's own schedule unless given). With ``prune`` the
        samples before the one used are discarded: theta = t - tau(t) never decreases when
        |dtau/dt| < 1. Reads at other delays (an agent's own history) pass ``prune=False``."""
        tau = float(self.delay(t)) if tau is None else float(tau)
        stale = self._last_recv is None or t - self._last_recv > self.stale_after
        if stale and self._last_recv is not None:
            self.counters["stale"] += 1
            if self.stale_policy == "drop":
                return Used(None, None, None, tau, True)
        theta = t - tau
        self._max_theta = max(self._max_theta, theta)
        k = bisect.bisect_right(self._times, theta + TIME_EPS, self._start) - 1
        if k < self._start:
            return Used(None, None, None, tau, stale)
        if prune and k - 1 > self._start:  # keep the one before the sample used
            k -= self._discard_to(k - 1)
        s = self._samples[k]
        if self.interpolate and k + 1 < len(self._samples) and theta > s.t + TIME_EPS:
            nxt = self._samples[k + 1]
            w = (theta - s.t) / (nxt.t - s.t)
            value = tuple(a + w * (b - a) for a, b in zip(s.y, nxt.y))
            return Used(value, s, tau, tau, stale, nxt)
        if self.interpolate and theta > s.t + TIME_EPS:
            self._held = True  # linear wanted the next sample, which has not come
        return Used(s.y, s, t - s.t, tau, stale)

    def __len__(self) -> int:
        """The samples kept (at most ``capacity``)."""
        return len(self._times) - self._start

    @property
    def last_receive_time(self) -> float | None:
        return self._last_recv
