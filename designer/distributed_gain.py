"""Step 2 of the two-step design: the scaling matrix Phi of Theorem 3.3.1.

In x-hat coordinates (3.16)-(3.19), mode l of the closed loop (3.39) is
x' = (A-hat_c - lambda_l B-hat Phi K-hat) x with A-hat_c = A-hat - B-hat K-hat. With
W_l = diag(W_l1, W2), Z_l = diag(Z_l1, Z2) (3.30) and Y-hat = [0, Y2] (3.31):

    minimise  sum_l trace(Z_l)   subject to   [[-Z_l, I], [I, -W_l]] <= 0                     (3.32)
    [[Psi_l, W_l (Q1 + lambda_l Q2)^1/2, (lambda_l Y + K W_l)'], [*, -I, 0], [*, *, -R^-1]] <= 0  (3.33)

Psi_l = A_c W_l - lambda_l B Y + W_l A_c' - lambda_l Y' B', and Phi = Y2 W2^-1 K2-hat^-1.
Modes with equal eigenvalues give identical LMIs (docs/readings.md#g-modal), so one LMI pair is solved per distinct
eigenvalue (lambda = 0 included) and its trace is counted by multiplicity.

Where Q1 + lambda Q2 is positive definite, the equivalent form (3.54) (blocks W Q_l and -Q_l) is
used instead of (3.33): it needs no matrix square root and is much better conditioned. With (3.33)
Clarabel stops with a numerical error at Q2 = 50 I (Table 3.4) and leaves Phi uncertain in the third
digit at Q2 = 75 I; with (3.54) it reproduces all three printed Phi of Table 3.4. At Q2 = 75 I the
optimum is flat in Phi and Clarabel stops "optimal_inaccurate": where it stops depends on the CPU
(the two axes, identical problems, come out between 1.398 and 1.428; printed 1.4126;
docs/thesis.md). (3.33) is kept for a
singular Q1 + lambda Q2 (Q1 only semi-definite at lambda = 0).

The scalable variant (``vertices=True``) uses (3.54) at lambda in {0, 2 delta_max} with one common
W and Z: (3.54) is affine in lambda for fixed variables, so the pair certifies every lambda in
[0, 2 delta_max] (Anderson's bound on the Laplacian spectrum); the cost bound is then N trace(Z).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from designer import cvx as cp
import numpy as np

from designer.lmi import SOLVER, SOLVER_OPTIONS, sym_bmat
from designer.lqr import ModelError
from designer.errors import DesignError


class DesignInfeasible(DesignError):
    """The design LMIs have no solution (or the solver could not find one)."""


@dataclass(frozen=True)
class DistributedGain:
    Phi: np.ndarray  # m x m
    cost_bound: float  # sum_l trace(Z_l)  (3.50)
    status: str
    W2: np.ndarray
    Y2: np.ndarray


def _positive_definite(m: np.ndarray) -> bool:
    w = np.linalg.eigvalsh(0.5 * (m + m.T))
    return bool(w[0] > 1e-9 * max(1.0, abs(w[-1])))


def _psd_sqrt(m: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(0.5 * (m + m.T))
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def theorem_3_3_1(a_hat: np.ndarray, b_hat: np.ndarray, k_hat: np.ndarray, q1_hat: np.ndarray,
                  q2_hat: np.ndarray, r: np.ndarray, eigenvalues: tuple[float, ...],
                  multiplicities: tuple[int, ...], vertices: bool = False, n_agents: int | None = None,
                  max_degree: int | None = None, eps: float = 1e-9) -> DistributedGain:
    """Solve Theorem 3.3.1 (or its vertex variant) in x-hat coordinates; see the module docstring."""
    n, m = b_hat.shape
    nm = n - m
    k2 = k_hat[:, nm:]
    if np.abs(k_hat[:, :nm]).max(initial=0.0) > 1e-8 * max(1.0, np.abs(k2).max()):
        raise ModelError("K-hat is not of the form [0, K2] (3.19): the T-hat transformation failed")
    r_inv = np.linalg.inv(r)
    a_c = a_hat - b_hat @ k_hat
    w2 = cp.Variable((m, m), symmetric=True)
    z2 = cp.Variable((m, m), symmetric=True)
    y2 = cp.Variable((m, m))
    y_hat = cp.hstack([np.zeros((m, nm)), y2]) if nm else y2

    def blockdiag(top: cp.Variable | None, bottom: cp.Variable) -> cp.Expression:
        if top is None:
            return bottom
        return cp.bmat([[top, np.zeros((nm, m))], [np.zeros((m, nm)), bottom]])

    def mode_lmis(lam: float, w: cp.Expression, z: cp.Expression, use_354: bool) -> list:
        q = q1_hat + lam * q2_hat
        psi = a_c @ w - lam * (b_hat @ y_hat) + w @ a_c.T - lam * (y_hat.T @ b_hat.T)
        gain = (lam * y_hat + k_hat @ w).T
        if use_354:  # (3.54): W Q_l, -Q_l; affine in lambda
            big = sym_bmat([[psi, w @ q, gain], [None, -q, None], [None, None, -r_inv]], [n, n, m])
        else:  # (3.33): W Q_l^1/2, -I
            big = sym_bmat([[psi, w @ _psd_sqrt(q), gain], [None, -np.eye(n), None],
                            [None, None, -r_inv]], [n, n, m])
        lyap = sym_bmat([[-z, np.eye(n)], [None, -w]], [n, n])  # (3.32)
        return [big << 0, lyap << 0, w >> eps * np.eye(n)]

    cons = []
    objective = 0
    if vertices:
        if n_agents is None or max_degree is None:
            raise ValueError("the vertex variant needs n_agents and max_degree")
        lam_hi = 2.0 * max_degree
        for lam in (0.0, lam_hi):
            if np.linalg.eigvalsh(q1_hat + lam * q2_hat)[0] <= 0:
                raise ModelError("the vertex variant (3.54) needs Q1 + lambda Q2 positive definite at "
                                 "lambda = 0: make Q1 positive definite, or set vertices = false")
        w1 = cp.Variable((nm, nm), symmetric=True) if nm else None
        z1 = cp.Variable((nm, nm), symmetric=True) if nm else None
        w, z = blockdiag(w1, w2), blockdiag(z1, z2)
        for lam in (0.0, lam_hi):
            cons += mode_lmis(lam, w, z, use_354=True)
        objective = cp.trace(z)  # times N below: scaling the objective by N = 5000 broke Clarabel
    else:
        for lam, mult in zip(eigenvalues, multiplicities):
            w1 = cp.Variable((nm, nm), symmetric=True) if nm else None
            z1 = cp.Variable((nm, nm), symmetric=True) if nm else None
            w, z = blockdiag(w1, w2), blockdiag(z1, z2)
            cons += mode_lmis(lam, w, z, use_354=_positive_definite(q1_hat + lam * q2_hat))
            objective = objective + mult * cp.trace(z)
    prob = cp.Problem(cp.Minimize(objective), cons)
    try:
        with warnings.catch_warnings():  # an inaccurate solve is reported through ``status``
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=SOLVER, **SOLVER_OPTIONS)
    except cp.error.SolverError as exc:
        raise DesignInfeasible(f"Theorem 3.3.1: the solver failed ({exc})") from exc
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise DesignInfeasible(f"Theorem 3.3.1 LMIs (3.32)-(3.33): solver status {prob.status}")
    w2v, y2v = np.asarray(w2.value), np.asarray(y2.value)
    phi = y2v @ np.linalg.inv(w2v) @ np.linalg.inv(k2)
    bound = float(prob.value) * (n_agents if vertices else 1)
    return DistributedGain(Phi=phi, cost_bound=bound, status=str(prob.status), W2=w2v, Y2=y2v)
