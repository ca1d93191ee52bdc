"""The loop the live agents actually run: the plant under zero-order hold at the tick rate, with
the delay line's reads of the neighbours' samples, and its exact delay margin.

Agent i ticks at t_k = k T + phi_i (T = 1 / rate, phi_i its phase), keeps x_i[k] = x_i(t_k),
and applies u_i[k] over [t_k, t_k+1):  x_i[k+1] = Phi x_i[k] + Gamma u_i[k], Phi = e^{A T}. At its
tick it reads agent j's output at theta = t_k - tau as the delay line does (:mod:`zennet.delay_line`):
the latest sample with sample time <= theta ("hold"), or the line between it and the next one when
that one is there ("linear"; a neighbour's sample of the same instant is not there yet, the
agent's own is). With a fixed delay each read is a fixed combination of x_j[k - o], so the whole
network is a finite-dimensional linear recursion X_{k+1} = M X_k on the lifted state
[x[k], x[k-1], ..., x[k-D]]: stable iff every eigenvalue of M lies inside the unit circle, exactly.

:func:`sampled_data_margin` scans the delay for the lifted system's spectral radius; with all agents
on one phase the network splits into one small system per Laplacian eigenvalue, as the continuous
loop does. :func:`simulate_ticks` runs the same loop tick by tick (brute force, with time-varying
delays too): what a live run records when the network is faster than the delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import brentq

from designer import graphs
from designer.discretize import ZohPlant, zoh
from designer.errors import InputError
from designer.laws import LinearDelayLaw
from designer.modal import unique_blocks

#: the delay line's tolerance on sample times (zennet.delay_line.TIME_EPS): times this close are equal
TIME_EPS = 1e-9
INTERPOLATIONS = ("hold", "linear")


def read_offsets(tau: float, period: float, phi_reader: float, phi_sender: float, interpolate: bool,
                 own: bool) -> list[tuple[int, float]]:
    """[(o, w), ...]: the value read at t_k - tau is sum w x_sender[k - o] (outputs C x), k large.

    Hold: the latest sample at or before theta, o = ceil((tau + phi_s - phi_r - eps) / T). Linear:
    weight w = (theta - s_o) / T towards the next sample, when theta is past s_o and the next sample
    has come (sent strictly before t_k by a neighbour, at or before t_k by the reader itself)."""
    o = math.ceil((tau + phi_sender - phi_reader - TIME_EPS) / period)
    if interpolate:
        ahead = (phi_reader - phi_sender - tau) + o * period  # theta - s_o
        nxt = (1 - o) * period + phi_sender - phi_reader  # s_(o-1) - t_k
        if ahead > TIME_EPS and (nxt <= 0 if own else nxt < 0):
            w = ahead / period
            return [(o, 1.0 - w), (o - 1, w)]
    return [(o, 1.0)]


@dataclass(frozen=True)
class SampledDataMargin:
    """The exact delay margin of the sampled-data loop and its stability intervals over delays.

    ``tau`` is the largest delay up to which the loop is stable, from the smallest delay on (0.0
    when it is unstable there, e.g. chapter 5's loops, stable on a window: ``intervals``); with
    "hold" the spectral radius only changes where a read moves to another sample, so the loop is
    stable at ``tau`` and unstable just past it. ``float(margin)`` is ``tau``."""

    tau: float
    intervals: tuple[tuple[float, float], ...]
    rate_hz: float
    interpolation: str
    phases: tuple[float, ...]
    horizon: float

    def __float__(self) -> float:
        return float(self.tau)


class LiftedLoop:
    """The lifted recursion X_{k+1} = M(tau) X_k of a design's network at one tick rate."""

    def __init__(self, a: np.ndarray, b: np.ndarray, law: LinearDelayLaw, laplacian: np.ndarray, rate_hz: float,
                 interpolation: str = "hold", phases: tuple[float, ...] | None = None) -> None:
        if interpolation not in INTERPOLATIONS:
            raise InputError(f"interpolation: use one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}")
        if not rate_hz > 0:
            raise InputError(f"rate_hz: must be > 0, got {rate_hz}")
        self.law = law.on_states()
        self.period = 1.0 / rate_hz
        self.phi, self.gamma = zoh(np.asarray(a, float), np.asarray(b, float), self.period)
        self.laplacian = np.asarray(laplacian, float)
        n_agents = self.laplacian.shape[0]
        self.phases = tuple(float(p) for p in phases) if phases is not None else (0.0,) * n_agents
        self.interpolate = interpolation == "linear"
        self.neighbours = [graphs.neighbours(self.laplacian, i) for i in range(n_agents)]
        self._modes = self._modal_data()
        self._a, self._b = np.asarray(a, float), np.asarray(b, float)

    def _modal_data(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per Laplacian eigenvalue and decoupled block, (Phi - Gamma F0, Gamma (F1 - lambda G))."""
        law, g = self.law, self.gamma
        mats = [self.phi, g @ law.F0, g @ law.G, g @ law.F1]
        out = []
        for lam in graphs.spectrum(self.laplacian).values:
            for idx in unique_blocks(*mats):
                ix = np.ix_(idx, idx)
                out.append((mats[0][ix] - mats[1][ix], mats[3][ix] - lam * mats[2][ix]))
        return out

    @property
    def synchronous(self) -> bool:
        return len(set(self.phases)) == 1

    def radius(self, tau: float) -> float:
        """Spectral radius of M(tau): the loop is stable iff it is below 1."""
        reads = read_offsets(tau, self.period, 0.0, 0.0, self.interpolate, own=False)
        own = read_offsets(tau, self.period, 0.0, 0.0, self.interpolate, own=True)
        if self.synchronous and reads == own:
            return self._modal_radius(reads)
        return self._network_radius(tau)

    def rate(self, tau: float) -> float:
        """The decay rate -ln(rho) / T of the slowest mode (negative: growth), 1/s."""
        return -math.log(max(self.radius(tau), 1e-300)) / self.period

    def continuous_rate(self, tau: float) -> float:
        """The decay rate of the continuous loop at the same delay: minus the spectral abscissa of
        x' = (A - B F0) x + B (F1 - lambda G) x(t - tau) over the Laplacian's modes."""
        from designer.characteristic import spectral_abscissa

        law, a, b = self.law, self._a, self._b
        mats = [a - b @ law.F0, b @ law.F1, b @ law.G]
        worst = -math.inf
        for lam in graphs.spectrum(self.laplacian).values:
            for idx in unique_blocks(*mats):
                ix = np.ix_(idx, idx)
                worst = max(worst, spectral_abscissa(mats[0][ix], mats[1][ix] - lam * mats[2][ix], tau))
        return -worst

    def _modal_radius(self, reads: list[tuple[int, float]]) -> float:
        """All agents on one phase and every read alike: one system per Laplacian eigenvalue,
        x[k+1] = Phi x[k] + Gamma (-F0 x[k] + (F1 - lambda G) sum_r w_r x[k - o_r])."""
        return max(_companion_radius(base, delayed, reads) for base, delayed in self._modes)

    def _network_radius(self, tau: float) -> float:
        """The whole network's lifted matrix (agents on different phases, or own and neighbour
        reads that differ), dense, once per block of states that no matrix couples."""
        law, g, n_agents = self.law, self.gamma, self.laplacian.shape[0]
        base, on_nb, on_own = self.phi - g @ law.F0, g @ law.G, g @ law.F1
        terms: list[tuple[int, int, int, np.ndarray]] = []  # (receiver, sender, offset, matrix on x_sender)
        for i in range(n_agents):
            terms.append((i, i, 0, base))
            p = self.phases[i]
            for j in self.neighbours[i]:
                terms += [(i, j, o, w * on_nb) for o, w in read_offsets(tau, self.period, p, self.phases[j],
                                                                         self.interpolate, own=False)]
                terms += [(i, i, o, -w * on_nb) for o, w in read_offsets(tau, self.period, p, p, self.interpolate,
                                                                          own=True)]
            if law.uses_own:
                terms += [(i, i, o, w * on_own) for o, w in read_offsets(tau, self.period, p, p, self.interpolate,
                                                                          own=True)]
        depth = max(o for _, _, o, _ in terms)
        return max(_lifted_radius(terms, idx, n_agents, depth) for idx in unique_blocks(base, on_nb, on_own))

    def breakpoints(self, tau_max: float) -> list[float]:
        """Delays in (0, tau_max] at which a read moves to another sample."""
        diffs = sorted({round(pj - pi, 15) for pi in self.phases for pj in self.phases})
        out = {k * self.period - d for d in diffs for k in range(0, int(tau_max / self.period) + 3)}
        return sorted(t for t in out if 0 < t <= tau_max)


def _lifted_radius(terms: list[tuple[int, int, int, np.ndarray]], idx: np.ndarray, n_agents: int,
                   depth: int) -> float:
    """Spectral radius of the network's lifted recursion on the states ``idx`` of every agent."""
    n = len(idx)
    size = n_agents * n
    m = np.zeros((size * (depth + 1), size * (depth + 1)))
    ix = np.ix_(idx, idx)
    for i, j, o, mat in terms:
        m[i * n:(i + 1) * n, o * size + j * n:o * size + (j + 1) * n] += mat[ix]
    m[size:, :size * depth] += np.eye(size * depth)
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def _companion_radius(base: np.ndarray, delayed: np.ndarray, reads: list[tuple[int, float]]) -> float:
    """Spectral radius of x[k+1] = base x[k] + delayed sum_r w_r x[k - o_r]."""
    if not np.any(delayed):
        return float(np.max(np.abs(np.linalg.eigvals(base))))
    n = base.shape[0]
    depth = max(o for o, _ in reads)
    m = np.zeros((n * (depth + 1), n * (depth + 1)))
    m[:n, :n] = base
    for o, w in reads:
        m[:n, o * n:(o + 1) * n] += w * delayed
    m[n:, :n * depth] = np.eye(n * depth)
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def _pieces(loop: LiftedLoop, tau_max: float) -> list[tuple[float, float]]:
    cuts = [TIME_EPS] + [t + TIME_EPS for t in loop.breakpoints(tau_max)]
    return [(lo, hi) for lo, hi in zip(cuts[:-1], cuts[1:]) if hi - lo > 4 * TIME_EPS]


def _stable_pieces(loop: LiftedLoop, pieces: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The delay intervals on which rho < 1. Each piece is judged at its midpoint ("hold": rho is
    constant on it); agents on different phases cut the delays into many pieces, so every
    ``stride``-th is judged first and the pieces between two that disagree after. With "linear"
    a crossing of rho = 1 inside a piece is found by root finding."""
    stride = max(1, len(set(round(pj - pi, 15) for pi in loop.phases for pj in loop.phases)))
    judged: dict[int, bool] = {}

    def stable(k: int) -> bool:
        if k not in judged:
            lo, hi = pieces[k]
            judged[k] = loop.radius(0.5 * (lo + hi)) < 1
        return judged[k]

    marks = list(range(0, len(pieces), stride)) + ([len(pieces) - 1] if pieces else [])
    for a, b in zip(marks[:-1], marks[1:]):
        if stable(a) != stable(b):
            for k in range(a + 1, b):
                stable(k)
        else:
            for k in range(a + 1, b):
                judged[k] = judged[a]
    out: list[tuple[float, float]] = []
    for k, (lo, hi) in enumerate(pieces):
        if loop.interpolate:
            _linear_piece(loop, lo, hi, out)
        elif stable(k):
            _append(out, lo - TIME_EPS, hi - TIME_EPS)
    return out


def _linear_piece(loop: LiftedLoop, lo: float, hi: float, out: list[tuple[float, float]]) -> None:
    """The stable part of one piece under "linear": rho varies with the weights inside it."""
    r_lo, r_hi = loop.radius(lo + 2 * TIME_EPS), loop.radius(hi - 2 * TIME_EPS)
    if (r_lo < 1) == (r_hi < 1):
        if loop.radius(0.5 * (lo + hi)) < 1:
            _append(out, lo - TIME_EPS, hi - TIME_EPS)
        return
    cross = brentq(lambda t: loop.radius(t) - 1.0, lo + 2 * TIME_EPS, hi - 2 * TIME_EPS, xtol=1e-13)
    if r_lo < 1:
        _append(out, lo - TIME_EPS, cross)
    else:
        _append(out, cross, hi - TIME_EPS)


def _append(out: list[tuple[float, float]], lo: float, hi: float) -> None:
    if out and abs(out[-1][1] - lo) <= 4 * TIME_EPS:
        out[-1] = (out[-1][0], hi)
    else:
        out.append((max(lo, 0.0), hi))


def sampled_data_margin(design, rate_hz: float, *, interpolation: str = "hold", phases=None,
                        tau_max: float | None = None) -> SampledDataMargin:
    """Exact delay margin of the loop the live agents run: ZOH at ``rate_hz``, the delay line's reads.

    Parameters
    ----------
    design : a result of distributed_lqr, delay_lqr or delayed_output_feedback
        Its plant, graph and ``law``.
    rate_hz : float
        The agents' tick rate.
    interpolation : {"hold", "linear"}
        The delay line's reads (``[delay] interpolation``).
    phases : sequence of float, optional
        Each agent's tick phase in seconds (``[run] phase_stagger``); all 0 by default.
    tau_max : float, optional
        The largest delay scanned; by default 1.5 times the design's continuous-time margin (or
        the end of its stable interval).

    Returns
    -------
    SampledDataMargin

    Examples
    --------
    >>> from designer import distributed_lqr, graphs, models
    >>> A, B = models.double_integrator_2d()
    >>> d = distributed_lqr(A, B, graphs.laplacian("ring", 5), 10.0, 25.0, 1.0)
    >>> m = sampled_data_margin(d, 200.0)
    >>> round(m.tau, 3), round(d.exact.tau, 3)
    (0.195, 0.204)
    """
    loop = LiftedLoop(design.A, design.B, design.law, design.laplacian, rate_hz, interpolation, phases)
    horizon = float(tau_max) if tau_max is not None else _default_horizon(design)
    stable = _stable_pieces(loop, _pieces(loop, horizon))
    first = stable[0] if stable else None
    tau = first[1] if first is not None and first[0] <= loop.period + TIME_EPS else 0.0
    return SampledDataMargin(tau, tuple(stable), float(rate_hz), interpolation, loop.phases, horizon)


def _default_horizon(design) -> float:
    """1.5 times the continuous loop's margin (or its stable interval's end): past every edge that
    sampling moves by a few periods."""
    exact = getattr(design, "exact", None)
    if exact is not None and math.isfinite(exact.tau):
        return 1.5 * exact.tau
    point = getattr(design, "point", None)
    if point is not None and point.stable_tau_interval is not None:
        return 1.5 * point.stable_tau_interval[1]
    return 2.0


@dataclass(frozen=True)
class TickTrajectory:
    """A tick-by-tick run of the sampled-data loop: per agent its tick times, states and inputs."""

    t: np.ndarray  # (K+1, N): agent i's tick times k T + phi_i
    x: np.ndarray  # (K+1, N, n)
    u: np.ndarray  # (K+1, N, m)


def simulate_ticks(a, b, c, law: LinearDelayLaw, laplacian, x0, rate_hz: float, duration: float,
                   delay: Callable[[int, int, float], float], interpolation: str = "hold",
                   phases=None) -> TickTrajectory:
    """The sampled-data loop tick by tick, as the agents run it over a network faster than the delay.

    ``delay(i, j, t)`` is the target delay of link j -> i at agent i's tick time t (``j == i``: the
    agent's own delayed output of (5.9)). Reads follow the delay line's rules (module docstring);
    before t - tau reaches 0 the read is the initial output, x(theta) = x(0), and a read that finds
    no sample yet at theta >= 0 leaves its term out. The arithmetic is the live agent's, operation
    for operation, so a live run whose samples all came in time is reproduced to the last bit."""
    a, b, c = (np.asarray(m, float) for m in (a, b, c))
    out_law = law.on_states().on_outputs(c)
    lap = np.asarray(laplacian, float)
    n_agents = lap.shape[0]
    period = 1.0 / rate_hz
    phases = tuple(float(p) for p in phases) if phases is not None else (0.0,) * n_agents
    steps = int(round(duration * rate_hz))
    plant = ZohPlant(a, b)
    x0 = np.asarray(x0, float)
    x = np.zeros((steps + 1, n_agents, a.shape[0]))
    u = np.zeros((steps + 1, n_agents, b.shape[1]))
    ts = np.array([[k * period + phases[i] for i in range(n_agents)] for k in range(steps + 1)])
    ys = np.zeros((steps + 1, n_agents, c.shape[0]))
    y0 = [tuple((c @ x0[j]).tolist()) for j in range(n_agents)]
    reader = _Reader(ts, ys, y0, interpolation == "linear", period, phases)
    neighbours = [graphs.neighbours(lap, i) for i in range(n_agents)]
    for k in range(steps + 1):
        for i in range(n_agents):
            x[k, i] = x0[i] if k == 0 else plant.step(x[k - 1, i], u[k - 1, i], ts[k, i] - ts[k - 1, i])
            ys[k, i] = np.array((c @ x[k, i]).tolist())
        for i in range(n_agents):
            u[k, i] = _tick_input(out_law, reader, neighbours[i], i, k, ts[k, i], x[k, i], delay)
    return TickTrajectory(ts, x, u)


def _tick_input(law: LinearDelayLaw, reader: "_Reader", neighbours: list[int], i: int, k: int, t: float,
                x: np.ndarray, delay) -> np.ndarray:
    """u_i[k] as the agent computes it: z summed link by link, own read at each link's target."""
    z = np.zeros(law.G.shape[1])
    for j in neighbours:
        tau = float(delay(i, j, t))
        nb, mine = reader.read(j, i, k, t, tau), reader.read(i, i, k, t, tau)
        if nb is not None and mine is not None:
            z += np.subtract(mine, nb)
    own_d = None
    if law.uses_own:
        got = reader.read(i, i, k, t, float(delay(i, i, t)))
        own_d = None if got is None else np.asarray(got)
    return law.input(x, z, own_d, law.offset(i))


class _Reader:
    """Reads of agent j's samples by agent i at its tick k, by the delay line's rules."""

    def __init__(self, ts: np.ndarray, ys: np.ndarray, y0: list, interpolate: bool, period: float, phases):
        self.ts, self.ys, self.y0, self.interpolate = ts, ys, y0, interpolate
        self.period, self.phases = period, phases

    def read(self, j: int, i: int, k: int, t: float, tau: float) -> tuple[float, ...] | None:
        theta = t - tau
        ts = self.ts[:, j]
        latest = k if j == i else int(np.searchsorted(ts, t, side="left")) - 1  # samples already there
        l = min(latest, int(np.searchsorted(ts, theta + TIME_EPS, side="right")) - 1)
        if l < 0:
            return self.y0[j] if theta < -TIME_EPS else None
        s = ts[l]
        if self.interpolate and l + 1 <= latest and theta > s + TIME_EPS:
            w = (theta - s) / (ts[l + 1] - s)
            return tuple(p + w * (q - p) for p, q in zip(self.ys[l, j].tolist(), self.ys[l + 1, j].tolist()))
        return tuple(self.ys[l, j].tolist())
