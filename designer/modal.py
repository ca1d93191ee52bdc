"""Exact reductions of the network delay system X' = A0 X + A1 X(t - tau) (3.60)-(3.62).

With A0 = I_N (x) F and A1 = -L (x) G (F = A - BK, G = B Phi K for chapter 3), the orthogonal
change X -> (V' (x) I) X, L = V Lambda V', splits the network into one n x n system per Laplacian
eigenvalue: x_l' = F x_l - lambda_l G x_l(t - tau). Stability, every LMI test of appendix B and the
exact margin split the same way (docs/readings.md#g-modal).

Inside one mode, a block-diagonal pattern shared by F and G (the decoupled x and y axes of the
planar double integrator) splits it further; identical blocks are kept once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from designer.graphs import Spectrum


@dataclass(frozen=True)
class ModalSystem:
    """The per-mode data of x_l' = F x_l - lambda_l G x_l(t - tau), lambda_l in ``spectrum``."""

    F: np.ndarray
    G: np.ndarray
    spectrum: Spectrum

    def mode(self, lam: float) -> tuple[np.ndarray, np.ndarray]:
        return self.F, -lam * self.G

    def network(self, lap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Nn x Nn matrices (3.61)-(3.62)."""
        return np.kron(np.eye(lap.shape[0]), self.F), -np.kron(lap, self.G)

    def blocks(self) -> list[np.ndarray]:
        """Index sets of the blocks shared by F and G, identical blocks kept once."""
        return unique_blocks(self.F, self.G)


#: Entries below this fraction of a matrix's largest entry count as zero in the block pattern. The
#: LMI solver leaves couplings of order 1e-14 between the decoupled axes; they are round-off.
PATTERN_RTOL = 1e-10


def block_components(*mats: np.ndarray) -> list[np.ndarray]:
    """Connected components of the joint sparsity pattern: indices that no matrix couples."""
    n = mats[0].shape[0]
    pattern = np.zeros((n, n), dtype=bool)
    for m in mats:
        pattern |= np.abs(m) > PATTERN_RTOL * max(np.abs(m).max(initial=0.0), 1e-300)
    pattern |= pattern.T
    label = -np.ones(n, dtype=int)
    comps: list[np.ndarray] = []
    for start in range(n):
        if label[start] >= 0:
            continue
        stack, members = [start], []
        label[start] = len(comps)
        while stack:
            i = stack.pop()
            members.append(i)
            for j in np.flatnonzero(pattern[i] & (label < 0)):
                label[j] = len(comps)
                stack.append(int(j))
        comps.append(np.array(sorted(members)))
    return comps


def unique_blocks(*mats: np.ndarray) -> list[np.ndarray]:
    """Block index sets with repeats removed (blocks equal in every matrix, in index order)."""
    kept: list[np.ndarray] = []
    for idx in block_components(*mats):
        sub = [m[np.ix_(idx, idx)] for m in mats]
        if not any(len(k) == len(idx) and all(np.array_equal(m[np.ix_(k, k)], s)
                                              for m, s in zip(mats, sub)) for k in kept):
            kept.append(idx)
    return kept
