"""The thesis examples as inputs for tests (inputs only: every expected number is computed)."""

from __future__ import annotations

import numpy as np

from designer import graphs
from designer.distributed_lqr import Chapter3Spec
from designer.models import double_integrator_2d  # noqa: F401  (re-exported for the tests)


def thesis_spec(**overrides) -> Chapter3Spec:
    """Section 3.6: five agents on the ring (3.121), Q1 = 10 I, Q2 = 25 I, R = I."""
    a, b = double_integrator_2d()
    kw = dict(A=a, B=b, laplacian=graphs.laplacian("ring", 5), Q1=10 * np.eye(4), Q2=25 * np.eye(4),
              R=np.eye(2), topology="ring")
    kw.update(overrides)
    return Chapter3Spec(**kw)


#: (3.134), the dense topology of Fig. 3.23, as printed (with the row that (4.108) misprints).
DENSE_LAPLACIAN = np.array([
    [2, -1, 0, 0, -1],
    [-1, 3, -1, -1, 0],
    [0, -1, 3, -1, -1],
    [0, -1, -1, 3, -1],
    [-1, 0, -1, -1, 3],
], dtype=float)
