"""PNG figures of a run (matplotlib, headless): Figs 3.2-3.5 and 3.22 of the thesis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from designer.simulator import Trajectory


def _subplots(*grid: int, **kw):
    """(figure, axes) drawn with Agg: a bare Figure, without pyplot's global state or its import."""
    fig = Figure(figsize=kw.pop("figsize"))
    return fig, fig.subplots(*grid, **kw)


def trajectory_figures(traj: Trajectory, positions: list[int], outdir: Path, title: str,
                       targets: np.ndarray | None = None) -> list[Path]:
    """x-y paths (Fig. 3.2), positions against time (Fig. 3.3), control effort per axis (Figs 3.4-3.5),
    and with formation ``targets`` (N x 2 positions) the formation reached (Figs 5.3, 5.11)."""
    out = []
    n_agents = traj.x.shape[1]
    if len(positions) >= 2:
        fig, ax = _subplots(figsize=(6, 6))
        for i in range(n_agents):
            p = traj.x[:, i, positions[:2]]
            ax.plot(p[:, 0], p[:, 1], label=f"agent {i}")
            ax.plot(p[0, 0], p[0, 1], "o", color=ax.lines[-1].get_color())
        ax.set(xlabel="x", ylabel="y", title=f"{title}: paths")
        ax.axis("equal")
        ax.legend(fontsize="small")
        out.append(_save(fig, outdir / "paths.png"))
    if targets is not None and len(positions) >= 2:
        fig, ax = _subplots(figsize=(6, 6))
        final = traj.x[-1][:, positions[:2]]
        ring = np.vstack([targets, targets[:1]])
        ax.plot(ring[:, 0], ring[:, 1], "k:", label="desired formation")
        ax.plot(targets[:, 0], targets[:, 1], "kx", markersize=10)
        for i in range(n_agents):
            p = traj.x[:, i, positions[:2]]
            ax.plot(p[:, 0], p[:, 1], alpha=0.5)
            ax.plot(final[i, 0], final[i, 1], "o", color=ax.lines[-1].get_color(), label=f"agent {i} at t = {traj.t[-1]:g} s")
        ax.set(xlabel="x", ylabel="y", title=f"{title}: formation")
        ax.axis("equal")
        ax.legend(fontsize="small")
        out.append(_save(fig, outdir / "formation.png"))
    fig, axes = _subplots(len(positions), 1, figsize=(8, 2.5 * len(positions)), sharex=True, squeeze=False)
    for row, idx in enumerate(positions):
        for i in range(n_agents):
            axes[row, 0].plot(traj.t, traj.x[:, i, idx], label=f"agent {i}")
        axes[row, 0].set(ylabel=f"state {idx}")
    axes[0, 0].set_title(f"{title}: positions")
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize="small", ncol=2)
    out.append(_save(fig, outdir / "positions.png"))
    m = traj.u.shape[2]
    for j in range(m):
        fig, ax = _subplots(figsize=(8, 3))
        for i in range(n_agents):
            ax.plot(traj.t, traj.u[:, i, j], label=f"agent {i}")
        ax.set(xlabel="t [s]", ylabel=f"u[{j}]", title=f"{title}: control effort, input {j}")
        ax.legend(fontsize="small", ncol=2)
        out.append(_save(fig, outdir / f"control_{j}.png"))
    return out


def sweep_plot(curve: dict, path: Path) -> Path:
    """Fig. 3.22: J against tau, with and without relative information, and the exact margin."""
    taus = np.array([r["tau"] for r in curve["rows"]])
    costs = np.array([np.nan if r["cost"] is None else r["cost"] for r in curve["rows"]])
    fig, ax = _subplots(figsize=(7, 4))
    ax.plot(taus, costs, "o-", label="with relative information")
    ax.axhline(curve["cost_without_relative"], linestyle=":", color="k", label="without relative information")
    margin = curve["exact_margin"]
    if np.isfinite(margin):
        ax.axvline(margin, color="r", linestyle="--", label=f"exact delay margin {margin:.4f} s")
    if curve["crossover_tau"] is not None:
        ax.axvline(curve["crossover_tau"], color="g", linestyle="-.", label=f"crossover {curve['crossover_tau']:.3f} s")
    ax.set_yscale("log")
    ax.set(xlabel="tau [s]", ylabel=f"J over {curve['duration']:g} s", title=f"{curve['scenario']}: cost against delay")
    ax.legend(fontsize="small")
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    """Fixed margins in inches (room for a title, tick labels and axis labels) instead of
    tight_layout, whose extra text layout pass took a third of the drawing time."""
    width, height = fig.get_size_inches()
    rows = len({ax.get_subplotspec().rowspan.start for ax in fig.axes})
    fig.subplots_adjust(left=0.85 / width, right=1 - 0.2 / width, bottom=0.55 / height,
                        top=1 - 0.4 / height, hspace=0.3 / max(rows, 1) * rows)
    fig.savefig(path, dpi=110)
    return path


def live_sweep_plot(doc: dict, curves: dict | None, path: Path) -> Path:
    """``zennet sweep``: the decay rate of the live runs and of the reference simulator against the
    axis, with (on a delay axis) the exact decay rate of the continuous loop and of the sampled-data
    loop the agents run, and vertical lines at the margins and the certified bounds."""
    rows = doc["points"]
    axis = rows[0]["axis"] if rows else (doc["axis"] or "tau")
    fig, ax = _subplots(figsize=(8, 4.5))
    if curves is not None and axis == "tau":
        ax.plot(curves["tau"], curves["continuous"], "-", color="0.35", lw=1.2, label="continuous loop (exact)")
        ax.plot(curves["tau"], curves["sampled"], "-", color="tab:orange", lw=1.2, drawstyle="steps-mid",
                label=f"sampled-data loop at {doc['rate_hz']:g} Hz (exact)")
    pts = [r for r in rows if r["axis"] == axis]
    ref = [(r["value"], r["reference"]["decay_rate"]) for r in pts if r["reference"]["decay_rate"] is not None]
    live = [(r["value"], r["decay_rate"]) for r in pts if r["decay_rate"] is not None]
    if ref:
        ax.plot(*zip(*ref), "o", mfc="none", color="0.2", ms=7, label="reference simulator")
    if live:
        ax.plot(*zip(*live), "o", color="tab:blue", ms=4, label="live runs (Zenoh, verified)" if all(
            r["verified"] for r in pts) else "live runs")
    ax.axhline(0.0, color="k", lw=0.6)
    if axis == "tau":
        _margin_lines(ax, doc)
    ax.set(xlabel={"tau": "fixed delay tau [s]", "loss": "sample loss probability",
                   "jitter": "delay jitter amplitude [s]"}[axis],
           ylabel="decay rate [1/s] (> 0: converges)",
           title=f"{doc['scenario']}: live {'delay' if axis == 'tau' else axis} sweep")
    ax.legend(fontsize="x-small", loc="best")
    return _save(fig, path)


def _margin_lines(ax, doc: dict) -> None:
    lines = [("exact margin (continuous)", doc.get("exact_margin"), "tab:red", "--"),
             ("sampled-data margin", doc.get("sampled_data_margin"), "tab:orange", "--"),
             ("live margin", doc.get("live_margin"), "tab:green", "-")]
    lines += [(f"bound {k}", v, "0.6", ":") for k, v in (doc.get("delay_bounds") or {}).items()]
    for label, x, color, style in lines:
        if isinstance(x, (int, float)) and np.isfinite(x) and x > 0:
            ax.axvline(x, color=color, ls=style, lw=1.0, label=f"{label} {x:.4g} s")
