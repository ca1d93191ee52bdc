"""Certified delay bounds (Props 4, 5, 6 + bisection) and the exact delay margin of a network.

Three certificates of the same network condition, all exact reformulations or sound relaxations:

- ``modal``    one small LMI per distinct nonzero Laplacian eigenvalue and per decoupled block,
               tested hardest mode (largest lambda) first, stopping at the first one not
               certified. Equivalent to the network LMI (docs/readings.md#g-modal).
- ``vertices`` one LMI per block with variables shared by the two vertices
               lambda in {lambda_2, lambda_max}: certifies every mode in between (affine in A1),
               at the price of some conservatism; its size does not grow with N.
- ``network``  the thesis's formulation (3.63)-(3.64) etc. on the full Nn x Nn system. Kept for
               the equivalence test and the benchmark.

The lambda = 0 mode is x' = F x (no delayed term): it is checked by its eigenvalues.

Public: :func:`delay_bound` (one certificate of a general pair (A0, A1), as one call) and
:func:`network_delay_bounds` (every asked-for certificate and the exact margin of a design's
closed loop: what ``zennet design`` reports).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from designer import arrays, delay_lmis
from designer.bisection import DelayBound, HiEndFeasible, Step, bisect
from designer.characteristic import delay_margin, is_hurwitz, spectral_abscissa
from designer.errors import InputError, SoundnessError
from designer.lmi import LmiCheck, Verdict
from designer.modal import ModalSystem
from designer.timing import Progress, quiet, timed

CERTIFICATES = ("modal", "vertices", "network")
#: the delay tests a design can be analysed with: the three certificates of appendix B, the exact margin
DELAY_METHODS = ("implicit", "discretized", "descriptor", "exact")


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
        per_mode.append((lam, min(delay_margin(a0[np.ix_(b, b)], a1[np.ix_(b, b)]).tau for b in blocks)))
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
        """Every mode (hardest first) until one is not certified: the network is certified at tau
        only if all are."""
        seconds = 0.0
        for label, test in self._tests:
            res = test.check(tau)
            seconds += res.seconds
            if res.verdict is not Verdict.FEASIBLE:
                return (LmiCheck(res.verdict, res.margin, res.status, seconds),
                        f"{label}: not certified ({res.status}, t={res.margin})")
        return LmiCheck(Verdict.FEASIBLE, None, "optimal", seconds), ""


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


class PairDelayTest:
    """tau -> (verdict, detail) for one appendix-B method on a general pair x' = A0 x + A1 x(t - tau)."""

    node_stable = True  # no lambda = 0 mode: stability at tau = 0 is the exact margin's business

    def __init__(self, a0: np.ndarray, a1: np.ndarray, method: str, n_parts: int = 1) -> None:
        self.method, self.n_parts = method, n_parts
        self.label = f"{method} (n_p={n_parts})" if method == "discretized" else method
        self._lmi = delay_lmis.build(method, a0, [a1], n_parts)

    @property
    def decision_variables(self) -> int:
        return self._lmi.decision_variables

    def __call__(self, tau: float) -> tuple[LmiCheck, str]:
        res = self._lmi.check(tau)
        return res, "" if res.verdict is Verdict.FEASIBLE else f"{res.verdict.value} ({res.status})"


