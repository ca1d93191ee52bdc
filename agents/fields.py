"""Readers of scenario fields (TOML values): each checks one value and names the field when it fails.

Every rejection is a :class:`ScenarioError` whose message is one line: the field, what is wrong,
and how to fix it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from designer import arrays
from designer.errors import InputError


class ScenarioError(InputError):
    """A scenario file that cannot be used; the message names the field and the fix."""


def section(doc: dict, key: str, required: bool = True) -> dict:
    val = doc.get(key)
    if val is None:
        if required:
            raise ScenarioError(f"[{key}]: section missing; add a [{key}] table (see configs/ch3_ring5.toml)")
        return {}
    if not isinstance(val, dict):
        raise ScenarioError(f"{key}: must be a table [{key}], not a {type(val).__name__}")
    return val


def no_unknown(section: str, table: dict, allowed: tuple[str, ...]) -> None:
    for k in table:
        if k not in allowed:
            where = f"{section}.{k}" if section else k
            raise ScenarioError(f"{where}: unknown key; allowed here: {', '.join(allowed)}")


def number(field: str, val: Any) -> float:
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise ScenarioError(f"{field}: expected a number, got {val!r}")
    if not math.isfinite(val):
        raise ScenarioError(f"{field}: must be finite, got {val!r}")
    return float(val)


def integer(field: str, val: Any) -> int:
    if isinstance(val, bool) or not isinstance(val, int):
        raise ScenarioError(f"{field}: expected a whole number, got {val!r}")
    return int(val)


def flag(field: str, val: Any) -> bool:
    if not isinstance(val, bool):
        raise ScenarioError(f"{field}: expected true or false, got {val!r}")
    return val


def choice(field: str, val: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(val, str) or val not in choices:
        raise ScenarioError(f"{field}: unknown value {val!r}; use one of {', '.join(choices)}")
    return val


def matrix(field: str, val: Any, shape: tuple[int, int] | None = None,
           square_size: int | None = None) -> np.ndarray:
    """A nested list, or a scalar meaning scalar * I (square_size x square_size)."""
    if isinstance(val, (int, float)) and not isinstance(val, bool):
        if square_size is None:
            raise ScenarioError(f"{field}: give a matrix as a nested list, e.g. [[0, 1], [0, 0]]")
        return number(field, val) * np.eye(square_size)
    if not isinstance(val, list) or not val or not all(isinstance(r, list) for r in val):
        raise ScenarioError(f"{field}: expected a nested list of rows, e.g. [[1, 0], [0, 1]]")
    width = len(val[0])
    if width == 0 or any(len(r) != width for r in val):
        raise ScenarioError(f"{field}: rows have different lengths; every row needs {width} entries")
    out = np.array([[number(f"{field}[{i}][{j}]", x) for j, x in enumerate(r)] for i, r in enumerate(val)])
    want = shape or ((square_size, square_size) if square_size is not None else None)
    if want is not None and out.shape != want:
        raise ScenarioError(f"{field}: has shape {out.shape[0]}x{out.shape[1]}, needs {want[0]}x{want[1]}")
    return out


def psd(field: str, m: np.ndarray, strict: bool) -> np.ndarray:
    """A symmetric positive (semi-)definite weight, symmetrised."""
    try:
        return arrays.psd(field, m, strict)
    except InputError as exc:
        raise ScenarioError(str(exc)) from exc


def positive(field: str, val: Any) -> float:
    x = number(field, val)
    if not x > 0:
        raise ScenarioError(f"{field}: must be > 0, got {x}")
    return x


def interval(field: str, val: Any) -> tuple[float, float]:
    if not isinstance(val, list) or len(val) != 2:
        raise ScenarioError(f"{field}: give a search range [low, high], e.g. {field.split('.')[-1]} = [1, 15]")
    lo, hi = number(f"{field}[0]", val[0]), number(f"{field}[1]", val[1])
    if not 0 < lo < hi:
        raise ScenarioError(f"{field}: need 0 < low < high, got [{lo}, {hi}]")
    return lo, hi
