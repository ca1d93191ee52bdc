"""Agent plant presets: the planar double integrators of the thesis."""

from __future__ import annotations

import numpy as np


def double_integrator_2d() -> tuple[np.ndarray, np.ndarray]:
    """(3.120), (4.96): state [x, y, vx, vy], input [ax, ay]."""
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    b = np.zeros((4, 2))
    b[2, 0] = b[3, 1] = 1.0
    return a, b


def double_integrator_2d_xv() -> tuple[np.ndarray, np.ndarray]:
    """(5.3): state [x, vx, y, vy], input [ax, ay]."""
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    b = np.zeros((4, 2))
    b[1, 0] = b[3, 1] = 1.0
    return a, b


MODELS = {"double_integrator_2d": double_integrator_2d, "double_integrator_2d_xv": double_integrator_2d_xv}
#: the preset's position states (plots, rendezvous, chapter 5's position output C)
MODEL_POSITIONS = {"double_integrator_2d": (0, 1), "double_integrator_2d_xv": (0, 2)}
