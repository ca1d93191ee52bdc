"""Chapter 5: delayed static output feedback designed by DIRECT search.

Control law (5.9), with the sign of the offset of docs/readings.md#c5-offsets:
    u_i = -K1 y_i(t) + K2 y_i(t - tau) + K2 (beta z_i(t - tau) + d_i),  K1 = k1 I, K2 = k2 I.
Mode i of the network (5.28)-(5.30): x' = (A - B K1 C) x + lambda_i B K2 C x(t - tau), lambda_i an
eigenvalue of I + beta L (all >= 1). A decay rate alpha is certified by Proposition 5.3.1: Gu's
discretized functional (Prop. 5, appendix B) on the alpha-shifted system (5.33)
    x' = (A0 + alpha I) x + e^{alpha tau} A_i x(t - tau),
one LMI per distinct eigenvalue on one decoupled axis, hardest (largest lambda) first, stopping at
the first mode not certified. The gains come from scipy's DIRECT (original variant) on the
objectives (5.55) (Case A, alpha fixed) and (5.56) (Case B, alpha searched), with points not certified
penalised; every evaluation is logged here, and the best point is taken from that log.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from designer import delay_lmis
from designer.characteristic import spectral_abscissa, stability_intervals
from designer.lmi import Verdict
from designer.modal import unique_blocks
from designer.laws import LinearDelayLaw
from designer.errors import DesignError, InputError

PENALTY = 1e6


@dataclass(frozen=True)
class OutputPlant:
    """x' = A x + B u, y = C x with as many outputs as inputs (K1 = k1 I, K2 = k2 I act on y)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    def mode(self, k1: float, k2: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
        """(A0, A_i) of (5.29)-(5.30)."""
        bc = self.B @ self.C
        return self.A - k1 * bc, lam * k2 * bc

    def axis(self) -> np.ndarray:
        """Indices of one decoupled axis (the blocks of A and BC are identical, as for (5.3))."""
        blocks = unique_blocks(self.A, self.B @ self.C)
        if len(blocks) != 1:
            return np.arange(self.A.shape[0])  # not decoupled into identical axes: the whole plant
        return blocks[0]

    def law(self, k1: float, k2: float, beta: float, offsets: np.ndarray | None = None) -> LinearDelayLaw:
        """(5.9) in the simulator's form: F0 = K1 C, F1 = K2 C, G = -beta K2 C, v_i = K2 d_i."""
        c = self.C
        return LinearDelayLaw(F0=k1 * c, F1=k2 * c, G=-beta * k2 * c,
                              offsets=None if offsets is None else k2 * offsets)


def modal_eigenvalues(laplacian_eigenvalues: tuple[float, ...], beta: float) -> tuple[float, ...]:
    """Distinct eigenvalues of I + beta L."""
    return tuple(1.0 + beta * lam for lam in laplacian_eigenvalues)


def formation_offsets(plant: OutputPlant, k1: float, k2: float, beta: float, laplacian: np.ndarray,
                      targets: np.ndarray) -> np.ndarray:
    """d_i (N x m) such that the formation X_f (state ``targets``, N x n) is an equilibrium.

    The equilibrium condition A x_f,i + B u_i = 0 with u_i of (5.9) and d_i unknown is solved by
    least squares; a nonzero residual means the formation cannot be held (ValueError). For (5.3)
    this is (5.20) with the sign of docs/readings.md#c5-offsets: d_i = (k1/k2 - 1) p_i - beta z_i(p).
    """
    law = plant.law(k1, k2, beta)
    z = laplacian @ targets
    u_law = -targets @ law.F0.T + targets @ law.F1.T - z @ law.G.T
    rhs = -(targets @ plant.A.T + u_law @ plant.B.T)  # = B (k2 d_i)
    kd, *_ = np.linalg.lstsq(plant.B, rhs.T, rcond=None)
    resid = plant.B @ kd - rhs.T
    if np.max(np.abs(resid)) > 1e-9 * max(1.0, np.max(np.abs(rhs))):
        raise InputError("formation: not an equilibrium for any offset (velocities must be 0)")
    return kd.T / k2


class Proposition531:
    """feasibility(k1, k2, tau, alpha): one compiled LMI per distinct eigenvalue of I + beta L."""

    def __init__(self, plant: OutputPlant, eigenvalues: tuple[float, ...], n_parts: int = 1) -> None:
        self.plant, self.n_parts = plant, n_parts
        self.idx = plant.axis()
        self.eigenvalues = tuple(sorted(set(eigenvalues), reverse=True))  # hardest first
        nb = len(self.idx)
        self._lmis = [delay_lmis.discretized(np.zeros((nb, nb)), [np.zeros((nb, nb))], n_parts)
                      for _ in self.eigenvalues]

    def __call__(self, k1: float, k2: float, tau: float, alpha: float) -> tuple[Verdict, float | None]:
        """(verdict, the first eigenvalue not certified or None)."""
        ix = np.ix_(self.idx, self.idx)
        for lam, lmi in zip(self.eigenvalues, self._lmis):
            a0, a1 = self.plant.mode(k1, k2, lam)
            lmi.set_system(a0[ix] + alpha * np.eye(len(self.idx)), [math.exp(alpha * tau) * a1[ix]])
            res = lmi.check(tau)
            if res.verdict is not Verdict.FEASIBLE:
                return res.verdict, lam
        return Verdict.FEASIBLE, None


