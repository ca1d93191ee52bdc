"""The design methods, one registry: what zennet asks of a ``[design] method`` lives here only.

A family (chapter 3, 4 or 5) knows its methods' ``[design]`` keys and how to validate them, how
a scenario becomes its designer call, how a design.json document becomes the control law that
the simulator, the agents and the verification run, and the rows that ``zennet design``, the
Rerun view and ``zennet simulate`` show. Adding a method touches this module only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from agents import fields
from agents.fields import ScenarioError
from designer.laws import LinearDelayLaw

if TYPE_CHECKING:
    from agents.scenario import Agent, Scenario


@dataclass(frozen=True)
class DesignSection:
    """[design]: Q1, Q2, R weigh the cost (for chapter 4, Q1 = Q and Q2 = 0: the cost (4.16));
    ``extra`` holds the method's other validated keys (H, tau, formation, bounds, ...)."""

    method: str
    Q1: np.ndarray
    Q2: np.ndarray
    R: np.ndarray
    vertices: bool
    extra: dict


Row = tuple[str, Any]  # (label, value): a float, a string or None ("-")


class Family:
    """One chapter's methods; the subclasses below are the registry's entries."""

    methods: tuple[str, ...] = ()
    keys: dict[str, tuple[str, ...]] = {}
    #: a fixed-delay sweep from 0 makes sense (the loop is stable without delay)
    stable_without_delay = True
    #: why --agents cannot resize a scenario of this family (None: it can)
    fixed_size: str | None = None

    def design_note(self, scenario: "Scenario") -> str | None:
        """What designing costs, said before a command that designs on the fly (None: quick)."""
        return None

    def parse(self, method: str, t: dict, agent: "Agent", n_agents: int) -> DesignSection:
        raise NotImplementedError

    def design(self, scenario: "Scenario", progress, quick: bool = False):
        """The designer result for the scenario; ``quick``: only what a simulation reports."""
        raise NotImplementedError

    def law(self, doc: dict, scenario: "Scenario") -> LinearDelayLaw:
        raise NotImplementedError

    def baseline_law(self, doc: dict, scenario: "Scenario") -> LinearDelayLaw | None:
        """The law without relative information (None where there is none to compare with)."""
        return None

    def design_tau(self, doc: dict) -> float | None:
        """The delay the design itself sets (chapter 5's artificial delay); None: the network's."""
        return None

    def exact_margin(self, doc: dict) -> float | None:
        exact = (doc.get("delay_bounds") or {}).get("exact")
        return math.inf if exact == "inf" else (None if exact is None else float(exact))

    def stable_delays(self, doc: dict) -> tuple[float, float] | None:
        """The interval of fixed delays on which the designed loop is stable (None: not known)."""
        margin = self.exact_margin(doc)
        return None if margin is None else (0.0, margin)

    def rows(self, doc: dict) -> list[Row]:
        """The design's figures, labelled, as ``zennet design`` prints them."""
        raise NotImplementedError

    def check_document(self, doc: dict, scenario: "Scenario") -> str | None:
        """Why a design.json does not fit the scenario (None: it does)."""
        n, m = scenario.agent.B.shape
        if np.asarray(doc.get("K"), float).shape != (m, n):
            return f"K must be {m}x{n} for this scenario's agent"
        return None


def _bound_rows(doc: dict) -> list[Row]:
    return [(("exact delay margin" if k == "exact" else f"delay bound {k}") + " [s]", v)
            for k, v in (doc.get("delay_bounds") or {}).items()]


def _weights(t: dict, names: tuple[str, ...], n: int, m: int, strict: tuple[bool, ...], method: str) -> list:
    for key in names:
        if key not in t:
            raise ScenarioError(f"design.{key}: missing; {method} needs {', '.join(names)}")
    return [fields.psd(f"design.{k}", fields.matrix(f"design.{k}", t[k], square_size=m if k == "R" else n), s)
            for k, s in zip(names, strict)]


