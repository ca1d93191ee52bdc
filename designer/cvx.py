"""cvxpy, imported on first use: ``from designer import cvx as cp``.

Importing cvxpy costs about 1.8 s (it pulls in scipy.stats). The LMI modules are imported by
everything that loads a scenario or a design, the agent processes included, which never solve an
LMI; with this module they start without it, and a restarted agent rejoins its run sooner.
The first attribute read (``cp.Variable``) imports cvxpy under the import lock (PEP 562)."""

from __future__ import annotations


def __getattr__(name: str):
    import cvxpy

    return getattr(cvxpy, name)
