"""Clocks: CLOCK_MONOTONIC on one machine, and an NTP-style offset estimate across machines.

The run clock is seconds since the start barrier t0 on CLOCK_MONOTONIC (``time.monotonic``), which
never jumps. Across machines each agent estimates the offset of the launcher's clock from its own
by request/reply exchanges (sent at t1 on its clock, stamped t2 by the server, received at t3):

    offset = t2 - (t1 + t3) / 2,   error <= (t3 - t1) / 2,

taking the exchange with the smallest round trip (the least queueing), as NTP does.
"""

from __future__ import annotations

import time
from dataclasses import dataclass


def monotonic() -> float:
    return time.monotonic()


@dataclass(frozen=True)
class RunClock:
    """Run time = monotonic time - t0 + offset (offset: the estimate of the reference clock)."""

    t0: float
    offset: float = 0.0

    def now(self) -> float:
        return monotonic() + self.offset - self.t0

    def to_local(self, run_time: float) -> float:
        """The local monotonic time at which the run clock reads ``run_time``."""
        return run_time + self.t0 - self.offset


@dataclass(frozen=True)
class OffsetEstimate:
    offset: float  # reference clock minus local clock, seconds
    error_bound: float  # half the best round trip
    exchanges: int


def estimate_offset(exchanges: list[tuple[float, float, float]]) -> OffsetEstimate:
    """From (t1 local send, t2 reference stamp, t3 local receive) triples, NTP's min-RTT choice."""
    valid = [(t1, t2, t3) for t1, t2, t3 in exchanges if t3 >= t1]
    if not valid:
        raise ValueError("no usable clock exchange (every reply came back before its request)")
    t1, t2, t3 = min(valid, key=lambda e: e[2] - e[0])
    return OffsetEstimate(t2 - 0.5 * (t1 + t3), 0.5 * (t3 - t1), len(valid))


def serve_clock(session, run_id: str, clock: RunClock):
    """Declare the reference clock's queryable: every query is answered with the run time now."""
    from zennet import keys

    def on_query(query) -> None:
        query.reply(keys.clock(run_id), repr(clock.now()).encode())

    return session.declare_queryable(keys.clock(run_id), on_query)


def measure_offset(session, run_id: str, local: RunClock, exchanges: int = 8,
                   timeout: float = 1.0) -> OffsetEstimate:
    """Offset of the reference run clock from ``local``, by ``exchanges`` queries (min round trip)."""
    from zennet import keys

    samples = []
    for _ in range(exchanges):
        t1 = local.now()
        for reply in session.get(keys.clock(run_id), timeout=timeout):
            if reply.ok is not None:
                t3 = local.now()
                samples.append((t1, float(reply.ok.payload.to_bytes().decode()), t3))
                break
    if not samples:
        raise TimeoutError(f"no reply from the reference clock of run {run_id!r} within {timeout} s")
    return estimate_offset(samples)


def offset_with_retry(session, run_id: str, local: RunClock, attempts: int = 20,
                      wait: float = 0.2) -> OffsetEstimate:
    """:func:`measure_offset`, retried while the reference clock is not up yet."""
    import time

    for _ in range(attempts):
        try:
            return measure_offset(session, run_id, local, exchanges=8, timeout=0.5)
        except TimeoutError:
            time.sleep(wait)
    raise TimeoutError(f"no reference clock for run {run_id!r}")
