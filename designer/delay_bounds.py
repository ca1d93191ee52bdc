"""Certified delay bounds (Props 4, 5, 6 + bisection) and the exact delay margin of a network.

Three certificates of the same network condition, all exact reformulations or sound relaxations:

- ``modal``    one small LMI per distinct nonzero Laplacian eigenvalue and per decoupled block,
               tested hardest mode (largest lambda) first, stopping at the first infeasible one.
               Equivalent to the network LMI (ERRATA.md, "General").
- ``vertices`` one LMI per block with variables shared by the two vertices
               lambda in {lambda_2, lambda_max}: certifies every mode in between (affine in A1),
               at the price of some conservatism; its size does not grow with N.
- ``network``  the thesis's formulation (3.63)-(3.64) etc. on the full Nn x Nn system. Kept for
               the equivalence test and the benchmark.

The lambda = 0 mode is x' = F x (no delayed term): it is checked by its eigenvalues.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from designer import delay_lmis
from designer.bisection import DelayBound, HiEndFeasible, Step, bisect
from designer.delay_margin import delay_margin, is_hurwitz, spectral_abscissa
from designer.lmi import LmiCheck, Verdict
from designer.modal import ModalSystem

CERTIFICATES = ("modal", "vertices", "network")


class SoundnessError(RuntimeError):
    """An LMI certified a delay at or above the exact margin: a bug, never a result."""


@dataclass(frozen=True)
class ExactMargin:
    tau: float  # math.inf: stable for every fixed delay; 0.0: unstable without delay
    per_mode: tuple[tuple[float, float], ...]  # (lambda, margin of that mode)
    seconds: float

    @property
    def limiting_lambda(self) -> float:
        return min(self.per_mode, key=lambda lm: lm[1])[0]


def exact_margin(system: ModalSystem) -> ExactMargin:
    """Smallest fixed delay at which some mode x' = F x - lambda G x(t - tau) loses stability."""
    start = time.perf_counter()
    per_mode = []
    blocks = system.blocks()
    for lam in system.spectrum.values:
        if lam == 0.0:
            per_mode.append((lam, math.inf if is_hurwitz(system.F) else 0.0))
            continue
        a0, a1 = system.mode(lam)
        per_mode.append((lam, min(delay_margin(a0[np.ix_(b, b)], a1[np.ix_(b, b)]) for b in blocks)))
    return ExactMargin(min(m for _, m in per_mode), tuple(per_mode), time.perf_counter() - start)


def network_spectral_abscissa(system: ModalSystem, tau: float) -> float:
    """max Re s over every mode of the network at the fixed delay tau (minus the decay rate)."""
    blocks = system.blocks()
    out = -math.inf
    for lam in system.spectrum.values:
        a0, a1 = system.mode(lam)
        for b in blocks:
            out = max(out, spectral_abscissa(a0[np.ix_(b, b)], a1[np.ix_(b, b)], tau))
    return out


class NetworkDelayTest:
    """tau -> (verdict, detail) for one appendix-B method on the whole network, by ``certificate``."""

    def __init__(self, system: ModalSystem, method: str, n_parts: int = 1,
                 certificate: str = "modal", lap: np.ndarray | None = None) -> None:
        if certificate not in CERTIFICATES:
            raise ValueError(f"unknown certificate {certificate!r}; use one of {', '.join(CERTIFICATES)}")
        self.method, self.n_parts, self.certificate = method, n_parts, certificate
        self.label = f"{method} (n_p={n_parts})" if method == "discretized" else method
        self.node_stable = is_hurwitz(system.F)
        self._tests: list[tuple[str, delay_lmis.DelayLmi]] = []
        spec = system.spectrum
        if certificate == "network":
            if lap is None:
                raise ValueError("the network certificate needs the Laplacian")
            a0, a1 = system.network(lap)
            self._tests.append(("network", delay_lmis.build(method, a0, [a1], n_parts)))
            return
        blocks = system.blocks()
        if certificate == "vertices":
            lo, hi = spec.algebraic_connectivity, spec.lambda_max
            for b in blocks:
                f, g = system.F[np.ix_(b, b)], system.G[np.ix_(b, b)]
                self._tests.append((f"lambda in [{lo:.6g}, {hi:.6g}] block {b.tolist()}",
                                    delay_lmis.build(method, f, [-lo * g, -hi * g], n_parts)))
            return
        for lam in sorted(spec.nonzero, reverse=True):  # hardest mode first
            for b in blocks:
                a0, a1 = system.mode(lam)
                self._tests.append((f"lambda={lam:.6g} block {b.tolist()}",
                                    delay_lmis.build(method, a0[np.ix_(b, b)], [a1[np.ix_(b, b)]], n_parts)))

    @property
    def decision_variables(self) -> int:
        return sum(t.decision_variables for _, t in self._tests)

    def __call__(self, tau: float) -> tuple[LmiCheck, str]:
        seconds, unknown = 0.0, ""
        status = "optimal"
        for label, test in self._tests:
            res = test.check(tau)
            seconds += res.seconds
            if res.verdict is Verdict.INFEASIBLE:
                return LmiCheck(Verdict.INFEASIBLE, res.margin, res.status, seconds), f"{label}: infeasible"
            if res.verdict is Verdict.UNKNOWN and not unknown:
                unknown, status = f"{label}: unknown ({res.status}, t={res.margin})", res.status
        verdict = Verdict.UNKNOWN if unknown else Verdict.FEASIBLE
        return LmiCheck(verdict, None, status, seconds), unknown


def lmi_delay_bound(test: NetworkDelayTest, exact: float, tol: float = 1e-4,
                    on_step: Callable[[Step], None] | None = None) -> DelayBound:
    """Largest delay certified by ``method`` (bisection to ``tol``), searched below the exact margin.

    The search interval ends at hi = the exact margin: a certificate at hi would contradict the
    exact analysis and raises SoundnessError. For a loop stable at every
    delay, hi doubles from 1 s until the test fails (at most 1024 s).
    """
    if not test.node_stable:
        return DelayBound(None, 0.0, Verdict.INFEASIBLE, tol, (), 0.0, "A - BK is not Hurwitz")
    if exact == 0.0:
        return DelayBound(None, 0.0, Verdict.INFEASIBLE, tol, (), 0.0, "unstable without delay")
    if math.isfinite(exact):
        try:
            return _bisect_from_below(test, exact, tol, on_step)
        except HiEndFeasible as exc:
            raise SoundnessError(f"{test.label} {exc}, the exact delay margin") from exc
    hi = 1.0
    while True:
        try:
            return _bisect_from_below(test, hi, tol, on_step)
        except HiEndFeasible:
            if hi >= 1024.0:
                return DelayBound(hi, math.inf, Verdict.FEASIBLE, tol, (), 0.0,
                                  f"certified up to the search limit {hi:g} s")
            hi *= 2.0


def _bisect_from_below(test: NetworkDelayTest, hi: float, tol: float,
                       on_step: Callable[[Step], None] | None) -> DelayBound:
    """Bisection on [lo, hi], lo = hi/20, hi/400 or hi/8000: the first lo the test certifies.

    A very small lo makes 1/tau terms huge and the solve inaccurate ("unknown"), so the search
    starts at a twentieth of hi and goes lower only when that is not certified.
    """
    earlier: tuple[Step, ...] = ()
    for lo in (hi / 20, hi / 400, hi / 8000):
        res = bisect(test, lo, hi, min(tol, lo), on_step)
        res = replace(res, steps=earlier + res.steps, seconds=res.seconds + sum(s.seconds for s in earlier))
        if res.tau is not None:
            return res
        earlier = res.steps
    return res
