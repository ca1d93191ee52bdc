"""Scenario files (TOML): load, validate, and turn into designer inputs.

Every rejection is a :class:`ScenarioError` whose message is one line: the field, what is wrong,
and how to fix it. Unknown keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from designer import graphs
from designer.models import MODEL_POSITIONS, MODELS
from designer.design import DELAY_METHODS, Chapter3Spec
from designer.lqr import controllable

MAX_FILE_BYTES = 1 << 20
#: graph.n and --agents: dense N x N Laplacians; 5000 agents are 200 MB (benchmarked), 10^9 would not fit
MAX_AGENTS = 5000
CHAPTER4_METHODS = ("delay_independent", "delay_dependent_fixed", "delay_dependent_varying")
DESIGN_METHODS = ("lqr_two_step",) + CHAPTER4_METHODS + ("delayed_output_feedback",)
DESIGN_KEYS = {
    "lqr_two_step": ("Q1", "Q2", "R", "vertices"),
    "delay_independent": ("Q", "R", "H", "tau"),
    "delay_dependent_fixed": ("Q", "R", "H", "tau", "alpha0", "alpha1", "search_alpha"),
    "delay_dependent_varying": ("Q", "R", "H", "tau_max"),
    "delayed_output_feedback": ("beta", "formation", "case", "alpha", "k1", "k2", "tau", "weights",
                                "max_evaluations", "n_parts", "objective"),
}
CERTIFICATES = ("modal", "vertices", "network")


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the field and the fix."""




@dataclass(frozen=True)
class Agent:
    model: str | None
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    positions: tuple[int, ...]  # state indices of the planar position (plots, rendezvous)


@dataclass(frozen=True)
class Graph:
    n: int
    topology: str
    laplacian: np.ndarray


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


@dataclass(frozen=True)
class Analysis:
    methods: tuple[str, ...]
    n_parts: tuple[int, ...]
    tol: float
    certificate: str | None
    given: bool = True  # False: no [analysis] section in the file


DELAY_KINDS = ("fixed", "sinusoid", "uniform", "trace")
DELAY_KEYS = {"fixed": ("tau",), "sinusoid": ("mean", "amplitude", "omega"),
              "uniform": ("low", "high", "seed", "hold", "max_rate"), "trace": ("file",)}


@dataclass(frozen=True)
class DelaySection:
    kind: str
    params: dict  # the kind's keys (validated), e.g. {"tau": 0.14}
    per_link: bool
    trace: tuple[tuple[float, ...], tuple[float, ...]] | None = None  # (t, tau) for kind = "trace"
    loss: float = 0.0  # probability that a sample is dropped at the receiver (seeded)
    stale_after: float | None = None  # None: 10 control periods
    stale_policy: str = "hold"  # hold | drop
    interpolation: str = "hold"  # hold: latest sample at or before t - tau; linear

    def model(self, horizon: float):
        """The zennet delay schedule this section describes."""
        from zennet import delay_models as dm

        try:
            return dm.build(self.kind, self.params, horizon, self.trace)
        except dm.DelayModelError as exc:
            raise ScenarioError(f"delay: {exc}") from exc


@dataclass(frozen=True)
class RunSection:
    duration: float
    dt: float
    initial: str | np.ndarray  # "random" or an N x n array
    seed: int
    initial_spread: float
    rate_hz: float
    phase_stagger: float = 0.0  # live runs: agent i ticks at t0 + (k + stagger * i / N) T

    def phase(self, agent: int, n_agents: int) -> float:
        """The tick phase of one agent in seconds, in [0, T)."""
        return self.phase_stagger * agent / n_agents / self.rate_hz

    def initial_states(self, n_agents: int, n: int, positions: tuple[int, ...]) -> np.ndarray:
        """x_i(0): explicit, or random positions uniform in [-spread/2, spread/2], zero velocity."""
        if isinstance(self.initial, np.ndarray):
            return self.initial.copy()
        rng = np.random.default_rng(self.seed)
        x0 = np.zeros((n_agents, n))
        x0[:, list(positions)] = rng.uniform(-self.initial_spread / 2, self.initial_spread / 2,
                                             (n_agents, len(positions)))
        return x0


