"""Offline reference simulator of the delayed network: fixed-step RK4 with an exact history buffer.

Every agent is x_i' = A x_i + B u_i with the delayed law of :mod:`designer.laws` on states,

    u_i = -F0 x_i(t) + F1 x_i(t - tau_ii(t)) - G z_i + v_i,
    z_i = sum_{j in J_i} (x_i(t - tau_ij(t)) - x_j(t - tau_ij(t))),

(chapters 3, 4 and 5: (3.58), (4.5), (5.9)); with a shared delay (per_link = false)
z = (L (x) I) X(t - tau), i.e. (3.59)-(3.62).

Delayed values between grid points come from cubic Hermite interpolation of the stored states and
derivatives (fourth-order accurate, like RK4 itself); before t = 0 the history is x(theta) = x(0).
Where tau(t) < dt (a time-varying delay touching 0, e.g. Fig. 4.14's 0.05 + 0.05 cos t) the delayed
point falls inside the step being computed; it is then extrapolated from the last completed step's
cubic, over at most one step. One step updates all agents at once (numpy); with a shared delay of
at least one step, the delayed terms of the next floor(tau_min / dt) steps are computed together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from designer.errors import SimulationError
from designer.laws import LinearDelayLaw


@dataclass(frozen=True)
class DelayInput:
    """The delays applied: one shared tau(t), or one per directed link (i <- j) plus the own delay."""

    tau_min: float
    tau_max: float
    shared: Callable[[float], float] | None = None
    links: tuple[tuple[int, int], ...] = ()
    per_link: Callable[[float], np.ndarray] | None = None  # (E,) in ``links`` order
    own: Callable[[float], np.ndarray] | None = None  # (N,), for F1

    @staticmethod
    def fixed(tau: float) -> "DelayInput":
        return DelayInput(tau, tau, shared=lambda _t: tau)


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray  # (K+1,)
    x: np.ndarray  # (K+1, N, n)
    u: np.ndarray  # (K+1, N, m)
    z: np.ndarray  # (K+1, N, n)
    tau: np.ndarray  # (K+1,) shared, or (K+1, E) per link
    links: tuple[tuple[int, int], ...] = ()

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def _hermite_weights(s: float, dt: float) -> np.ndarray:
    """Cubic Hermite weights on [h_k, d_k, h_k+1, d_k+1] at fraction s of the step."""
    s2, s3 = s * s, s * s * s
    return np.array([2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * dt, -2 * s3 + 3 * s2, (s3 - s2) * dt])


class _History:
    """States and derivatives on the grid t_k = k dt, with Hermite evaluation in between.

    ``hd[k] = [x_k, x'_k]`` side by side, so one interpolation is a single (4,) @ (4, N n) product.
    """

    def __init__(self, steps: int, x0: np.ndarray, dt: float) -> None:
        self.hd = np.zeros((steps + 1, 2) + x0.shape)
        self.hd[0, 0] = x0
        self.shape = x0.shape
        self.dt = dt
        self._flat = self.hd.reshape(steps + 1, 2, -1)
        self._pairs = self.hd.reshape(-1, x0.size)  # row 2k: x_k, row 2k+1: x'_k

    @property
    def h(self) -> np.ndarray:
        return self.hd[:, 0]

    @property
    def d(self) -> np.ndarray:
        return self.hd[:, 1]

    #: index of the last grid point whose state *and* derivative are stored
    complete = -1

    def at(self, theta: float) -> np.ndarray:
        """All agents at one time theta: interpolated on stored steps, and extrapolated by the
        last step's Hermite cubic (over at most one step) where tau(t) < dt puts theta beyond it."""
        if theta <= 0.0:
            return self.hd[0, 0]
        u = theta / self.dt
        k = int(u)
        s = u - k
        if k + 1 > self.complete:  # beyond the stored steps
            if self.complete == 0:
                return self.hd[0, 0] + theta * self.hd[0, 1]
            k = self.complete - 1
            s = u - k
        elif s < 1e-12:
            return self.hd[k, 0]
        return (_hermite_weights(s, self.dt) @ self._pairs[2 * k:2 * k + 4]).reshape(self.shape)

    def at_times(self, theta: np.ndarray, complete: np.ndarray) -> np.ndarray:
        """All agents at each time ``theta[e]``, as :meth:`at` gives them when ``complete[e]`` is
        the last complete grid point: (E, N, n), for stored steps only (no extrapolation)."""
        u = theta / self.dt
        k = np.floor(u).astype(int)
        beyond = k + 1 > complete
        k = np.where(beyond, complete - 1, k)
        s = u - k
        on_grid = ~beyond & (s < 1e-12)
        k = np.maximum(k, 0)
        s2, s3 = s * s, s * s * s
        weights = np.stack([2 * s3 - 3 * s2 + 1, (s3 - 2 * s2 + s) * self.dt, -2 * s3 + 3 * s2, (s3 - s2) * self.dt], 1)
        rows = 2 * k[:, None] + np.arange(4)
        out = np.matmul(weights[:, None, :], self._pairs[rows]).reshape((len(theta),) + self.shape)
        out[on_grid] = self.hd[k[on_grid], 0]
        out[theta <= 0.0] = self.hd[0, 0]
        return out

    def at_each(self, theta: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """Agent ``agents[e]`` at time ``theta[e]`` for every e (vectorised, extrapolating like ``at``)."""
        theta = np.maximum(theta, 0.0)
        u = theta / self.dt
        k = np.minimum(np.floor(u).astype(int), max(self.complete - 1, 0))
        s = (u - k)[:, None]
        k1 = np.minimum(k + 1, self.hd.shape[0] - 1)
        h, d = self.hd[:, 0], self.hd[:, 1]
        s2, s3 = s * s, s * s * s
        out = ((2 * s3 - 3 * s2 + 1) * h[k, agents] + ((s3 - 2 * s2 + s) * self.dt) * d[k, agents]
               + (-2 * s3 + 3 * s2) * h[k1, agents] + ((s3 - s2) * self.dt) * d[k1, agents])
        if self.complete == 0:
            out = h[0, agents] + theta[:, None] * d[0, agents]
        return np.where(theta[:, None] <= 0.0, h[0, agents], out)


class _Network:
    """The delayed terms of every agent at a time t: its own delayed state, z_i and the delays."""

    def __init__(self, hist: _History, laplacian: np.ndarray, delay: DelayInput, own: bool) -> None:
        self.hist, self.delay, self.own = hist, delay, own
        lap = np.asarray(laplacian, float)
        if lap.shape[0] > 64:
            import scipy.sparse as sp

            lap = sp.csr_matrix(lap)
        self.lap = lap
        self.links = np.array(delay.links, dtype=int).reshape(-1, 2)
        self.agents = np.arange(laplacian.shape[0])

    def block(self, dt: float) -> int:
        """How many steps can be taken from one batch of delayed terms: with a shared delay of at
        least a step, every delayed time of the next floor(tau_min / dt) steps is already stored
        (0: the delay is per link or shorter than a step, or the Laplacian is sparse)."""
        if self.delay.shared is None or self.delay.tau_min < dt or not isinstance(self.lap, np.ndarray):
            return 0
        return int(np.floor(self.delay.tau_min / dt * (1.0 - 1e-9)))

    def delayed_at(self, times: np.ndarray, complete: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`delayed` at many times of a shared delay at once, ``complete[e]`` the last
        complete grid point at ``times[e]``: (own delayed states, z, delays), stacked."""
        tau = np.array([float(self.delay.shared(t)) for t in times])
        xd = self.hist.at_times(times - tau, complete)
        return xd, np.matmul(self.lap, xd), tau

    def delayed(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | float]:
        """(own delayed state, z, applied delay) at time t for current state x."""
        delay, hist = self.delay, self.hist
        if delay.tau_max == 0.0:
            return x, self.lap @ x, 0.0
        if delay.shared is not None:
            tau = float(delay.shared(t))
            xd = hist.at(t - tau)
            return xd, self.lap @ xd, tau
        tau = np.asarray(delay.per_link(t), float)
        rec, snd = self.links[:, 0], self.links[:, 1]
        theta = t - tau
        z = np.zeros_like(x)
        np.add.at(z, rec, hist.at_each(theta, rec) - hist.at_each(theta, snd))
        xd = hist.at_each(t - np.asarray(delay.own(t), float), self.agents) if self.own else x
        return xd, z, tau


def _check_inputs(x0: np.ndarray, laplacian: np.ndarray, duration: float, dt: float, delay: DelayInput) -> int:
    """The number of steps; SimulationError for inputs the simulator cannot integrate."""
    n_agents = x0.shape[0]
    if laplacian.shape != (n_agents, n_agents):
        raise SimulationError(f"Laplacian is {laplacian.shape}, x0 has {n_agents} agents")
    if not dt > 0 or not duration > 0:
        raise SimulationError("dt and duration must be positive")
    steps = int(round(duration / dt))
    if abs(steps * dt - duration) > 1e-9 * duration:
        raise SimulationError(f"duration {duration} is not a whole number of steps dt = {dt}")
    if delay.tau_min < 0:
        raise SimulationError(f"delays must be >= 0, got a minimum of {delay.tau_min:g} s")
    return steps


def simulate_law(a: np.ndarray, b: np.ndarray, law: LinearDelayLaw, laplacian: np.ndarray,
                 x0: np.ndarray, duration: float, dt: float, delay: DelayInput) -> Trajectory:
    """Integrate the network on [0, duration] with step dt; see the module docstring."""
    x0 = np.asarray(x0, float)
    laplacian = np.asarray(laplacian, float)
    steps = _check_inputs(x0, laplacian, duration, dt, delay)
    law = law.on_states()
    n_agents, n = x0.shape
    hist = _History(steps, x0, dt)
    net = _Network(hist, laplacian, delay, law.uses_own)
    rec = _Record(steps, n_agents, b.shape[1], n, delay.shared is not None, len(net.links))
    step = _Rk4(a, b, law, law.offsets if law.offsets is not None else np.zeros((n_agents, b.shape[1])))
    block = net.block(dt)
    if (law.uses_own or np.any(law.G)) and block > 0:
        step.blocks(hist, net, rec, steps, dt, block)
    elif law.uses_own or np.any(law.G):
        step.delayed(hist, net, rec, steps, dt, delay.tau_max > 0.0)
    else:
        step.undelayed(hist, net, rec, steps, dt)
    return Trajectory(t=np.arange(steps + 1) * dt, x=hist.h.copy(), u=rec.u, z=rec.z, tau=rec.tau,
                      links=tuple(map(tuple, net.links.tolist())))


class _Record:
    """Inputs, relative information and delays at every grid point."""

    def __init__(self, steps: int, n_agents: int, m: int, n: int, shared: bool, n_links: int) -> None:
        self.u = np.zeros((steps + 1, n_agents, m))
        self.z = np.zeros((steps + 1, n_agents, n))
        self.tau = np.zeros(steps + 1) if shared else np.zeros((steps + 1, n_links))


class _Rk4:
    """Classical RK4 on x' = x M + w(t) B' (row vectors), M = A' - F0' B', where w is the part of u
    that the current state does not enter (:meth:`LinearDelayLaw.delayed_part`)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, law: LinearDelayLaw, offsets: np.ndarray) -> None:
        self.law, self.offsets, self.bt = law, offsets, b.T
        self.m_x = a.T - law.F0.T @ self.bt

    def delayed(self, hist: _History, net: _Network, rec: _Record, steps: int, dt: float, cache: bool) -> None:
        """Step the delayed network. With a delay, w depends on t and the stored history only, so
        the stages at t + dt/2 (k2, k3) and at t + dt (k4, then the next step's k1) compute it once;
        without one z = (L (x) I) x(t) is recomputed at every stage."""
        law, offsets, bt, m_x = self.law, self.offsets, self.bt, self.m_x
        seen: dict[tuple[float, int], tuple] = {}

        def drive(t: float, x: np.ndarray) -> tuple:
            key = (t, hist.complete)
            found = seen.get(key)
            if found is None:
                xd, z, tau = net.delayed(t, x)
                w = law.delayed_part(z, xd, offsets)
                found = (w, w @ bt, z, tau)
                if cache:
                    if len(seen) >= 3:
                        del seen[next(iter(seen))]
                    seen[key] = found
            return found

        def record(k: int, x: np.ndarray) -> np.ndarray:
            """u, z and tau at grid point k, and the derivative there."""
            w, wb, z, tau = drive(k * dt, x)
            rec.u[k], rec.z[k], rec.tau[k] = law.with_state(x, w), z, tau
            return x @ m_x + wb

        half = 0.5 * dt
        x = hist.hd[0, 0]
        for k in range(steps):
            t = k * dt
            hist.complete = k - 1
            k1 = hist.hd[k, 1] = record(k, x)
            hist.complete = k
            x2 = x + half * k1
            k2 = x2 @ m_x + drive(t + half, x2)[1]
            x3 = x + half * k2
            k3 = x3 @ m_x + drive(t + half, x3)[1]
            x4 = x + dt * k3
            k4 = x4 @ m_x + drive((k + 1) * dt, x4)[1]
            x = hist.hd[k + 1, 0] = x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        hist.complete = steps - 1
        hist.hd[steps, 1] = record(steps, x)

    def blocks(self, hist: _History, net: _Network, rec: _Record, steps: int, dt: float, block: int) -> None:
        """:meth:`delayed` for a shared delay of at least ``block`` steps: once a batch's first
        grid point is stored, the delayed terms of its ``block`` steps' stages (t + dt/2 and
        t + dt) all read stored history, so they are computed in a few array operations and only
        the RK4 stages run step by step."""
        law, offsets, bt, m_x = self.law, self.offsets, self.bt, self.m_x
        half = 0.5 * dt
        x = hist.hd[0, 0]
        hist.complete = -1
        xd, rec.z[0], rec.tau[0] = net.delayed(0.0, x)
        w_grid = np.zeros_like(rec.u)  # the delayed part of u at every grid point
        w_grid[0] = law.delayed_part(rec.z[0], xd, offsets)
        wb_next = w_grid[0] @ bt
        for k0 in range(0, steps, block):
            kb = min(block, steps - k0)
            ks = np.arange(k0, k0 + kb)
            k1 = hist.hd[k0, 1] = x @ m_x + wb_next
            xd, z, tau = net.delayed_at(np.concatenate([ks * dt + half, (ks + 1) * dt]), np.concatenate([ks, ks]))
            w = law.delayed_part(z, xd, offsets)
            wb = w @ bt
            rec.z[k0 + 1:k0 + kb + 1], rec.tau[k0 + 1:k0 + kb + 1], w_grid[k0 + 1:k0 + kb + 1] = z[kb:], tau[kb:], w[kb:]
            for j in range(kb):
                if j:
                    k1 = hist.hd[k0 + j, 1] = x @ m_x + wb[kb + j - 1]
                x2 = x + half * k1
                k2 = x2 @ m_x + wb[j]
                x3 = x + half * k2
                k3 = x3 @ m_x + wb[j]
                x4 = x + dt * k3
                k4 = x4 @ m_x + wb[kb + j]
                x = hist.hd[k0 + j + 1, 0] = x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            wb_next = wb[-1]
        hist.complete = steps - 1
        hist.hd[steps, 1] = x @ m_x + wb_next
        rec.u[:] = law.with_state(hist.hd[:, 0], w_grid)

    def undelayed(self, hist: _History, net: _Network, rec: _Record, steps: int, dt: float) -> None:
        """A law that reads no delayed signal (the plain LQR baseline, G = 0): x' = x M + c with c
        constant, whose RK4 step is exactly x+ = x P + c Q with P and Q the Taylor polynomials of
        degree 4 and 3 in h M. z and tau are still recorded, read as in :meth:`delayed`."""
        h_m = dt * self.m_x
        eye = np.eye(h_m.shape[0])
        h2 = h_m @ h_m
        h3 = h2 @ h_m
        p = eye + h_m + h2 / 2.0 + h3 / 6.0 + h3 @ h_m / 24.0
        cq = (self.offsets @ self.bt) @ (dt * (eye + h_m / 2.0 + h2 / 6.0 + h3 / 24.0))
        x = hist.hd[0, 0]
        for k in range(steps):
            x = hist.hd[k + 1, 0] = x @ p + cq
        xs = hist.hd[:, 0]
        hist.hd[:, 1] = xs @ self.m_x + self.offsets @ self.bt
        for k in range(steps + 1):
            hist.complete = k - 1
            _, rec.z[k], rec.tau[k] = net.delayed(k * dt, xs[k])
        hist.complete = steps - 1
        rec.u[:] = self.law.input(xs, rec.z, None, self.offsets)


def simulate(design, x0, duration: float, *, tau: float | None = None, delay: DelayInput | None = None,
             dt: float = 1e-3, relative: bool = True) -> Trajectory:
    """The reference simulation of a design's network from x0, under a fixed or time-varying delay.

    Parameters
    ----------
    design : DistributedLqrDesign, DelayLqrDesign or OutputFeedbackDesign
        A result of :func:`designer.distributed_lqr`, :func:`designer.delay_lqr` or
        :func:`designer.delayed_output_feedback`: its plant, graph and ``law`` are simulated.
    x0 : array_like, (N, n)
        Initial states; the history before t = 0 is x(theta) = x0.
    duration : float
        Seconds, a whole number of steps ``dt``.
    tau : float, optional
        A fixed delay on every link (s); chapter 5 designs default to their designed delay.
    delay : DelayInput, optional
        Any delay schedule instead of ``tau``.
    relative : bool
        False drops z_i (the plain LQR baseline of chapters 3 and 4).

    Returns
    -------
    Trajectory
        Times t, states x (K+1, N, n), inputs u, relative information z and the delays applied.

    Examples
    --------
    >>> from designer import distributed_lqr
    >>> A = [[0, 1], [0, 0]]; B = [[0], [1]]
    >>> L = [[1, -1], [-1, 1]]
    >>> d = distributed_lqr(A, B, L, Q1=1.0, Q2=1.0, R=1.0)
    >>> traj = simulate(d, [[1.0, 0.0], [-1.0, 0.0]], 20.0, tau=0.1, dt=0.01)
    >>> bool(abs(traj.x[-1]).max() < 1e-3)
    True
    """
    if delay is None:
        tau = getattr(design, "tau", None) if tau is None else tau
        if tau is None:
            raise SimulationError("give tau (a fixed delay, s) or a delay schedule")
        delay = DelayInput.fixed(float(tau))
    law = design.law if relative else design.baseline_law
    return simulate_law(design.A, design.B, law, design.laplacian, x0, duration, dt, delay)
