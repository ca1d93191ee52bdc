"""Exact stability of the retarded system x'(t) = A0 x(t) + A1 x(t - tau), for any (A0, A1).

The characteristic equation is det(s I - A0 - A1 e^{-s tau}) = 0. Two independent methods:

1. Frequency crossing (Chen, Gu & Nett 1995). A root s = j omega at delay tau means
   z = e^{-j omega tau} is on the unit circle and j omega is an eigenvalue of A0 + z A1. Since the
   matrices are real, -j omega is then an eigenvalue of A0 + z^-1 A1, so the Kronecker sum
   (A0 + z A1) (+) (A0 + z^-1 A1) is singular: the quadratic eigenproblem
   z^2 (A1 (x) I) + z (A0 (x) I + I (x) A0) + (I (x) A1) = 0, solved by linearisation. Every
   unit-modulus z gives crossing frequencies omega and delays tau = (-arg z mod 2 pi) / omega + 2 pi k / omega.
2. Spectral discretisation of the infinitesimal generator (Breda, Maset & Vermiglio) on Chebyshev
   points of [-tau, 0], whose rightmost eigenvalues are refined by Newton's method on det T(s).

``delay_margin`` is the smallest crossing delay at which a root moves into the right half-plane,
given stability at tau = 0; ``spectral_abscissa`` is max Re s over the characteristic roots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Crossing:
    """A root j*omega on the imaginary axis at the delays tau0 + 2 pi k / omega, k = 0, 1, ..."""

    omega: float
    tau0: float

    def delays(self, tau_max: float) -> list[float]:
        if self.tau0 > tau_max:
            return []
        k = int(math.floor((tau_max - self.tau0) * self.omega / TWO_PI))
        return [self.tau0 + TWO_PI * i / self.omega for i in range(k + 1)]


def _scale(a0: np.ndarray, a1: np.ndarray) -> float:
    return max(1.0, float(np.linalg.norm(a0, 2) + np.linalg.norm(a1, 2)))


def crossings(a0: np.ndarray, a1: np.ndarray, tol: float = 1e-7) -> list[Crossing]:
    """All imaginary-axis crossings (omega > 0) of x' = A0 x + A1 x(t - tau), over every tau >= 0."""
    a0, a1 = np.asarray(a0, float), np.asarray(a1, float)
    n = a0.shape[0]
    if not np.any(a1):
        return []
    eye_n = np.eye(n)
    c2 = np.kron(a1, eye_n)
    c1 = np.kron(a0, eye_n) + np.kron(eye_n, a0)
    c0 = np.kron(eye_n, a1)
    nn = n * n
    eye, zero = np.eye(nn), np.zeros((nn, nn))
    lin_a = np.block([[zero, eye], [-c0, -c1]])
    lin_b = np.block([[eye, zero], [zero, c2]])
    zs = sla.eig(lin_a, lin_b, right=False)
    scale = _scale(a0, a1)
    found: list[Crossing] = []
    for z in zs:
        if not np.isfinite(z) or abs(abs(z) - 1.0) > 1e-5:
            continue
        phi = float(np.angle(z))
        for mu in np.linalg.eigvals(a0 + np.exp(1j * phi) * a1):
            if abs(mu.real) > 1e-5 * scale or mu.imag <= tol * scale:
                continue
            phi_r, omega = _refine(a0, a1, phi, complex(mu))
            tau0 = ((-phi_r) % TWO_PI) / omega
            if tau0 <= 1e-14:
                tau0 = TWO_PI / omega  # a root on the axis at tau = 0 itself returns one period later
            if not any(abs(c.omega - omega) <= 1e-8 * omega and abs(c.tau0 - tau0) <= 1e-8 * (1 + tau0)
                       for c in found):
                found.append(Crossing(omega, tau0))
    return sorted(found, key=lambda c: c.tau0)


def _refine(a0: np.ndarray, a1: np.ndarray, phi: float, mu: complex) -> tuple[float, float]:
    """Polish (phi, omega): Re mu(phi) = 0 for the eigenvalue mu of A0 + e^{j phi} A1 tracked from mu."""

    def tracked(ph: float) -> complex:
        ev = np.linalg.eigvals(a0 + np.exp(1j * ph) * a1)
        return complex(ev[np.argmin(np.abs(ev - mu))])

    for step in (1e-7, 1e-6, 1e-5, 1e-4, 1e-3):  # widen the bracket: repeated roots lose digits
        lo, hi = phi - step, phi + step
        if tracked(lo).real * tracked(hi).real < 0:
            ph = brentq(lambda x: tracked(x).real, lo, hi, xtol=1e-15, rtol=1e-15)
            return ph, tracked(ph).imag
    return phi, mu.imag


def is_hurwitz(a: np.ndarray) -> bool:
    return bool(np.max(np.linalg.eigvals(a).real) < 0)


