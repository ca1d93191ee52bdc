"""LQR costs of the network (3.8), computed per Laplacian mode.

With L = V Lambda V' and the orthogonal change X -> (V' (x) I) X, every network matrix below becomes
block-diagonal, one n x n block per eigenvalue, and the trace is invariant; so each network trace
is the multiplicity-weighted sum of modal traces. ``network_*`` functions solve the full Nn x Nn
equations and exist to test that identity.

- Trace(P*) (3.130): ARE with Q1 + lambda Q2 per mode (the centralised optimum).
- Trace(Ps) (3.132): Lyapunov equation of A - BK - lambda B Phi K with weight
  Q1 + lambda Q2 + (K + lambda Phi K)' R (K + lambda Phi K) (the last factor is K, not BK: docs/readings.md#c3-ps).
- Trace(Pk) (3.133): the Borrelli-Keviczky controller (3.114) with M = L: mode gain
  -(K1 - lambda K2), K1 = R^-1 B' P1-tilde, K2 = R^-1 B' P2, P1-tilde = P1 + (N_L - 1) P2
  (docs/readings.md#c3-bk), from the ARE (3.105) of N_L = delta_max + 1 agents on the complete graph.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def _lyap_trace(a_cl: np.ndarray, weight: np.ndarray) -> float:
    """trace(P) for A' P + P A + W = 0 (A Hurwitz)."""
    p = sla.solve_continuous_lyapunov(a_cl.T, -weight)
    return float(np.trace(p))


def closed_loop_trace(a, b, k, phi, q1, q2, r, eigenvalues, multiplicities) -> float:
    """Trace(Ps) of (3.132) for u = -K x - Phi K z, as a sum over Laplacian modes."""
    total = 0.0
    for lam, mult in zip(eigenvalues, multiplicities):
        gain = k + lam * phi @ k
        total += mult * _lyap_trace(a - b @ gain, q1 + lam * q2 + gain.T @ r @ gain)
    return total


def centralized_trace(a, b, q1, q2, r, eigenvalues, multiplicities) -> float:
    """Trace(P*) of the centralised optimum (3.130), as a sum over Laplacian modes."""
    return float(sum(mult * np.trace(sla.solve_continuous_are(a, b, q1 + lam * q2, r))
                     for lam, mult in zip(eigenvalues, multiplicities)))


def borrelli_keviczky_gains(a, b, q1, q2, r, max_degree: int) -> tuple[np.ndarray, np.ndarray]:
    """(R^-1 B' P1-tilde, R^-1 B' P2) from the reduced ARE (3.104)-(3.106) with N_L = delta_max + 1."""
    n = a.shape[0]
    n_l = max_degree + 1
    l_complete = n_l * np.eye(n_l) - np.ones((n_l, n_l))
    a_l, b_l = np.kron(np.eye(n_l), a), np.kron(np.eye(n_l), b)
    q_l = np.kron(np.eye(n_l), q1) + np.kron(l_complete, q2)  # (3.104)
    p_l = sla.solve_continuous_are(a_l, b_l, q_l, np.kron(np.eye(n_l), r))  # (3.105)
    p1, p2 = p_l[:n, :n], p_l[:n, n:2 * n]
    p1_tilde = p1 + (n_l - 1) * p2
    return np.linalg.solve(r, b.T @ p1_tilde), np.linalg.solve(r, b.T @ p2)


def borrelli_keviczky_trace(a, b, q1, q2, r, max_degree, eigenvalues, multiplicities) -> float:
    """Trace(Pk) of (3.133) for K-hat_c = -I (x) K1 + L (x) K2 (3.114, M = L), summed over modes."""
    k1, k2 = borrelli_keviczky_gains(a, b, q1, q2, r, max_degree)
    total = 0.0
    for lam, mult in zip(eigenvalues, multiplicities):
        gain = k1 - lam * k2  # u_l = -gain x_l
        total += mult * _lyap_trace(a - b @ gain, q1 + lam * q2 + gain.T @ r @ gain)
    return total


# --- network-level twins, for tests of the modal identity ------------------------------------

def network_closed_loop_trace(a, b, k, phi, q1, q2, r, lap) -> float:
    """Trace(Ps) from the full (3.132) on the Nn x Nn system."""
    eye = np.eye(lap.shape[0])
    gain = np.kron(eye, k) + np.kron(lap, phi @ k)
    a_cl = np.kron(eye, a) - np.kron(eye, b) @ gain
    weight = np.kron(eye, q1) + np.kron(lap, q2) + gain.T @ np.kron(eye, r) @ gain
    return _lyap_trace(a_cl, weight)


def network_centralized_trace(a, b, q1, q2, r, lap) -> float:
    """Trace(P*) from the full ARE (3.130)."""
    eye = np.eye(lap.shape[0])
    p = sla.solve_continuous_are(np.kron(eye, a), np.kron(eye, b),
                                 np.kron(eye, q1) + np.kron(lap, q2), np.kron(eye, r))
    return float(np.trace(p))


def network_borrelli_keviczky_trace(a, b, q1, q2, r, lap, max_degree) -> float:
    """Trace(Pk) from the full (3.133) with K-hat_c of (3.114)."""
    k1, k2 = borrelli_keviczky_gains(a, b, q1, q2, r, max_degree)
    eye = np.eye(lap.shape[0])
    kc = -np.kron(eye, k1) + np.kron(lap, k2)
    a_cl = np.kron(eye, a) + np.kron(eye, b) @ kc
    weight = np.kron(eye, q1) + np.kron(lap, q2) + kc.T @ np.kron(eye, r) @ kc
    return _lyap_trace(a_cl, weight)
