"""Tri-state LMI feasibility, solved with cvxpy and Clarabel on the homogeneous problem.

ERRATA.md, "General": the delay-stability LMIs are homogeneous in their decision variables, so a
strict system F_k(x) > 0, k = 1..K, is feasible iff the normalised problem

    maximise t   subject to   t I <= F_k(x),  k = 1..K,   sum_k trace F_k(x) <= 1

has t* > 0 (the trace normalisation bounds t; one cone per LMI). The verdict is

- FEASIBLE   when the returned point passes an independent numpy eigenvalue check (every F_k(x*)
             has a positive smallest eigenvalue): the point itself is the proof, so a solve that
             Clarabel calls "optimal_inaccurate" still counts when its point verifies;
- UNKNOWN    otherwise: "not certified" (any status, a solver error, t* in the noise band, or a
             point that fails the eigenvalue check).

Infeasibility is not decided here. x = 0, t = 0 is always feasible, so t* >= 0 and a negative t*
never proves anything; the proof would be a dual certificate Z_k >= 0, not all zero, with
sum_k <Z_k, F_k(x)> = 0 for every x (the theorem of alternatives). For these delay LMIs the best
such Z (max s with Z_k >= s I) has s* = -t*, about -1e-10, at every uncertified delay tried: the
certificates are singular, and a singular Z cannot be checked in floating point. So UNKNOWN is
the only other verdict the solver gives; INFEASIBLE is kept for what eigenvalues decide (a loop
unstable without delay). An UNKNOWN is never reported as a bound.
"""

from __future__ import annotations

import enum
import time
import warnings
from dataclasses import dataclass
from typing import Sequence

from designer import cvx as cp
import numpy as np

SOLVER = "CLARABEL"
#: One thread: Clarabel's threaded factorisation made repeated solves differ in the last digits,
#: which moved "unknown" verdicts near the boundary from run to run. One thread is deterministic.
SOLVER_OPTIONS = {"max_threads": 1}


class Verdict(str, enum.Enum):
    FEASIBLE = "feasible"
    INFEASIBLE = "infeasible"
    UNKNOWN = "unknown"


@dataclass(frozen=True)
class LmiCheck:
    """One feasibility test: the verdict, the normalised margin t*, solver status and wall time."""

    verdict: Verdict
    margin: float | None
    status: str
    seconds: float


def solver_info() -> dict[str, str]:
    """Name and version of the LMI solver stack, for design.json."""
    import clarabel

    return {"name": SOLVER, "clarabel": clarabel.__version__, "cvxpy": cp.__version__}


def sym_bmat(upper: Sequence[Sequence[object]], sizes: Sequence[int] | None = None) -> cp.Expression:
    """Symmetric block matrix from its upper triangle (None or 0 for zero blocks).

    ``upper[i][j]`` for j >= i gives block (i, j); block (j, i) is its transpose, so the result is
    symmetric by construction, never by averaging away an assembly mistake. ``sizes`` gives the
    block sizes when they cannot be read off the blocks.
    """
    k = len(upper)
    sizes = list(sizes) if sizes is not None else _block_sizes(upper)
    rows = []
    for i in range(k):
        row = []
        for j in range(k):
            blk = upper[i][j] if j >= i else upper[j][i]
            if blk is None or (isinstance(blk, (int, float)) and blk == 0):
                row.append(np.zeros((sizes[i], sizes[j])))
            else:
                row.append(blk if j >= i else blk.T)
        rows.append(row)
    return cp.bmat(rows)


def _block_sizes(upper: Sequence[Sequence[object]]) -> list[int]:
    k = len(upper)
    sizes = [0] * k
    for i in range(k):
        for j in range(i, k):
            blk = upper[i][j]
            if blk is None or isinstance(blk, (int, float)):
                continue
            sizes[i] = blk.shape[0]
            sizes[j] = blk.shape[1]
    if 0 in sizes:
        raise ValueError("every block row of sym_bmat needs at least one sized block")
    return sizes


class StrictLmiSystem:
    """A strict LMI system F_k(x) > 0 whose parameters may change between solves (cvxpy DPP).

    Build once, set the cvxpy parameters, call :meth:`check`; repeated solves reuse the compiled
    problem, which is what makes bisection cheap.
    """

    def __init__(self, positive: Sequence[cp.Expression], feasible_eig: float = 1e-9) -> None:
        self._positive = list(positive)
        self._t = cp.Variable()
        cons = [f >> self._t * np.eye(f.shape[0]) for f in self._positive]
        cons.append(sum(cp.trace(f) for f in self._positive) <= 1)  # normalisation: bounds t
        self.problem = cp.Problem(cp.Maximize(self._t), cons)
        self.feasible_eig = feasible_eig

    @property
    def size(self) -> int:
        """Number of scalar decision variables (t excluded)."""
        total = 0
        for v in self.problem.variables():
            if v is self._t:
                continue
            k = v.shape[0]
            total += k * (k + 1) // 2 if v.attributes.get("symmetric") else v.size
        return total

    def check(self) -> LmiCheck:
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():  # "inaccurate" is a status here, turned into UNKNOWN
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=SOLVER, **SOLVER_OPTIONS)
            status = str(self.problem.status)
        except cp.error.SolverError as exc:  # numerical breakdown: not a verdict
            return LmiCheck(Verdict.UNKNOWN, None, f"solver error: {exc}", time.perf_counter() - start)
        seconds = time.perf_counter() - start
        t = self._t.value
        if t is None or status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return LmiCheck(Verdict.UNKNOWN, None if t is None else float(t), status, seconds)
        t = float(t)
        if t > 0 and self._certified():  # a verified point proves feasibility, whatever the status
            return LmiCheck(Verdict.FEASIBLE, t, status, seconds)
        return LmiCheck(Verdict.UNKNOWN, t, status, seconds)

    def _certified(self) -> bool:
        """Independent check of the returned point: every F_k(x*) is positive definite."""
        for f in self._positive:
            val = np.asarray(f.value, dtype=float)
            if not np.all(np.isfinite(val)):
                return False
            val = 0.5 * (val + val.T)
            if np.linalg.eigvalsh(val)[0] <= self.feasible_eig:
                return False
        return True
