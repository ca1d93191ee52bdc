"""Delay-dependent stability LMIs of appendix B for x' = A0 x + A1 x(t - tau).

Each builder compiles one cvxpy problem whose delay enters through parameters, so that a bisection
over tau re-solves without recompiling. Every builder accepts several A1 matrices ("vertices") that
share one set of decision variables: all three conditions are affine in A1 for fixed variables, so a
certificate at the vertices A1 = -lambda G, lambda in {lambda_lo, lambda_hi}, holds for every lambda
in between (the polytopic certificate used for large networks).

- :func:`implicit`     Proposition 4 / 3.4.1, (B.19)-(B.21), fixed delay (implicit model transformation).
- :func:`discretized`  Proposition 5 / 3.4.2, (B.24)-(B.44), Gu's discretized functional, n_p parts,
                       with the readings of docs/readings.md#c3-discretized and #c5-sign: D1p^a holds (Q_{p-1} - Q_p); R-tilde is the full
                       (n_p+1)x(n_p+1) block matrix of R_pq; S-tilde = diag(S_p / h).
- :func:`descriptor`   Proposition 6, (B.56)-(B.60), Fridman's descriptor method, time-varying delay
                       0 <= tau(t) <= tau_m; the (1,2) block of (B.58) is [0 A1'] P.
"""

from __future__ import annotations

from typing import Callable, Sequence

from designer import cvx as cp
import numpy as np

from designer.lmi import LmiCheck, StrictLmiSystem, sym_bmat

METHODS = ("implicit", "discretized", "descriptor")


class DelayLmi:
    """A compiled delay LMI: :meth:`check` sets tau and solves."""

    def __init__(self, system: StrictLmiSystem, set_tau: Callable[[float], None],
                 set_system: Callable[[np.ndarray, Sequence[np.ndarray]], None] | None = None) -> None:
        self.system = system
        self._set_tau = set_tau
        self._set_system = set_system

    def set_system(self, a0: np.ndarray, a1s: Sequence[np.ndarray]) -> None:
        """New A0 and A1 matrices for the next checks (same shapes; no recompile)."""
        if self._set_system is None:
            raise NotImplementedError("this LMI was compiled for fixed system matrices")
        self._set_system(a0, a1s)

    @property
    def decision_variables(self) -> int:
        return self.system.size

    def check(self, tau: float) -> LmiCheck:
        if not tau > 0:
            raise ValueError(f"tau must be positive, got {tau}")
        self._set_tau(tau)
        return self.system.check()


def _grid(k: int) -> list[list[object]]:
    return [[None] * k for _ in range(k)]


def implicit(a0: np.ndarray, a1s: Sequence[np.ndarray]) -> DelayLmi:
    """Proposition 4 (B.19)-(B.21): P > 0 and

        [[N, P A1 - Y2, -A0' Y2'], [*, -S, -A1' Y2'], [*, *, -Y1 / tau]] < 0,
        N = P A0 + A0' P + S + tau Y1 + Y2 + Y2'.
    """
    n = a0.shape[0]
    tau, inv_tau = cp.Parameter(pos=True), cp.Parameter(pos=True)
    p = cp.Variable((n, n), symmetric=True)
    s = cp.Variable((n, n), symmetric=True)
    y1 = cp.Variable((n, n), symmetric=True)
    y2 = cp.Variable((n, n))
    positive = [p]
    for a1 in a1s:
        big = _grid(3)
        big[0][0] = p @ a0 + a0.T @ p + s + tau * y1 + y2 + y2.T
        big[0][1] = p @ a1 - y2
        big[0][2] = -a0.T @ y2.T
        big[1][1] = -s
        big[1][2] = -a1.T @ y2.T
        big[2][2] = -inv_tau * y1
        positive.append(-sym_bmat(big, [n, n, n]))

    system = StrictLmiSystem(positive)

    def set_tau(value: float) -> None:
        system.set({tau: value, inv_tau: 1.0 / value})

    return DelayLmi(system, set_tau)


