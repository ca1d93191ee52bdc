"""The delayed control law of every chapter, and its one step u = law.input(...).

Every agent i runs

    u_i = -F0 x_i(t) + F1 w_i(t - tau_ii) - G z_i + v_i,
    z_i = sum_{j in J_i} (w_i(t - tau_ij) - w_j(t - tau_ij)),

on the signal w = C x that the agents exchange: the state (C = I) in chapters 3 and 4, the
position output y in chapter 5. It covers (3.58) (F0 = K, F1 = 0, G = Phi K), (4.5) (G = H),
(5.9) (F0 = K1 C, F1 = K2, G = -beta K2, v_i = K2 d_i) and the plain LQR baseline (G = 0).
The reference simulator, the live agents and the verification of a live run all compute u
through :meth:`LinearDelayLaw.input`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class LinearDelayLaw:
    """u_i = -F0 x_i + F1 w_i(t - tau_ii) - G z_i + v_i on the exchanged signal w = C x.

    ``C`` None means the state itself (w = x); :meth:`on_outputs` rewrites a law on states as one
    on y = C x (F1 = F1' C, G = G' C), which is what a live agent can compute from the samples it
    receives.
    """

    F0: np.ndarray  # m x n, on x_i(t)
    F1: np.ndarray  # m x p, on the agent's own delayed w_i
    G: np.ndarray  # m x p, on z_i
    offsets: np.ndarray | None = None  # N x m constant inputs v_i
    C: np.ndarray | None = None  # p x n; None: w = x
    _t: tuple = field(default=(), init=False, repr=False, compare=False)
    _own: bool = field(default=False, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        f0, f1, g = (np.atleast_2d(np.asarray(m, float)) for m in (self.F0, self.F1, self.G))
        object.__setattr__(self, "F0", f0)
        object.__setattr__(self, "F1", f1)
        object.__setattr__(self, "G", g)
        if self.offsets is not None:
            object.__setattr__(self, "offsets", np.atleast_2d(np.asarray(self.offsets, float)))
        object.__setattr__(self, "_t", (f0.T.copy(), f1.T.copy(), g.T.copy()))
        object.__setattr__(self, "_own", bool(np.any(f1)))

    @property
    def uses_own(self) -> bool:
        """Whether u reads the agent's own delayed signal (F1 != 0: chapter 5)."""
        return self._own

    def offset(self, agent: int) -> np.ndarray:
        """v_i of one agent (zeros without offsets)."""
        if self.offsets is None:
            return np.zeros(self.F0.shape[0])
        return self.offsets[agent]

    def input(self, x, z, own_delayed=None, offset=None) -> np.ndarray:
        """u from x (n,) or (N, n), z and the own delayed signal (p,) or (N, p) (arrays), and v.

        Examples
        --------
        >>> law = LinearDelayLaw(F0=[[1.0, 2.0]], F1=[[0.0, 0.0]], G=[[0.5, 0.0]])
        >>> law.input(np.array([1.0, 1.0]), np.array([2.0, 0.0]))
        array([-4.])
        """
        return self.with_state(x, self.delayed_part(z, own_delayed, offset))

    def delayed_part(self, z, own_delayed=None, offset=None) -> np.ndarray:
        """-G z + F1 w_i(t - tau_ii) + v: the part of u that the current state does not enter
        (the reference simulator reuses it across RK4 stages that share a time)."""
        f0t, f1t, gt = self._t
        w = -(z @ gt)
        if own_delayed is not None and self._own:
            w = w + own_delayed @ f1t
        if offset is not None:
            w = w + offset
        return w

    def with_state(self, x, delayed_part) -> np.ndarray:
        """u = -F0 x + (the delayed part)."""
        return delayed_part - x @ self._t[0]

    def on_outputs(self, c: np.ndarray) -> "LinearDelayLaw":
        """The same law acting on y = C x: F1 = F1' C, G = G' C solved for F1', G'.

        Raises ValueError where the law needs more than the published output."""
        c = np.atleast_2d(np.asarray(c, float))
        out = []
        for mat in (self.F1, self.G):
            sol, *_ = np.linalg.lstsq(c.T, mat.T, rcond=None)
            if np.max(np.abs(sol.T @ c - mat), initial=0.0) > 1e-9 * max(1.0, np.abs(mat).max(initial=0.0)):
                raise ValueError("the control law uses more than the published output y = C x")
            out.append(sol.T)
        return LinearDelayLaw(self.F0, out[0], out[1], self.offsets, c)

    def on_states(self) -> "LinearDelayLaw":
        """The same law acting on the state (w = x): F1 C and G C."""
        if self.C is None:
            return self
        return LinearDelayLaw(self.F0, self.F1 @ self.C, self.G @ self.C, self.offsets)
