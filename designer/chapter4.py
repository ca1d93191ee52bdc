"""Chapter 4: delay-dependent LQR synthesis of K for u_i = -K x_i - H z_i(t - tau) (4.5), H fixed.

Mode l of the network is x_l' = (A - BK) x_l + A_l x_l(t - tau) with A_l = -lambda_l B H (4.13)
(the "+lambda_l B H" of Remarks 4.4-4.5 is a sign slip: docs/readings.md#c4-sign). One gain K = Y W^-1 serves
every distinct Laplacian eigenvalue (lambda = 0 included); all modes share W and Y.

- :func:`delay_independent`  Theorem 4.3.1 (4.17)-(4.20), solved as the well-posed limit problem of
  docs/readings.md#c4-independent: S = H' Sigma H, T = Sigma^-1 a decision variable, so the mode condition is
  [[AW - BY + (.)' + lambda^2 B T B', W H', W Q^1/2, Y'], [*, -T, 0, 0], [*, *, -I, 0],
  [*, *, *, -R^-1]] < 0, with Z1 >= W^-1, Z2 >= H' T^-1 H; minimise trace(Z1 + tau Z2) (4.21).
- :func:`delay_dependent_fixed`  Theorem 4.3.2 (4.40)-(4.42) for a known tau and alpha0, alpha1,
  reading (4.41) as docs/readings.md#c4-fixed says (-I/tau and -R^-1/tau blocks); bound (4.43).
- :func:`delay_dependent_varying`  Theorem 4.3.3 (4.67)-(4.70) for 0 <= tau(t) <= tau_m, with the
  readings of docs/readings.md#c4-varying: -R^-1 last block, W1 (A + A_l)' in Phi_l, one F-bar for all modes.

The reported ``cost_bound`` is the sum of the per-mode bounds over the N modes (unit initial
covariance per mode), as for Theorem 3.3.1.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable

from designer import cvx as cp
import numpy as np

from designer.lmi import SOLVER, SOLVER_OPTIONS, sym_bmat
from designer.errors import DesignError

EPS = 1e-7


class Chapter4Infeasible(DesignError):
    """The theorem's LMIs have no solution; the message names the failing mode and what to try."""


@dataclass(frozen=True)
class Chapter4Gain:
    K: np.ndarray
    cost_bound: float
    status: str
    method: str
    alpha0: float | None = None
    alpha1: float | None = None


def _psd_sqrt(m: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(0.5 * (m + m.T))
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


SECOND_SOLVER = ("SCS", {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 5000})


def _solve(objective, cons, second_opinion: bool = True) -> tuple[str, float | None]:
    """Clarabel first; when it does not report a verified solution, SCS gives a second opinion
    (docs/readings.md#g-homogeneous: a status other than optimal is not yet "infeasible"). The status names both."""
    prob = cp.Problem(cp.Minimize(objective), cons)
    statuses = []
    solvers = ((SOLVER, SOLVER_OPTIONS),) + ((SECOND_SOLVER,) if second_opinion else ())
    for solver, opts in solvers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=solver, **opts)
            status = str(prob.status)
        except cp.error.SolverError:
            status = "solver_error"
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and prob.value is not None and not _verified(cons):
            status = f"{status} but the point violates the LMIs"
        statuses.append(f"{solver.lower()}: {status}")
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and prob.value is not None:
            return status if solver == SOLVER else "; ".join(statuses), float(prob.value)
    return "; ".join(statuses), None


#: A returned point counts only if every LMI holds to this accuracy, relative to the matrix's size.
VERIFY_RTOL = 1e-6


def _verified(cons) -> bool:
    """Independent check of the returned point: each constraint's matrix (cvxpy's PSD expression)
    has its smallest eigenvalue above -VERIFY_RTOL * max(1, its largest entry). The theorems'
    guarantee is then checked once more, exactly, by the delay margin of the designed loop."""
    for c in cons:
        val = c.expr.value
        if val is None:
            return False
        val = np.atleast_2d(np.asarray(val, dtype=float))
        if not np.all(np.isfinite(val)):
            return False
        if val.shape[0] == val.shape[1] and val.size > 1:
            low = float(np.linalg.eigvalsh(0.5 * (val + val.T))[0])
        else:
            low = float(-np.max(c.violation()))
        if low < -VERIFY_RTOL * max(1.0, float(np.abs(val).max())):
            return False
    return True


