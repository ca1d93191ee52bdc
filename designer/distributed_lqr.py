"""Chapter 3: the two-step distributed LQR design u_i = -K x_i - Phi K z_i(t - tau) (3.58).

1. node-level LQR (3.14)-(3.15) in regular form (3.13);
2. Theorem 3.3.1 (3.30)-(3.33), or its vertex variant (3.54): the scaling matrix Phi;
3. the costs Trace(Ps) (3.132), Trace(P*) (3.130) and Borrelli-Keviczky Trace(Pk) (3.133);
4. the delay analysis of the closed loop (3.60)-(3.62): :func:`designer.network_delay_bounds`.

Pure: :func:`distributed_lqr` (and :func:`design_chapter3`, behind ``zennet design``) return a
frozen :class:`DistributedLqrDesign`; progress goes to an optional callback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from designer import arrays, graphs
from designer.bisection import DelayBound
from designer.characteristic import is_hurwitz
from designer.delay_bounds import DELAY_METHODS, ExactMargin, NetworkDelayBounds, network_delay_bounds
from designer.distributed_gain import theorem_3_3_1
from designer.laws import LinearDelayLaw
from designer.lmi import solver_info
from designer.lqr import in_hat_coordinates, node_lqr
from designer.modal import ModalSystem
from designer.timing import Progress, quiet, timed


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
class DistributedLqrDesign:
    """The chapter 3 design: gains, costs and the delay analysis of its closed loop.

    ``law`` is (3.58) for the simulator and the agents; ``loop`` the modal closed loop
    x_l' = (A - BK) x_l - lambda_l B Phi K x_l(t - tau); :meth:`to_dict` is design.json."""

    spec: Chapter3Spec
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
    analysis: NetworkDelayBounds
    timings: dict[str, float] = field(default_factory=dict)

    method = "lqr_two_step"
    A = property(lambda self: self.spec.A)
    B = property(lambda self: self.spec.B)
    laplacian = property(lambda self: self.spec.laplacian)
    vertices = property(lambda self: self.spec.vertices)
    exact = property(lambda self: self.analysis.exact)
    bounds = property(lambda self: self.analysis.bounds)
    decision_variables = property(lambda self: self.analysis.decision_variables)
    certificate = property(lambda self: self.analysis.certificate)

    @property
    def loop(self) -> ModalSystem:
        return ModalSystem(F=self.A - self.B @ self.K, G=self.B @ self.Phi @ self.K, spectrum=self.spectrum)

    @property
    def law(self) -> LinearDelayLaw:
        """(3.58): u_i = -K x_i - Phi K z_i."""
        return LinearDelayLaw(F0=self.K, F1=np.zeros_like(self.K), G=self.Phi @ self.K)

    @property
    def baseline_law(self) -> LinearDelayLaw:
        """The node LQR alone, u_i = -K x_i (3.122): no relative information."""
        return LinearDelayLaw(F0=self.K, F1=np.zeros_like(self.K), G=np.zeros_like(self.K))

    def delay_bounds(self) -> dict[str, float | str | None]:
        return self.analysis.taus()

    def to_dict(self) -> dict[str, Any]:
        """The design.json document (keys are the user's interface; see README)."""
        return {
            "method": self.method,
            "K": self.K.tolist(),
            "Phi": self.Phi.tolist(),
            "Phi_K": (self.Phi @ self.K).tolist(),
            "P": self.P.tolist(),
            "T_hat": self.T_hat.tolist(),
            "node_cost": self.node_cost,
            "n_agents": self.spec.n_agents,
            "laplacian_eigenvalues": self.spectrum.all_values.tolist(),
            "vertices": self.vertices,
            "cost_bound": self.cost_bound,
            "cost_bound_status": self.cost_bound_status,
            "cost_closed_loop": self.cost_closed_loop,
            "cost_centralized": self.cost_centralized,
            "cost_borrelli_keviczky": self.cost_borrelli_keviczky,
            "closed_loop_stable": self.closed_loop_stable,
            "delay_bounds": self.delay_bounds(),
            "delay_certificate": self.certificate,
            "delay_tolerance": self.spec.tol,
            "exact_margin_per_mode": self.analysis.to_dict()["exact_margin_per_mode"],
            "decision_variables": self.decision_variables,
            "delay_bound_details": {k: b.as_dict() for k, b in self.bounds.items()},
            "timings": {k: round(v, 4) for k, v in {**self.timings, **self.analysis.timings}.items()},
            "solver": solver_info(),
        }


def _costs(spec: Chapter3Spec, k: np.ndarray, phi: np.ndarray, spec_l: graphs.Spectrum,
           stable: bool) -> tuple[float, float, float | None]:
    """Trace(Ps) (3.132), Trace(P*) (3.130) and Trace(Pk) (3.133), per Laplacian mode."""
    from designer import costs  # scipy.linalg: imported by a design, not by loading a scenario

    a, b, q1, q2, r = spec.A, spec.B, spec.Q1, spec.Q2, spec.R
    vals, mult = spec_l.values, spec_l.multiplicities
    delta = graphs.max_degree(spec.laplacian)
    ps = costs.closed_loop_trace(a, b, k, phi, q1, q2, r, vals, mult) if stable else math.inf
    pc = costs.centralized_trace(a, b, q1, q2, r, vals, mult)
    k1, k2 = costs.borrelli_keviczky_gains(a, b, q1, q2, r, delta)
    bk_stable = all(is_hurwitz(a - b @ (k1 - lam * k2)) for lam in vals)
    pk = costs.borrelli_keviczky_trace(a, b, q1, q2, r, delta, vals, mult) if bk_stable else None
    return ps, pc, pk