def delay_bound(A0, A1, method: str = "discretized", *, n_parts: int = 1, tol: float = 1e-4,
                on_step: Callable[[Step], None] | None = None) -> DelayBound:
    """Largest delay certified stable for x'(t) = A0 x(t) + A1 x(t - tau), by one LMI of appendix B.

    ``method`` is ``"implicit"`` (Proposition 4, fixed delay), ``"discretized"`` (Proposition 5,
    Gu's discretized functional with ``n_parts`` partitions, fixed delay) or ``"descriptor"``
    (Proposition 6, every delay 0 <= tau(t) <= tau_m). Bisection to ``tol`` (s) below the exact
    delay margin; an LMI that certifies the margin itself raises :class:`SoundnessError`.

    Parameters
    ----------
    A0, A1 : array_like, (n, n)
        The undelayed and delayed system matrices.
    method : {"implicit", "discretized", "descriptor"}
        The certificate: Proposition 4, 5 or 6.
    n_parts : int
        Partitions of the delay interval for ``"discretized"`` (more: a tighter bound, a larger LMI).
    tol : float
        The bisection's tolerance in seconds, in (0, 1).
    on_step : callable, optional
        Called with every bisection :class:`Step` (its delay, verdict and solve time).

    Returns
    -------
    DelayBound
        ``tau`` (None where nothing is certified), the smallest delay not certified, and every
        bisection step; ``float(bound)`` is ``tau``.

    Examples
    --------
    >>> b = delay_bound([[-2, 0], [0, -0.9]], [[-1, 0], [-1, -1]], "discretized", n_parts=1)
    >>> round(b.tau, 4)
    6.0593
    """
    a0 = arrays.matrix("A0", A0)
    a1 = arrays.matrix("A1", A1, a0.shape)
    if method not in delay_lmis.METHODS:
        raise InputError(f"method: unknown {method!r}; use one of {', '.join(delay_lmis.METHODS)}")
    if not 0 < tol < 1:
        raise InputError(f"tol: bisection tolerance must be in (0, 1) s, got {tol}")
    exact = delay_margin(a0, a1).tau
    return lmi_delay_bound(PairDelayTest(a0, a1, method, n_parts), exact, tol, on_step)


@dataclass(frozen=True)
class NetworkDelayBounds:
    """The delay analysis of a network loop: exact margin over its modes and certified bounds.

    ``bounds`` is keyed ``implicit``, ``discretized_np<k>``, ``descriptor``; :meth:`to_dict` gives
    the design.json keys ``delay_bounds`` (seconds, null when not asked for, "inf" for every
    delay), ``exact_margin_per_mode``, ``decision_variables`` and ``delay_bound_details``."""

    exact: ExactMargin | None
    bounds: dict[str, DelayBound]
    decision_variables: dict[str, int]
    certificate: str
    n_parts: tuple[int, ...]
    tol: float
    timings: dict[str, float] = field(default_factory=dict)

    def taus(self) -> dict[str, float | str | None]:
        """The design.json ``delay_bounds`` object."""
        return delay_bounds_json(self.n_parts, self.bounds, self.exact)

    def to_dict(self) -> dict[str, Any]:
        return {"delay_bounds": self.taus(), "exact_margin_per_mode": exact_per_mode_json(self.exact),
                "decision_variables": self.decision_variables,
                "delay_bound_details": {k: b.as_dict() for k, b in self.bounds.items()}}


