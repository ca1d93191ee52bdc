"""Step 1 of the two-step design: node-level LQR in regular form, and the T-hat coordinates.

- Regular form (3.13): an orthogonal T_r with T_r B = [0; B2], B2 (m x m) nonsingular.
- Node LQR (3.14)-(3.15): P A + A' P + Q1 - P B R^-1 B' P = 0, K = R^-1 B' P, u = -K x.
  (3.14) prints K = -R^-1 B' P; with u = -K x, as in (3.7) and the printed gain (3.122), the sign is +.
- T-hat (3.16): x-hat = T-hat x with T-hat = [[I, 0], [P22^-1 P12', I]], which makes P-hat
  block-diagonal (3.18) and K-hat = [0, K2-hat] (3.19).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from designer.errors import DesignError


class ModelError(DesignError, ValueError):
    """A plant or weight that the design cannot use (uncontrollable pair, rank-deficient B, ...)."""


def is_regular_form(b: np.ndarray, tol: float = 0.0) -> bool:
    """True when the first n - m rows of B vanish and the last m rows are nonsingular."""
    n, m = b.shape
    top, b2 = b[: n - m], b[n - m :]
    return bool(np.all(np.abs(top) <= tol) and abs(np.linalg.det(b2)) > 1e-12)


def regular_form_transform(b: np.ndarray) -> np.ndarray:
    """Orthogonal T_r with T_r B = [0; B2] (3.13); the identity when B is already in that form.

    From B = Q [R; 0] (full QR), T_r = [Q2'; Q1'] moves the range of B to the last m coordinates.
    """
    n, m = b.shape
    if np.linalg.matrix_rank(b) < m:
        raise ModelError(f"B ({n}x{m}) has rank below {m}: drop dependent input columns")
    if is_regular_form(b):
        return np.eye(n)
    q, _ = np.linalg.qr(b, mode="complete")
    return np.vstack([q[:, m:].T, q[:, :m].T])


def controllable(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: rank [A - s I, B] = n at every eigenvalue s of A."""
    n = a.shape[0]
    scale = max(1.0, np.linalg.norm(a), np.linalg.norm(b))
    for s in np.linalg.eigvals(a):
        sv = np.linalg.svd(np.hstack([a - s * np.eye(n), b]), compute_uv=False)
        if sv[-1] <= tol * scale:
            return False
    return True


@dataclass(frozen=True)
class NodeLqr:
    """Node-level LQR (3.14)-(3.15) in the user's coordinates, with its regular-form data."""

    K: np.ndarray  # m x n, u = -K x
    P: np.ndarray  # n x n Riccati solution
    T_r: np.ndarray  # orthogonal regular-form transform (identity if B is already regular)
    T_hat: np.ndarray  # (3.16), in regular coordinates
    cost: float  # Trace(P): the node cost 33.63 of section 3.6 (docs/readings.md#c3-node-cost)

    @property
    def T(self) -> np.ndarray:
        """Full change of coordinates x-hat = T x, T = T-hat T_r."""
        return self.T_hat @ self.T_r


def node_lqr(a: np.ndarray, b: np.ndarray, q1: np.ndarray, r: np.ndarray) -> NodeLqr:
    """Solve (3.15) with scipy.linalg.solve_continuous_are and build T-hat (3.16)."""
    import scipy.linalg as sla  # here: scenario validation imports this module without needing it

    n, m = b.shape
    try:
        p = sla.solve_continuous_are(a, b, q1, r)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ModelError("the node Riccati equation (3.15) has no stabilising solution: make "
                         "(A, Q1) detectable, e.g. Q1 positive definite") from exc
    p = 0.5 * (p + p.T)
    k = np.linalg.solve(r, b.T @ p)
    if not np.all(np.isfinite(p)) or np.max(np.linalg.eigvals(a - b @ k).real) >= 0:
        raise ModelError("the node Riccati equation (3.15) has no stabilising solution: make "
                         "(A, Q1) detectable, e.g. Q1 positive definite")
    t_r = regular_form_transform(b)
    p_r = t_r @ p @ t_r.T  # Riccati solution in regular coordinates
    p12, p22 = p_r[: n - m, n - m :], p_r[n - m :, n - m :]
    t_hat = np.eye(n)
    t_hat[n - m :, : n - m] = np.linalg.solve(p22, p12.T)
    return NodeLqr(K=k, P=p, T_r=t_r, T_hat=t_hat, cost=float(np.trace(p)))


def in_hat_coordinates(lqr: NodeLqr, a: np.ndarray, b: np.ndarray, *weights: np.ndarray):
    """(A-hat, B-hat, K-hat, weights-hat) in x-hat = T x: A T^-1 conjugation, W -> T^-T W T^-1."""
    t = lqr.T
    t_inv = np.linalg.inv(t)
    out = [t @ a @ t_inv, t @ b, lqr.K @ t_inv]
    out += [t_inv.T @ w @ t_inv for w in weights]
    return out
