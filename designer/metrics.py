"""Figures of merit of a trajectory: LQR cost, settling time, fitted decay rate.

All take plain arrays (t, x (K, N, n), u (K, N, m)) so that simulated and live runs are scored by
the same code.
"""

from __future__ import annotations

import math

import numpy as np


def lqr_cost(t: np.ndarray, x: np.ndarray, u: np.ndarray, q1: np.ndarray, q2: np.ndarray,
             r: np.ndarray, laplacian: np.ndarray) -> float:
    """J of (3.8) on [t_0, t_end]: int X'(I (x) Q1 + L (x) Q2) X + U'(I (x) R) U dt (trapezoid).

    X'(L (x) Q2) X = sum_ij L_ij x_i' Q2 x_j; with Q2 = 0 this is the chapter 4 cost (4.16).
    """
    state = np.einsum("kia,ab,kib->k", x, q1, x) + np.einsum("ij,kia,ab,kjb->k", laplacian, x, q2, x)
    effort = np.einsum("kia,ab,kib->k", u, r, u)
    return float(np.trapezoid(state + effort, t))


def deviation(x: np.ndarray, positions: list[int], targets: np.ndarray | None = None) -> np.ndarray:
    """max_i |p_i(t) - p_i*| over time: the distance to rendezvous (targets None = origin) or formation."""
    p = x[:, :, positions]
    if targets is not None:
        p = p - targets[None]
    return np.max(np.linalg.norm(p, axis=2), axis=1)


def settling_time(t: np.ndarray, dev: np.ndarray, fraction: float = 0.01) -> float | None:
    """First time after which the deviation stays within ``fraction`` of its initial value, or None."""
    band = fraction * dev[0]
    outside = np.flatnonzero(dev > band)
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last == len(t) - 1:
        return None
    return float(t[last + 1])


def decay_rate(t: np.ndarray, x: np.ndarray, skip: float = 0.3, floor: float = 1e-11) -> float | None:
    """Exponential rate -d/dt log|X(t)|, fitted on the tail (positive when it decays).

    The fit uses the local maxima of log|X| when the norm oscillates (a complex dominant root) and
    all points otherwise, after the first ``skip`` of the run and above the round-off ``floor``
    relative to the start. None when fewer than two usable points remain.
    """
    norm = np.linalg.norm(x.reshape(len(t), -1), axis=1)
    if norm[0] == 0 or not np.all(np.isfinite(norm)):
        return None
    use = (t >= t[0] + skip * (t[-1] - t[0])) & (norm > floor * norm[0])
    tt, ln = t[use], np.log(norm[use])
    if tt.size < 2:
        return None
    peaks = np.flatnonzero((ln[1:-1] >= ln[:-2]) & (ln[1:-1] > ln[2:])) + 1
    if peaks.size >= 3:
        tt, ln = tt[peaks], ln[peaks]
    slope = np.polyfit(tt, ln, 1)[0]
    return float(-slope)


def summary(t: np.ndarray, x: np.ndarray, u: np.ndarray, q1: np.ndarray, q2: np.ndarray, r: np.ndarray,
            laplacian: np.ndarray, positions: list[int], targets: np.ndarray | None = None) -> dict:
    """The keys of summary.json / report.json: converged, settling_time, cost, max_abs_u, decay_rate.

    With formation ``targets`` (N x len(positions)) everything is measured on X - X_f (5.16).
    """
    dev = deviation(x, positions, targets)
    settle = settling_time(t, dev) if np.all(np.isfinite(dev)) else None
    err = x if targets is None else x - _target_states(x, positions, targets)  # X - X_f (5.16)
    rate = decay_rate(t, err)
    cost = lqr_cost(t, err, u, q1, q2, r, laplacian)
    return {
        "converged": settle is not None and bool(dev[-1] <= 0.01 * dev[0]),
        "settling_time": settle,
        "cost": cost if math.isfinite(cost) else None,
        "max_abs_u": float(np.max(np.abs(u))) if np.all(np.isfinite(u)) else None,
        "decay_rate": rate,
        "final_deviation": float(dev[-1]) if math.isfinite(dev[-1]) else None,
        "initial_deviation": float(dev[0]),
    }


def _target_states(x: np.ndarray, positions: list[int], targets: np.ndarray) -> np.ndarray:
    out = np.zeros_like(x[:1])
    out[0][:, positions] = targets
    return out