class DistributedLqr(Family):
    """Chapter 3: ``lqr_two_step``, the law (3.58)."""

    methods = ("lqr_two_step",)
    keys = {"lqr_two_step": ("Q1", "Q2", "R", "vertices")}

    def parse(self, method, t, agent, n_agents):
        n, m = agent.B.shape
        q1, q2, r = _weights(t, ("Q1", "Q2", "R"), n, m, (False, False, True), method)
        return DesignSection(method, q1, q2, r, fields.flag("design.vertices", t.get("vertices", False)), {})

    def design(self, scenario, progress, quick=False):
        from dataclasses import replace

        from designer.distributed_lqr import design_chapter3

        spec = scenario.chapter3_spec()
        return design_chapter3(replace(spec, analysis_methods=("exact",)) if quick else spec, progress)

    def law(self, doc, scenario):
        k = np.asarray(doc["K"], float)
        return LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=np.asarray(doc["Phi"], float) @ k)

    def baseline_law(self, doc, scenario):
        k = np.asarray(doc["K"], float)  # the node LQR gain (3.122)
        return LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=np.zeros_like(k))

    def rows(self, doc):
        phi = doc["Phi"]
        return [("node LQR cost Trace(P)", doc["node_cost"]),
                ("Phi", ", ".join(f"{phi[i][i]:.4f}" for i in range(min(len(phi), len(phi[0]))))),
                ("cost bound (Thm 3.3.1)", doc["cost_bound"]), ("Trace(Ps) closed loop", doc["cost_closed_loop"]),
                ("Trace(P*) centralised", doc["cost_centralized"]),
                ("Trace(Pk) Borrelli-Keviczky", doc["cost_borrelli_keviczky"])] + _bound_rows(doc)


class DelayLqr(Family):
    """Chapter 4: the three theorems, the law (4.5)."""

    methods = ("delay_independent", "delay_dependent_fixed", "delay_dependent_varying")
    keys = {"delay_independent": ("Q", "R", "H", "tau"),
            "delay_dependent_fixed": ("Q", "R", "H", "tau", "alpha0", "alpha1", "search_alpha"),
            "delay_dependent_varying": ("Q", "R", "H", "tau_max")}

    def parse(self, method, t, agent, n_agents):
        n, m = agent.B.shape
        q, r = _weights(t, ("Q", "R", "H"), n, m, (True, True), method)
        extra: dict = {"H": fields.matrix("design.H", t["H"], shape=(m, n))}
        if method == "delay_dependent_varying":
            if "tau_max" not in t:
                raise ScenarioError("design.tau_max: missing; give the largest delay (s), e.g. tau_max = 0.1")
            extra["tau_max"] = fields.positive("design.tau_max", t["tau_max"])
        else:
            if method == "delay_dependent_fixed" and "tau" not in t:
                raise ScenarioError("design.tau: missing; give the known delay (s), e.g. tau = 0.1")
            extra["tau"] = fields.positive("design.tau", t.get("tau", 0.1))
        if method == "delay_dependent_fixed":
            extra["alpha0"] = fields.positive("design.alpha0", t.get("alpha0", 3.0))
            extra["alpha1"] = fields.positive("design.alpha1", t.get("alpha1", 3.0))
            extra["search_alpha"] = fields.flag("design.search_alpha", t.get("search_alpha", False))
        return DesignSection(method, q, np.zeros((n, n)), r, False, extra)

    def design(self, scenario, progress, quick=False):
        from designer.delay_lqr import Chapter4Spec, design_chapter4

        sc, x = scenario, scenario.design.extra
        analysis = sc.analysis.methods if sc.analysis.given and not quick else ("exact",)
        spec = Chapter4Spec(
            method=sc.design.method, A=sc.agent.A, B=sc.agent.B, H=x["H"], Q=sc.design.Q1, R=sc.design.R,
            laplacian=sc.graph.laplacian, topology=sc.graph.topology, tau=x.get("tau", 0.1),
            tau_max=x.get("tau_max", 0.1), alpha0=x.get("alpha0", 3.0), alpha1=x.get("alpha1", 3.0),
            search_alpha=x.get("search_alpha", False), analysis_methods=analysis,
            n_parts=sc.analysis.n_parts, tol=sc.analysis.tol, certificate=sc.analysis.certificate or "modal")
        return design_chapter4(spec, progress)

    def law(self, doc, scenario):
        k = np.asarray(doc["K"], float)
        return LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=np.asarray(doc["H"], float))

    def baseline_law(self, doc, scenario):
        from designer.lqr import node_lqr  # the plain LQR of (A, B, Q, R) (4.102)

        sc = scenario
        k = node_lqr(sc.agent.A, sc.agent.B, sc.design.Q1, sc.design.R).K
        return LinearDelayLaw(F0=k, F1=np.zeros_like(k), G=np.zeros_like(k))

    def rows(self, doc):
        return [("K", np.array2string(np.asarray(doc["K"]), precision=4).replace("\n", "")),
                ("cost bound", doc["cost_bound"])] + [r for r in _bound_rows(doc) if r[1] is not None]


