"""Tri-state LMI feasibility, solved with cvxpy and Clarabel on the homogeneous problem.

docs/readings.md#g-homogeneous: the delay-stability LMIs are homogeneous in their decision variables, so a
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
        """Solve with Clarabel on the compiled problem and judge the point (module docstring).

        The problem is compiled once (cvxpy's DPP data); each check applies the parameters, hands
        that data to Clarabel directly, as cvxpy's own ``solve`` would, and checks the returned
        point on the compiled LMIs' own matrices, F_k(x*) = s_k + t* I for the cone slacks s = b - A x*:
        cvxpy's unpacking of the solution, half of a small check's time, is skipped."""
        start = time.perf_counter()
        try:
            data, _, _ = self.problem.get_problem_data(SOLVER)
            solution = _clarabel(data)
        except (cp.error.SolverError, ValueError, RuntimeError) as exc:  # numerical breakdown: not a verdict
            return LmiCheck(Verdict.UNKNOWN, None, f"solver error: {exc}", time.perf_counter() - start)
        seconds = time.perf_counter() - start
        status = _status(str(solution.status))
        x = np.asarray(solution.x, dtype=float)
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or not np.all(np.isfinite(x)):
            return LmiCheck(Verdict.UNKNOWN, None, status, seconds)
        t = -float(data["c"] @ x)  # the objective is max t: c = -e_t
        if t > 0 and self._certified(data, x, t):  # a verified point proves feasibility, whatever the status
            return LmiCheck(Verdict.FEASIBLE, t, status, seconds)
        return LmiCheck(Verdict.UNKNOWN, t, status, seconds)

    def _certified(self, data: dict, x: np.ndarray, t: float) -> bool:
        """Independent check of the returned point: every F_k(x*) is positive definite, with
        F_k(x*) - t* I the cone slack of LMI k in the compiled problem (numpy's eigenvalues)."""
        dims = data["dims"]
        slack = data["b"] - data["A"] @ x
        offset = dims.zero + dims.nonneg
        for k in dims.psd:
            m = k * (k + 1) // 2
            block = unsvec(slack[offset:offset + m], k) + t * np.eye(k)
            offset += m
            if not np.all(np.isfinite(block)) or np.linalg.eigvalsh(block)[0] <= self.feasible_eig:
                return False
        return True


def unsvec(v: np.ndarray, k: int) -> np.ndarray:
    """The symmetric k x k matrix of Clarabel's PSD triangle: the upper triangle column by column,
    off-diagonal entries scaled by sqrt(2)."""
    out = np.zeros((k, k))
    iu = np.triu_indices(k)
    order = np.lexsort((iu[0], iu[1]))  # column-major: by column, then row
    rows, cols = iu[0][order], iu[1][order]
    vals = np.where(rows == cols, v, v / np.sqrt(2.0))
    out[rows, cols] = vals
    out[cols, rows] = vals
    return out


def _status(name: str) -> str:
    """Clarabel's status name as cvxpy's status, by cvxpy's own map (the one map)."""
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    return CLARABEL.STATUS_MAP.get(name, cp.SOLVER_ERROR)


def _clarabel(data: dict):
    """Clarabel on cvxpy's problem data, with the settings cvxpy's own solve uses (DefaultSettings,
    quiet, ``SOLVER_OPTIONS``)."""
    import clarabel
    import scipy.sparse as sp
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones

    q = data["c"]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in SOLVER_OPTIONS.items():
        setattr(settings, key, value)
    p = sp.csc_array((q.size, q.size))
    solver = clarabel.DefaultSolver(p, q, sp.csc_array(data["A"]), data["b"], dims_to_solver_cones(data["dims"]),
                                    settings)
    return solver.solve()
