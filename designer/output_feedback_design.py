"""The chapter 5 pipeline behind ``zennet design``: (k1, k2, tau[, alpha]) by DIRECT, with ground truth.

Pure: a :class:`Chapter5Spec` in, a design.json document out; progress (a bar with the best
objective so far) through a callback.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from designer import chapter5 as c5
from designer import graphs
from designer.delay_bounds import SoundnessError
from designer.lmi import Verdict, solver_info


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


def _design_summary(spec: Chapter5Spec, res: c5.SearchResult, check: c5.Proposition531,
                    eig: tuple[float, ...]) -> dict[str, Any]:
    plant = spec.plant
    rate = c5.exact_decay_rate(plant, eig, res.k1, res.k2, res.tau)
    cap = max(2.0, 2.0 * spec.bounds["tau"][1])
    interval = c5.stable_tau_interval(plant, eig, res.k1, res.k2, res.tau, cap)
    certified = res.alpha if res.feasibility == "lmi" else None
    best_certified = max_certified_alpha(check, res.k1, res.k2, res.tau, hi=max(rate, 1e-3) * 1.05)
    offsets = c5.formation_offsets(plant, res.k1, res.k2, spec.beta, spec.laplacian, spec.formation)
    return {
        "k1": res.k1, "k2": res.k2, "tau": res.tau, "beta": spec.beta,
        "alpha": res.alpha,
        "alpha_certified": certified if certified is not None else best_certified,
        "alpha_certified_max": best_certified,
        "alpha_exact": rate,
        "stable_tau_interval": None if interval is None else [interval[0], interval[1]],
        "offsets": offsets.tolist(),
        "objective": res.objective,
        "evaluations": len(res.evaluations),
        "feasibility": res.feasibility,
        "search_seconds": res.seconds,
        "scipy_message": res.scipy_message,
    }


def design_chapter5(spec: Chapter5Spec, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    say = progress or (lambda _m: None)
    timings: dict[str, float] = {}
    sp = graphs.spectrum(spec.laplacian, spec.topology)
    eig = c5.modal_eigenvalues(sp.values, spec.beta)
    check = c5.Proposition531(spec.plant, eig, spec.n_parts)

    def bar(label: str) -> Callable[[int, float], None]:
        def on_eval(count: int, best: float) -> None:
            filled = int(30 * count / spec.max_evaluations)
            shown = "none yet" if best >= c5.PENALTY else f"{best:.6g}"
            say(f"  {label} [{'#' * filled}{'.' * (30 - filled)}] {count}/{spec.max_evaluations} best {shown}")
        return on_eval

    runs: dict[str, c5.SearchResult] = {}
    kinds = ("lmi",) if spec.objective == "lmi" else ("exact", "lmi")
    for kind in kinds:
        feasible = c5.lmi_feasibility(check) if kind == "lmi" else c5.exact_feasibility(spec.plant, eig)
        say(f"DIRECT, case {spec.case}, {kind} feasibility, up to {spec.max_evaluations} evaluations")
        start = time.perf_counter()
        runs[kind] = c5.search(spec.case, spec.bounds, spec.weights, spec.max_evaluations, feasible,
                               alpha=spec.alpha, feasibility=kind, on_eval=bar(kind))
        timings[f"direct_{kind}"] = time.perf_counter() - start
        r = runs[kind]
        say(f"{kind}: k1 = {r.k1:.4f}, k2 = {r.k2:.4f}, tau = {r.tau:.4f}, alpha = {r.alpha:.4f}, "
            f"objective {r.objective:.6g} ({len(r.evaluations)} evaluations)")
    start = time.perf_counter()
    main = _design_summary(spec, runs[kinds[0]], check, eig)
    timings["ground_truth"] = time.perf_counter() - start
    doc: dict[str, Any] = {
        "method": "delayed_output_feedback",
        "case": spec.case,
        **main,
        "K1": (main["k1"] * np.eye(spec.plant.C.shape[0])).tolist(),
        "K2": (main["k2"] * np.eye(spec.plant.C.shape[0])).tolist(),
        "C": spec.plant.C.tolist(),
        "formation": spec.formation.tolist(),
        "n_parts": spec.n_parts,
        "modal_eigenvalues": list(eig),
        "weights": list(spec.weights),
        "bounds": {k: list(v) for k, v in spec.bounds.items()},
        "objective_kind": spec.objective,
        "evaluation_log": [e.as_dict() for e in runs[kinds[0]].evaluations],
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "solver": solver_info(),
    }
    if spec.objective == "exact":
        doc["lmi_design"] = _design_summary(spec, runs["lmi"], check, eig)
        doc["lmi_design"]["evaluation_log"] = [e.as_dict() for e in runs["lmi"].evaluations]
    if main["alpha_certified"] is not None and main["alpha_certified"] > main["alpha_exact"] + 1e-6:
        raise SoundnessError(f"certified alpha {main['alpha_certified']} exceeds the exact decay rate "
                           f"{main['alpha_exact']}: a bug, please report")
    doc["certified_below_exact"] = True
    return doc