@dataclass(frozen=True)
class NetworkSection:
    """[network]: empty for the embedded loopback default; or mode, listen and connect endpoints,
    or a raw Zenoh config file (next to the scenario)."""

    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    config: str | None = None

    @property
    def embedded(self) -> bool:
        return not (self.listen or self.connect or self.config) and self.mode == "peer"

    def session_config(self, port: int, seed_port: int):
        """The zennet session config of one process: loopback peers by default, else this section."""
        from zennet.session import NetworkConfig, loopback

        if self.embedded:
            return loopback(port, seed_port)
        return NetworkConfig(self.mode, self.listen, self.connect, self.config)


ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")


@dataclass(frozen=True)
class Scenario:
    name: str
    agent: Agent
    graph: Graph
    design: DesignSection
    analysis: Analysis
    delay: DelaySection
    run: RunSection
    source: str  # the file's text, kept for metadata
    base_dir: Path = Path(".")
    network: NetworkSection = NetworkSection()

    def design_spec(self):
        """The designer input for this scenario's method."""
        method = self.design.method
        if method == "lqr_two_step":
            return self.chapter3_spec()
        if method in CHAPTER4_METHODS:
            from designer.delay_dependent_design import Chapter4Spec

            x = self.design.extra
            return Chapter4Spec(
                method=method, A=self.agent.A, B=self.agent.B, H=x["H"], Q=self.design.Q1, R=self.design.R,
                laplacian=self.graph.laplacian, topology=self.graph.topology, tau=x.get("tau", 0.1),
                tau_max=x.get("tau_max", 0.1), alpha0=x.get("alpha0", 3.0), alpha1=x.get("alpha1", 3.0),
                search_alpha=x.get("search_alpha", False),
                analysis_methods=self.analysis.methods if self.analysis.given else ("exact",),
                n_parts=self.analysis.n_parts, tol=self.analysis.tol,
                certificate=self.analysis.certificate or "modal")
        from designer.chapter5 import OutputPlant
        from designer.output_feedback_design import Chapter5Spec

        x = self.design.extra
        bounds = {"k1": x["k1"], "k2": x["k2"], "tau": x["tau"]}
        if x["case"] == "B":
            bounds["alpha"] = x["alpha"]
        return Chapter5Spec(
            plant=OutputPlant(self.agent.A, self.agent.B, self.agent.C), laplacian=self.graph.laplacian,
            formation=self.formation_states(), beta=x["beta"], case=x["case"], bounds=bounds,
            alpha=x["alpha"] if x["case"] == "A" else None, weights=x["weights"],
            max_evaluations=x["max_evaluations"], n_parts=x["n_parts"], objective=x["objective"],
            topology=self.graph.topology)

    def data_files(self) -> list[str]:
        """Files the scenario names, relative to its directory (validated to stay inside it)."""
        import os

        files = [self.delay.params["file"]] if self.delay.kind == "trace" else []
        if self.network.config is not None:
            files.append(os.path.relpath(self.network.config, self.base_dir))
        return files

    def copy_data_files(self, rundir: Path) -> None:
        """Copy :meth:`data_files` into a run directory, so that its scenario.toml loads there."""
        for name in self.data_files():
            (rundir / name).parent.mkdir(parents=True, exist_ok=True)
            (rundir / name).write_bytes((self.base_dir / name).read_bytes())

    def formation_states(self) -> np.ndarray | None:
        """Target states x_f (N x n) of a chapter 5 formation: positions set, every other state 0."""
        formation = self.design.extra.get("formation")
        if formation is None:
            return None
        out = np.zeros((self.graph.n, self.agent.A.shape[0]))
        out[:, list(self.agent.positions)] = formation
        return out

    def chapter3_spec(self) -> Chapter3Spec:
        return Chapter3Spec(
            A=self.agent.A, B=self.agent.B, laplacian=self.graph.laplacian,
            Q1=self.design.Q1, Q2=self.design.Q2, R=self.design.R, topology=self.graph.topology,
            vertices=self.design.vertices, analysis_methods=self.analysis.methods,
            n_parts=self.analysis.n_parts, tol=self.analysis.tol,
            certificate=self.analysis.certificate)


# --- generic field readers --------------------------------------------------------------------

