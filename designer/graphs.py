"""Undirected communication graphs, their Laplacians and Laplacian spectra.

The Laplacian L = D - Adj of an undirected connected graph is symmetric positive semi-definite with
zero row sums and rank N - 1 (section 3.2.1). Every Laplacian is validated before use (docs/readings.md#g-laplacian: a
misprinted Laplacian can look fine to ``eigvalsh``, which reads one triangle only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from designer.errors import InputError

TOPOLOGIES = ("ring", "path", "complete", "star", "edges")


class GraphError(InputError):
    """A graph or Laplacian that the theory does not cover (directed, disconnected, malformed)."""


@dataclass(frozen=True)
class Spectrum:
    """Distinct Laplacian eigenvalues with their multiplicities, ascending (lambda_1 = 0 first)."""

    values: tuple[float, ...]
    multiplicities: tuple[int, ...]

    @property
    def all_values(self) -> np.ndarray:
        """Every eigenvalue, repeated by multiplicity."""
        return np.repeat(np.asarray(self.values), self.multiplicities)

    @property
    def nonzero(self) -> tuple[float, ...]:
        return tuple(v for v in self.values if v > 0.0)

    @property
    def lambda_max(self) -> float:
        return self.values[-1]

    @property
    def algebraic_connectivity(self) -> float:
        return self.nonzero[0]


def edges_for(topology: str, n: int) -> list[tuple[int, int]]:
    """Undirected edge list of a named topology on n nodes (0-based)."""
    if topology == "ring":
        return [(i, (i + 1) % n) for i in range(n)] if n > 2 else [(0, 1)]
    if topology == "path":
        return [(i, i + 1) for i in range(n - 1)]
    if topology == "complete":
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    if topology == "star":
        return [(0, j) for j in range(1, n)]
    raise GraphError(f"unknown topology {topology!r}; use one of {', '.join(TOPOLOGIES)}")


def laplacian_from_edges(n: int, edges: list[tuple[int, int]] | list[list[int]]) -> np.ndarray:
    """L = D - Adj for an undirected simple graph; duplicate edges are an error, not a weight."""
    lap = np.zeros((n, n))
    seen: set[tuple[int, int]] = set()
    for e in edges:
        if len(e) != 2:
            raise GraphError(f"edge {list(e)} must have two node indices")
        i, j = int(e[0]), int(e[1])
        if not (0 <= i < n and 0 <= j < n):
            raise GraphError(f"edge {[i, j]} names a node outside 0..{n - 1}")
        if i == j:
            raise GraphError(f"edge {[i, j]} is a self-loop")
        key = (min(i, j), max(i, j))
        if key in seen:
            raise GraphError(f"edge {[i, j]} is listed twice")
        seen.add(key)
        lap[i, j] -= 1.0
        lap[j, i] -= 1.0
        lap[i, i] += 1.0
        lap[j, j] += 1.0
    return lap


def laplacian(topology: str, n: int, edges: list | None = None) -> np.ndarray:
    """Laplacian of a named topology, or of an explicit undirected edge list."""
    if n < 2:
        raise GraphError(f"a network needs n >= 2 agents, got {n}")
    if topology == "edges":
        if not edges:
            raise GraphError("topology 'edges' needs a non-empty edge list")
        lap = laplacian_from_edges(n, edges)
    else:
        lap = laplacian_from_edges(n, edges_for(topology, n))
    validate_laplacian(lap)
    return lap


def validate_laplacian(lap: np.ndarray, tol: float = 1e-12) -> None:
    """Symmetric, zero row sums, non-positive off-diagonal, connected; raise GraphError otherwise."""
    lap = np.asarray(lap, dtype=float)
    if lap.ndim != 2 or lap.shape[0] != lap.shape[1]:
        raise GraphError(f"a Laplacian must be square, got shape {lap.shape}")
    if not np.allclose(lap, lap.T, atol=tol):
        i, j = np.argwhere(~np.isclose(lap, lap.T, atol=tol))[0]
        raise GraphError(f"Laplacian is not symmetric (entry [{i},{j}]): the graph must be undirected")
    off = lap - np.diag(np.diag(lap))
    if (off > tol).any():
        raise GraphError("Laplacian has a positive off-diagonal entry")
    rows = np.abs(lap.sum(axis=1))
    if (rows > tol * max(1.0, np.abs(lap).max())).any():
        raise GraphError(f"Laplacian row {int(np.argmax(rows))} does not sum to zero")
    if not is_connected(lap):
        raise GraphError("graph is disconnected: every agent must be reachable (rank L = N - 1)")


def is_connected(lap: np.ndarray) -> bool:
    """Breadth-first search on the off-diagonal pattern."""
    n = lap.shape[0]
    adj = (np.abs(lap) > 0) & ~np.eye(n, dtype=bool)
    seen = np.zeros(n, dtype=bool)
    seen[0] = True
    frontier = [0]
    while frontier:
        nxt = np.flatnonzero(adj[frontier].any(axis=0) & ~seen)
        seen[nxt] = True
        frontier = list(nxt)
    return bool(seen.all())


def max_degree(lap: np.ndarray) -> int:
    """delta_max(G), the largest vertex degree."""
    return int(round(float(np.max(np.diag(lap)))))


def neighbours(lap: np.ndarray, i: int) -> list[int]:
    """The set J_i of (3.2): the agents that agent i exchanges relative information with."""
    return [int(j) for j in np.flatnonzero(lap[i] < 0)]


def closed_form_eigenvalues(topology: str, n: int) -> np.ndarray | None:
    """Exact Laplacian eigenvalues of the named topologies (None for an explicit edge list)."""
    k = np.arange(n)
    if topology == "ring":
        return np.sort(2.0 - 2.0 * np.cos(2.0 * np.pi * k / n)) if n > 2 else np.array([0.0, 2.0])
    if topology == "path":
        return np.sort(2.0 - 2.0 * np.cos(np.pi * k / n))
    if topology == "complete":
        return np.array([0.0] + [float(n)] * (n - 1))
    if topology == "star":
        return np.array([0.0] + [1.0] * (n - 2) + [float(n)])
    return None


def spectrum(lap: np.ndarray, topology: str = "edges", decimals: int = 10) -> Spectrum:
    """Distinct eigenvalues (merged to ``decimals``) and multiplicities of a validated Laplacian.

    Named topologies use their closed forms, so that N = 5000 needs no dense eigensolver; the tests
    check the closed forms against ``numpy.linalg.eigvalsh``.
    """
    vals = closed_form_eigenvalues(topology, lap.shape[0])
    if vals is None:
        vals = np.linalg.eigvalsh(lap)
    vals = np.where(np.abs(vals) < 10.0 ** (-decimals + 1), 0.0, vals)
    distinct: list[float] = []
    mult: list[int] = []
    for v in np.sort(vals):
        if distinct and abs(v - distinct[-1]) <= 10.0 ** (-decimals) * max(1.0, abs(v)) * 10:
            mult[-1] += 1
        else:
            distinct.append(float(v))
            mult.append(1)
    return Spectrum(tuple(distinct), tuple(mult))
