"""Exact zero-order-hold discretisation of x' = A x + B u over a step dt.

x(t + dt) = Phi x(t) + Gamma u with Phi = e^{A dt}, Gamma = int_0^dt e^{A s} ds B, both read off the
matrix exponential of [[A, B], [0, 0]] dt (Van Loan).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.linalg as sla


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = sla.expm(block * dt)
    return e[:n, :n], e[:n, n:]


class ZohPlant:
    """A plant stepped exactly over arbitrary steps (the nominal one cached)."""

    def __init__(self, a: np.ndarray, b: np.ndarray) -> None:
        self.a, self.b = np.asarray(a, float), np.asarray(b, float)
        self._cached = lru_cache(maxsize=64)(self._zoh)
        self._last: tuple[int, tuple[np.ndarray, np.ndarray]] | None = None  # the step just taken

    def _zoh(self, dt_ns: int) -> tuple[np.ndarray, np.ndarray]:
        return zoh(self.a, self.b, dt_ns * 1e-9)

    def step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        ns = int(round(dt * 1e9))
        if self._last is None or self._last[0] != ns:  # a live loop takes the same step tick after tick
            self._last = (ns, self._cached(ns))
        phi, gamma = self._last[1]
        return phi @ x + gamma @ u
