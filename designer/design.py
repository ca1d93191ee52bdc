"""The chapter 3 pipeline behind ``zennet design``: LQR, Theorem 3.3.1, costs, delay bounds.

Pure: it takes a :class:`Chapter3Spec` and returns a :class:`Chapter3Design`; progress goes to an
optional callback, never to a file or the terminal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from designer import costs, graphs
from designer.bisection import DelayBound, Step
from designer.delay_bounds import ExactMargin, NetworkDelayTest, exact_margin, lmi_delay_bound
from designer.delay_margin import is_hurwitz
from designer.distributed_gain import theorem_3_3_1
from designer.lmi import solver_info
from designer.lqr import in_hat_coordinates, node_lqr
from designer.modal import ModalSystem

DELAY_METHODS = ("implicit", "discretized", "descriptor", "exact")

Progress = Callable[[str], None]


@dataclass(frozen=True)
class Chapter3Spec:
    """Identical agents x' = A x + B u on an undirected graph, weights of the cost (3.8)."""

    A: np.ndarray
    B: np.ndarray
    laplacian: np.ndarray
    Q1: np.ndarray
    Q2: np.ndarray
    R: np.ndarray
    topology: str = "edges"
    vertices: bool = False
    analysis_methods: tuple[str, ...] = DELAY_METHODS
    n_parts: tuple[int, ...] = (1, 2)
    tol: float = 1e-4
    certificate: str | None = None  # None: "vertices" with vertices = true, else "modal"

    @property
    def n_agents(self) -> int:
        return self.laplacian.shape[0]

    @property
    def chosen_certificate(self) -> str:
        return self.certificate or ("vertices" if self.vertices else "modal")


@dataclass(frozen=True)
class Chapter3Design:
    K: np.ndarray
    Phi: np.ndarray
    P: np.ndarray
    T_hat: np.ndarray
    node_cost: float
    spectrum: graphs.Spectrum
    cost_bound: float
    cost_bound_status: str
    cost_closed_loop: float
    cost_centralized: float
    cost_borrelli_keviczky: float | None
    closed_loop_stable: bool
    exact: ExactMargin | None
    bounds: dict[str, DelayBound]
    decision_variables: dict[str, int]
    certificate: str
    vertices: bool
    timings: dict[str, float] = field(default_factory=dict)

    def delay_bounds(self, spec: Chapter3Spec) -> dict[str, float | str | None]:
        return delay_bounds_json(spec.n_parts, self.bounds, self.exact)

    def to_json(self, spec: Chapter3Spec) -> dict[str, Any]:
        """The design.json document (keys are the user's interface; see README)."""
        return {
            "method": "lqr_two_step",
            "K": self.K.tolist(),
            "Phi": self.Phi.tolist(),
            "Phi_K": (self.Phi @ self.K).tolist(),
            "P": self.P.tolist(),
            "T_hat": self.T_hat.tolist(),
            "node_cost": self.node_cost,
            "n_agents": spec.n_agents,
            "laplacian_eigenvalues": self.spectrum.all_values.tolist(),
            "vertices": self.vertices,
            "cost_bound": self.cost_bound,
            "cost_bound_status": self.cost_bound_status,
            "cost_closed_loop": self.cost_closed_loop,
            "cost_centralized": self.cost_centralized,
            "cost_borrelli_keviczky": self.cost_borrelli_keviczky,
            "closed_loop_stable": self.closed_loop_stable,
            "delay_bounds": self.delay_bounds(spec),
            "delay_certificate": self.certificate,
            "delay_tolerance": spec.tol,
            "exact_margin_per_mode": exact_per_mode_json(self.exact),
            "decision_variables": self.decision_variables,
            "delay_bound_details": {k: b.as_dict() for k, b in self.bounds.items()},
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "solver": solver_info(),
        }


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
        out["exact"] = _json_float(exact.tau)
    return out


def exact_per_mode_json(exact: ExactMargin | None) -> list[dict] | None:
    return None if exact is None else [{"lambda": lam, "tau": _json_float(t)} for lam, t in exact.per_mode]


def _json_float(x: float) -> float | str:
    return "inf" if math.isinf(x) else x


def _timed(timings: dict[str, float], key: str, fn: Callable[[], Any]) -> Any:
    start = time.perf_counter()
    out = fn()
    timings[key] = time.perf_counter() - start
    return out


