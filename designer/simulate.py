"""Offline reference simulator of the delayed network: fixed-step RK4 with an exact history buffer.

Every agent is x_i' = A x_i + B u_i with the linear delayed law

    u_i = -F0 x_i(t) + F1 x_i(t - tau_ii(t)) - G z_i + v_i,
    z_i = sum_{j in J_i} (x_i(t - tau_ij(t)) - x_j(t - tau_ij(t))),

which covers chapter 3 (3.58) (F0 = K, F1 = 0, G = Phi K), chapter 4 (4.5) (G = H), chapter 5
(5.9) (F0 = K1 C, F1 = K2 C, G = -beta K2 C, v_i = K2 d_i) and the plain LQR baseline (G = 0).
With a shared delay (per_link = false) z = (L (x) I) X(t - tau), i.e. (3.59)-(3.62).

Delayed values between grid points come from cubic Hermite interpolation of the stored states and
derivatives (fourth-order accurate, like RK4 itself); before t = 0 the history is x(theta) = x(0).
Where tau(t) < dt (a time-varying delay touching 0, e.g. Fig. 4.14's 0.05 + 0.05 cos t) the delayed
point falls inside the step being computed; it is then extrapolated from the last completed step's
cubic, over at most one step. One step updates all agents at once (numpy).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


class SimulationError(ValueError):
    """Inputs the simulator cannot integrate (bad step, delay below the step, wrong shapes)."""


@dataclass(frozen=True)
class LinearDelayLaw:
    F0: np.ndarray  # m x n, on x_i(t)
    F1: np.ndarray  # m x n, on x_i(t - tau_ii)
    G: np.ndarray  # m x n, on z_i
    offsets: np.ndarray | None = None  # N x m constant inputs v_i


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


def simulate(a: np.ndarray, b: np.ndarray, law: LinearDelayLaw, laplacian: np.ndarray,
             x0: np.ndarray, duration: float, dt: float, delay: DelayInput) -> Trajectory:
    """Integrate the network on [0, duration] with step dt; see the module docstring."""
    n_agents, n = x0.shape
    if laplacian.shape != (n_agents, n_agents):
        raise SimulationError(f"Laplacian is {laplacian.shape}, x0 has {n_agents} agents")
    if not dt > 0 or not duration > 0:
        raise SimulationError("dt and duration must be positive")
    steps = int(round(duration / dt))
    if abs(steps * dt - duration) > 1e-9 * duration:
        raise SimulationError(f"duration {duration} is not a whole number of steps dt = {dt}")
    if delay.tau_min < 0:
        raise SimulationError(f"delays must be >= 0, got a minimum of {delay.tau_min:g} s")
    m = b.shape[1]
    offsets = np.zeros((n_agents, m)) if law.offsets is None else np.asarray(law.offsets, float)
    f0t, f1t, gt, bt = law.F0.T, law.F1.T, law.G.T, b.T
    has_f1 = bool(np.any(law.F1))
    # closed-loop form of x' = A x + B u: x' = x M0 + xd M1 - z MG + c
    m0, m1, mg, c = a.T - f0t @ bt, f1t @ bt, gt @ bt, offsets @ bt
    hist = _History(steps, x0.astype(float), dt)
    us = np.zeros((steps + 1, n_agents, m))
    zs = np.zeros((steps + 1, n_agents, n))
    shared = delay.shared is not None
    links = np.array(delay.links, dtype=int).reshape(-1, 2)
    taus = np.zeros(steps + 1) if shared else np.zeros((steps + 1, len(links)))
    no_delay = delay.tau_max == 0.0
    lap = np.asarray(laplacian, float)
    if n_agents > 64:
        import scipy.sparse as sp

        lap = sp.csr_matrix(lap)

    def delayed(t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | float]:
        """(own delayed state, z, applied delay) at time t for current state x."""
        if no_delay:
            return x, lap @ x, 0.0
        if shared:
            tau = float(delay.shared(t))
            xd = hist.at(t - tau)
            return xd, lap @ xd, tau
        tau = np.asarray(delay.per_link(t), float)
        rec, snd = links[:, 0], links[:, 1]
        theta = t - tau
        z = np.zeros_like(x)
        np.add.at(z, rec, hist.at_each(theta, rec) - hist.at_each(theta, snd))
        xd = hist.at_each(t - np.asarray(delay.own(t), float), np.arange(n_agents)) if has_f1 else x
        return xd, z, tau

    def deriv(t: float, x: np.ndarray) -> np.ndarray:
        xd, z, _ = delayed(t, x)
        out = x @ m0 - z @ mg + c
        return out + xd @ m1 if has_f1 else out

    def record(k: int, t: float, x: np.ndarray) -> np.ndarray:
        """Inputs at grid point k (for the record) and the derivative there."""
        xd, z, tau = delayed(t, x)
        u = offsets - x @ f0t - z @ gt
        if has_f1:
            u = u + xd @ f1t
        us[k], zs[k], taus[k] = u, z, tau
        return x @ a.T + u @ bt

    half = 0.5 * dt
    x = hist.hd[0, 0]
    for k in range(steps):
        t = k * dt
        hist.complete = k - 1
        k1 = record(k, t, x)
        hist.hd[k, 1] = k1
        hist.complete = k
        k2 = deriv(t + half, x + half * k1)
        k3 = deriv(t + half, x + half * k2)
        k4 = deriv(t + dt, x + dt * k3)
        x = x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        hist.hd[k + 1, 0] = x
    hist.complete = steps - 1
    hist.hd[steps, 1] = record(steps, steps * dt, x)
    return Trajectory(t=np.arange(steps + 1) * dt, x=hist.h.copy(), u=us, z=zs, tau=taus,
                      links=tuple(map(tuple, links.tolist())))