def _table(doc: dict, key: str, required: bool = True) -> dict:
    val = doc.get(key)
    if val is None:
        if required:
            raise ScenarioError(f"[{key}]: section missing; add a [{key}] table (see configs/ch3_ring5.toml)")
        return {}
    if not isinstance(val, dict):
        raise ScenarioError(f"{key}: must be a table [{key}], not a {type(val).__name__}")
    return val


def _no_unknown(section: str, table: dict, allowed: tuple[str, ...]) -> None:
    for k in table:
        if k not in allowed:
            where = f"{section}.{k}" if section else k
            raise ScenarioError(f"{where}: unknown key; allowed here: {', '.join(allowed)}")


def _number(field: str, val: Any) -> float:
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise ScenarioError(f"{field}: expected a number, got {val!r}")
    if not math.isfinite(val):
        raise ScenarioError(f"{field}: must be finite, got {val!r}")
    return float(val)


def _int(field: str, val: Any) -> int:
    if isinstance(val, bool) or not isinstance(val, int):
        raise ScenarioError(f"{field}: expected a whole number, got {val!r}")
    return int(val)


def _bool(field: str, val: Any) -> bool:
    if not isinstance(val, bool):
        raise ScenarioError(f"{field}: expected true or false, got {val!r}")
    return val


