"""Designs for a scenario (any chapter) and the control laws they define for simulation."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.scenario import Scenario, ScenarioError
from designer.chapter5 import OutputPlant, formation_offsets
from designer.lqr import node_lqr
from designer.simulate import LinearDelayLaw


def run_design(scenario: Scenario, progress) -> dict:
    """The design.json document for the scenario's method (chapters 3, 4 and 5)."""
    from designer.delay_dependent_design import Chapter4Spec, design_chapter4
    from designer.design import Chapter3Spec, design_chapter3
    from designer.output_feedback_design import design_chapter5

    spec = scenario.design_spec()
    if isinstance(spec, Chapter3Spec):
        doc = design_chapter3(spec, progress).to_json(spec)
    elif isinstance(spec, Chapter4Spec):
        doc = design_chapter4(spec, progress)
    else:
        doc = design_chapter5(spec, progress)
    return {"scenario": scenario.name, **doc}


@dataclass(frozen=True)
class DesignedLaw:
    """A design.json document read against its scenario: the law, its margin, its targets."""

    scenario: Scenario
    document: dict

    @property
    def method(self) -> str:
        return self.document["method"]

    @property
    def exact_margin(self) -> float | None:
        if self.method == "delayed_output_feedback":
            return None  # stability holds on an interval of delays: see stable_tau_interval
        exact = self.document.get("delay_bounds", {}).get("exact")
        return math.inf if exact == "inf" else (None if exact is None else float(exact))

    @property
    def design_tau(self) -> float | None:
        """Chapter 5's designed (artificial) delay; None where the network sets the delay."""
        return float(self.document["tau"]) if self.method == "delayed_output_feedback" else None

    @property
    def targets(self) -> np.ndarray | None:
        return self.scenario.formation_states() if self.method == "delayed_output_feedback" else None

    def baseline_law(self) -> LinearDelayLaw:
        """The plain LQR baseline: u_i = -K x_i with K the node LQR gain of (A, B, Q1 or Q, R)
        ((3.122), (4.102)), no relative information."""
        sc = self.scenario
        k = node_lqr(sc.agent.A, sc.agent.B, sc.design.Q1, sc.design.R).K
        return LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=np.zeros_like(k))

    def law(self, relative: bool = True) -> LinearDelayLaw:
        """(3.58), (4.5) or (5.9); relative = False drops z_i (the plain LQR / no-relative baseline)."""
        doc, sc = self.document, self.scenario
        if not relative and self.method != "delayed_output_feedback":
            return self.baseline_law()
        if self.method == "delayed_output_feedback":
            plant = OutputPlant(sc.agent.A, sc.agent.B, sc.agent.C)
            k1, k2 = float(doc["k1"]), float(doc["k2"])
            beta = float(doc["beta"]) if relative else 0.0
            offsets = formation_offsets(plant, k1, k2, beta, sc.graph.laplacian, self.targets)
            return plant.law(k1, k2, beta, offsets)
        k = np.asarray(doc["K"], float)
        if self.method == "lqr_two_step":
            g = np.asarray(doc["Phi"], float) @ k
        else:
            g = np.asarray(doc["H"], float)
        return LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=g)


def load_design(path: Path, scenario: Scenario) -> DesignedLaw:
    """Read design.json and check that it fits the scenario's agent and graph."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"--design: cannot read {path} ({exc})") from exc
    method = doc.get("method")
    if method != scenario.design.method:
        raise ScenarioError(f"--design: {path} is a {method!r} design, the scenario asks for "
                            f"{scenario.design.method!r}")
    n, m = scenario.agent.B.shape
    if method == "delayed_output_feedback":
        if "k1" not in doc or "tau" not in doc:
            raise ScenarioError(f"--design: {path} lacks k1/k2/tau")
    else:
        k = np.asarray(doc.get("K"), float)
        if k.shape != (m, n):
            raise ScenarioError(f"--design: K must be {m}x{n} for this scenario's agent")
    if len(doc.get("laplacian_eigenvalues", [None] * scenario.graph.n)) != scenario.graph.n:
        raise ScenarioError(f"--design: {path} was made for another number of agents")
    return DesignedLaw(scenario, doc)