class DelayedOutputFeedback(Family):
    """Chapter 5: ``delayed_output_feedback``, the law (5.9) with its designed delay."""

    methods = ("delayed_output_feedback",)
    keys = {"delayed_output_feedback": ("beta", "formation", "case", "alpha", "k1", "k2", "tau", "weights",
                                        "max_evaluations", "n_parts", "objective")}
    stable_without_delay = False
    fixed_size = "design.formation has one row per agent; edit the scenario to resize"

    def design_note(self, scenario):
        return (f"designing first: DIRECT search, up to {scenario.design.extra['max_evaluations']} evaluations "
                "(give --design design.json to skip it)")

    def parse(self, method, t, agent, n_agents):
        n, m = agent.B.shape
        if agent.C.shape[0] != m:
            raise ScenarioError(f"agent.C: chapter 5 needs as many outputs as inputs ({m}); give C with {m} rows, "
                                "or use model = \"double_integrator_2d_xv\"")
        case = fields.choice("design.case", t.get("case"), ("A", "B"))
        extra: dict = {"case": case, "beta": fields.positive("design.beta", t.get("beta", 0.1))}
        if "formation" not in t:
            raise ScenarioError("design.formation: missing; give one position row per agent, e.g. [[3, 3], [-3, 3], ...]")
        extra["formation"] = fields.matrix("design.formation", t["formation"], shape=(n_agents, len(agent.positions)))
        for key in ("k1", "k2", "tau"):
            if key not in t:
                raise ScenarioError(f"design.{key}: missing; give the search range, e.g. {key} = [1, 15]")
            extra[key] = fields.interval(f"design.{key}", t[key])
        extra["alpha"] = self._alpha(case, t)
        weights = t.get("weights", [1.0, 1.0, 1.0])
        if not isinstance(weights, list) or len(weights) != 3:
            raise ScenarioError("design.weights: give three weights [W1, W2, W3] for k1, k2 and tau")
        extra["weights"] = tuple(fields.number("design.weights", w) for w in weights)
        extra["max_evaluations"] = fields.integer("design.max_evaluations", t.get("max_evaluations", 500))
        if not 1 <= extra["max_evaluations"] <= 1_000_000:
            raise ScenarioError("design.max_evaluations: must be between 1 and 1000000")
        extra["n_parts"] = fields.integer("design.n_parts", t.get("n_parts", 1))
        if not 1 <= extra["n_parts"] <= 8:
            raise ScenarioError("design.n_parts: must be between 1 and 8")
        extra["objective"] = fields.choice("design.objective", t.get("objective", "lmi"), ("lmi", "exact"))
        return DesignSection(method, np.eye(n), np.zeros((n, n)), np.eye(m), False, extra)

    @staticmethod
    def _alpha(case: str, t: dict):
        if case == "A":
            if isinstance(t.get("alpha"), list) or "alpha" not in t:
                raise ScenarioError("design.alpha: case A needs the fixed decay rate, e.g. alpha = 1.0")
            return fields.positive("design.alpha", t["alpha"])
        if "alpha" not in t:
            raise ScenarioError("design.alpha: case B needs the decay-rate range, e.g. alpha = [0.5, 1.5]")
        return fields.interval("design.alpha", t["alpha"])

    def design(self, scenario, progress, quick=False):
        from designer.chapter5 import OutputPlant
        from designer.output_feedback import Chapter5Spec, design_chapter5

        sc, x = scenario, scenario.design.extra
        bounds = {"k1": x["k1"], "k2": x["k2"], "tau": x["tau"]}
        if x["case"] == "B":
            bounds["alpha"] = x["alpha"]
        spec = Chapter5Spec(
            plant=OutputPlant(sc.agent.A, sc.agent.B, sc.agent.C), laplacian=sc.graph.laplacian,
            formation=sc.formation_states(), beta=x["beta"], case=x["case"], bounds=bounds,
            alpha=x["alpha"] if x["case"] == "A" else None, weights=x["weights"],
            max_evaluations=x["max_evaluations"], n_parts=x["n_parts"], objective=x["objective"],
            topology=sc.graph.topology)
        return design_chapter5(spec, progress)

    def law(self, doc, scenario):
        from designer.chapter5 import OutputPlant, formation_offsets

        sc = scenario
        plant = OutputPlant(sc.agent.A, sc.agent.B, sc.agent.C)
        k1, k2, beta = float(doc["k1"]), float(doc["k2"]), float(doc["beta"])
        offsets = formation_offsets(plant, k1, k2, beta, sc.graph.laplacian, sc.formation_states())
        return plant.law(k1, k2, beta, offsets)

    def design_tau(self, doc):
        return float(doc["tau"])

    def exact_margin(self, doc):
        return None  # stability holds on an interval of delays: see stable_delays

    def stable_delays(self, doc):
        interval = doc.get("stable_tau_interval")
        return None if interval is None else (float(interval[0]), float(interval[1]))

    def rows(self, doc):
        interval = doc["stable_tau_interval"]
        rows = [("case", doc["case"]), ("k1, k2", f"{doc['k1']:.4f}, {doc['k2']:.4f}"),
                ("tau [s]", doc["tau"]), ("objective", doc["objective"]),
                ("alpha certified (Prop. 5.3.1)", doc["alpha_certified"]),
                ("alpha certified, max at these gains", doc["alpha_certified_max"]),
                ("alpha exact (decay rate)", doc["alpha_exact"]),
                ("stable for fixed tau in [s]", "-" if interval is None else f"[{interval[0]:.4f}, {interval[1]:.4f}]"),
                ("evaluations", str(doc["evaluations"]))]
        if "lmi_design" in doc:
            lmi = doc["lmi_design"]
            rows.append(("LMI-objective design (k1, k2, tau, alpha)",
                         f"{lmi['k1']:.4f}, {lmi['k2']:.4f}, {lmi['tau']:.4f}, {lmi['alpha']:.4f}"))
        return rows

    def check_document(self, doc, scenario):
        return None if "k1" in doc and "tau" in doc else "lacks k1/k2/tau"


FAMILIES = (DistributedLqr(), DelayLqr(), DelayedOutputFeedback())
REGISTRY: dict[str, Family] = {m: f for f in FAMILIES for m in f.methods}
METHODS = tuple(REGISTRY)


def family(method: str) -> Family:
    """The registry entry of a method (ScenarioError naming the methods for an unknown one)."""
    try:
        return REGISTRY[method]
    except KeyError:
        raise ScenarioError(f"design.method: unknown value {method!r}; use one of {', '.join(METHODS)}") from None


def parse_design(doc: dict, agent: "Agent", n_agents: int) -> DesignSection:
    """The [design] table of a scenario document, validated by its method's family."""
    t = fields.section(doc, "design")
    method = fields.choice("design.method", t.get("method"), METHODS)
    fam = family(method)
    fields.no_unknown("design", t, ("method",) + fam.keys[method])
    return fam.parse(method, t, agent, n_agents)