def _choice(field: str, val: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(val, str) or val not in choices:
        raise ScenarioError(f"{field}: unknown value {val!r}; use one of {', '.join(choices)}")
    return val


def _matrix(field: str, val: Any, shape: tuple[int, int] | None = None,
            square_size: int | None = None) -> np.ndarray:
    """A nested list, or a scalar meaning scalar * I (square_size x square_size)."""
    if isinstance(val, (int, float)) and not isinstance(val, bool):
        if square_size is None:
            raise ScenarioError(f"{field}: give a matrix as a nested list, e.g. [[0, 1], [0, 0]]")
        return _number(field, val) * np.eye(square_size)
    if not isinstance(val, list) or not val or not all(isinstance(r, list) for r in val):
        raise ScenarioError(f"{field}: expected a nested list of rows, e.g. [[1, 0], [0, 1]]")
    width = len(val[0])
    if width == 0 or any(len(r) != width for r in val):
        raise ScenarioError(f"{field}: rows have different lengths; every row needs {width} entries")
    out = np.array([[_number(f"{field}[{i}][{j}]", x) for j, x in enumerate(r)] for i, r in enumerate(val)])
    want = shape or ((square_size, square_size) if square_size is not None else None)
    if want is not None and out.shape != want:
        raise ScenarioError(f"{field}: has shape {out.shape[0]}x{out.shape[1]}, needs {want[0]}x{want[1]}")
    return out


def _psd(field: str, m: np.ndarray, strict: bool) -> np.ndarray:
    if not np.allclose(m, m.T, atol=1e-12 * max(1.0, np.abs(m).max())):
        raise ScenarioError(f"{field}: must be symmetric; make entry [i][j] equal to [j][i]")
    eig = np.linalg.eigvalsh(0.5 * (m + m.T))
    scale = max(1.0, np.abs(eig).max())
    if strict and eig[0] <= 1e-12 * scale:
        raise ScenarioError(f"{field}: must be positive definite (smallest eigenvalue {eig[0]:.3g}); "
                            "use a positive scalar or a positive definite matrix")
    if not strict and eig[0] < -1e-10 * scale:
        raise ScenarioError(f"{field}: must be positive semi-definite (smallest eigenvalue {eig[0]:.3g})")
    return 0.5 * (m + m.T)


# --- sections ---------------------------------------------------------------------------------

def _agent(doc: dict) -> Agent:
    t = _table(doc, "agent")
    _no_unknown("agent", t, ("model", "A", "B", "C", "positions"))
    model = t.get("model")
    if model is not None:
        if "A" in t or "B" in t:
            raise ScenarioError("agent: give either model or A and B, not both")
        a, b = MODELS[_choice("agent.model", model, tuple(MODELS))]()
    else:
        if "A" not in t or "B" not in t:
            raise ScenarioError("agent: give model = \"double_integrator_2d\", or both A and B as nested lists")
        a = _matrix("agent.A", t["A"])
        if a.shape[0] != a.shape[1]:
            raise ScenarioError(f"agent.A: must be square, got {a.shape[0]}x{a.shape[1]}")
        b = _matrix("agent.B", t["B"])
        if b.shape[0] != a.shape[0]:
            raise ScenarioError(f"agent.B: has {b.shape[0]} rows, needs {a.shape[0]} (the size of A)")
        if b.shape[1] > a.shape[0]:
            raise ScenarioError(f"agent.B: has more inputs ({b.shape[1]}) than states ({a.shape[0]})")
        if np.linalg.matrix_rank(b) < b.shape[1]:
            raise ScenarioError("agent.B: columns are linearly dependent; remove redundant inputs")
    n = a.shape[0]
    if "C" in t:
        c = _matrix("agent.C", t["C"])
    elif model == "double_integrator_2d_xv":
        c = np.eye(n)[list(MODEL_POSITIONS[model])]  # position output (5.3)
    else:
        c = np.eye(n)  # state output: chapters 3 and 4 sense relative states
    if c.shape[1] != n:
        raise ScenarioError(f"agent.C: has {c.shape[1]} columns, needs {n} (the size of A)")
    if not controllable(a, b):
        raise ScenarioError("agent: (A, B) is not controllable; every state must be reachable from the inputs")
    default = MODEL_POSITIONS.get(model, (0, 1) if n >= 2 else (0,))
    pos = t.get("positions", list(default))
    if not isinstance(pos, list) or not pos or not all(
            isinstance(p, int) and not isinstance(p, bool) and 0 <= p < n for p in pos) or len(set(pos)) != len(pos):
        raise ScenarioError(f"agent.positions: give distinct state indices in 0..{n - 1}, e.g. [0, 1]")
    return Agent(model, a, b, c, tuple(pos))


def _graph(doc: dict) -> Graph:
    t = _table(doc, "graph")
    _no_unknown("graph", t, ("n", "topology", "edges", "laplacian"))
    if "n" not in t:
        raise ScenarioError("graph.n: missing; give the number of agents, e.g. n = 5")
    n = _int("graph.n", t["n"])
    if n < 2:
        raise ScenarioError(f"graph.n: a network needs at least 2 agents, got {n}")
    if n > MAX_AGENTS:
        raise ScenarioError(f"graph.n: at most {MAX_AGENTS} agents, got {n}")
    topo = _choice("graph.topology", t.get("topology", "ring"), graphs.TOPOLOGIES + ("laplacian",))
    if "edges" in t and topo != "edges":
        raise ScenarioError("graph.edges: only used with topology = \"edges\"; remove it or change topology")
    if "laplacian" in t and topo != "laplacian":
        raise ScenarioError("graph.laplacian: only used with topology = \"laplacian\"")
    try:
        if topo == "laplacian":
            if "laplacian" not in t:
                raise ScenarioError("graph.laplacian: missing; give the N x N Laplacian as a nested list")
            lap = _matrix("graph.laplacian", t["laplacian"], square_size=n)
            graphs.validate_laplacian(lap)
        elif topo == "edges":
            edges = t.get("edges")
            if not isinstance(edges, list) or not edges:
                raise ScenarioError("graph.edges: give a list of undirected edges, e.g. edges = [[0, 1], [1, 2]]")
            for e in edges:
                if not isinstance(e, list) or len(e) != 2 or not all(
                        isinstance(x, int) and not isinstance(x, bool) for x in e):
                    raise ScenarioError(f"graph.edges: entry {e!r} must be a pair of node indices [i, j]")
            lap = graphs.laplacian("edges", n, edges)
        else:
            lap = graphs.laplacian(topo, n)
    except graphs.GraphError as exc:
        raise ScenarioError(f"graph: {exc}") from exc
    return Graph(n, topo, lap)


def _design(doc: dict, agent: "Agent", n_agents: int) -> DesignSection:
    t = _table(doc, "design")
    method = _choice("design.method", t.get("method"), DESIGN_METHODS)
    _no_unknown("design", t, ("method",) + DESIGN_KEYS[method])
    n, m = agent.B.shape
    if method == "lqr_two_step":
        for key in ("Q1", "Q2", "R"):
            if key not in t:
                raise ScenarioError(f"design.{key}: missing; give a scalar (times identity) or a matrix")
        q1 = _psd("design.Q1", _matrix("design.Q1", t["Q1"], square_size=n), strict=False)
        q2 = _psd("design.Q2", _matrix("design.Q2", t["Q2"], square_size=n), strict=False)
        r = _psd("design.R", _matrix("design.R", t["R"], square_size=m), strict=True)
        return DesignSection(method, q1, q2, r, _bool("design.vertices", t.get("vertices", False)), {})
    if method in CHAPTER4_METHODS:
        for key in ("Q", "R", "H"):
            if key not in t:
                raise ScenarioError(f"design.{key}: missing; {method} needs Q, R and H")
        q = _psd("design.Q", _matrix("design.Q", t["Q"], square_size=n), strict=True)
        r = _psd("design.R", _matrix("design.R", t["R"], square_size=m), strict=True)
        h = _matrix("design.H", t["H"], shape=(m, n))
        extra: dict = {"H": h}
        if method == "delay_dependent_varying":
            if "tau_max" not in t:
                raise ScenarioError("design.tau_max: missing; give the largest delay (s), e.g. tau_max = 0.1")
            extra["tau_max"] = _positive("design.tau_max", t["tau_max"])
        else:
            if method == "delay_dependent_fixed" and "tau" not in t:
                raise ScenarioError("design.tau: missing; give the known delay (s), e.g. tau = 0.1")
            extra["tau"] = _positive("design.tau", t.get("tau", 0.1))
        if method == "delay_dependent_fixed":
            extra["alpha0"] = _positive("design.alpha0", t.get("alpha0", 3.0))
            extra["alpha1"] = _positive("design.alpha1", t.get("alpha1", 3.0))
            extra["search_alpha"] = _bool("design.search_alpha", t.get("search_alpha", False))
        return DesignSection(method, q, np.zeros((n, n)), r, False, extra)
    return _design_chapter5(t, agent, n_agents)


def _positive(field: str, val: Any) -> float:
    x = _number(field, val)
    if not x > 0:
        raise ScenarioError(f"{field}: must be > 0, got {x}")
    return x


def _range(field: str, val: Any) -> tuple[float, float]:
    if not isinstance(val, list) or len(val) != 2:
        raise ScenarioError(f"{field}: give a search range [low, high], e.g. {field.split('.')[-1]} = [1, 15]")
    lo, hi = _number(f"{field}[0]", val[0]), _number(f"{field}[1]", val[1])
    if not 0 < lo < hi:
        raise ScenarioError(f"{field}: need 0 < low < high, got [{lo}, {hi}]")
    return lo, hi


def _design_chapter5(t: dict, agent: "Agent", n_agents: int) -> DesignSection:
    n, m = agent.B.shape
    if agent.C.shape[0] != m:
        raise ScenarioError(f"agent.C: chapter 5 needs as many outputs as inputs ({m}); give C with {m} rows, "
                            "or use model = \"double_integrator_2d_xv\"")
    case = _choice("design.case", t.get("case"), ("A", "B"))
    extra: dict = {"case": case, "beta": _positive("design.beta", t.get("beta", 0.1))}
    if "formation" not in t:
        raise ScenarioError("design.formation: missing; give one position row per agent, e.g. [[3, 3], [-3, 3], ...]")
    extra["formation"] = _matrix("design.formation", t["formation"], shape=(n_agents, len(agent.positions)))
    for key in ("k1", "k2", "tau"):
        if key not in t:
            raise ScenarioError(f"design.{key}: missing; give the search range, e.g. {key} = [1, 15]")
        extra[key] = _range(f"design.{key}", t[key])
    if case == "A":
        if isinstance(t.get("alpha"), list) or "alpha" not in t:
            raise ScenarioError("design.alpha: case A needs the fixed decay rate, e.g. alpha = 1.0")
        extra["alpha"] = _positive("design.alpha", t["alpha"])
    else:
        if "alpha" not in t:
            raise ScenarioError("design.alpha: case B needs the decay-rate range, e.g. alpha = [0.5, 1.5]")
        extra["alpha"] = _range("design.alpha", t["alpha"])
    weights = t.get("weights", [1.0, 1.0, 1.0])
    if not isinstance(weights, list) or len(weights) != 3:
        raise ScenarioError("design.weights: give three weights [W1, W2, W3] for k1, k2 and tau")
    extra["weights"] = tuple(_number("design.weights", w) for w in weights)
    extra["max_evaluations"] = _int("design.max_evaluations", t.get("max_evaluations", 500))
    if not 1 <= extra["max_evaluations"] <= 1_000_000:
        raise ScenarioError("design.max_evaluations: must be between 1 and 1000000")
    extra["n_parts"] = _int("design.n_parts", t.get("n_parts", 1))
    if not 1 <= extra["n_parts"] <= 8:
        raise ScenarioError("design.n_parts: must be between 1 and 8")
    extra["objective"] = _choice("design.objective", t.get("objective", "lmi"), ("lmi", "exact"))
    eye_n, eye_m = np.eye(n), np.eye(m)
    return DesignSection("delayed_output_feedback", eye_n, np.zeros((n, n)), eye_m, False, extra)


def _analysis(doc: dict) -> Analysis:
    t = _table(doc, "analysis", required=False)
    _no_unknown("analysis", t, ("methods", "n_parts", "tol", "certificate"))
    methods = t.get("methods", list(DELAY_METHODS))
    if not isinstance(methods, list):
        raise ScenarioError(f"analysis.methods: expected a list, e.g. {list(DELAY_METHODS)}")
    methods = tuple(_choice("analysis.methods", x, DELAY_METHODS) for x in methods)
    if len(set(methods)) != len(methods):
        raise ScenarioError("analysis.methods: lists a method twice; keep one of each")
    parts = t.get("n_parts", [1, 2])
    if not isinstance(parts, list) or not parts:
        raise ScenarioError("analysis.n_parts: expected a non-empty list of partitions, e.g. [1, 2]")
    parts_t = tuple(_int("analysis.n_parts", x) for x in parts)
    if any(p < 1 or p > 8 for p in parts_t):
        raise ScenarioError("analysis.n_parts: each partition count must be between 1 and 8")
    tol = _number("analysis.tol", t.get("tol", 1e-4))
    if not 0 < tol < 1:
        raise ScenarioError(f"analysis.tol: bisection tolerance must be in (0, 1) s, got {tol}")
    cert = t.get("certificate")
    if cert is not None:
        cert = _choice("analysis.certificate", cert, CERTIFICATES)
    return Analysis(methods, tuple(dict.fromkeys(parts_t)), tol, cert, given="analysis" in doc)


def _delay(doc: dict, base_dir: Path) -> DelaySection:
    t = _table(doc, "delay", required=False)
    kind = _choice("delay.kind", t.get("kind", "fixed"), DELAY_KINDS)
    allowed = DELAY_KEYS[kind]
    _no_unknown("delay", t, ("kind", "per_link", "loss", "stale_after", "stale_policy", "interpolation") + allowed)
    per_link = _bool("delay.per_link", t.get("per_link", False))
    loss = _number("delay.loss", t.get("loss", 0.0))
    if not 0 <= loss < 1:
        raise ScenarioError(f"delay.loss: a probability in [0, 1), got {loss}")
    stale_after = t.get("stale_after")
    if stale_after is not None:
        stale_after = _positive("delay.stale_after", stale_after)
    stale_policy = _choice("delay.stale_policy", t.get("stale_policy", "hold"), ("hold", "drop"))
    interpolation = _choice("delay.interpolation", t.get("interpolation", "hold"), ("hold", "linear"))
    params: dict = {}
    for key in allowed:
        if key not in t:
            if kind == "uniform" and key in ("seed", "max_rate"):
                continue
            if kind == "fixed" and key == "tau":
                params["tau"] = 0.0
                continue
            raise ScenarioError(f"delay.{key}: missing; kind = \"{kind}\" needs {', '.join(allowed)}")
        if key == "seed":
            params[key] = _int("delay.seed", t[key])
        elif key == "file":
            params[key] = t[key]
        else:
            params[key] = _number(f"delay.{key}", t[key])
            if params[key] < 0:
                raise ScenarioError(f"delay.{key}: must be >= 0, got {params[key]}")
    trace = None
    if kind == "trace":
        trace = _read_trace(params["file"], base_dir)
    section = DelaySection(kind, params, per_link, trace, loss, stale_after, stale_policy, interpolation)
    section.model(horizon=1.0)  # validates the parameters now, with the field's name
    return section


def _read_trace(name: object, base_dir: Path) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """t, tau columns from a CSV next to the scenario (paths stay inside its directory)."""
    if not isinstance(name, str) or not name:
        raise ScenarioError("delay.file: give the CSV file name, e.g. file = \"delays.csv\"")
    path = (base_dir / name).resolve()
    if Path(name).is_absolute() or base_dir.resolve() not in path.parents:
        raise ScenarioError("delay.file: must be a relative path inside the scenario's directory")
    try:
        rows = [ln.split(",") for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    except OSError as exc:
        raise ScenarioError(f"delay.file: cannot read {name} ({exc.strerror})") from exc
    if rows and not _is_float(rows[0][0]):
        rows = rows[1:]  # header line
    try:
        ts = tuple(float(r[0]) for r in rows)
        taus = tuple(float(r[1]) for r in rows)
    except (ValueError, IndexError) as exc:
        raise ScenarioError(f"delay.file: {name} needs two numeric columns t, tau") from exc
    if not ts:
        raise ScenarioError(f"delay.file: {name} has no rows")
    return ts, taus


def _is_float(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _run(doc: dict, n_agents: int, n: int) -> RunSection:
    t = _table(doc, "run", required=False)
    _no_unknown("run", t, ("duration", "dt", "initial", "seed", "initial_spread", "rate_hz",
                            "phase_stagger"))
    duration = _number("run.duration", t.get("duration", 10.0))
    dt = _number("run.dt", t.get("dt", 1e-3))
    if not duration > 0:
        raise ScenarioError(f"run.duration: must be > 0 s, got {duration}")
    if not 0 < dt <= duration:
        raise ScenarioError(f"run.dt: must be in (0, duration], got {dt}")
    if duration / dt > 5e7:
        raise ScenarioError("run.dt: more than 5e7 steps; raise dt or shorten duration")
    seed = _int("run.seed", t.get("seed", 1))
    spread = _number("run.initial_spread", t.get("initial_spread", 10.0))
    if not spread > 0:
        raise ScenarioError(f"run.initial_spread: must be > 0, got {spread}")
    rate = _number("run.rate_hz", t.get("rate_hz", 200.0))
    if not 0 < rate <= 10000:
        raise ScenarioError(f"run.rate_hz: must be in (0, 10000], got {rate}")
    stagger = _number("run.phase_stagger", t.get("phase_stagger", 0.0))
    if not 0 <= stagger < 1:
        raise ScenarioError(f"run.phase_stagger: a fraction of the tick period in [0, 1), got {stagger}")
    initial = t.get("initial", "random")
    if isinstance(initial, str):
        if initial != "random":
            raise ScenarioError("run.initial: use \"random\" or one [x, y, vx, vy]-style row per agent")
    else:
        initial = _matrix("run.initial", initial, shape=(n_agents, n))
    return RunSection(duration, dt, initial, seed, spread, rate, stagger)


def _endpoints(field: str, val: Any) -> tuple[str, ...]:
    if not isinstance(val, list) or not all(isinstance(e, str) for e in val):
        raise ScenarioError(f"{field}: give a list of endpoints, e.g. [\"tcp/192.0.2.10:7447\"]")
    for e in val:
        proto, _, rest = e.partition("/")
        if proto not in ENDPOINT_PROTOCOLS or not rest:
            raise ScenarioError(f"{field}: {e!r} is not an endpoint like tcp/HOST:PORT "
                                f"(protocols: {', '.join(ENDPOINT_PROTOCOLS)})")
    return tuple(val)


def _network(doc: dict, base_dir: Path) -> NetworkSection:
    t = _table(doc, "network", required=False)
    _no_unknown("network", t, ("mode", "listen", "connect", "config"))
    mode = _choice("network.mode", t.get("mode", "peer"), ("peer", "client"))
    config = t.get("config")
    if config is not None:
        if not isinstance(config, str) or Path(config).is_absolute() or ".." in Path(config).parts:
            raise ScenarioError("network.config: give a Zenoh config file name inside the scenario's directory")
        if not (base_dir / config).is_file():
            raise ScenarioError(f"network.config: {config} not found next to the scenario")
        config = str(base_dir / config)
    net = NetworkSection(mode, _endpoints("network.listen", t.get("listen", [])),
                         _endpoints("network.connect", t.get("connect", [])), config)
    if mode == "client" and not net.connect and not config:
        raise ScenarioError("network.connect: a client needs a router to connect to, e.g. [\"tcp/192.0.2.1:7447\"]")
    return net


def parse(text: str, origin: str = "<scenario>", base_dir: Path | None = None) -> Scenario:
    """Validate a scenario document given as TOML text."""
    if len(text.encode()) > MAX_FILE_BYTES:
        raise ScenarioError(f"{origin}: larger than {MAX_FILE_BYTES} bytes; scenario files are small data")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{origin}: not valid TOML ({exc})") from exc
    _no_unknown("", doc, ("name", "agent", "graph", "design", "analysis", "delay", "run", "network"))
    name = doc.get("name", Path(origin).stem)
    if not isinstance(name, str) or not name or not all(ch.isalnum() or ch in "-_." for ch in name):
        raise ScenarioError("name: use letters, digits, '-', '_' or '.', e.g. name = \"ch3_ring5\"")
    agent = _agent(doc)
    graph = _graph(doc)
    design = _design(doc, agent, graph.n)
    base = base_dir if base_dir is not None else Path(".")
    return Scenario(name, agent, graph, design, _analysis(doc), _delay(doc, base),
                    _run(doc, graph.n, agent.A.shape[0]), text, base, _network(doc, base))


def apply_overrides(scenario: Scenario, overrides: dict) -> Scenario:
    """Command-line overrides: ``duration`` (s), ``tau`` (a fixed delay on every link, s) and
    ``agents`` (N, for a named topology with random initial states), ``rate_hz`` (live tick rate)
    and ``connect`` (a router endpoint: every process becomes its client)."""
    from dataclasses import replace

    if overrides.get("agents") is not None and overrides["agents"] != scenario.graph.n:
        n = overrides["agents"]
        if not 2 <= n <= MAX_AGENTS:
            raise ScenarioError(f"--agents: give 2 to {MAX_AGENTS} agents, got {n}")
        if scenario.graph.topology in ("edges", "laplacian"):
            raise ScenarioError(f"--agents: graph.topology = \"{scenario.graph.topology}\" fixes N; "
                                "use a named topology (ring, path, complete, star) to resize")
        if not isinstance(scenario.run.initial, str):
            raise ScenarioError("--agents: run.initial lists one row per agent; use initial = \"random\" to resize")
        if scenario.design.method == "delayed_output_feedback":
            raise ScenarioError("--agents: design.formation has one row per agent; edit the scenario to resize")
        scenario = replace(scenario, graph=replace(scenario.graph, n=int(n),
                                                   laplacian=graphs.laplacian(scenario.graph.topology, int(n))))

    if overrides.get("rate_hz") is not None:
        if not 0 < overrides["rate_hz"] <= 10000:
            raise ScenarioError("--rate: the tick rate must be in (0, 10000] Hz")
        scenario = replace(scenario, run=replace(scenario.run, rate_hz=float(overrides["rate_hz"])))
    if overrides.get("connect") is not None:
        scenario = replace(scenario, network=NetworkSection(
            "client", (), _endpoints("--network", [overrides["connect"]]), None))
    if overrides.get("duration") is not None:
        if not overrides["duration"] > 0:
            raise ScenarioError("--duration: must be > 0 s")
        scenario = replace(scenario, run=replace(scenario.run, duration=float(overrides["duration"])))
    if overrides.get("tau") is not None:
        if overrides["tau"] < 0:
            raise ScenarioError("--tau: must be >= 0 s")
        scenario = replace(scenario, delay=replace(scenario.delay, kind="fixed",
                                                   params={"tau": float(overrides["tau"])}, per_link=False))
    return scenario


def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file ({exc.strerror})") from exc
    if size > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: larger than {MAX_FILE_BYTES} bytes; scenario files are small data")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file ({exc})") from exc
    return parse(text, str(path), p.parent)