def analyse_delays(system: ModalSystem, methods: tuple[str, ...], n_parts: tuple[int, ...], tol: float,
                   certificate: str, lap: np.ndarray, say: Progress,
                   timings: dict[str, float]) -> tuple[ExactMargin | None, dict[str, DelayBound], dict[str, int]]:
    """Step 4-5 of ``zennet design`` for any loop x_l' = F x_l - lambda_l G x_l(t - tau): the exact
    margin (always computed when any bound is asked for: it ends every bisection) and the bounds."""
    exact = None
    if methods:
        exact = _timed(timings, "exact", lambda: exact_margin(system))
        say(f"exact delay margin {exact.tau:.6g} s (limiting lambda = {exact.limiting_lambda:.6g})")
    bounds: dict[str, DelayBound] = {}
    dof: dict[str, int] = {}
    for method in methods:
        if method == "exact":
            continue
        for parts in (n_parts if method == "discretized" else (1,)):
            key = f"discretized_np{parts}" if method == "discretized" else method

            def step_report(step: Step, key: str = key) -> None:
                say(f"  {key}: tau = {step.tau:.6f} s {step.verdict.value:<10} "
                    f"{1e3 * step.seconds:7.1f} ms {step.detail}")

            say(f"{key}: bisection to {tol:g} s ({certificate} certificate)")

            def run(method: str = method, parts: int = parts, report=step_report):
                test = NetworkDelayTest(system, method, parts, certificate, lap)
                return test, lmi_delay_bound(test, exact.tau, tol, report)

            test, bound = _timed(timings, key, run)
            bounds[key] = bound
            dof[key] = test.decision_variables
            say(f"{key}: {bound.tau if bound.tau is None else f'{bound.tau:.6f}'} s "
                f"({len(bound.steps)} steps, {bound.seconds:.2f} s)")
    if "exact" not in methods:
        exact = None
    return exact, bounds, dof


def design_chapter3(spec: Chapter3Spec, progress: Progress | None = None) -> Chapter3Design:
    """Steps 1-5 of ``zennet design`` for ``method = "lqr_two_step"``."""
    say = progress or (lambda _msg: None)
    timings: dict[str, float] = {}
    a, b, q1, q2, r = spec.A, spec.B, spec.Q1, spec.Q2, spec.R
    lap = spec.laplacian
    spec_l = _timed(timings, "spectrum", lambda: graphs.spectrum(lap, spec.topology))
    lqr = _timed(timings, "lqr", lambda: node_lqr(a, b, q1, r))
    a_hat, b_hat, k_hat, q1_hat, q2_hat = in_hat_coordinates(lqr, a, b, q1, q2)
    say(f"step 1: node LQR, Trace(P) = {lqr.cost:.4f}")
    gain = _timed(timings, "theorem_3_3_1", lambda: theorem_3_3_1(
        a_hat, b_hat, k_hat, q1_hat, q2_hat, r, spec_l.values, spec_l.multiplicities,
        vertices=spec.vertices, n_agents=spec.n_agents, max_degree=graphs.max_degree(lap)))
    k, phi = lqr.K, gain.Phi
    say(f"step 2: Theorem 3.3.1{' (vertices)' if spec.vertices else ''}, bound {gain.cost_bound:.2f}")
    system = ModalSystem(F=a - b @ k, G=b @ phi @ k, spectrum=spec_l)
    stable = all(is_hurwitz(system.F - lam * system.G) for lam in spec_l.values)

    def all_costs():
        vals, mult = spec_l.values, spec_l.multiplicities
        ps = costs.closed_loop_trace(a, b, k, phi, q1, q2, r, vals, mult) if stable else math.inf
        pc = costs.centralized_trace(a, b, q1, q2, r, vals, mult)
        k1, k2 = costs.borrelli_keviczky_gains(a, b, q1, q2, r, graphs.max_degree(lap))
        bk_stable = all(is_hurwitz(a - b @ (k1 - lam * k2)) for lam in vals)
        pk = costs.borrelli_keviczky_trace(a, b, q1, q2, r, graphs.max_degree(lap), vals, mult) \
            if bk_stable else None
        return ps, pc, pk

    ps, pc, pk = _timed(timings, "costs", all_costs)
    exact, bounds, dof = analyse_delays(system, spec.analysis_methods, spec.n_parts, spec.tol,
                                        spec.chosen_certificate, lap, say, timings)
    certificate = spec.chosen_certificate
    return Chapter3Design(
        K=k, Phi=phi, P=lqr.P, T_hat=lqr.T_hat, node_cost=lqr.cost, spectrum=spec_l,
        cost_bound=gain.cost_bound, cost_bound_status=gain.status, cost_closed_loop=ps, cost_centralized=pc,
        cost_borrelli_keviczky=pk, closed_loop_stable=stable,
        exact=exact, bounds=bounds,
        decision_variables=dof, certificate=certificate, vertices=spec.vertices, timings=timings)