def discretized(a0: np.ndarray, a1s: Sequence[np.ndarray], n_parts: int = 1) -> DelayLmi:
    """Proposition 5 (B.24)-(B.25), Gu's discretized Lyapunov-Krasovskii functional, h = tau / n_p.

    A0 and A1 are cvxpy parameters, so :meth:`DelayLmi.set_system` can change them without a
    recompile (chapter 5 tests thousands of gain sets); the products (h/2) A' are parameters too,
    which keeps the problem DPP.
    """
    if n_parts < 1:
        raise ValueError(f"n_parts must be >= 1, got {n_parts}")
    n, npart = a0.shape[0], n_parts
    h, inv_h = cp.Parameter(pos=True), cp.Parameter(pos=True)
    a0p, a1p = cp.Parameter((n, n)), [cp.Parameter((n, n)) for _ in a1s]
    ha0t, ha1t = cp.Parameter((n, n)), [cp.Parameter((n, n)) for _ in a1s]  # (h/2) A0', (h/2) A1'
    hr = cp.Parameter(pos=True)  # h/2 on the R terms
    p = cp.Variable((n, n), symmetric=True)
    q = [cp.Variable((n, n)) for _ in range(npart + 1)]
    s = [cp.Variable((n, n), symmetric=True) for _ in range(npart + 1)]
    r_up = {(i, j): cp.Variable((n, n), symmetric=(i == j))
            for i in range(npart + 1) for j in range(i, npart + 1)}

    def r(i: int, j: int) -> cp.Expression:  # R_pq = R_qp'
        return r_up[(i, j)] if i <= j else r_up[(j, i)].T

    # (B.24): [[P, F~], [*, R~ + S~]] > 0
    k1 = npart + 2
    lmi1 = _grid(k1)
    lmi1[0][0] = p
    for j in range(npart + 1):
        lmi1[0][1 + j] = q[j]
        for i in range(j + 1):
            lmi1[1 + i][1 + j] = r(i, j) + (inv_h * s[i] if i == j else 0)
    positive = [sym_bmat(lmi1, [n] * k1)]

    s_d = [s[i - 1] - s[i] for i in range(1, npart + 1)]  # (B.34)
    for a1, ha1 in zip(a1p, ha1t):
        k2 = 2 + 2 * npart
        lmi2 = _grid(k2)
        lmi2[0][0] = -p @ a0p - a0p.T @ p - q[0] - q[0].T - s[0]  # (B.30)
        lmi2[0][1] = q[npart] - p @ a1  # (B.31)
        lmi2[1][1] = s[npart]  # (B.32)
        for i in range(1, npart + 1):
            qs, qd = q[i - 1] + q[i], q[i - 1] - q[i]
            d0s = ha0t @ qs + hr * (r(0, i - 1) + r(0, i)) - qd  # (B.39)
            d1s = ha1 @ qs - hr * (r(npart, i - 1) + r(npart, i))  # (B.40)
            d0a = -ha0t @ qd - hr * (r(0, i - 1) - r(0, i))  # (B.43)
            d1a = -ha1 @ qd + hr * (r(npart, i - 1) - r(npart, i))  # (B.44), readings.md#c5-sign
            cs, ca = 1 + i, 1 + npart + i
            lmi2[0][cs], lmi2[1][cs] = -d0s, -d1s
            lmi2[0][ca], lmi2[1][ca] = -d0a, -d1a
            for j in range(i, npart + 1):
                rd = h * (r(i - 1, j - 1) - r(i, j))  # (B.36)
                lmi2[cs][1 + j] = rd + (s_d[i - 1] if i == j else 0)
            lmi2[ca][ca] = 3 * s_d[i - 1]
        positive.append(sym_bmat(lmi2, [n] * k2))

    state = {"a0": np.asarray(a0, float), "a1s": [np.asarray(m, float) for m in a1s]}
    system = StrictLmiSystem(positive)

    def set_tau(value: float) -> None:
        hv = value / npart
        values = {h: hv, inv_h: 1.0 / hv, hr: hv / 2.0, a0p: state["a0"], ha0t: (hv / 2.0) * state["a0"].T}
        for par, hpar, m in zip(a1p, ha1t, state["a1s"]):
            values[par], values[hpar] = m, (hv / 2.0) * m.T
        system.set(values)

    def set_system(new_a0: np.ndarray, new_a1s: Sequence[np.ndarray]) -> None:
        state["a0"], state["a1s"] = np.asarray(new_a0, float), [np.asarray(m, float) for m in new_a1s]

    return DelayLmi(system, set_tau, set_system)


def descriptor(a0: np.ndarray, a1s: Sequence[np.ndarray]) -> DelayLmi:
    """Proposition 6 (B.56)-(B.60), for every delay 0 <= tau(t) <= tau_m (tau_m set by ``check``).

    With P = [[P1, 0], [P2, P3]], Z = [[Z1, Z2], [*, Z3]] (symmetric, docs/readings.md#c3-prop6) and
    A-bar = [[0, I], [A0 + A1, -I]]:  P1 > 0, R > 0, [[R, [0 A1'] P], [*, Z]] > 0 and
    P' A-bar + A-bar' P + tau_m Z + diag(0, tau_m R) < 0.
    """
    n = a0.shape[0]
    tau = cp.Parameter(pos=True)
    p1 = cp.Variable((n, n), symmetric=True)
    p2, p3 = cp.Variable((n, n)), cp.Variable((n, n))
    z1, z3 = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
    z2 = cp.Variable((n, n))
    rb = cp.Variable((n, n), symmetric=True)
    positive = [p1, rb]
    for a1 in a1s:
        a = a0 + a1
        lyap = _grid(2)
        lyap[0][0] = p2.T @ a + a.T @ p2 + tau * z1
        lyap[0][1] = p1 - p2.T + a.T @ p3 + tau * z2
        lyap[1][1] = -p3.T - p3 + tau * z3 + tau * rb
        positive.append(-sym_bmat(lyap, [n, n]))
        bound = _grid(3)
        bound[0][0], bound[0][1], bound[0][2] = rb, a1.T @ p2, a1.T @ p3
        bound[1][1], bound[1][2], bound[2][2] = z1, z2, z3
        positive.append(sym_bmat(bound, [n, n, n]))

    system = StrictLmiSystem(positive)

    def set_tau(value: float) -> None:
        system.set({tau: value})

    return DelayLmi(system, set_tau)


def build(method: str, a0: np.ndarray, a1s: Sequence[np.ndarray], n_parts: int = 1) -> DelayLmi:
    """Dispatch by method name: 'implicit', 'discretized' (with n_parts) or 'descriptor'."""
    if method == "implicit":
        return implicit(a0, a1s)
    if method == "discretized":
        return discretized(a0, a1s, n_parts)
    if method == "descriptor":
        return descriptor(a0, a1s)
    raise ValueError(f"unknown delay method {method!r}; use one of {', '.join(METHODS)}")
