"""Target-delay schedules tau(t) for the ``[delay]`` section: fixed, sinusoid, uniform, trace.

Pure and seeded: the same parameters give the same realisation, in the offline simulator and in
the receiver-side delay lines alike. Every schedule keeps |dtau/dt| < 1, so that the delayed time
t - tau(t) never runs backwards and samples are used in order (the time-delay theory's standing
assumption); constructors reject parameters that break it.

- ``FixedDelay(tau)``
- ``SinusoidDelay(mean, amplitude, omega, phase)``: tau(t) = mean + amplitude cos(omega t + phase)
- ``UniformDelay(low, high, hold, max_rate, seed)``: a bounded-rate random walk. Every ``hold``
  seconds a new knot is drawn uniformly from the part of [low, high] reachable at slope
  ``max_rate``; tau is linear between knots. The first knot is uniform on [low, high].
- ``TraceDelay(times, taus)``: linear interpolation of measured (t, tau) pairs, held at the ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class DelayModelError(ValueError):
    """Parameters that would make a delay schedule invalid (negative, or |dtau/dt| >= 1)."""


@dataclass(frozen=True)
class FixedDelay:
    tau: float

    def __post_init__(self) -> None:
        if not (self.tau >= 0 and math.isfinite(self.tau)):
            raise DelayModelError(f"tau must be a finite number >= 0, got {self.tau}")

    @property
    def tau_max(self) -> float:
        return self.tau

    @property
    def tau_min(self) -> float:
        return self.tau

    def __call__(self, t: np.ndarray | float) -> np.ndarray | float:
        if isinstance(t, (float, int)):  # the delay lines' per-sample call: no numpy on the hot path
            return self.tau
        return np.full_like(np.asarray(t, dtype=float), self.tau) if np.ndim(t) else self.tau


@dataclass(frozen=True)
class SinusoidDelay:
    mean: float
    amplitude: float
    omega: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.amplitude < 0 or self.omega < 0:
            raise DelayModelError("amplitude and omega must be >= 0")
        if self.mean - self.amplitude < 0:
            raise DelayModelError(f"mean - amplitude = {self.mean - self.amplitude:g} < 0: the delay "
                                  "would go negative; raise mean or lower amplitude")
        if self.amplitude * self.omega >= 1:
            raise DelayModelError(f"amplitude * omega = {self.amplitude * self.omega:g} >= 1: the delay "
                                  "would change faster than time; lower amplitude or omega")

    @property
    def tau_max(self) -> float:
        return self.mean + self.amplitude

    @property
    def tau_min(self) -> float:
        return self.mean - self.amplitude

    def __call__(self, t):
        return self.mean + self.amplitude * np.cos(self.omega * np.asarray(t, dtype=float) + self.phase)


@dataclass(frozen=True)
class UniformDelay:
    low: float
    high: float
    hold: float
    seed: int = 1
    max_rate: float = 0.5
    horizon: float = 3600.0
    _knots: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not 0 <= self.low <= self.high:
            raise DelayModelError(f"need 0 <= low <= high, got low = {self.low}, high = {self.high}")
        if not self.hold > 0:
            raise DelayModelError(f"hold must be > 0 s, got {self.hold}")
        if not 0 < self.max_rate < 1:
            raise DelayModelError(f"max_rate must be in (0, 1), got {self.max_rate}")
        rng = np.random.default_rng(self.seed)
        count = int(math.ceil(self.horizon / self.hold)) + 2
        knots = np.empty(count)
        knots[0] = rng.uniform(self.low, self.high)
        step = self.max_rate * self.hold
        for k in range(1, count):
            lo, hi = max(self.low, knots[k - 1] - step), min(self.high, knots[k - 1] + step)
            knots[k] = rng.uniform(lo, hi)
        object.__setattr__(self, "_knots", knots)

    @property
    def tau_max(self) -> float:
        return self.high

    @property
    def tau_min(self) -> float:
        return self.low

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        grid = np.arange(self._knots.size) * self.hold
        if np.any(t > grid[-1]):
            raise DelayModelError(f"uniform delay realised only up to {grid[-1]:g} s")
        out = np.interp(t, grid, self._knots)
        return out if out.ndim else float(out)


@dataclass(frozen=True)
class TraceDelay:
    times: tuple[float, ...]
    taus: tuple[float, ...]

    def __post_init__(self) -> None:
        t, tau = np.asarray(self.times, float), np.asarray(self.taus, float)
        if t.ndim != 1 or t.size < 1 or t.size != tau.size:
            raise DelayModelError("a delay trace needs matching, non-empty t and tau columns")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(tau))):
            raise DelayModelError("a delay trace must not contain NaN or infinite values")
        if np.any(np.diff(t) <= 0):
            raise DelayModelError("trace times must be strictly increasing")
        if np.any(tau < 0):
            raise DelayModelError("trace delays must be >= 0")
        if t.size > 1 and np.max(np.abs(np.diff(tau) / np.diff(t))) >= 1:
            raise DelayModelError("the trace's delay changes faster than time (|dtau/dt| >= 1)")

    @property
    def tau_max(self) -> float:
        return float(max(self.taus))

    @property
    def tau_min(self) -> float:
        return float(min(self.taus))

    def __call__(self, t):
        out = np.interp(np.asarray(t, dtype=float), self.times, self.taus)
        return out if np.ndim(out) else float(out)


DelayModel = FixedDelay | SinusoidDelay | UniformDelay | TraceDelay


def per_link_models(base: DelayModel, links: list[tuple[int, int]], seed: int) -> dict[tuple[int, int], DelayModel]:
    """Independent realisations per directed link (i <- j): new seeds for ``uniform``, random phases
    for ``sinusoid``; ``fixed`` and ``trace`` are the same on every link."""
    rng = np.random.default_rng(seed)
    out: dict[tuple[int, int], DelayModel] = {}
    for k, link in enumerate(links):
        if isinstance(base, UniformDelay):
            out[link] = UniformDelay(base.low, base.high, base.hold, seed=seed * 100003 + k + 1,
                                     max_rate=base.max_rate, horizon=base.horizon)
        elif isinstance(base, SinusoidDelay):
            out[link] = SinusoidDelay(base.mean, base.amplitude, base.omega, float(rng.uniform(0, 2 * np.pi)))
        else:
            out[link] = base
    return out


KINDS = ("fixed", "sinusoid", "uniform", "trace")


def build(kind: str, params: dict, horizon: float = 3600.0,
          trace: tuple[tuple[float, ...], tuple[float, ...]] | None = None) -> DelayModel:
    """The schedule of a ``[delay]`` section: ``kind`` and its keys (tau | mean, amplitude, omega |
    low, high, hold, seed, max_rate | a (t, tau) trace)."""
    if kind == "fixed":
        return FixedDelay(params.get("tau", 0.0))
    if kind == "sinusoid":
        return SinusoidDelay(params["mean"], params["amplitude"], params["omega"])
    if kind == "uniform":
        return UniformDelay(params["low"], params["high"], params["hold"], seed=params.get("seed", 1),
                            max_rate=params.get("max_rate", 0.5), horizon=horizon + 1.0)
    if kind == "trace":
        if trace is None:
            raise DelayModelError("a trace delay needs its (t, tau) columns")
        return TraceDelay(*trace)
    raise DelayModelError(f"unknown delay kind {kind!r}; use one of {', '.join(KINDS)}")
