"""What the Rerun view of a run shows, computed from the scenario and its design (no Rerun here).

One :class:`ViewLayout` serves the live view, the replays and ``zennet simulate``: the agents'
colours and labels (one qualitative palette, the same as the PNG figures'), the graph's edges, the
targets (the origin for chapters 3 and 4, the formation slots for chapter 5), fixed 2-D bounds from
the initial spread, the delay lines to draw (target, exact margin, certified bounds), and the
design panel's table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from designer import graphs

#: the convergence band: 2 % of the initial spread (the settling criterion drawn in the view)
BAND = 0.02


def palette(n: int) -> list[tuple[int, int, int]]:
    """n distinct qualitative colours: matplotlib's tab10, then tab20, then evenly spaced hues."""
    from matplotlib import colormaps

    if n <= 20:
        cmap = colormaps["tab10" if n <= 10 else "tab20"]  # listed: cmap(i) is its i-th colour
        rgb = [cmap(i)[:3] for i in range(n)]
    else:
        rgb = [colormaps["hsv"](i / n)[:3] for i in range(n)]
    return [tuple(int(round(255 * c)) for c in col) for col in rgb]


@dataclass(frozen=True)
class ViewLayout:
    n: int
    positions: tuple[int, ...]  # state indices of the planar position
    edges: tuple[tuple[int, int], ...]
    targets: np.ndarray  # N x 2: where each agent should end (the origin, or its formation slot)
    formation: bool  # chapter 5: targets are slots
    bounds: tuple[tuple[float, float], tuple[float, float]]  # fixed x and y ranges of the positions view
    spread: float  # the largest initial distance to the target
    delay_lines: tuple[tuple[str, float], ...]  # (label, seconds): target, exact margin, certified bounds
    applied: float | None  # the fixed delay the run applies (None: time-varying)
    duration: float
    design_rows: tuple[tuple[str, ...], ...]
    rate_hz: float = 200.0

    @property
    def colors(self) -> list[tuple[int, int, int]]:
        return palette(self.n)

    @property
    def labels(self) -> list[str]:
        return [f"agent {i}" for i in range(self.n)]

    @property
    def band(self) -> float:
        """log10 of the convergence band (2 % of the initial spread)."""
        return math.log10(max(BAND * self.spread, 1e-300))

    def distance(self, agent: int, p) -> float:
        """log10 of the agent's distance to its target (the convergence plot)."""
        d = float(np.linalg.norm(np.asarray(p, float)[:2] - self.targets[agent]))
        return math.log10(max(d, 1e-12))


def plane2(p: np.ndarray) -> np.ndarray:
    """(N, k) positions as (N, 2): a 1-D position drawn on y = 0."""
    p = np.atleast_2d(np.asarray(p, float))
    return np.hstack([p, np.zeros_like(p)]) if p.shape[1] == 1 else p[:, :2]


def layout_for(scenario, design, applied: float | None = None, bounds_pad: float = 0.15) -> ViewLayout:
    """The layout of a run of ``scenario`` with the design.json ``design`` (a DesignedLaw)."""
    sc = scenario
    n, pos = sc.graph.n, tuple(sc.agent.positions)
    x0 = sc.run.initial_states(n, sc.agent.A.shape[0], sc.agent.positions)
    p0 = plane2(x0[:, list(pos)])
    formation = design.targets is not None
    targets = plane2(design.targets[:, list(pos)]) if formation else np.zeros((n, 2))
    pts = np.vstack([p0, targets])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = 0.5 * max(float(np.max(hi - lo)), 1e-6) * (1 + 2 * bounds_pad)
    mid = 0.5 * (lo + hi)
    edges = tuple((i, j) for i in range(n) for j in graphs.neighbours(sc.graph.laplacian, i) if i < j)
    if applied is None:
        applied = design.design_tau if design.design_tau is not None and not sc.delay.overridden else (
            sc.delay.params.get("tau") if sc.delay.kind == "fixed" and not sc.delay.per_link else None)
    return ViewLayout(n, pos, edges, targets, formation,
                      ((mid[0] - half, mid[0] + half), (mid[1] - half, mid[1] + half)),
                      float(np.max(np.linalg.norm(p0 - targets, axis=1))), _delay_lines(design, applied),
                      None if applied is None else float(applied), sc.run.duration,
                      tuple(design_table(design.document, applied)), sc.run.rate_hz)


def _delay_lines(design, applied: float | None) -> tuple[tuple[str, float], ...]:
    doc = design.document
    lines: list[tuple[str, float]] = []
    if applied is not None:
        lines.append(("target delay", float(applied)))
    stable = design.stable_delays
    if design.exact_margin is not None and math.isfinite(design.exact_margin):
        lines.append(("exact margin", design.exact_margin))
    elif stable is not None and design.exact_margin is None:
        lines += [("stable from", stable[0]), ("stable up to", stable[1])]
    for key, val in (doc.get("delay_bounds") or {}).items():
        if key != "exact" and isinstance(val, (int, float)):
            lines.append((f"bound {key}", float(val)))
    return tuple(lines)


def sig(x, digits: int = 4) -> str:
    """A number to ``digits`` significant digits ("-" for none, "inf" for infinity)."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.{digits}g}"


def design_table(doc: dict, applied: float | None) -> list[tuple[str, str, str]]:
    """The design panel's rows (figure, value, applied delay as a share of it): each delay figure to
    4 significant digits."""
    rows = [("method", f"`{doc.get('method')}`", "")]
    if doc.get("method") == "delayed_output_feedback":
        rows += [("k1, k2", f"{sig(doc.get('k1'))}, {sig(doc.get('k2'))}", ""),
                 ("decay rate certified", f"{sig(doc.get('alpha_certified'))} 1/s", ""),
                 ("decay rate exact", f"{sig(doc.get('alpha_exact'))} 1/s", "")]
        interval = doc.get("stable_tau_interval")
        if interval:
            rows.append(("stable for fixed delays", f"{sig(interval[0])} to {sig(interval[1])} s", ""))
    if applied is not None:
        rows.append(("applied delay", f"{sig(applied)} s", ""))
    for key, val in (doc.get("delay_bounds") or {}).items():
        if val is None:
            continue
        label = "exact delay margin" if key == "exact" else f"bound {key}"
        share = f"{100 * applied / val:.0f} %" if applied is not None and isinstance(val, (int, float)) and val > 0 else ""
        rows.append((label, f"{sig(val if not isinstance(val, str) else math.inf)} s", share))
    return rows


def markdown_table(rows, title: str, header: tuple[str, ...] = ("", "")) -> str:
    width = max(len(r) for r in rows)
    head = list(header) + [""] * (width - len(header))
    lines = [f"### {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * width]
    lines += ["| " + " | ".join(list(r) + [""] * (width - len(r))) + " |" for r in rows]
    return "\n".join(lines)


def verification_rows(report: dict) -> list[tuple[str, str]]:
    """The verification summary for the design panel: the verdict, each check, the counts."""
    verdict = {True: "verified", False: "NOT verified"}[bool(report.get("verified"))]
    rows = [("verdict", f"**{verdict}**")]
    for name, ok in (report.get("checks") or {}).items():
        rows.append((name, {True: "passed", False: "**failed**", None: "not judged"}[ok]))
    rows += [("late ticks", str(report.get("late_ticks"))), ("lost samples", str(report.get("lost_samples"))),
             ("fidelity (deviation / spread)", sig(report.get("fidelity_deviation"), 3)),
             ("settling time", f"{sig(report.get('settling_time'), 3)} s")]
    return rows
