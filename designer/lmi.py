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
import functools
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
        self._values: dict = {}  # Parameter -> value for the next check
        self._program = None  # cvxpy's compiled (parametrized) cone program, after the first check

    def set(self, values: dict) -> None:
        """Parameter values for the next check ({cvxpy Parameter: array-like}). The first check
        sets them through cvxpy, which validates them, and compiles; later checks apply them to the
        compiled program directly."""
        self._values.update((par, np.asarray(value, float)) for par, value in values.items())

    def set_cvxpy_values(self) -> None:
        """Give every cvxpy Parameter its current value (validated), e.g. for ``problem.solve()``."""
        for par, value in self._values.items():
            par.value = value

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
            data = self.problem_data()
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

    def problem_data(self) -> dict:
        """Clarabel's data (c, A, b, dims) at the current parameter values: cvxpy's
        ``get_problem_data`` on the first call, afterwards :class:`_AffineData` on what it compiled
        (the same arrays, to the bit, without validating each value or re-running cvxpy's chain)."""
        if self._program is None:
            self.set_cvxpy_values()
            data, _, _ = self.problem.get_problem_data(SOLVER)
            self._program = _AffineData(data["param_prob"], data)
            return data
        return self._program(self._values)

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


class _AffineData:
    """Clarabel's (c, A, b) as the affine function of the parameters that cvxpy compiled for a DPP
    problem: its reduced tensor times the parameter vector gives the data of A and b in one
    sparse product, laid out by cvxpy's own CSC structure. This is what cvxpy's
    ``ParamConeProg.apply_parameters`` and ``ConicSolver.apply`` compute, without the column
    slicing and the conversions around it; tests/designer/test_lmi.py holds it to cvxpy's data
    bit for bit. The objective (max t) has no parameter, so c is the first call's."""

    def __init__(self, program, first: dict) -> None:
        import scipy.sparse as sp
        from cvxpy.cvxcore.python import canonInterface
        from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones

        if sp.csc_array(program.q)[:, :-1].nnz:  # columns: the parameters, then the constant
            raise ValueError("the objective depends on a parameter: the compiled c cannot be reused")
        self._vector = canonInterface.get_parameter_vector
        self.program = program
        program.reduced_A.cache(False)
        indices, indptr, shape = program.reduced_A.problem_data_index
        n = shape[1] - 1  # the last column is the offset b
        self._cut = int(indptr[n])
        self._a_index = (indices[:self._cut], indptr[:n + 1])
        self._b_rows = indices[self._cut:]
        self._shape = (shape[0], n)
        self._c, self._dims = first["c"], first["dims"]
        self._cones = dims_to_solver_cones(self._dims)
        self._params = {par.id: par for par in program.parameters}

    def __call__(self, values: dict) -> dict:
        import scipy.sparse as sp

        prog = self.program
        by_id = {i: values[par] for i, par in self._params.items()}
        vec = self._vector(prog.total_param_size, prog.param_id_to_col, prog.param_id_to_size, by_id.__getitem__)
        flat = prog.reduced_A.reduced_mat @ vec
        b = np.zeros(self._shape[0])
        b[self._b_rows] = flat[self._cut:]
        a = sp.csc_array((-flat[:self._cut], *self._a_index), shape=self._shape)
        return {"c": self._c, "A": a, "b": b, "dims": self._dims, "cones": self._cones}


def unsvec(v: np.ndarray, k: int) -> np.ndarray:
    """The symmetric k x k matrix of Clarabel's PSD triangle: the upper triangle column by column,
    off-diagonal entries scaled by sqrt(2)."""
    rows, cols, diagonal = _triangle(k)
    out = np.zeros((k, k))
    vals = np.where(diagonal, v, v / np.sqrt(2.0))
    out[rows, cols] = vals
    out[cols, rows] = vals
    return out


@functools.lru_cache(maxsize=64)
def _triangle(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and diagonal mask of the svec triangle, column by column."""
    iu = np.triu_indices(k)
    order = np.lexsort((iu[0], iu[1]))  # column-major: by column, then row
    rows, cols = iu[0][order], iu[1][order]
    return rows, cols, rows == cols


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
    cones = data.get("cones") or dims_to_solver_cones(data["dims"])
    return clarabel.DefaultSolver(_zero_objective(q.size), q, sp.csc_array(data["A"]), data["b"], cones,
                                  _settings()).solve()


@functools.lru_cache(maxsize=1)
def _settings():
    """One settings object for every solve (each solver copies it)."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in SOLVER_OPTIONS.items():
        setattr(settings, key, value)
    return settings


@functools.lru_cache(maxsize=64)
def _zero_objective(size: int):
    import scipy.sparse as sp

    return sp.csc_array((size, size))