def _solved(status: str) -> bool:
    return status.split("; ")[-1].split(": ")[-1] in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _builder_4_3_1(a, b, h, q, r, tau, fixed_k=None):
    n, m = b.shape
    w = cp.Variable((n, n), symmetric=True)
    y = fixed_k @ w if fixed_k is not None else cp.Variable((m, n))
    t = cp.Variable((m, m), symmetric=True)
    z1, z2 = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
    q_half, r_inv = _psd_sqrt(q), np.linalg.inv(r)
    common = [w >> EPS * np.eye(n), t >> EPS * np.eye(m),
              sym_bmat([[-z1, np.eye(n)], [None, -w]], [n, n]) << 0,
              sym_bmat([[-z2, h.T], [None, -t]], [n, m]) << 0]

    def mode(lam: float) -> list:
        ab = a @ w - b @ y
        big = sym_bmat([[ab + ab.T + lam ** 2 * (b @ t @ b.T), w @ h.T, w @ q_half, y.T],
                        [None, -t, None, None], [None, None, -np.eye(n), None], [None, None, None, -r_inv]],
                       [n, m, n, m])
        return [big << -EPS * np.eye(big.shape[0])]

    return common, mode, cp.trace(z1 + tau * z2), (w, y)


def _builder_4_3_2(a, b, h, q, r, tau, alpha0, alpha1):
    n, m = b.shape
    w = cp.Variable((n, n), symmetric=True)
    y = cp.Variable((m, n))
    zb = cp.Variable((n, n), symmetric=True)
    q_half, r_inv = _psd_sqrt(q), np.linalg.inv(r)
    common = [w >> EPS * np.eye(n), sym_bmat([[-zb, np.eye(n)], [None, -w]], [n, n]) << 0]

    def mode(lam: float) -> list:
        al = -lam * b @ h
        ab = (a + al) @ w - b @ y
        phi = (ab + ab.T) / tau + (alpha0 + alpha1) * w  # (4.42)
        big = sym_bmat([
            [phi, -al @ a @ w + al @ b @ y, -al @ al @ w, w @ q_half / tau, y.T / tau],
            [None, -alpha0 * w, None, None, None],
            [None, None, -alpha1 * w, None, None],
            [None, None, None, -np.eye(n) / tau, None],
            [None, None, None, None, -r_inv / tau]], [n, n, n, n, m])
        return [big << -EPS * np.eye(big.shape[0])]

    scale = 1 + 0.5 * alpha0 * tau ** 2 + 1.5 * alpha1 * tau ** 2  # (4.43)
    return common, mode, scale * cp.trace(zb), (w, y)


def _builder_4_3_3(a, b, h, q, r, tau_m):
    n, m = b.shape
    w1 = cp.Variable((n, n), symmetric=True)
    w2, w3 = cp.Variable((n, n)), cp.Variable((n, n))
    f1, f3 = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
    f2 = cp.Variable((n, n))
    s_bar = cp.Variable((n, n), symmetric=True)
    y = cp.Variable((m, n))
    zt = cp.Variable((n, n), symmetric=True)
    q_half, r_inv = _psd_sqrt(q), np.linalg.inv(r)
    common = [w1 >> EPS * np.eye(n), s_bar >> EPS * np.eye(n),
              sym_bmat([[-zt, np.eye(n)], [None, -w1]], [n, n]) << 0]

    def mode(lam: float) -> list:
        al = -lam * b @ h
        bound = sym_bmat([[s_bar, None, s_bar @ al.T], [None, f1, f2], [None, None, f3]], [n, n, n])  # (4.68)
        phi = w3 - w2.T + w1 @ (a + al).T + tau_m * f2 - y.T @ b.T  # (4.70), readings.md#c4-varying
        big = sym_bmat([
            [w2 + w2.T + tau_m * f1, phi, tau_m * w2.T, w1 @ q_half, y.T],
            [None, -w3 - w3.T + tau_m * f3, tau_m * w3.T, None, None],
            [None, None, -tau_m * s_bar, None, None],
            [None, None, None, -np.eye(n), None],
            [None, None, None, None, -r_inv]], [n, n, n, n, m])  # (4.69), -R^-1 (readings.md#c4-varying)
        return [bound >> EPS * np.eye(3 * n), big << -EPS * np.eye(big.shape[0])]

    return common, mode, cp.trace(zt), (w1, y)


def _design(name: str, builder: Callable, eigenvalues: tuple[float, ...], n_agents: int,
            advice: str, thorough: bool = True) -> Chapter4Gain:
    """Solve; on failure name the mode. ``thorough = False`` (inside searches) skips the second
    solver and the per-mode diagnosis."""
    common, mode, objective, (w, y) = builder()
    cons = list(common)
    for lam in eigenvalues:
        cons += mode(lam)
    status, value = _solve(objective, cons, second_opinion=thorough)
    if _solved(status) and value is not None:
        k = np.asarray(y.value) @ np.linalg.inv(np.asarray(w.value))
        return Chapter4Gain(K=k, cost_bound=n_agents * value, status=status, method=name)
    if not thorough:
        raise Chapter4Infeasible(f"{name}: no solution ({status})")
    raise Chapter4Infeasible(_diagnose(name, builder, eigenvalues, status, advice))


