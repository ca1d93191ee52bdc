"""Chapter 4: delay-dependent LQR synthesis of K for u_i = -K x_i - H z_i(t - tau) (4.5), H fixed.

The three theorems (:mod:`designer.chapter4`): 4.3.1 (every fixed delay), 4.3.2 (a known fixed
delay), 4.3.3 (every delay 0 <= tau(t) <= tau_max); then the exact delay margin (and any asked-for
LMI bounds) of the designed loop, against which each theorem's guarantee is checked.

Pure: :func:`delay_lqr` (and :func:`design_chapter4`, behind ``zennet design``) return a frozen
:class:`DelayLqrDesign`; progress goes to an optional callback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from designer import arrays, chapter4, graphs
from designer.delay_bounds import NetworkDelayBounds, network_delay_bounds
from designer.errors import InputError, SoundnessError
from designer.laws import LinearDelayLaw
from designer.lmi import solver_info
from designer.modal import ModalSystem
from designer.timing import Progress, quiet, timed

METHODS = ("delay_independent", "delay_dependent_fixed", "delay_dependent_varying")


@dataclass(frozen=True)
class Chapter4Spec:
    method: str
    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    laplacian: np.ndarray
    topology: str = "edges"
    tau: float = 0.1  # 4.3.2: the known delay; 4.3.1: the delay in the cost bound (4.21)
    tau_max: float = 0.1  # 4.3.3
    alpha0: float = 3.0
    alpha1: float = 3.0
    search_alpha: bool = False
    analysis_methods: tuple[str, ...] = ("exact",)
    n_parts: tuple[int, ...] = (1,)
    tol: float = 1e-4
    certificate: str = "modal"


@dataclass(frozen=True)
class DelayLqrDesign:
    """The chapter 4 design: K, its cost bound, and the delay analysis of its closed loop.

    ``law`` is (4.5); ``loop`` the modal closed loop x_l' = (A - BK) x_l - lambda_l B H x_l(t - tau)
    (4.13); :meth:`to_dict` is design.json."""

    spec: Chapter4Spec
    gain: chapter4.Chapter4Gain
    spectrum: graphs.Spectrum
    analysis: NetworkDelayBounds
    timings: dict[str, float] = field(default_factory=dict)

    A = property(lambda self: self.spec.A)
    B = property(lambda self: self.spec.B)
    H = property(lambda self: self.spec.H)
    K = property(lambda self: self.gain.K)
    method = property(lambda self: self.spec.method)
    laplacian = property(lambda self: self.spec.laplacian)
    cost_bound = property(lambda self: self.gain.cost_bound)
    exact = property(lambda self: self.analysis.exact)
    bounds = property(lambda self: self.analysis.bounds)

    @property
    def loop(self) -> ModalSystem:
        return ModalSystem(F=self.A - self.B @ self.K, G=self.B @ self.H, spectrum=self.spectrum)

    @property
    def law(self) -> LinearDelayLaw:
        """(4.5): u_i = -K x_i - H z_i."""
        return LinearDelayLaw(F0=self.K, F1=np.zeros_like(self.K), G=self.H)

    @property
    def baseline_law(self) -> LinearDelayLaw:
        """u_i = -K x_i with K the plain node LQR gain of (A, B, Q, R) (4.102)."""
        from designer.lqr import node_lqr

        k = node_lqr(self.A, self.B, self.spec.Q, self.spec.R).K
        return LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=np.zeros_like(k))

    def guarantee(self) -> tuple[float, str]:
        """The delay the theorem certifies (math.inf: every fixed delay), in words too."""
        s = self.spec
        if s.method == "delay_independent":
            return math.inf, "every fixed delay"
        if s.method == "delay_dependent_fixed":
            return s.tau, f"the fixed delay {s.tau:g} s"
        return s.tau_max, f"every delay up to {s.tau_max:g} s"

    def to_dict(self) -> dict[str, Any]:
        s, exact = self.spec, self.exact
        doc: dict[str, Any] = {
            "method": s.method, "theorem": self.gain.method, "K": self.K.tolist(), "H": s.H.tolist(),
            "n_agents": s.laplacian.shape[0], "laplacian_eigenvalues": self.spectrum.all_values.tolist(),
            "cost_bound": self.gain.cost_bound, "cost_bound_status": self.gain.status,
            **self.analysis.to_dict(),
            "timings": {k: round(v, 4) for k, v in {**self.timings, **self.analysis.timings}.items()},
            "solver": solver_info(),
        }
        if s.method == "delay_independent":
            doc["tau"] = s.tau  # only in the bound (4.21)
            # "stable for every delay" only once the exact analysis found no crossing in any mode
            doc["stable_for_all_delays"] = math.isinf(exact.tau)
        elif s.method == "delay_dependent_fixed":
            doc.update({"tau": s.tau, "alpha0": self.gain.alpha0, "alpha1": self.gain.alpha1,
                        "search_alpha": s.search_alpha})
        else:
            doc["tau_max"] = s.tau_max
        return doc


def _gain(spec: Chapter4Spec, sp: graphs.Spectrum, say: Progress) -> chapter4.Chapter4Gain:
    args = (spec.A, spec.B, spec.H, spec.Q, spec.R, sp.values, spec.laplacian.shape[0])
    if spec.method == "delay_independent":
        return chapter4.delay_independent(*args, tau=spec.tau)
    if spec.method == "delay_dependent_fixed":
        if spec.search_alpha:
            return chapter4.search_alphas(*args, tau=spec.tau, say=say)
        return chapter4.delay_dependent_fixed(*args, tau=spec.tau, alpha0=spec.alpha0, alpha1=spec.alpha1)
    if spec.method == "delay_dependent_varying":
        return chapter4.delay_dependent_varying(*args, tau_max=spec.tau_max)
    raise InputError(f"method: unknown chapter 4 method {spec.method!r}; use one of {', '.join(METHODS)}")


def design_chapter4(spec: Chapter4Spec, progress: Progress | None = None) -> DelayLqrDesign:
    """Design K, then the exact margin (and any asked-for LMI bounds) of the designed loop; the
    theorem's guarantee is checked against the exact margin (SoundnessError where it fails)."""
    say = progress or quiet
    timings: dict[str, float] = {}
    sp = graphs.spectrum(spec.laplacian, spec.topology)
    gain = timed(timings, "design", lambda: _gain(spec, sp, say))
    say(f"{gain.method}: K = {np.array2string(gain.K, precision=4)}, bound {gain.cost_bound:.6g}")
    design = DelayLqrDesign(spec, gain, sp, NetworkDelayBounds(None, {}, {}, spec.certificate, spec.n_parts,
                                                                spec.tol), timings)
    methods = tuple(dict.fromkeys(spec.analysis_methods + ("exact",)))  # the exact margin always
    analysis = network_delay_bounds(design, methods, n_parts=spec.n_parts, tol=spec.tol,
                                    certificate=spec.certificate, progress=say)
    design = DelayLqrDesign(spec, gain, sp, analysis, timings)
    guaranteed, claim = design.guarantee()
    if not (analysis.exact.tau > guaranteed or (math.isinf(guaranteed) and math.isinf(analysis.exact.tau))):
        raise SoundnessError(f"{gain.method} certified {claim}, but the exact delay margin of the designed "
                             f"loop is {analysis.exact.tau:.6g} s")
    return design