def design_chapter3(spec: Chapter3Spec, progress: Progress | None = None) -> DistributedLqrDesign:
    """Steps 1-4 of ``zennet design`` for ``method = "lqr_two_step"``."""
    say = progress or quiet
    timings: dict[str, float] = {}
    lap = spec.laplacian
    spec_l = timed(timings, "spectrum", lambda: graphs.spectrum(lap, spec.topology))
    lqr = timed(timings, "lqr", lambda: node_lqr(spec.A, spec.B, spec.Q1, spec.R))
    a_hat, b_hat, k_hat, q1_hat, q2_hat = in_hat_coordinates(lqr, spec.A, spec.B, spec.Q1, spec.Q2)
    say(f"step 1: node LQR, Trace(P) = {lqr.cost:.4f}")
    gain = timed(timings, "theorem_3_3_1", lambda: theorem_3_3_1(
        a_hat, b_hat, k_hat, q1_hat, q2_hat, spec.R, spec_l.values, spec_l.multiplicities,
        vertices=spec.vertices, n_agents=spec.n_agents, max_degree=graphs.max_degree(lap)))
    k, phi = lqr.K, gain.Phi
    say(f"step 2: Theorem 3.3.1{' (vertices)' if spec.vertices else ''}, bound {gain.cost_bound:.2f}")
    loop = ModalSystem(F=spec.A - spec.B @ k, G=spec.B @ phi @ k, spectrum=spec_l)
    stable = all(is_hurwitz(loop.F - lam * loop.G) for lam in spec_l.values)
    ps, pc, pk = timed(timings, "costs", lambda: _costs(spec, k, phi, spec_l, stable))
    design = DistributedLqrDesign(
        spec=spec, K=k, Phi=phi, P=lqr.P, T_hat=lqr.T_hat, node_cost=lqr.cost, spectrum=spec_l,
        cost_bound=gain.cost_bound, cost_bound_status=gain.status, cost_closed_loop=ps, cost_centralized=pc,
        cost_borrelli_keviczky=pk, closed_loop_stable=stable,
        analysis=NetworkDelayBounds(None, {}, {}, spec.chosen_certificate, spec.n_parts, spec.tol), timings=timings)
    analysis = network_delay_bounds(design, spec.analysis_methods, n_parts=spec.n_parts, tol=spec.tol,
                                    certificate=spec.chosen_certificate, progress=say)
    return replace(design, analysis=analysis)


def distributed_lqr(*args, laplacian=None, Q1=None, Q2=None, R=None, vertices: bool = False,
                    analysis: tuple[str, ...] = ("exact",), n_parts: tuple[int, ...] = (1, 2), tol: float = 1e-4,
                    certificate: str | None = None, progress: Progress | None = None) -> DistributedLqrDesign:
    """Distributed LQR gains of chapter 3 for identical agents x_i' = A x_i + B u_i on a graph.

    Called as ``distributed_lqr(A, B, laplacian, Q1, Q2, R)`` or ``distributed_lqr(sys, laplacian,
    Q1, Q2, R)`` with any object that has ``.A`` and ``.B``. The law is

        u_i = -K x_i - Phi K z_i(t - tau),   z_i = sum_{j in J_i} (x_i - x_j)          (3.58)

    with K the node LQR gain of (A, B, Q1, R) (3.15) and Phi from Theorem 3.3.1 (3.30)-(3.33),
    which bounds the network cost J = int X'(I (x) Q1 + L (x) Q2) X + U'(I (x) R) U dt (3.8).

    Parameters
    ----------
    A, B : array_like
        The agent's plant, n x n and n x m (or ``sys``).
    laplacian : array_like, (N, N)
        Laplacian of an undirected connected graph (validated).
    Q1, Q2, R : array_like or float
        Weights of (3.8); a scalar means scalar * I.
    vertices : bool
        The scalable variant (3.54), certified for every lambda in [0, 2 delta_max].
    analysis : tuple of str
        Delay tests of the closed loop, any of ``implicit``, ``discretized``, ``descriptor``,
        ``exact`` (see :func:`designer.network_delay_bounds`); the exact margin alone by default.
    n_parts, tol, certificate
        Partitions of the discretized test, bisection tolerance (s), certificate kind.

    Returns
    -------
    DistributedLqrDesign
        ``K``, ``Phi``, the costs, ``exact`` (the exact delay margin), ``bounds``, ``law``;
        ``to_dict()`` is design.json.

    Examples
    --------
    >>> import numpy as np
    >>> from designer import graphs, models
    >>> A, B = models.double_integrator_2d()
    >>> d = distributed_lqr(A, B, graphs.laplacian("ring", 5), 10.0, 25.0, 1.0)
    >>> round(float(d.Phi[0, 0]), 4), round(d.exact.tau, 4)
    (0.6736, 0.204)
    """
    (a, b), rest = arrays.system(args)
    lap, q1, q2, r = arrays.bind(rest, ("laplacian", "Q1", "Q2", "R"), {"laplacian": laplacian, "Q1": Q1,
                                                                       "Q2": Q2, "R": R})
    n, m = b.shape
    spec = Chapter3Spec(A=a, B=b, laplacian=arrays.laplacian(lap),
                        Q1=arrays.psd("Q1", arrays.weight("Q1", q1, n), strict=False),
                        Q2=arrays.psd("Q2", arrays.weight("Q2", q2, n), strict=False),
                        R=arrays.psd("R", arrays.weight("R", r, m), strict=True), vertices=bool(vertices),
                        analysis_methods=tuple(analysis), n_parts=tuple(n_parts), tol=float(tol),
                        certificate=certificate)
    return design_chapter3(spec, progress)