def _chebyshev(npts: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points x_j = cos(j pi / N) on [-1, 1] and the differentiation matrix (Trefethen)."""
    if npts == 0:
        return np.array([1.0]), np.zeros((1, 1))
    x = np.cos(np.pi * np.arange(npts + 1) / npts)
    c = np.hstack([2.0, np.ones(npts - 1), 2.0]) * (-1.0) ** np.arange(npts + 1)
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(npts + 1))
    d -= np.diag(d.sum(axis=1))
    return x, d


def generator_eigenvalues(a0: np.ndarray, a1: np.ndarray, tau: float, npts: int) -> np.ndarray:
    """Eigenvalues of the Chebyshev collocation of the infinitesimal generator on [-tau, 0].

    Rows 1..N collocate phi' (the shift); row 0 imposes phi'(0) = A0 phi(0) + A1 phi(-tau).
    """
    n = a0.shape[0]
    _, d = _chebyshev(npts)
    gen = np.kron(d * (2.0 / tau), np.eye(n))
    gen[:n, :] = 0.0
    gen[:n, :n] = a0
    gen[:n, npts * n:] = a1
    return np.linalg.eigvals(gen)


def _newton(a0: np.ndarray, a1: np.ndarray, tau: float, s: complex, iters: int = 30) -> complex | None:
    """Newton's method on det T(s), T(s) = s I - A0 - A1 e^{-s tau}: s <- s - 1 / tr(T^-1 T')."""
    n = a0.shape[0]
    eye = np.eye(n)
    for _ in range(iters):
        e = np.exp(-s * tau)
        t = s * eye - a0 - a1 * e
        dt = eye + tau * a1 * e
        try:
            g = np.trace(np.linalg.solve(t, dt))
        except np.linalg.LinAlgError:
            return s  # exactly singular: s is a root
        if g == 0 or not np.isfinite(g):
            return None
        step = 1.0 / g
        s = s - step
        if abs(step) <= 1e-14 * max(1.0, abs(s)):
            return s
    return s


def characteristic_roots(a0: np.ndarray, a1: np.ndarray, tau: float, count: int = 8) -> np.ndarray:
    """The ``count`` rightmost characteristic roots (refined), sorted by decreasing real part."""
    a0, a1 = np.asarray(a0, float), np.asarray(a1, float)
    if tau <= 0.0 or not np.any(a1):
        ev = np.linalg.eigvals(a0 + a1 if tau <= 0.0 else a0)
        return ev[np.argsort(-ev.real)][:count]
    npts = int(min(200, max(24, math.ceil(12 + 2.0 * tau * _scale(a0, a1)))))
    ev = generator_eigenvalues(a0, a1, tau, npts)
    ev = ev[np.argsort(-ev.real)][: max(count, 2 * a0.shape[0])]
    refined = []
    for s in ev:
        r = _newton(a0, a1, tau, complex(s))
        refined.append(r if r is not None and abs(r - s) < 0.1 * max(1.0, abs(s)) else s)
    out = np.array(refined)
    return out[np.argsort(-out.real)][:count]


def spectral_abscissa(a0: np.ndarray, a1: np.ndarray, tau: float) -> float:
    """max Re s over the roots of det(s I - A0 - A1 e^{-s tau}) = 0; -(decay rate)."""
    return float(characteristic_roots(a0, a1, tau, count=1)[0].real)


def delay_margin(a0: np.ndarray, a1: np.ndarray) -> float:
    """Smallest fixed tau >= 0 at which the system stops being asymptotically stable.

    0.0 if it is unstable without delay; math.inf if no root ever reaches the imaginary axis
    (stable for every fixed delay). Each candidate crossing is confirmed by the spectral
    abscissa just beyond it, so a root that only touches the axis is not taken for a loss.
    """
    a0, a1 = np.asarray(a0, float), np.asarray(a1, float)
    if not is_hurwitz(a0 + a1):
        return 0.0
    candidates = sorted(t for c in crossings(a0, a1) for t in c.delays(_horizon(a0, a1)))
    for tau in candidates:
        if spectral_abscissa(a0, a1, tau * (1 + 1e-6) + 1e-12) > 0:
            return tau
    return math.inf if not candidates else _unresolved(a0, a1, candidates)


def _horizon(a0: np.ndarray, a1: np.ndarray) -> float:
    """Delays up to which crossings are enumerated: generous beyond any first loss of stability."""
    return 1e3 / max(1e-3, min(1.0, _scale(a0, a1)))


def _unresolved(a0: np.ndarray, a1: np.ndarray, candidates: list[float]) -> float:
    # Every crossing only touched the axis; stability is kept up to the last enumerated delay.
    return math.inf if spectral_abscissa(a0, a1, candidates[-1] * 1.01) < 0 else candidates[-1]


@dataclass(frozen=True)
class StabilityInterval:
    lo: float
    hi: float  # math.inf when stability holds for every larger delay checked


def stability_intervals(a0: np.ndarray, a1: np.ndarray, tau_max: float) -> list[StabilityInterval]:
    """The sub-intervals of [0, tau_max] of fixed delays for which the system is stable.

    The stability can only change at crossing delays; each piece between two of them is classified
    by its spectral abscissa at the midpoint.
    """
    a0, a1 = np.asarray(a0, float), np.asarray(a1, float)
    cuts = sorted({0.0, tau_max, *(t for c in crossings(a0, a1) for t in c.delays(tau_max))})
    out: list[StabilityInterval] = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (lo + hi)
        if spectral_abscissa(a0, a1, mid) < 0:
            if out and out[-1].hi == lo:
                out[-1] = StabilityInterval(out[-1].lo, hi)
            else:
                out.append(StabilityInterval(lo, hi))
    return out
