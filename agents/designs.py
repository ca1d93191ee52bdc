"""Designs for a scenario (any chapter), and design.json documents read back as control laws.

The method-specific parts are the registry's (:mod:`agents.methods`)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.files import write_json
from agents.methods import Family, family
from agents.scenario import Scenario, ScenarioError
from designer.laws import LinearDelayLaw


def design_scenario(scenario: Scenario, progress, quick: bool = False):
    """The designer result for the scenario's method; ``quick``: only what a simulation reports
    (the gains and the exact margin, not every LMI bound)."""
    return family(scenario.design.method).design(scenario, progress, quick)


def run_design(scenario: Scenario, progress, quick: bool = False) -> dict:
    """The design.json document for the scenario's method (chapters 3, 4 and 5)."""
    return {"scenario": scenario.name, **design_scenario(scenario, progress, quick).to_dict()}


def write_design(path: Path, doc: dict) -> None:
    """design.json, written atomically."""
    write_json(path, doc)


@dataclass(frozen=True)
class DesignedLaw:
    """A design.json document read against its scenario: the law, its margin, its targets."""

    scenario: Scenario
    document: dict

    @property
    def method(self) -> str:
        return self.document["method"]

    @property
    def family(self) -> Family:
        return family(self.method)

    @property
    def exact_margin(self) -> float | None:
        """The exact delay margin; None for chapter 5 (stable on an interval: :attr:`stable_delays`)."""
        return self.family.exact_margin(self.document)

    @property
    def stable_delays(self) -> tuple[float, float] | None:
        return self.family.stable_delays(self.document)

    @property
    def design_tau(self) -> float | None:
        """Chapter 5's designed (artificial) delay; None where the network sets the delay."""
        return self.family.design_tau(self.document)

    @property
    def targets(self) -> np.ndarray | None:
        """Chapter 5's formation states (N x n); None for rendezvous."""
        return None if self.family.stable_without_delay else self.scenario.formation_states()

    def law(self, relative: bool = True) -> LinearDelayLaw:
        """(3.58), (4.5) or (5.9); relative = False drops z_i (the plain LQR baseline)."""
        if relative:
            return self.family.law(self.document, self.scenario)
        base = self.family.baseline_law(self.document, self.scenario)
        if base is None:
            raise ScenarioError(f"{self.method}: the loop is not stabilisable without z_i; there is no baseline")
        return base


def load_design(path: Path, scenario: Scenario) -> DesignedLaw:
    """Read design.json and check that it fits the scenario's agent and graph."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"--design: cannot read {path} ({exc})") from exc
    method = doc.get("method") if isinstance(doc, dict) else None
    if method != scenario.design.method:
        raise ScenarioError(f"--design: {path} is a {method!r} design, the scenario asks for "
                            f"{scenario.design.method!r}")
    problem = family(method).check_document(doc, scenario)
    if problem is not None:
        raise ScenarioError(f"--design: {path}: {problem}")
    if len(doc.get("laplacian_eigenvalues", [None] * scenario.graph.n)) != scenario.graph.n:
        raise ScenarioError(f"--design: {path} was made for another number of agents")
    return DesignedLaw(scenario, doc)
