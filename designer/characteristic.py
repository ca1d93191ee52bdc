"""Exact stability of the retarded system x'(t) = A0 x(t) + A1 x(t - tau), for any (A0, A1).

The characteristic equation is det(s I - A0 - A1 e^{-s tau}) = 0. Two independent methods:

1. Frequency crossing (Chen, Gu & Nett 1995). A root s = j omega at delay tau means
   z = e^{-j omega tau} is on the unit circle and j omega is an eigenvalue of A0 + z A1. Since the
   matrices are real, -j omega is then an eigenvalue of A0 + z^-1 A1, so the Kronecker sum
   (A0 + z A1) (+) (A0 + z^-1 A1) is singular: the quadratic eigenproblem
   z^2 (A1 (x) I) + z (A0 (x) I + I (x) A0) + (I (x) A1) = 0, solved by linearisation. Every
   unit-modulus z gives a crossing frequency omega and the delays tau0 + 2 pi k / omega. The
   direction in which the root moves, sign Re ds/dtau, is the same for every k (Cooke and van den
   Driessche), so the number of roots in the right half-plane is known at every delay by counting.
2. Spectral discretisation of the infinitesimal generator (Breda, Maset & Vermiglio) on Chebyshev
   points of [-tau, 0], whose rightmost eigenvalues are refined by Newton's method on det T(s).

:func:`delay_margin` is the smallest delay at which a root is on the imaginary axis, given
stability at tau = 0, with the stability intervals over delays; :func:`spectral_abscissa` is
max Re s over the characteristic roots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from designer.errors import InputError

TWO_PI = 2.0 * math.pi
#: |Re (ds/dtau)^-1| below this fraction of its modulus: the root touches the axis and goes back
TOUCH_RTOL = 1e-7


@dataclass(frozen=True)
class Crossing:
    """A root j*omega on the imaginary axis at the delays tau0 + 2 pi k / omega, k = 0, 1, ...

    ``direction`` counts the roots there that move into the right half-plane as tau grows, less
    those that move out (one of each conjugate pair): 0 where they only touch the axis; None where
    j*omega is a defective eigenvalue of A0 + e^{-j omega tau} A1 (no first-order direction)."""

    omega: float
    tau0: float
    direction: int | None = None

    def delays(self, tau_max: float) -> list[float]:
        if self.tau0 > tau_max:
            return []
        k = int(math.floor((tau_max - self.tau0) * self.omega / TWO_PI))
        return [self.tau0 + TWO_PI * i / self.omega for i in range(k + 1)]


def _scale(a0: np.ndarray, a1: np.ndarray) -> float:
    return max(1.0, float(np.linalg.norm(a0, 2) + np.linalg.norm(a1, 2)))


def _unit_circle_roots(a0: np.ndarray, a1: np.ndarray) -> np.ndarray:
    """z with |z| = 1 (to 1e-5) of the quadratic eigenproblem of the module docstring."""
    n = a0.shape[0]
    eye_n = np.eye(n)
    c2, c0 = np.kron(a1, eye_n), np.kron(eye_n, a1)
    c1 = np.kron(a0, eye_n) + np.kron(eye_n, a0)
    nn = n * n
    eye, zero = np.eye(nn), np.zeros((nn, nn))
    import scipy.linalg as sla  # here, not at the top: loading a scenario or the simulator skips scipy

    zs = sla.eig(np.block([[zero, eye], [-c0, -c1]]), np.block([[eye, zero], [zero, c2]]), right=False)
    return np.array([z for z in zs if np.isfinite(z) and abs(abs(z) - 1.0) <= 1e-5])


def crossings(a0: np.ndarray, a1: np.ndarray, tol: float = 1e-7) -> list[Crossing]:
    """All imaginary-axis roots (omega > 0) of x' = A0 x + A1 x(t - tau), over every tau >= 0.

    A candidate counts only if, once refined, j*omega is an eigenvalue of A0 + e^{j phi} A1 to
    1e-9 of the matrices' scale: a root that comes near the axis without reaching it is no
    crossing."""
    a0, a1 = np.asarray(a0, float), np.asarray(a1, float)
    if not np.any(a1):
        return []
    scale = _scale(a0, a1)
    found: list[Crossing] = []
    for z in _unit_circle_roots(a0, a1):
        phi = float(np.angle(z))
        for mu in np.linalg.eigvals(a0 + np.exp(1j * phi) * a1):
            if abs(mu.real) > 1e-5 * scale or mu.imag <= tol * scale:
                continue
            refined = _refine(a0, a1, phi, complex(mu), scale)
            if refined is None:
                continue
            phi_r, omega = refined
            tau0 = ((-phi_r) % TWO_PI) / omega
            if tau0 <= 1e-14 or TWO_PI / omega - tau0 <= 1e-14 * (1 + tau0):
                tau0 = 0.0  # on the axis at tau = 0 itself (and every period after)
            if not any(abs(c.omega - omega) <= 1e-8 * omega and abs(c.tau0 - tau0) <= 1e-8 * (1 + tau0)
                       for c in found):
                found.append(Crossing(omega, tau0, _direction(a0, a1, omega, phi_r, scale)))
    return sorted(found, key=lambda c: c.tau0)


def _refine(a0: np.ndarray, a1: np.ndarray, phi: float, mu: complex, scale: float) -> tuple[float, float] | None:
    """(phi, omega) with Re mu(phi) = 0 for the eigenvalue mu of A0 + e^{j phi} A1 tracked from mu:
    a sign change of Re mu is bracketed (a crossing), else the maximum of Re mu nearby is found
    as the root of its derivative (a root that touches the axis has Re mu <= 0 with a maximum of
    0, a double root of Re mu). None where the axis is not reached."""

    def tracked(ph: float) -> complex:
        ev = np.linalg.eigvals(a0 + np.exp(1j * ph) * a1)
        return complex(ev[np.argmin(np.abs(ev - mu))])

    from scipy.optimize import brentq

    for step in (1e-7, 1e-6, 1e-5, 1e-4, 1e-3):  # widen the bracket: repeated roots lose digits
        lo, hi = phi - step, phi + step
        if tracked(lo).real * tracked(hi).real < 0:
            ph = brentq(lambda x: tracked(x).real, lo, hi, xtol=1e-15, rtol=1e-15)
            return ph, tracked(ph).imag
    ph = _touch_point(a0, a1, phi, mu)
    got = tracked(ph)
    if abs(got.real) > 1e-9 * scale:
        return None
    return ph, got.imag


def _touch_point(a0: np.ndarray, a1: np.ndarray, phi: float, mu: complex) -> float:
    """Where d Re mu / d phi = 0 near phi, from the eigenvalue derivative
    d mu / d phi = w^H (j e^{j phi} A1) v / (w^H v); phi itself if no sign change is bracketed."""

    import scipy.linalg as sla
    from scipy.optimize import brentq

    def slope(ph: float) -> float:
        z = np.exp(1j * ph)
        vals, left, right = sla.eig(a0 + z * a1, left=True, right=True)
        k = int(np.argmin(np.abs(vals - mu)))
        v, w = right[:, k], left[:, k]
        return float((np.vdot(w, 1j * z * (a1 @ v)) / np.vdot(w, v)).real)

    for step in (1e-6, 1e-5, 1e-4, 1e-3):
        lo, hi = phi - step, phi + step
        if slope(lo) * slope(hi) < 0:
            return brentq(slope, lo, hi, xtol=1e-15, rtol=1e-15)
    return phi


def _direction(a0: np.ndarray, a1: np.ndarray, omega: float, phi: float, scale: float) -> int | None:
    """Roots that enter the right half-plane minus roots that leave it at s = j omega, where
    e^{-j omega tau} = e^{j phi} (0: they only touch the axis); the same at every delay of the
    crossing. None where j omega is a defective eigenvalue of A0 + e^{j phi} A1.

    With right and left eigenvectors V, W of M = A0 + z A1 for the eigenvalue s (m of them for a
    repeated root), each root moves as ds/dtau = -c s / (1 + c tau), c an eigenvalue of
    z (W^H V)^-1 W^H A1 V; the sign of Re ds/dtau is that of Re(-1 / (c s)), independent of tau."""
    import scipy.linalg as sla

    z, s = np.exp(1j * phi), 1j * omega
    vals, left, right = sla.eig(a0 + z * a1, left=True, right=True)
    near = np.flatnonzero(np.abs(vals - s) <= 1e-6 * scale)
    if len(near) == 0:
        return None
    v, w = right[:, near], left[:, near]
    whv = w.conj().T @ v
    if np.linalg.svd(whv, compute_uv=False)[-1] <= 1e-9:
        return None
    cs = np.linalg.eigvals(z * np.linalg.solve(whv, w.conj().T @ a1 @ v))
    net = 0
    for c in cs:
        if c == 0:
            continue
        inv = -1.0 / (c * s)
        if abs(inv.real) > TOUCH_RTOL * abs(inv):
            net += 1 if inv.real > 0 else -1
    return net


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
    """The spectral abscissa of x' = A0 x + A1 x(t - tau): max Re s over the roots of
    det(s I - A0 - A1 e^{-s tau}) = 0, the negative of the decay rate.

    Parameters
    ----------
    a0, a1 : array_like, (n, n)
        The undelayed and delayed system matrices.
    tau : float
        A fixed delay (s), >= 0.

    Returns
    -------
    float
        Negative where the system is exponentially stable at ``tau``, 0 at a margin.

    Examples
    --------
    >>> A0, A1 = [[-2, 0], [0, -0.9]], [[-1, 0], [-1, -1]]
    >>> spectral_abscissa(A0, A1, 0.0)  # the eigenvalues of A0 + A1
    -1.9
    >>> abs(spectral_abscissa(A0, A1, delay_margin(A0, A1).tau)) < 1e-9
    True
    """
    return float(characteristic_roots(a0, a1, tau, count=1)[0].real)


@dataclass(frozen=True)
class StabilityInterval:
    """An open interval of fixed delays on which the system is asymptotically stable."""

    lo: float
    hi: float  # math.inf: stable for every larger delay (touches excepted, see DelayMargin.touches)


#: kinds of DelayMargin
CROSSING, TOUCH, STABLE_FOR_EVERY_DELAY, UNSTABLE_WITHOUT_DELAY = (
    "crossing", "touch", "stable for every delay", "unstable without delay")


@dataclass(frozen=True)
class DelayMargin:
    """The exact delay margin of x' = A0 x + A1 x(t - tau) and its stability intervals.

    ``tau`` is the smallest delay at which a characteristic root is on the imaginary axis, given
    stability at tau = 0 (math.inf if none ever is, 0.0 if the system is unstable without delay);
    ``omega`` the root's frequency there (rad/s; MATLAB's ``allmargin`` calls it DMFrequency).
    ``kind`` says what happens at ``tau``: a root crosses into the right half-plane, or only touches
    the axis and goes back. ``intervals`` are the delays in [0, ``horizon``] at which the system is
    stable, except at the delays in ``touches``; with ``complete`` it is unstable at every delay
    beyond ``horizon``. ``float(margin)`` is ``tau``.
    """

    tau: float
    omega: float | None
    kind: str
    intervals: tuple[StabilityInterval, ...]
    touches: tuple[float, ...]
    horizon: float
    complete: bool

    def __float__(self) -> float:
        return float(self.tau)

    @property
    def stable_window(self) -> bool:
        """Unstable without delay but stable on some window of delays (chapter 5's loops)."""
        return self.kind == UNSTABLE_WITHOUT_DELAY and bool(self.intervals)


def delay_margin(A0, A1, *, horizon: float | None = None) -> DelayMargin:
    """Exact delay margin and stability intervals of x'(t) = A0 x(t) + A1 x(t - tau).

    The roots of det(s I - A0 - A1 e^{-s tau}) = 0 reach the imaginary axis only at the crossing
    delays tau0 + 2 pi k / omega of the module docstring; counting the roots that enter and leave
    the right half-plane there gives the stability at every delay, which the spectral abscissa
    confirms inside the intervals found.

    Parameters
    ----------
    A0, A1 : array_like, (n, n)
        The undelayed and delayed matrices.
    horizon : float, optional
        Largest delay for ``intervals``; by default, where stability is lost for good when it is,
        else a few periods past the last first crossing.

    Returns
    -------
    DelayMargin

    Examples
    --------
    >>> m = delay_margin([[-2, 0], [0, -0.9]], [[-1, 0], [-1, -1]])
    >>> round(m.tau, 5), m.kind
    (6.17258, 'crossing')
    """
    a0, a1 = _square_pair(A0, A1)
    singular = np.linalg.svd(a0 + a1, compute_uv=False)[-1] <= 1e-12 * _scale(a0, a1)
    if singular:  # s = 0 is a root at every delay
        return DelayMargin(0.0, None, UNSTABLE_WITHOUT_DELAY, (), (), 0.0, True)
    found = crossings(a0, a1)
    stable0 = is_hurwitz(a0 + a1)
    hzn, complete = _interval_horizon(a0, a1, found, horizon)
    intervals, touches = _intervals(a0, a1, found, hzn, complete)
    if not stable0:
        return DelayMargin(0.0, None, UNSTABLE_WITHOUT_DELAY, intervals, touches, hzn, complete)
    if not found:
        return DelayMargin(math.inf, None, STABLE_FOR_EVERY_DELAY, intervals, touches, hzn, complete)
    first = min(found, key=lambda c: c.tau0)
    tau = first.tau0
    kind = CROSSING if spectral_abscissa(a0, a1, tau * (1 + 1e-6) + 1e-12) > 0 else TOUCH
    return DelayMargin(tau, first.omega, kind, intervals, touches, hzn, complete)


def _square_pair(a0, a1) -> tuple[np.ndarray, np.ndarray]:
    from designer.arrays import matrix

    a0 = matrix("A0", a0)
    if a0.shape[0] != a0.shape[1]:
        raise InputError(f"A0: must be square, got {a0.shape[0]}x{a0.shape[1]}")
    return a0, matrix("A1", a1, a0.shape)


def _interval_horizon(a0: np.ndarray, a1: np.ndarray, found: list[Crossing],
                      given: float | None) -> tuple[float, bool]:
    """(horizon, complete): with more roots entering than leaving per unit delay (sum of
    direction * omega > 0), the count of right half-plane roots is at least
    N0 + 2 sum_in (tau - tau0) omega / 2 pi - 2 sum_out ((tau - tau0) omega / 2 pi + 1), which is
    positive beyond the horizon returned: stability is then lost for good."""
    cap = _horizon(a0, a1)
    if given is not None:
        return float(given), False
    if not found:
        return 0.0, True
    if any(c.direction is None for c in found):
        return min(cap, max(c.tau0 for c in found) + 3 * TWO_PI / min(c.omega for c in found)), False
    rate = sum(c.direction * c.omega for c in found) / TWO_PI
    if rate > 0:
        n0 = int(np.sum(np.linalg.eigvals(a0 + a1).real > 0))
        offset = n0 - 2 * sum(c.direction * c.omega * c.tau0 / TWO_PI for c in found if c.direction) \
            + 2 * sum(c.direction for c in found if c.direction < 0)
        tau_star = max(max(c.tau0 for c in found), -offset / (2 * rate))
        return min(cap, tau_star * (1 + 1e-9) + 1e-12), tau_star <= cap
    return min(cap, max(c.tau0 for c in found) + 3 * TWO_PI / min(c.omega for c in found)), False


def _horizon(a0: np.ndarray, a1: np.ndarray) -> float:
    """Delays up to which crossings are enumerated: generous beyond any first loss of stability."""
    return 1e3 / max(1e-3, min(1.0, _scale(a0, a1)))


def _intervals(a0: np.ndarray, a1: np.ndarray, found: list[Crossing], horizon: float,
               complete: bool) -> tuple[tuple[StabilityInterval, ...], tuple[float, ...]]:
    """Stability intervals in [0, horizon] by counting roots at the crossings, confirmed by the
    spectral abscissa inside each; by the spectral abscissa of every piece where the count is
    not defined (a repeated root) or not confirmed."""
    touches = tuple(sorted(t for c in found if c.direction == 0 for t in c.delays(horizon)))
    counted = None if any(c.direction is None for c in found) else _counted(a0, a1, found, horizon, complete)
    if counted is not None and _confirmed(a0, a1, counted, horizon):
        return counted, touches
    cuts = sorted({0.0, horizon, *(t for c in found for t in c.delays(horizon))})
    out: list[StabilityInterval] = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        if spectral_abscissa(a0, a1, 0.5 * (lo + hi)) < 0:
            if out and out[-1].hi == lo and lo in touches:
                out[-1] = StabilityInterval(out[-1].lo, hi)
            else:
                out.append(StabilityInterval(lo, hi))
    return tuple(out), touches


def _counted(a0: np.ndarray, a1: np.ndarray, found: list[Crossing], horizon: float,
             complete: bool) -> tuple[StabilityInterval, ...]:
    """Pieces of [0, horizon] where no root is in the right half-plane, by counting crossings."""
    count = int(np.sum(np.linalg.eigvals(a0 + a1).real > 1e-12 * _scale(a0, a1)))
    events: dict[float, int] = {}
    for c in found:
        if not c.direction:
            continue
        for t in c.delays(horizon):
            if t == 0.0:  # on the axis at tau = 0: only a root that moves right counts from 0+
                count += 2 * max(c.direction, 0)
            else:
                events[t] = events.get(t, 0) + 2 * c.direction
    out: list[StabilityInterval] = []
    lo = 0.0
    for t in sorted(events):
        if count == 0:
            out.append(StabilityInterval(lo, t))
        count += events[t]
        lo = t
    if count == 0:
        out.append(StabilityInterval(lo, math.inf if not complete and _only_touches_left(found) else horizon))
    return tuple(out)


def _only_touches_left(found: list[Crossing]) -> bool:
    """No root ever crosses (only touches): the count of right half-plane roots never changes."""
    return all(c.direction == 0 for c in found)


def _confirmed(a0: np.ndarray, a1: np.ndarray, intervals: tuple[StabilityInterval, ...], horizon: float,
               checks: int = 6) -> bool:
    """The spectral abscissa is negative inside the first ``checks`` intervals and positive just
    past their ends (where the count says the system turns unstable)."""
    for iv in intervals[:checks]:
        hi = iv.hi if math.isfinite(iv.hi) else max(2 * iv.lo, iv.lo + 1.0)
        if spectral_abscissa(a0, a1, 0.5 * (iv.lo + min(hi, max(horizon, iv.lo + 1.0)))) >= 0:
            return False
    return True


def stability_intervals(a0: np.ndarray, a1: np.ndarray, tau_max: float) -> list[StabilityInterval]:
    """The sub-intervals of [0, tau_max] of fixed delays on which the system is stable (touch
    delays excepted), from :func:`delay_margin`."""
    return list(delay_margin(a0, a1, horizon=tau_max).intervals)
