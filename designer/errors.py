"""The exceptions zennet reports to its user, under one base class.

Every message is one line that names what to change. ``label`` and ``exit_code`` are what the
``zennet`` command prints and returns for each kind: the one map from error to exit status.
"""

from __future__ import annotations


class ZennetError(Exception):
    """Base of every error zennet reports: the command line catches this one type."""

    label = "error"
    exit_code = 2


class InputError(ZennetError, ValueError):
    """Input that cannot be used: a matrix of the wrong shape, a graph the theory does not cover."""


class DesignError(ZennetError, RuntimeError):
    """A design that cannot be made from valid input (infeasible LMIs, no feasible point found)."""

    label = "design failed"


class SimulationError(ZennetError, ValueError):
    """Inputs the simulator cannot integrate (bad step, delay below the step, wrong shapes)."""

    label = "simulation failed"


class SoundnessError(ZennetError, RuntimeError):
    """A certificate that contradicts the exact analysis: a bug, never a result."""

    label = "internal error (please report)"
    exit_code = 3
