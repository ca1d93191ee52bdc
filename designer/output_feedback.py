"""Chapter 5: delayed static output feedback (5.9), (k1, k2, tau[, alpha]) by DIRECT, with ground truth.

Pure: :func:`delayed_output_feedback` (and :func:`design_chapter5`, behind ``zennet design``)
return a frozen :class:`OutputFeedbackDesign`; progress (a bar with the best objective so far)
goes through a callback.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from designer import arrays, graphs
from designer import chapter5 as c5
from designer.errors import InputError, SoundnessError
from designer.laws import LinearDelayLaw
from designer.lmi import Verdict, solver_info
from designer.timing import Progress, quiet

@dataclass(frozen=True)
class Chapter5Spec:
    plant: c5.OutputPlant
    laplacian: np.ndarray
    formation: np.ndarray  # N x n target states (positions set, velocities 0)
    beta: float
    case: str  # "A" or "B"
    bounds: dict[str, tuple[float, float]]
    alpha: float | None = None  # case A
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    max_evaluations: int = 500
    n_parts: int = 1
    objective: str = "lmi"  # or "exact"
    topology: str = "edges"
    extra: dict = field(default_factory=dict)


def max_certified_alpha(check: c5.Proposition531, k1: float, k2: float, tau: float, hi: float,
                        tol: float = 1e-4) -> float | None:
    """Largest alpha in (0, hi] that Proposition 5.3.1 certifies at (k1, k2, tau), by bisection."""
    lo = 0.0
    if check(k1, k2, tau, tol)[0] is not Verdict.FEASIBLE:
        return None
    lo = tol
    if check(k1, k2, tau, hi)[0] is Verdict.FEASIBLE:
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if check(k1, k2, tau, mid)[0] is Verdict.FEASIBLE:
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class OutputFeedbackPoint:
    """One DIRECT result and its ground truth: the gains, the designed delay, the certified and
    exact decay rates, the interval of fixed delays that keeps every mode stable, the offsets."""

    k1: float
    k2: float
    tau: float
    beta: float
    alpha: float
    alpha_certified: float | None
    alpha_certified_max: float | None
    alpha_exact: float
    stable_tau_interval: tuple[float, float] | None
    offsets: np.ndarray
    search: c5.SearchResult

    def to_dict(self) -> dict[str, Any]:
        res = self.search
        return {
            "k1": self.k1, "k2": self.k2, "tau": self.tau, "beta": self.beta, "alpha": self.alpha,
            "alpha_certified": self.alpha_certified, "alpha_certified_max": self.alpha_certified_max,
            "alpha_exact": self.alpha_exact,
            "stable_tau_interval": None if self.stable_tau_interval is None else list(self.stable_tau_interval),
            "offsets": self.offsets.tolist(), "objective": res.objective, "evaluations": len(res.evaluations),
            "feasibility": res.feasibility, "search_seconds": res.seconds, "scipy_message": res.scipy_message,
        }


def _ground_truth(spec: Chapter5Spec, res: c5.SearchResult, check: c5.Proposition531,
                  eig: tuple[float, ...]) -> OutputFeedbackPoint:
    plant = spec.plant
    rate = c5.exact_decay_rate(plant, eig, res.k1, res.k2, res.tau)
    cap = max(2.0, 2.0 * spec.bounds["tau"][1])
    interval = c5.stable_tau_interval(plant, eig, res.k1, res.k2, res.tau, cap)
    certified = res.alpha if res.feasibility == "lmi" else None
    best_certified = max_certified_alpha(check, res.k1, res.k2, res.tau, hi=max(rate, 1e-3) * 1.05)
    offsets = c5.formation_offsets(plant, res.k1, res.k2, spec.beta, spec.laplacian, spec.formation)
    return OutputFeedbackPoint(res.k1, res.k2, res.tau, spec.beta, res.alpha,
                               certified if certified is not None else best_certified, best_certified, rate,
                               interval, offsets, res)


@dataclass(frozen=True)
class OutputFeedbackDesign:
    """The chapter 5 design: (k1, k2, tau) with its certified and exact decay rates.

    ``law`` is (5.9) with the offsets that make ``formation`` the equilibrium; ``tau`` is the
    designed (artificial) delay; :meth:`to_dict` is design.json. With ``objective = "exact"``,
    ``lmi_point`` is the design the LMI objective gives, for comparison."""

    spec: Chapter5Spec
    point: OutputFeedbackPoint
    eigenvalues: tuple[float, ...]
    lmi_point: OutputFeedbackPoint | None = None
    timings: dict[str, float] = field(default_factory=dict)

    method = "delayed_output_feedback"
    A = property(lambda self: self.spec.plant.A)
    B = property(lambda self: self.spec.plant.B)
    C = property(lambda self: self.spec.plant.C)
    laplacian = property(lambda self: self.spec.laplacian)
    k1 = property(lambda self: self.point.k1)
    k2 = property(lambda self: self.point.k2)
    tau = property(lambda self: self.point.tau)

    @property
    def law(self) -> LinearDelayLaw:
        """(5.9): u_i = -K1 y_i + K2 y_i(t - tau) + K2 (beta z_i(t - tau) + d_i)."""
        return self.spec.plant.law(self.k1, self.k2, self.spec.beta, self.point.offsets)

    @property
    def baseline_law(self) -> LinearDelayLaw:
        raise InputError("chapter 5 loops are not stabilisable without z_i: there is no baseline law")

    def to_dict(self) -> dict[str, Any]:
        s, p = self.spec, self.point
        doc: dict[str, Any] = {
            "method": self.method, "case": s.case, **p.to_dict(),
            "K1": (p.k1 * np.eye(s.plant.C.shape[0])).tolist(), "K2": (p.k2 * np.eye(s.plant.C.shape[0])).tolist(),
            "C": s.plant.C.tolist(), "formation": s.formation.tolist(), "n_parts": s.n_parts,
            "modal_eigenvalues": list(self.eigenvalues), "weights": list(s.weights),
            "bounds": {k: list(v) for k, v in s.bounds.items()}, "objective_kind": s.objective,
            "evaluation_log": [e.as_dict() for e in p.search.evaluations],
            "timings": {k: round(v, 4) for k, v in self.timings.items()}, "solver": solver_info(),
        }
        if self.lmi_point is not None:
            doc["lmi_design"] = {**self.lmi_point.to_dict(),
                                 "evaluation_log": [e.as_dict() for e in self.lmi_point.search.evaluations]}
        doc["certified_below_exact"] = True
        return doc


def _progress_bar(say: Progress, label: str, budget: int) -> Callable[[int, float], None]:
    def on_eval(count: int, best: float) -> None:
        filled = int(30 * count / budget)
        shown = "none yet" if best >= c5.PENALTY else f"{best:.6g}"
        say(f"  {label} [{'#' * filled}{'.' * (30 - filled)}] {count}/{budget} best {shown}")
    return on_eval


def design_chapter5(spec: Chapter5Spec, progress: Progress | None = None) -> OutputFeedbackDesign:
    """DIRECT on the spec's objective, then the ground truth of the point found; the certified
    decay rate is checked against the exact one (SoundnessError where it exceeds it)."""
    say = progress or quiet
    timings: dict[str, float] = {}
    sp = graphs.spectrum(spec.laplacian, spec.topology)
    eig = c5.modal_eigenvalues(sp.values, spec.beta)
    check = c5.Proposition531(spec.plant, eig, spec.n_parts)
    runs: dict[str, c5.SearchResult] = {}
    kinds = ("lmi",) if spec.objective == "lmi" else ("exact", "lmi")
    for kind in kinds:
        feasible = c5.lmi_feasibility(check) if kind == "lmi" else c5.exact_feasibility(spec.plant, eig)
        say(f"DIRECT, case {spec.case}, {kind} feasibility, up to {spec.max_evaluations} evaluations")
        start = time.perf_counter()
        runs[kind] = c5.search(spec.case, spec.bounds, spec.weights, spec.max_evaluations, feasible,
                               alpha=spec.alpha, feasibility=kind,
                               on_eval=_progress_bar(say, kind, spec.max_evaluations))
        timings[f"direct_{kind}"] = time.perf_counter() - start
        r = runs[kind]
        say(f"{kind}: k1 = {r.k1:.4f}, k2 = {r.k2:.4f}, tau = {r.tau:.4f}, alpha = {r.alpha:.4f}, "
            f"objective {r.objective:.6g} ({len(r.evaluations)} evaluations)")
    start = time.perf_counter()
    main = _ground_truth(spec, runs[kinds[0]], check, eig)
    timings["ground_truth"] = time.perf_counter() - start
    lmi = _ground_truth(spec, runs["lmi"], check, eig) if spec.objective == "exact" else None
    if main.alpha_certified is not None and main.alpha_certified > main.alpha_exact + 1e-6:
        raise SoundnessError(f"certified alpha {main.alpha_certified} exceeds the exact decay rate "
                             f"{main.alpha_exact}: a bug, please report")
    return OutputFeedbackDesign(spec, main, eig, lmi, timings)


def _box(name: str, value) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: give a search range (low, high), e.g. {name}=(1, 15)") from exc
    if not 0 < lo < hi:
        raise InputError(f"{name}: need 0 < low < high, got ({lo}, {hi})")
    return lo, hi


def delayed_output_feedback(*args, laplacian=None, beta: float, formation, case: str, k1, k2, tau, alpha,
                            weights=(1.0, 1.0, 1.0), max_evaluations: int = 500, n_parts: int = 1,
                            objective: str = "lmi", progress: Progress | None = None) -> OutputFeedbackDesign:
    """Delayed static output feedback of chapter 5, its gains and delay searched by DIRECT.

    Called as ``delayed_output_feedback(A, B, C, laplacian, ...)`` or with ``sys`` (``.A``, ``.B``,
    ``.C``) in place of the three matrices. The law (5.9) is

        u_i = -K1 y_i(t) + K2 y_i(t - tau) + K2 (beta z_i(t - tau) + d_i),  K1 = k1 I, K2 = k2 I,

    with offsets d_i that make the formation the equilibrium. A decay rate alpha is certified by
    Proposition 5.3.1 on the alpha-shifted modes (5.33); DIRECT minimises (5.55) (case ``"A"``,
    ``alpha`` fixed) or (5.56) (case ``"B"``, ``alpha`` a range searched too).

    Parameters
    ----------
    A, B, C : array_like
        The agent's plant and its output y = C x, with as many outputs as inputs.
    laplacian : array_like, (N, N)
        The graph's Laplacian.
    beta : float
        Weight of the relative term; the modes are the eigenvalues of I + beta L.
    formation : array_like
        Target states (N x n) or target outputs (N x p, the states then pinv(C) y).
    case : {"A", "B"}
    k1, k2, tau : (float, float)
        The search box; ``alpha`` is a float for case A, a range for case B.
    weights : (float, float, float)
        W1, W2, W3 of the objective on k1, k2 and tau.
    max_evaluations : int
        DIRECT's budget, in counted evaluations.
    n_parts : int
        Partitions of the discretized functional.
    objective : {"lmi", "exact"}
        Feasibility by Proposition 5.3.1, or by the exact decay rate (then the LMI design too).

    Returns
    -------
    OutputFeedbackDesign
        ``k1``, ``k2``, ``tau``, ``point`` (certified and exact decay rates, the stable delay
        interval), ``law``; ``to_dict()`` is design.json.

    Examples
    --------
    >>> import numpy as np
    >>> from designer import graphs, models
    >>> A, B = models.double_integrator_2d_xv()
    >>> C = np.eye(4)[[0, 2]]
    >>> square = [[3, 3], [-3, 3], [-3, -3], [3, -3]]
    >>> d = delayed_output_feedback(A, B, C, graphs.laplacian("ring", 4), beta=0.1, formation=square,
    ...                             case="A", alpha=1.0, k1=(10, 30), k2=(5, 20), tau=(0.1, 0.5),
    ...                             max_evaluations=60)
    >>> d.point.alpha_certified <= d.point.alpha_exact
    True
    """
    (a, b, c), rest = arrays.system(args, with_c=True)
    (lap,) = arrays.bind(rest, ("laplacian",), {"laplacian": laplacian})
    lap = arrays.laplacian(lap)
    n, m = b.shape
    if c.shape[0] != m:
        raise InputError(f"C: needs as many outputs as inputs ({m}), got {c.shape[0]}")
    if case not in ("A", "B"):
        raise InputError(f"case: use \"A\" (alpha fixed) or \"B\" (alpha searched), got {case!r}")
    if objective not in ("lmi", "exact"):
        raise InputError(f"objective: use \"lmi\" or \"exact\", got {objective!r}")
    target = arrays.matrix("formation", formation, (lap.shape[0], None))
    if target.shape[1] == c.shape[0] and target.shape[1] != n:
        target = target @ np.linalg.pinv(c).T
    if target.shape[1] != n:
        raise InputError(f"formation: give N x {n} states or N x {c.shape[0]} outputs")
    bounds = {"k1": _box("k1", k1), "k2": _box("k2", k2), "tau": _box("tau", tau)}
    if case == "B":
        bounds["alpha"] = _box("alpha", alpha)
    spec = Chapter5Spec(plant=c5.OutputPlant(a, b, c), laplacian=lap, formation=target, beta=float(beta), case=case,
                        bounds=bounds, alpha=float(alpha) if case == "A" else None,
                        weights=tuple(float(w) for w in weights), max_evaluations=int(max_evaluations),
                        n_parts=int(n_parts), objective=objective)
    return design_chapter5(spec, progress)