def delay_lqr(*args, laplacian=None, Q=None, R=None, H=None, method: str, tau: float | None = None,
              tau_max: float | None = None, alpha=(3.0, 3.0), analysis: tuple[str, ...] = ("exact",),
              n_parts: tuple[int, ...] = (1,), tol: float = 1e-4, certificate: str = "modal",
              progress: Progress | None = None) -> DelayLqrDesign:
    """Delay-dependent LQR gain K of chapter 4 for u_i = -K x_i - H z_i(t - tau) (4.5), H given.

    Called as ``delay_lqr(A, B, laplacian, Q, R, H, method=...)`` or ``delay_lqr(sys, laplacian, Q,
    R, H, method=...)``. Mode l of the network is x_l' = (A - BK) x_l - lambda_l B H x_l(t - tau)
    (4.13); one K = Y W^-1 serves every mode, and the LMIs bound the cost (4.16).

    Parameters
    ----------
    A, B : array_like
        The agent's plant (or ``sys`` with ``.A``, ``.B``).
    laplacian, Q, R, H : array_like
        Graph Laplacian (N x N), weights (a scalar means scalar * I) and the m x n coupling gain.
    method : str
        ``"delay_independent"`` (Theorem 4.3.1, every fixed delay; ``tau`` enters the bound
        (4.21) only), ``"delay_dependent_fixed"`` (Theorem 4.3.2 at the known delay ``tau``, with
        ``alpha = (alpha0, alpha1)``, or ``alpha = "search"`` to minimise the bound over them) or
        ``"delay_dependent_varying"`` (Theorem 4.3.3, every delay up to ``tau_max``).
    analysis, n_parts, tol, certificate
        Delay tests of the designed loop (see :func:`designer.network_delay_bounds`); the exact
        margin is always computed, and the theorem's guarantee checked against it.

    Returns
    -------
    DelayLqrDesign
        ``K``, ``cost_bound``, ``exact``, ``bounds``, ``law``; ``to_dict()`` is design.json.

    Examples
    --------
    >>> import numpy as np
    >>> from designer import graphs, models
    >>> A, B = models.double_integrator_2d()
    >>> H = np.hstack([np.eye(2), np.eye(2)])
    >>> d = delay_lqr(A, B, graphs.laplacian("ring", 5), 10.0, 1.0, H, method="delay_dependent_varying",
    ...               tau_max=0.1)
    >>> d.exact.tau > 0.1
    True
    """
    (a, b), rest = arrays.system(args)
    lap, q, r, h = arrays.bind(rest, ("laplacian", "Q", "R", "H"), {"laplacian": laplacian, "Q": Q, "R": R, "H": H})
    n, m = b.shape
    if method not in METHODS:
        raise InputError(f"method: unknown {method!r}; use one of {', '.join(METHODS)}")
    search = isinstance(alpha, str)
    if search and alpha != "search":
        raise InputError(f"alpha: give (alpha0, alpha1) or \"search\", got {alpha!r}")
    a0, a1 = (3.0, 3.0) if search else (float(alpha[0]), float(alpha[1]))
    if method == "delay_dependent_fixed" and tau is None:
        raise InputError("tau: delay_dependent_fixed needs the known delay, e.g. tau=0.1")
    if method == "delay_dependent_varying" and tau_max is None:
        raise InputError("tau_max: delay_dependent_varying needs the largest delay, e.g. tau_max=0.1")
    spec = Chapter4Spec(method=method, A=a, B=b, H=arrays.matrix("H", h, (m, n)),
                        Q=arrays.psd("Q", arrays.weight("Q", q, n), strict=True),
                        R=arrays.psd("R", arrays.weight("R", r, m), strict=True), laplacian=arrays.laplacian(lap),
                        tau=0.1 if tau is None else float(tau), tau_max=0.1 if tau_max is None else float(tau_max),
                        alpha0=a0, alpha1=a1, search_alpha=search, analysis_methods=tuple(analysis),
                        n_parts=tuple(n_parts), tol=float(tol), certificate=certificate)
    return design_chapter4(spec, progress)