def _diagnose(name: str, builder: Callable, eigenvalues: tuple[float, ...], status: str, advice: str) -> str:
    """Which mode fails on its own (hardest first); or that the modes cannot share one K."""
    for lam in sorted(eigenvalues, reverse=True):
        common, mode, objective, _ = builder()
        st, _ = _solve(objective, list(common) + mode(lam), second_opinion=False)
        if not _solved(st):
            return (f"{name}: no solution at mode lambda = {lam:.4g} ({st}; "
                    f"eigenvalues {', '.join(f'{v:.4g}' for v in eigenvalues)}); {advice}")
    return (f"{name}: every mode is feasible alone but no single K serves all of them ({status}); {advice}")


ADVICE_FIXED = "try a lower H, larger alpha0/alpha1 (or search_alpha = true), or a sparser graph"
ADVICE_VARYING = "try a lower H, a smaller tau_max, or a sparser graph"


def delay_independent(a, b, h, q, r, eigenvalues, n_agents, tau: float,
                      fixed_k: np.ndarray | None = None) -> Chapter4Gain:
    """Theorem 4.3.1 as the limit problem (module docstring); ``fixed_k`` evaluates a given gain."""
    gain = _design("Theorem 4.3.1", lambda: _builder_4_3_1(a, b, h, q, r, tau, fixed_k), eigenvalues,
                   n_agents, "try a lower H")
    if fixed_k is not None:
        return Chapter4Gain(K=fixed_k, cost_bound=gain.cost_bound, status=gain.status, method=gain.method)
    return gain


def delay_dependent_fixed(a, b, h, q, r, eigenvalues, n_agents, tau: float, alpha0: float = 3.0,
                          alpha1: float = 3.0, thorough: bool = True) -> Chapter4Gain:
    """Theorem 4.3.2 for a known fixed tau and given alpha0, alpha1 > 0."""
    if not (alpha0 > 0 and alpha1 > 0 and tau > 0):
        raise ValueError("Theorem 4.3.2 needs tau, alpha0, alpha1 > 0")
    g = _design("Theorem 4.3.2", lambda: _builder_4_3_2(a, b, h, q, r, tau, alpha0, alpha1), eigenvalues,
                n_agents, ADVICE_FIXED, thorough)
    return Chapter4Gain(g.K, g.cost_bound, g.status, g.method, alpha0, alpha1)


def search_alphas(a, b, h, q, r, eigenvalues, n_agents, tau: float,
                  grid: tuple[float, ...] = (0.3, 1.0, 3.0, 10.0, 30.0),
                  say: Callable[[str], None] | None = None) -> Chapter4Gain:
    """Minimise the Theorem 4.3.2 bound over (alpha0, alpha1): a log-grid, then Nelder-Mead in log."""
    say = say or (lambda _m: None)
    cache: dict[tuple[float, float], float] = {}
    best: list[Chapter4Gain] = []

    def bound(log_a: np.ndarray) -> float:
        a0, a1 = float(np.exp(log_a[0])), float(np.exp(log_a[1]))
        key = (round(a0, 9), round(a1, 9))
        if key not in cache:
            try:
                g = delay_dependent_fixed(a, b, h, q, r, eigenvalues, n_agents, tau, a0, a1, thorough=False)
                cache[key] = g.cost_bound
                if not best or g.cost_bound < best[0].cost_bound:
                    best[:] = [g]
                    say(f"  search_alpha: alpha0 = {a0:.4g}, alpha1 = {a1:.4g}, bound {g.cost_bound:.6g}")
            except Chapter4Infeasible:
                cache[key] = math.inf
        return cache[key]

    start = min(((x, y) for x in grid for y in grid), key=lambda p: bound(np.log(np.array(p))))
    if math.isfinite(bound(np.log(np.array(start)))):
        from scipy.optimize import minimize  # here: importing designer does not load scipy.optimize

        minimize(bound, np.log(np.array(start)), method="Nelder-Mead",
                 options={"xatol": 1e-3, "fatol": 1e-6, "maxfev": 80})
    if not best:
        raise Chapter4Infeasible(f"Theorem 4.3.2: no (alpha0, alpha1) of the grid {grid} gave a solution; "
                                 "try a lower H or a sparser graph")
    top = best[0]  # re-solved with the full checks, for its status
    return delay_dependent_fixed(a, b, h, q, r, eigenvalues, n_agents, tau, top.alpha0, top.alpha1)


def delay_dependent_varying(a, b, h, q, r, eigenvalues, n_agents, tau_max: float) -> Chapter4Gain:
    """Theorem 4.3.3 for every delay 0 <= tau(t) <= tau_max."""
    if not tau_max > 0:
        raise ValueError("Theorem 4.3.3 needs tau_max > 0")
    return _design("Theorem 4.3.3", lambda: _builder_4_3_3(a, b, h, q, r, tau_max), eigenvalues,
                   n_agents, ADVICE_VARYING)