def network_delay_bounds(design, methods: tuple[str, ...] = DELAY_METHODS, *, n_parts: tuple[int, ...] = (1, 2),
                         tol: float = 1e-4, certificate: str = "modal",
                         progress: Progress | None = None) -> NetworkDelayBounds:
    """Certified delay bounds and the exact delay margin of a design's closed loop (3.60)-(3.62).

    ``design`` is a :func:`designer.distributed_lqr` or :func:`designer.delay_lqr` result (its
    ``loop``: every mode x_l' = F x_l - lambda_l G x_l(t - tau)). ``methods`` is any of
    ``implicit``, ``discretized`` (once per ``n_parts``), ``descriptor`` and ``exact``; the exact
    margin is always computed when a bound is asked for, since it ends every bisection.
    ``certificate`` is ``modal`` (one LMI per mode), ``vertices`` (one LMI for every mode between
    lambda_2 and lambda_max) or ``network`` (the thesis's Nn x Nn form).

    Parameters
    ----------
    design : DistributedLqrDesign or DelayLqrDesign
        The design whose closed loop is analysed.
    methods : tuple of str
        The bounds (and ``exact``) to compute; all of them by default.
    n_parts : tuple of int
        The partitions of each ``discretized`` bound.
    tol : float
        The bisection's tolerance in seconds.
    certificate : {"modal", "vertices", "network"}
        How the network's LMI is posed.
    progress : callable, optional
        Called with one line of text per bound and per bisection step.

    Returns
    -------
    NetworkDelayBounds
        ``exact`` (the :class:`ExactMargin` over the modes, None without ``exact`` in
        ``methods``), ``bounds`` (a :class:`DelayBound` per key) and ``to_dict()``, the
        design.json keys.

    Examples
    --------
    >>> from designer import distributed_lqr
    >>> d = distributed_lqr([[0, 1], [0, 0]], [[0], [1]], [[1, -1], [-1, 1]], 1.0, 1.0, 1.0)
    >>> nb = network_delay_bounds(d, ("implicit", "exact"))
    >>> 0 < nb.bounds["implicit"].tau < nb.exact.tau
    True
    """
    unknown = [m for m in methods if m not in DELAY_METHODS]
    if unknown:
        raise InputError(f"methods: unknown {unknown[0]!r}; use any of {', '.join(DELAY_METHODS)}")
    if certificate not in CERTIFICATES:
        raise InputError(f"certificate: unknown {certificate!r}; use one of {', '.join(CERTIFICATES)}")
    say = progress or quiet
    timings: dict[str, float] = {}
    system, lap = design.loop, design.laplacian
    exact = None
    if methods:
        exact = timed(timings, "exact", lambda: exact_margin(system))
        say(f"exact delay margin {exact.tau:.6g} s (limiting lambda = {exact.limiting_lambda:.6g})")
    bounds: dict[str, DelayBound] = {}
    dof: dict[str, int] = {}
    for method, parts in _bound_runs(methods, n_parts):
        key = f"discretized_np{parts}" if method == "discretized" else method
        say(f"{key}: bisection to {tol:g} s ({certificate} certificate)")
        test = NetworkDelayTest(system, method, parts, certificate, lap)
        bound = timed(timings, key, lambda t=test, k=key: lmi_delay_bound(t, exact.tau, tol, _step_reporter(say, k)))
        bounds[key], dof[key] = bound, test.decision_variables
        say(f"{key}: {bound.tau if bound.tau is None else f'{bound.tau:.6f}'} s "
            f"({len(bound.steps)} steps, {bound.seconds:.2f} s)")
    return NetworkDelayBounds(exact if "exact" in methods else None, bounds, dof, certificate,
                              tuple(n_parts), tol, timings)


def _bound_runs(methods: tuple[str, ...], n_parts: tuple[int, ...]) -> list[tuple[str, int]]:
    return [(m, p) for m in methods if m != "exact" for p in (n_parts if m == "discretized" else (1,))]


def _step_reporter(say: Progress, key: str) -> Callable[[Step], None]:
    def report(step: Step) -> None:
        say(f"  {key}: tau = {step.tau:.6f} s {step.verdict.value:<10} {1e3 * step.seconds:7.1f} ms {step.detail}")
    return report


def delay_bounds_json(n_parts: tuple[int, ...], bounds: dict[str, DelayBound],
                      exact: ExactMargin | None) -> dict[str, float | str | None]:
    """The design.json ``delay_bounds`` object: seconds, null when not asked for, "inf" for stable
    at every delay."""
    out: dict[str, float | str | None] = {"implicit": None}
    out.update({f"discretized_np{k}": None for k in n_parts})
    out["descriptor"] = None
    out["exact"] = None
    for key, b in bounds.items():
        out[key] = b.tau
    if exact is not None:
        out["exact"] = json_float(exact.tau)
    return out


def exact_per_mode_json(exact: ExactMargin | None) -> list[dict] | None:
    return None if exact is None else [{"lambda": lam, "tau": json_float(t)} for lam, t in exact.per_mode]


def json_float(x: float) -> float | str:
    """A float for design.json, with infinity as the string "inf"."""
    return "inf" if math.isinf(x) else x
