"""The chapter 4 pipeline behind ``zennet design``: K for u_i = -K x_i - H z_i(t - tau) (4.5).

Pure: a :class:`Chapter4Spec` in, a design.json document out (progress through a callback).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from designer import chapter4, graphs
from designer.delay_bounds import SoundnessError
from designer.design import Progress, analyse_delays, delay_bounds_json, exact_per_mode_json
from designer.lmi import solver_info
from designer.modal import ModalSystem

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


def design_chapter4(spec: Chapter4Spec, progress: Progress | None = None) -> dict[str, Any]:
    """Design K, then the exact margin (and any asked-for LMI bounds) of the designed loop."""
    say = progress or (lambda _m: None)
    timings: dict[str, float] = {}
    sp = graphs.spectrum(spec.laplacian, spec.topology)
    n_agents = spec.laplacian.shape[0]
    args = (spec.A, spec.B, spec.H, spec.Q, spec.R, sp.values, n_agents)
    start = time.perf_counter()
    if spec.method == "delay_independent":
        gain = chapter4.delay_independent(*args, tau=spec.tau)
    elif spec.method == "delay_dependent_fixed":
        gain = (chapter4.search_alphas(*args, tau=spec.tau, say=say) if spec.search_alpha else
                chapter4.delay_dependent_fixed(*args, tau=spec.tau, alpha0=spec.alpha0, alpha1=spec.alpha1))
    elif spec.method == "delay_dependent_varying":
        gain = chapter4.delay_dependent_varying(*args, tau_max=spec.tau_max)
    else:
        raise ValueError(f"unknown chapter 4 method {spec.method!r}; use one of {', '.join(METHODS)}")
    timings["design"] = time.perf_counter() - start
    say(f"{gain.method}: K = {np.array2string(gain.K, precision=4)}, bound {gain.cost_bound:.6g}")
    system = ModalSystem(F=spec.A - spec.B @ gain.K, G=spec.B @ spec.H, spectrum=sp)
    methods = tuple(dict.fromkeys(spec.analysis_methods + ("exact",)))  # the exact margin always
    exact, bounds, dof = analyse_delays(system, methods, spec.n_parts, spec.tol, spec.certificate,
                                        spec.laplacian, say, timings)
    doc: dict[str, Any] = {
        "method": spec.method,
        "theorem": gain.method,
        "K": gain.K.tolist(),
        "H": spec.H.tolist(),
        "n_agents": n_agents,
        "laplacian_eigenvalues": sp.all_values.tolist(),
        "cost_bound": gain.cost_bound,
        "cost_bound_status": gain.status,
        "delay_bounds": delay_bounds_json(spec.n_parts, bounds, exact),
        "exact_margin_per_mode": exact_per_mode_json(exact),
        "decision_variables": dof,
        "delay_bound_details": {k: b.as_dict() for k, b in bounds.items()},
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "solver": solver_info(),
    }
    # The theorems' guarantees, checked against the exact analysis of the designed loop.
    if spec.method == "delay_independent":
        doc["tau"] = spec.tau  # only in the bound (4.21)
        # "stable for every delay" only once the exact analysis found no crossing in any mode
        doc["stable_for_all_delays"] = math.isinf(exact.tau)
        guaranteed, claim = math.inf, "every fixed delay"
    elif spec.method == "delay_dependent_fixed":
        doc.update({"tau": spec.tau, "alpha0": gain.alpha0, "alpha1": gain.alpha1,
                    "search_alpha": spec.search_alpha})
        guaranteed, claim = spec.tau, f"the fixed delay {spec.tau:g} s"
    else:
        doc["tau_max"] = spec.tau_max
        guaranteed, claim = spec.tau_max, f"every delay up to {spec.tau_max:g} s"
    if not (exact.tau > guaranteed or (math.isinf(guaranteed) and math.isinf(exact.tau))):
        raise SoundnessError(f"{gain.method} certified {claim}, but the exact delay margin of the designed "
                             f"loop is {exact.tau:.6g} s")
    return doc

