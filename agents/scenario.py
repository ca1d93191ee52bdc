"""Scenario files (TOML): load, validate, and turn into designer inputs.

Every rejection is a :class:`ScenarioError` whose message is one line: the field, what is wrong,
and how to fix it. Unknown keys are errors (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import methods
from agents.fields import (ScenarioError, choice, flag, integer, interval, matrix, no_unknown, number,  # noqa: F401
                           positive, section)
from agents.methods import DesignSection
from designer import graphs
from designer.delay_bounds import CERTIFICATES, DELAY_METHODS
from designer.distributed_lqr import Chapter3Spec
from designer.lqr import controllable
from designer.models import MODEL_POSITIONS, MODELS

MAX_FILE_BYTES = 1 << 20
#: graph.n and --agents: dense N x N Laplacians; 5000 agents are 200 MB (benchmarked), 10^9 would not fit
MAX_AGENTS = 5000
#: [run] clock of a live run: "deadline" integrates each tick at its deadline (the sampled-data
#: model, reproducible whatever the load); "wall" at the time the agent woke (what a loaded
#: computer does to its plant)
CLOCKS = ("deadline", "wall")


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
    #: given on the command line (--tau): it replaces chapter 5's designed delay too, so that a
    #: delay sweep (zennet sweep --tau) moves the delay of a chapter 5 loop
    overridden: bool = False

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
    clock: str = "deadline"  # live runs: "deadline" (each tick at its deadline) or "wall" (at its wake)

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


# --- sections ---------------------------------------------------------------------------------

def _agent(doc: dict) -> Agent:
    t = section(doc, "agent")
    no_unknown("agent", t, ("model", "A", "B", "C", "positions"))
    model = t.get("model")
    if model is not None:
        if "A" in t or "B" in t:
            raise ScenarioError("agent: give either model or A and B, not both")
        a, b = MODELS[choice("agent.model", model, tuple(MODELS))]()
    else:
        if "A" not in t or "B" not in t:
            raise ScenarioError("agent: give model = \"double_integrator_2d\", or both A and B as nested lists")
        a = matrix("agent.A", t["A"])
        if a.shape[0] != a.shape[1]:
            raise ScenarioError(f"agent.A: must be square, got {a.shape[0]}x{a.shape[1]}")
        b = matrix("agent.B", t["B"])
        if b.shape[0] != a.shape[0]:
            raise ScenarioError(f"agent.B: has {b.shape[0]} rows, needs {a.shape[0]} (the size of A)")
        if b.shape[1] > a.shape[0]:
            raise ScenarioError(f"agent.B: has more inputs ({b.shape[1]}) than states ({a.shape[0]})")
        if np.linalg.matrix_rank(b) < b.shape[1]:
            raise ScenarioError("agent.B: columns are linearly dependent; remove redundant inputs")
    n = a.shape[0]
    if "C" in t:
        c = matrix("agent.C", t["C"])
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
    t = section(doc, "graph")
    no_unknown("graph", t, ("n", "topology", "edges", "laplacian"))
    if "n" not in t:
        raise ScenarioError("graph.n: missing; give the number of agents, e.g. n = 5")
    n = integer("graph.n", t["n"])
    if n < 2:
        raise ScenarioError(f"graph.n: a network needs at least 2 agents, got {n}")
    if n > MAX_AGENTS:
        raise ScenarioError(f"graph.n: at most {MAX_AGENTS} agents, got {n}")
    topo = choice("graph.topology", t.get("topology", "ring"), graphs.TOPOLOGIES + ("laplacian",))
    if "edges" in t and topo != "edges":
        raise ScenarioError("graph.edges: only used with topology = \"edges\"; remove it or change topology")
    if "laplacian" in t and topo != "laplacian":
        raise ScenarioError("graph.laplacian: only used with topology = \"laplacian\"")
    try:
        if topo == "laplacian":
            if "laplacian" not in t:
                raise ScenarioError("graph.laplacian: missing; give the N x N Laplacian as a nested list")
            lap = matrix("graph.laplacian", t["laplacian"], square_size=n)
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


def _analysis(doc: dict) -> Analysis:
    t = section(doc, "analysis", required=False)
    no_unknown("analysis", t, ("methods", "n_parts", "tol", "certificate"))
    methods = t.get("methods", list(DELAY_METHODS))
    if not isinstance(methods, list):
        raise ScenarioError(f"analysis.methods: expected a list, e.g. {list(DELAY_METHODS)}")
    methods = tuple(choice("analysis.methods", x, DELAY_METHODS) for x in methods)
    if len(set(methods)) != len(methods):
        raise ScenarioError("analysis.methods: lists a method twice; keep one of each")
    parts = t.get("n_parts", [1, 2])
    if not isinstance(parts, list) or not parts:
        raise ScenarioError("analysis.n_parts: expected a non-empty list of partitions, e.g. [1, 2]")
    parts_t = tuple(integer("analysis.n_parts", x) for x in parts)
    if any(p < 1 or p > 8 for p in parts_t):
        raise ScenarioError("analysis.n_parts: each partition count must be between 1 and 8")
    tol = number("analysis.tol", t.get("tol", 1e-4))
    if not 0 < tol < 1:
        raise ScenarioError(f"analysis.tol: bisection tolerance must be in (0, 1) s, got {tol}")
    cert = t.get("certificate")
    if cert is not None:
        cert = choice("analysis.certificate", cert, CERTIFICATES)
    return Analysis(methods, tuple(dict.fromkeys(parts_t)), tol, cert, given="analysis" in doc)


def _delay(doc: dict, base_dir: Path) -> DelaySection:
    t = section(doc, "delay", required=False)
    kind = choice("delay.kind", t.get("kind", "fixed"), DELAY_KINDS)
    allowed = DELAY_KEYS[kind]
    no_unknown("delay", t, ("kind", "per_link", "loss", "stale_after", "stale_policy", "interpolation") + allowed)
    per_link = flag("delay.per_link", t.get("per_link", False))
    loss = number("delay.loss", t.get("loss", 0.0))
    if not 0 <= loss < 1:
        raise ScenarioError(f"delay.loss: a probability in [0, 1), got {loss}")
    stale_after = t.get("stale_after")
    if stale_after is not None:
        stale_after = positive("delay.stale_after", stale_after)
    stale_policy = choice("delay.stale_policy", t.get("stale_policy", "hold"), ("hold", "drop"))
    interpolation = choice("delay.interpolation", t.get("interpolation", "hold"), ("hold", "linear"))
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
            params[key] = integer("delay.seed", t[key])
        elif key == "file":
            params[key] = t[key]
        else:
            params[key] = number(f"delay.{key}", t[key])
            if params[key] < 0:
                raise ScenarioError(f"delay.{key}: must be >= 0, got {params[key]}")
    trace = None
    if kind == "trace":
        trace = _read_trace(params["file"], base_dir)
    delay = DelaySection(kind, params, per_link, trace, loss, stale_after, stale_policy, interpolation)
    delay.model(horizon=1.0)  # validates the parameters now, with the field's name
    return delay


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
    t = section(doc, "run", required=False)
    no_unknown("run", t, ("duration", "dt", "initial", "seed", "initial_spread", "rate_hz",
                           "phase_stagger", "clock"))
    duration = number("run.duration", t.get("duration", 10.0))
    dt = number("run.dt", t.get("dt", 1e-3))
    if not duration > 0:
        raise ScenarioError(f"run.duration: must be > 0 s, got {duration}")
    if not 0 < dt <= duration:
        raise ScenarioError(f"run.dt: must be in (0, duration], got {dt}")
    if duration / dt > 5e7:
        raise ScenarioError("run.dt: more than 5e7 steps; raise dt or shorten duration")
    seed = integer("run.seed", t.get("seed", 1))
    spread = number("run.initial_spread", t.get("initial_spread", 10.0))
    if not spread > 0:
        raise ScenarioError(f"run.initial_spread: must be > 0, got {spread}")
    rate = number("run.rate_hz", t.get("rate_hz", 200.0))
    if not 0 < rate <= 10000:
        raise ScenarioError(f"run.rate_hz: must be in (0, 10000], got {rate}")
    stagger = number("run.phase_stagger", t.get("phase_stagger", 0.0))
    if not 0 <= stagger < 1:
        raise ScenarioError(f"run.phase_stagger: a fraction of the tick period in [0, 1), got {stagger}")
    initial = t.get("initial", "random")
    if isinstance(initial, str):
        if initial != "random":
            raise ScenarioError("run.initial: use \"random\" or one [x, y, vx, vy]-style row per agent")
    else:
        initial = matrix("run.initial", initial, shape=(n_agents, n))
    clock = choice("run.clock", t.get("clock", "deadline"), CLOCKS)
    return RunSection(duration, dt, initial, seed, spread, rate, stagger, clock)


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
    t = section(doc, "network", required=False)
    no_unknown("network", t, ("mode", "listen", "connect", "config"))
    mode = choice("network.mode", t.get("mode", "peer"), ("peer", "client"))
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
    no_unknown("", doc, ("name", "agent", "graph", "design", "analysis", "delay", "run", "network"))
    name = doc.get("name", Path(origin).stem)
    if not isinstance(name, str) or not name or not all(ch.isalnum() or ch in "-_." for ch in name):
        raise ScenarioError("name: use letters, digits, '-', '_' or '.', e.g. name = \"ch3_ring5\"")
    agent = _agent(doc)
    graph = _graph(doc)
    design = methods.parse_design(doc, agent, graph.n)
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
        fixed = methods.family(scenario.design.method).fixed_size
        if fixed:
            raise ScenarioError(f"--agents: {fixed}")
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
        scenario = replace(scenario, delay=replace(scenario.delay, kind="fixed", params={"tau": float(overrides["tau"])},
                                                   per_link=False, overridden=True))
    return _delay_overrides(scenario, overrides)


#: --jitter A[:KIND]: the delay's kinds around the scenario's mean delay, and their other parameters
JITTER_KINDS = {"uniform": {"hold": 0.05}, "sinusoid": {"omega": 1.0}}


def _mean_delay(delay: DelaySection) -> float:
    """The mean of a fixed, sinusoid or uniform delay (the centre of a jitter sweep)."""
    p = delay.params
    if delay.kind == "uniform":
        return 0.5 * (p["low"] + p["high"])
    if delay.kind == "trace":
        raise ScenarioError("--jitter: a delay trace has no mean to jitter around; use a fixed delay")
    return float(p.get("tau", p.get("mean", 0.0)))


def _delay_overrides(scenario: Scenario, overrides: dict) -> Scenario:
    """``loss`` (a probability) and ``jitter`` ({"amplitude": a, "kind": uniform | sinusoid}): a
    delay of the scenario's mean, varying by +-a."""
    from dataclasses import replace

    if overrides.get("loss") is not None:
        loss = float(overrides["loss"])
        if not 0 <= loss < 1:
            raise ScenarioError(f"--loss: a probability in [0, 1), got {loss:g}")
        scenario = replace(scenario, delay=replace(scenario.delay, loss=loss))
    jitter = overrides.get("jitter")
    if jitter is not None:
        kind, amp = jitter.get("kind", "uniform"), float(jitter["amplitude"])
        if kind not in JITTER_KINDS:
            raise ScenarioError(f"--jitter: kind {kind!r}; use {' or '.join(JITTER_KINDS)}")
        mean = _mean_delay(scenario.delay)
        if not 0 <= amp <= mean:
            raise ScenarioError(f"--jitter: the amplitude must be in [0, {mean:g}] s (the mean delay), got {amp:g}")
        params = ({"low": mean - amp, "high": mean + amp, "seed": scenario.run.seed, **JITTER_KINDS[kind]}
                  if kind == "uniform" else {"mean": mean, "amplitude": amp, **JITTER_KINDS[kind]})
        scenario = replace(scenario, delay=replace(scenario.delay, kind=kind, params=params))
        scenario.delay.model(horizon=1.0)  # validates the parameters with the delay model's own message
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