def exact_decay_rate(plant: OutputPlant, eigenvalues: tuple[float, ...], k1: float, k2: float,
                     tau: float) -> float:
    """-(spectral abscissa) over all modes at the fixed delay tau: the true decay rate."""
    axis = plant.axis()
    ix = np.ix_(axis, axis)
    worst = -math.inf
    for lam in set(eigenvalues):
        a0, a1 = plant.mode(k1, k2, lam)
        worst = max(worst, spectral_abscissa(a0[ix], a1[ix], tau))
    return -worst


def stable_tau_interval(plant: OutputPlant, eigenvalues: tuple[float, ...], k1: float, k2: float,
                        tau: float, tau_cap: float) -> tuple[float, float] | None:
    """The interval of fixed delays around ``tau`` on which every mode is stable (within [0, tau_cap])."""
    axis = plant.axis()
    ix = np.ix_(axis, axis)
    lo, hi = 0.0, tau_cap
    for lam in set(eigenvalues):
        a0, a1 = plant.mode(k1, k2, lam)
        ivs = [iv for iv in stability_intervals(a0[ix], a1[ix], tau_cap) if iv.lo <= tau <= iv.hi]
        if not ivs:
            return None
        lo, hi = max(lo, ivs[0].lo), min(hi, ivs[0].hi)
    return (lo, hi)


@dataclass(frozen=True)
class Evaluation:
    x: tuple[float, ...]  # (k1, k2, tau) or (k1, k2, tau, alpha)
    objective: float
    verdict: str
    detail: str
    seconds: float

    def as_dict(self) -> dict:
        return {"x": list(self.x), "objective": self.objective, "verdict": self.verdict,
                "detail": self.detail, "seconds": round(self.seconds, 6)}


@dataclass(frozen=True)
class SearchResult:
    k1: float
    k2: float
    tau: float
    alpha: float
    objective: float
    evaluations: tuple[Evaluation, ...]
    scipy_message: str
    seconds: float
    feasibility: str  # "lmi" or "exact"
    meta: dict = field(default_factory=dict)


class _Budget(Exception):
    pass


class SearchFailed(DesignError):
    """DIRECT found no point that passes the feasibility test."""


def search(case: str, bounds: dict[str, tuple[float, float]], weights: tuple[float, float, float],
           max_evaluations: int, feasible: Callable[[float, float, float, float], tuple[bool, str]],
           alpha: float | None = None, feasibility: str = "lmi",
           on_eval: Callable[[int, float], None] | None = None) -> SearchResult:
    """DIRECT (original, ``locally_biased=False``) on (5.55) (case "A") or (5.56) (case "B").

    ``feasible(k1, k2, tau, alpha)`` is the constraint; points not certified cost PENALTY. The budget is
    ``max_evaluations`` counted here (scipy's own count overshoots on penalty plateaus), and the
    best point is the best logged feasible evaluation (docs/readings.md#c5-direct on scipy's ``res.x``).
    """
    names = ("k1", "k2", "tau") + (("alpha",) if case == "B" else ())
    if case not in ("A", "B") or (case == "A" and alpha is None):
        raise ValueError("case must be 'A' (with alpha) or 'B'")
    box = [tuple(map(float, bounds[n])) for n in names]
    w1, w2, w3 = weights
    log: list[Evaluation] = []
    best = [math.inf]

    def objective(x: np.ndarray) -> float:
        if len(log) >= max_evaluations:
            raise _Budget
        start = time.perf_counter()
        k1, k2, tau = float(x[0]), float(x[1]), float(x[2])
        a = float(x[3]) if case == "B" else float(alpha)
        ok, detail = feasible(k1, k2, tau, a)
        value = (w1 * k1 + w2 * k2 + w3 * tau) / (a if case == "B" else 1.0) if ok else PENALTY
        log.append(Evaluation(tuple(map(float, x)), value, "feasible" if ok else "rejected", detail,
                              time.perf_counter() - start))
        best[0] = min(best[0], value)
        if on_eval is not None:
            on_eval(len(log), best[0])
        return value

    from scipy.optimize import direct  # here: importing designer does not load scipy.optimize

    start = time.perf_counter()
    try:
        res = direct(objective, box, maxfun=max_evaluations * 10, maxiter=100000, locally_biased=False,
                     eps=1e-4, vol_tol=1e-16, len_tol=1e-8)
        message = str(res.message)
    except _Budget:
        message = f"stopped at the evaluation budget ({max_evaluations})"
    feasible_log = [e for e in log if e.verdict == "feasible"]
    if not feasible_log:
        raise SearchFailed(f"DIRECT found no feasible point in {len(log)} evaluations; widen the bounds, "
                           "raise max_evaluations, or lower beta or alpha")
    top = min(feasible_log, key=lambda e: e.objective)
    a = top.x[3] if case == "B" else float(alpha)
    return SearchResult(top.x[0], top.x[1], top.x[2], a, top.objective, tuple(log), message,
                        time.perf_counter() - start, feasibility)


def lmi_feasibility(check: Proposition531) -> Callable[[float, float, float, float], tuple[bool, str]]:
    def feasible(k1: float, k2: float, tau: float, alpha: float) -> tuple[bool, str]:
        verdict, lam = check(k1, k2, tau, alpha)
        return verdict is Verdict.FEASIBLE, "" if lam is None else f"{verdict.value} at lambda={lam:.4g}"
    return feasible


def exact_feasibility(plant: OutputPlant, eigenvalues: tuple[float, ...]) -> Callable:
    def feasible(k1: float, k2: float, tau: float, alpha: float) -> tuple[bool, str]:
        rate = exact_decay_rate(plant, eigenvalues, k1, k2, tau)
        return rate >= alpha, f"exact decay rate {rate:.6g}"
    return feasible
