"""``zennet simulate``: the offline reference run of a scenario, its MCAP, summary and figures."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from agents.figure_worker import FigureWorker
from agents.designs import DesignedLaw, load_design, run_design, write_design
from agents.methods import family
from agents.recording import McapRecorder
from agents.scenario import Scenario, ScenarioError
from agents.view_layout import sig
from designer import graphs, metrics
from designer.simulator import DelayInput, Trajectory, simulate_law
from zennet import delay_models


def design_on_the_fly(scenario: Scenario, say) -> DesignedLaw:
    """What a run reports: the gains and the exact margin (``zennet design`` gives the LMI bounds);
    chapter 5 runs its DIRECT search, which it says on the terminal."""
    note = family(scenario.design.method).design_note(scenario)
    if note:
        say(note)
    return DesignedLaw(scenario, run_design(scenario, say, quick=True))


def directed_links(lap: np.ndarray) -> tuple[tuple[int, int], ...]:
    """Every (receiver i, sender j) with j in J_i."""
    return tuple((i, j) for i in range(lap.shape[0]) for j in graphs.neighbours(lap, i))


def link_delay_models(scenario: Scenario, duration: float) -> dict:
    """Independent realisations per directed link (i <- j) and per own delay (i, i), for per_link
    scenarios: the one definition that the simulator and the live agents share."""
    base = scenario.delay.model(horizon=duration)
    n = scenario.graph.n
    return delay_models.per_link_models(base, list(directed_links(scenario.graph.laplacian)) + [(i, i) for i in range(n)],
                                        seed=scenario.delay.params.get("seed", scenario.run.seed))


def link_delays(scenario: Scenario, design_tau: float | None):
    """(i, j) -> the delay model of link j -> i (j == i: the agent's own delayed output) as the live
    agents' delay lines hold it: chapter 5's designed delay (unless --tau overrode it), else the
    scenario's realisation (per link, or shared), the same as the reference simulator's."""
    duration = scenario.run.duration
    if design_tau is not None and not scenario.delay.overridden:
        fixed = delay_models.FixedDelay(design_tau)
        return lambda i, j: fixed
    if scenario.delay.per_link:
        models = link_delay_models(scenario, duration)
        return lambda i, j: models[(i, j)]
    return lambda i, j: scenario.delay.model(duration)


def delay_input(scenario: Scenario, duration: float, tau: float | None = None) -> DelayInput:
    """The [delay] section as simulator input; ``tau`` overrides it with a fixed delay."""
    if tau is not None:
        return DelayInput.fixed(tau)
    base = scenario.delay.model(horizon=duration)
    if not scenario.delay.per_link:
        return DelayInput(base.tau_min, base.tau_max, shared=base)
    links = directed_links(scenario.graph.laplacian)
    n = scenario.graph.n
    models = link_delay_models(scenario, duration)
    link_models = [models[link] for link in links]
    own_models = [models[(i, i)] for i in range(n)]
    return DelayInput(base.tau_min, base.tau_max, links=links,
                      per_link=lambda t: np.array([m(t) for m in link_models]),
                      own=lambda t: np.array([m(t) for m in own_models]))


def run(scenario: Scenario, design: DesignedLaw, relative: bool = True, tau: float | None = None,
        duration: float | None = None) -> Trajectory:
    """The reference trajectory. Chapter 5's delay is its designed one unless ``tau`` overrides it."""
    duration = duration or scenario.run.duration
    a, b = scenario.agent.A, scenario.agent.B
    x0 = scenario.run.initial_states(scenario.graph.n, a.shape[0], scenario.agent.positions)
    if tau is None and design.design_tau is not None:
        tau = scenario.delay.params["tau"] if scenario.delay.overridden else design.design_tau
    return simulate_law(a, b, design.law(relative), scenario.graph.laplacian, x0, duration, scenario.run.dt,
                        delay_input(scenario, duration, tau))


def score(scenario: Scenario, design: DesignedLaw, traj: Trajectory) -> dict:
    """summary.json figures; the cost is (3.8) for chapter 3, (4.16) for chapter 4 (Q2 = 0) and the
    unweighted integral of |X - X_f|^2 + |U|^2 for chapter 5."""
    d = scenario.design
    targets = design.targets
    pos = list(scenario.agent.positions)
    return metrics.summary(traj.t, traj.x, traj.u, d.Q1, d.Q2, d.R, scenario.graph.laplacian, pos,
                           None if targets is None else targets[:, pos])


def record_grid(traj: Trajectory, rate_hz: float | None) -> np.ndarray:
    """The steps written to trajectory.mcap: those on the live run's tick grid k / rate_hz (so that
    live and simulated files line up tick for tick), or every step (``rate_hz`` None)."""
    if rate_hz is None:
        return np.arange(len(traj.t))
    ticks = np.arange(int(np.floor(traj.t[-1] * rate_hz + 1e-9)) + 1) / rate_hz
    return np.unique(np.clip(np.round(ticks / traj.dt).astype(int), 0, len(traj.t) - 1))


def record(path: Path, scenario: Scenario, design: DesignedLaw, traj: Trajectory, run_id: str,
           every_step: bool = False) -> None:
    """Write the trajectory in the shared MCAP layout: every agent on the live tick grid
    (``[run] rate_hz``), or at every integration step with ``every_step``."""
    lap = scenario.graph.laplacian
    n_agents = lap.shape[0]
    neigh = {i: graphs.neighbours(lap, i) for i in range(n_agents)}
    link_index = {link: e for e, link in enumerate(traj.links)}
    # a diverged run (NaN, inf) is written with the standard library's encoder, which keeps them
    finite = all(np.isfinite(a).all() for a in (traj.t, traj.x, traj.u, traj.z, traj.tau))
    with McapRecorder(path, "simulated", run_id, range(n_agents), scenario.source,
                      design.document, finite=finite) as rec:
        for tick, k in enumerate(record_grid(traj, None if every_step else scenario.run.rate_hz)):
            t = float(traj.t[k])
            for i in range(n_agents):
                samples = []
                for j in neigh[i]:
                    tau = float(traj.tau[k] if not traj.links else traj.tau[k, link_index[(i, j)]])
                    samples.append({"sender": j, "seq": None, "sample_time": t - tau, "age": tau, "target": tau})
                rec.tick(i, tick, t, traj.x[k, i], traj.u[k, i], traj.z[k, i], samples)


def parse_sweep(text: str) -> np.ndarray:
    """'a:b:c' -> a, a + c, ..., b (inclusive within round-off)."""
    try:
        a, b, c = (float(v) for v in text.split(":"))
    except ValueError as exc:
        raise ScenarioError(f"--sweep-delay: expected START:STOP:STEP, e.g. 0:0.3:0.01, got {text!r}") from exc
    if not (a >= 0 and b >= a and c > 0):
        raise ScenarioError("--sweep-delay: need 0 <= START <= STOP and STEP > 0")
    return np.round(a + c * np.arange(int(math.floor((b - a) / c + 1e-9)) + 1), 12)


def sweep(scenario: Scenario, design: DesignedLaw, taus: np.ndarray, say) -> dict:
    """Fig. 3.22: J against a fixed tau with relative information, and the plain LQR line."""
    if not design.family.stable_without_delay:
        raise ScenarioError("--sweep-delay: chapter 5 loops are unstable without their delay; sweep "
                            "chapter 3 or 4 designs")
    dt = scenario.run.dt
    base = score(scenario, design, run(scenario, design, relative=False, tau=0.0))["cost"]
    rows = []
    for tau in taus:
        tau_f = float(tau)
        if 0 < tau_f < dt:
            raise ScenarioError(f"--sweep-delay: tau = {tau_f:g} s is below run.dt = {dt:g} s")
        s = score(scenario, design, run(scenario, design, relative=True, tau=tau_f))
        rows.append({"tau": tau_f, "cost": s["cost"], "converged": s["converged"]})
        say(f"  tau = {tau_f:.4f} s  J = {s['cost'] if s['cost'] is None else round(s['cost'], 3)}")
    crossover = None
    for lo, hi in zip(rows[:-1], rows[1:]):
        if lo["cost"] is not None and hi["cost"] is not None and lo["cost"] <= base < hi["cost"]:
            f = (base - lo["cost"]) / (hi["cost"] - lo["cost"])
            crossover = lo["tau"] + f * (hi["tau"] - lo["tau"])
            break
    return {"scenario": scenario.name, "duration": scenario.run.duration, "cost_without_relative": base,
            "exact_margin": design.exact_margin, "crossover_tau": crossover, "rows": rows}


def _reference_run(scenario: Scenario, design: DesignedLaw, outdir: Path, tau: float | None,
                   duration: float | None, every_step: bool, worker: FigureWorker | None) -> dict:
    """The run, its figures handed to ``worker``, the baseline, trajectory.mcap and summary.json."""
    start = time.perf_counter()
    traj = run(scenario, design, relative=True, tau=tau, duration=duration)
    sim_seconds = time.perf_counter() - start
    if worker is not None:
        pos = list(scenario.agent.positions)
        targets = None if design.targets is None else design.targets[:, pos[:2]]
        worker.draw("trajectory_figures", traj, pos, outdir, scenario.name, targets)
    summary = score(scenario, design, traj)
    applied = tau if tau is not None else design.design_tau
    summary.update({
        "scenario": scenario.name, "method": design.method,
        "delay_kind": "fixed" if applied is not None else scenario.delay.kind,
        "tau": applied if applied is not None else scenario.delay.params.get("tau"),
        "per_link": scenario.delay.per_link and applied is None, "duration": float(traj.t[-1]),
        "dt": traj.dt, "exact_margin": design.exact_margin, "simulation_seconds": sim_seconds,
    })
    if design.family.stable_without_delay:  # without z a chapter 5 loop is not stabilisable
        baseline = run(scenario, design, relative=False, tau=tau, duration=duration)
        summary["baseline_without_relative"] = score(scenario, design, baseline)
    else:
        summary["stable_tau_interval"] = design.document.get("stable_tau_interval")
        summary["final_formation"] = traj.x[-1][:, list(scenario.agent.positions)].tolist()
    record(outdir / "trajectory.mcap", scenario, design, traj, run_id=f"{scenario.name}-sim", every_step=every_step)
    (outdir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main(scenario: Scenario, outdir: Path, design_file: Path | None, tau: float | None,
         duration: float | None, sweep_spec: str | None, worker: FigureWorker | None, say,
         every_step: bool = False) -> dict:
    """The reference run (or with ``sweep_spec`` the delay sweep) into ``outdir``; ``worker``, started
    by the caller as early as it can, draws the figures (None: no figures)."""
    outdir.mkdir(parents=True, exist_ok=True)
    scenario.copy_data_files(outdir)
    if sweep_spec is not None:
        return _delay_sweep(scenario, outdir, design_file, sweep_spec, worker, say)
    design = _design(scenario, outdir, design_file, say)
    summary = _reference_run(scenario, design, outdir, tau, duration, every_step, worker)
    if worker is not None:
        worker.wait()
    return summary


def _design(scenario: Scenario, outdir: Path, design_file: Path | None, say) -> DesignedLaw:
    """The design given (``--design``) or made now, written to the output's design.json."""
    design = load_design(design_file, scenario) if design_file else design_on_the_fly(scenario, say)
    write_design(outdir / "design.json", design.document)
    return design


def _delay_sweep(scenario: Scenario, outdir: Path, design_file: Path | None, sweep_spec: str,
                 worker: FigureWorker | None, say) -> dict:
    """``--sweep-delay``: Fig. 3.22's curve, sweep.json and sweep.png."""
    design = _design(scenario, outdir, design_file, say)
    taus = parse_sweep(sweep_spec)
    say(f"sweeping {len(taus)} delays ({scenario.run.duration:g} s each)")
    curve = sweep(scenario, design, taus, say)
    (outdir / "sweep.json").write_text(json.dumps(curve, indent=2) + "\n")
    if worker is not None:
        worker.draw("sweep_plot", curve, outdir / "sweep.png")
        worker.wait()
    crossover = "none in the range" if curve["crossover_tau"] is None else f"{sig(curve['crossover_tau'])} s"
    say(f"crossover (relative information stops paying off): {crossover}; exact margin {design.exact_margin:.4f} s")
    return curve
