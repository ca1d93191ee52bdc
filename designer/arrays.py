"""Array-like arguments of the public functions: matrices, weights and plants, checked by name.

A plant may be given as matrices (A, B) or (A, B, C), or as one object with ``.A``, ``.B`` (and
``.C``) attributes, such as a ``control.StateSpace``, as python-control's ``lqr(sys, Q, R)`` takes it.
Every error is an :class:`designer.errors.InputError` naming the argument.
"""

from __future__ import annotations

import numpy as np

from designer.errors import InputError


def matrix(name: str, value, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """A finite 2-D float array; ``shape`` entries None are free."""
    try:
        out = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: not a numeric matrix ({exc})") from exc
    if out.ndim == 0:
        out = out.reshape(1, 1)
    if out.ndim != 2:
        raise InputError(f"{name}: expected a matrix (a list of rows), got an array of {out.ndim} dimensions")
    if not np.all(np.isfinite(out)):
        raise InputError(f"{name}: has entries that are not finite")
    if shape is not None:
        for axis, want in enumerate(shape):
            if want is not None and out.shape[axis] != want:
                raise InputError(f"{name}: has shape {out.shape[0]}x{out.shape[1]}, needs "
                                 f"{'x'.join('?' if w is None else str(w) for w in shape)}")
    return out


def weight(name: str, value, size: int) -> np.ndarray:
    """A square weight: a scalar means scalar * I (size x size)."""
    if np.ndim(value) == 0:
        try:
            return float(value) * np.eye(size)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name}: not a number or a matrix ({exc})") from exc
    return matrix(name, value, (size, size))


def system(args: tuple, with_c: bool = False) -> tuple[tuple[np.ndarray, ...], tuple]:
    """((A, B) or (A, B, C), the remaining arguments) from (A, B[, C], ...) or (sys, ...)."""
    names = ("A", "B", "C") if with_c else ("A", "B")
    if args and all(hasattr(args[0], k) for k in names) and not isinstance(args[0], (list, tuple, np.ndarray)):
        sys_, rest = args[0], args[1:]
        raw = [getattr(sys_, k) for k in names]
    else:
        if len(args) < len(names):
            raise InputError(f"give the plant as {', '.join(names)} matrices, or one object with "
                             f"{', '.join('.' + k for k in names)}")
        raw, rest = list(args[:len(names)]), args[len(names):]
    a = matrix("A", raw[0])
    n = a.shape[0]
    if a.shape != (n, n):
        raise InputError(f"A: must be square, got {a.shape[0]}x{a.shape[1]}")
    b = matrix("B", raw[1], (n, None))
    out = [a, b]
    if with_c:
        out.append(matrix("C", raw[2], (None, n)))
    return tuple(out), tuple(rest)


def laplacian(value, n_agents: int | None = None) -> np.ndarray:
    """A validated graph Laplacian (symmetric, zero row sums, connected)."""
    from designer import graphs

    lap = matrix("laplacian", value, (n_agents, n_agents))
    graphs.validate_laplacian(lap)
    return lap


def bind(rest: tuple, names: tuple[str, ...], given: dict) -> list:
    """The arguments ``names`` from the positional ``rest`` and the keywords ``given`` (None: not
    given), each exactly once."""
    if len(rest) > len(names):
        raise InputError(f"too many arguments: after the plant give {', '.join(names)}")
    out = list(rest) + [None] * (len(names) - len(rest))
    for k, name in enumerate(names):
        if given.get(name) is not None:
            if k < len(rest):
                raise InputError(f"{name}: given twice, by position and by keyword")
            out[k] = given[name]
        if out[k] is None:
            raise InputError(f"{name}: missing; give {', '.join(names)} after the plant")
    return out


def psd(name: str, m: np.ndarray, strict: bool) -> np.ndarray:
    """A symmetric positive (semi-)definite weight, symmetrised; InputError naming ``name``."""
    if not np.allclose(m, m.T, atol=1e-12 * max(1.0, np.abs(m).max(initial=0.0))):
        raise InputError(f"{name}: must be symmetric; make entry [i][j] equal to [j][i]")
    eig = np.linalg.eigvalsh(0.5 * (m + m.T))
    scale = max(1.0, np.abs(eig).max())
    if strict and eig[0] <= 1e-12 * scale:
        raise InputError(f"{name}: must be positive definite (smallest eigenvalue {eig[0]:.3g}); "
                         "use a positive scalar or a positive definite matrix")
    if not strict and eig[0] < -1e-10 * scale:
        raise InputError(f"{name}: must be positive semi-definite (smallest eigenvalue {eig[0]:.3g})")
    return 0.5 * (m + m.T)
