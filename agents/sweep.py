"""``zennet sweep``: live runs along one axis (delay, loss or jitter), beside the theory.

Each point is a full ``zennet launch`` (agent processes over Zenoh, verified as always) in its own
run directory ``SWEEPDIR/points/<axis>=<value>/``, with the reference simulator on the same
scenario and delay beside it. ``--find-margin`` bisects on live runs for the smallest fixed delay at
which the emulated network stops converging. The rule: a run converges when the decay rate fitted
on its deviation from the targets (:func:`designer.metrics.decay_rate`, after the first 30 % of the
run) is positive; the runs are long enough (``MARGIN_RUN_S``) for the rate one tick past the
sampled-data margin of the thesis ring (-0.008 1/s at 200 Hz) to tell against the rate one tick
before it (+0.064 1/s). The live margin is set beside the exact margin of the loop the agents run
(:func:`designer.sampled_data.sampled_data_margin`) and of the continuous loop, and the certified
bounds. Outputs: ``sweep.json`` (written after every point), ``sweep.png``, a table.

A sweep run again on the same SWEEPDIR skips the points that finished and verified; Ctrl-C stops
the current point cleanly and keeps the others.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from agents.designs import DesignedLaw, load_design, run_design, write_design
from agents.files import write_json
from agents.scenario import Scenario, ScenarioError, apply_overrides, load
from agents.view_layout import sig

AXES = ("tau", "loss", "jitter")
#: the length of each live run of --find-margin (see the module docstring)
MARGIN_RUN_S = 30.0


@dataclass(frozen=True)
class SweepSpec:
    config: Path
    sweep_dir: Path
    axis: str | None  # None: --find-margin only
    values: tuple[float, ...]
    duration: float | None = None
    rate: float | None = None
    agents: int | None = None
    rerun: str = "off"
    jobs: int = 1
    find_margin: bool = False
    tol: float = 0.002
    jitter_kind: str = "uniform"

    def overrides(self, axis: str | None = None, value: float | None = None, duration: float | None = None) -> dict:
        """The launch's overrides at one point (and the base ones: duration, rate, agents)."""
        out = {k: v for k, v in (("duration", duration or self.duration), ("rate_hz", self.rate),
                                 ("agents", self.agents)) if v is not None}
        if axis == "tau":
            out["tau"] = float(value)
        elif axis == "loss":
            out["loss"] = float(value)
        elif axis == "jitter":
            out["jitter"] = {"amplitude": float(value), "kind": self.jitter_kind}
        return out


def parse_range(flag: str, text: str) -> tuple[float, ...]:
    """'A:B:STEP' -> A, A + STEP, ..., B (inclusive within round-off); one-line errors name the flag."""
    try:
        a, b, step = (float(v) for v in text.split(":"))
    except ValueError as exc:
        raise ScenarioError(f"{flag}: expected START:STOP:STEP, e.g. 0.1:0.2:0.01, got {text!r}") from exc
    if not (math.isfinite(a) and math.isfinite(b) and step > 0 and b >= a >= 0):
        raise ScenarioError(f"{flag}: need 0 <= START <= STOP and STEP > 0, got {text!r}")
    if flag == "--loss" and b >= 1:
        raise ScenarioError(f"--loss: the loss probabilities must be below 1, got STOP = {b:g}")
    n = int(math.floor((b - a) / step + 1e-9)) + 1
    if n > 200:
        raise ScenarioError(f"{flag}: {n} points; give a larger STEP (at most 200 points, each a live run)")
    return tuple(float(v) for v in np.round(a + step * np.arange(n), 12))


def point_name(axis: str, value: float) -> str:
    return f"{axis}={value:.6g}"


def _launch_cmd(spec: SweepSpec, design: Path, rundir: Path, overrides: dict) -> list[str]:
    cmd = [sys.executable, "-m", "agents.cli", "launch", str(spec.config), "-o", str(rundir), "--design", str(design),
           "--rerun", spec.rerun, "-q"]
    flags = {"duration": "--duration", "rate_hz": "--rate", "agents": "--agents", "tau": "--tau", "loss": "--loss"}
    for key, flag in flags.items():
        if key in overrides:
            cmd += [flag, repr(overrides[key])]
    if "jitter" in overrides:
        cmd += ["--jitter", f"{overrides['jitter']['amplitude']!r}:{overrides['jitter']['kind']}"]
    return cmd


def reference_row(scenario: Scenario, design: DesignedLaw) -> dict:
    """The reference simulator on the point's scenario and delay: converged, decay rate, cost."""
    from agents import simulate as sim

    traj = sim.run(scenario, design)
    s = sim.score(scenario, design, traj)
    rate = s["decay_rate"]
    return {"converged": rate is not None and rate > 0, "decay_rate": rate, "cost": s["cost"],
            "settling_time": s["settling_time"]}


def run_point(spec: SweepSpec, design_path: Path, axis: str, value: float, duration: float | None = None) -> dict:
    """One live run at one point of the axis, verified, with the reference beside it (point.json)."""
    rundir = spec.sweep_dir / "points" / point_name(axis, value)
    done = rundir / "point.json"
    if done.exists():
        row = json.loads(done.read_text())
        if row.get("verified") and row.get("duration") == (duration or spec.duration):
            return {**row, "skipped": True}  # finished and verified by an earlier run of this sweep
    overrides = spec.overrides(axis, value, duration)
    start = time.monotonic()
    proc = subprocess.run(_launch_cmd(spec, design_path, rundir, overrides), capture_output=True, text=True)
    wall = time.monotonic() - start
    report_path = rundir / "report.json"
    if not report_path.exists():
        raise ScenarioError(f"{axis} = {value:g}: the launch wrote no report (exit {proc.returncode}): "
                            + (proc.stderr.strip().splitlines() or ["no message"])[-1])
    report = json.loads(report_path.read_text())
    scenario = apply_overrides(load(spec.config), overrides)
    design = load_design(design_path, scenario)
    rate = report.get("decay_rate")
    row = {"axis": axis, "value": value, "converged": rate is not None and rate > 0, "decay_rate": rate,
           "cost": report.get("cost"), "settling_time": report.get("settling_time"),
           "late_ticks": report.get("late_ticks"), "late_samples": report.get("late_samples"),
           "lost_samples": report.get("lost_samples"), "delay_error_ms": report.get("delay_error_ms"),
           "verified": bool(report.get("verified")), "checks": report.get("checks"), "rundir": str(rundir),
           "wall_s": wall, "duration": duration or spec.duration, "exit_code": proc.returncode,
           "reference": reference_row(scenario, design)}
    write_json(done, row)
    return row


class SweepInterrupted(Exception):
    """Ctrl-C during a point: that point stopped cleanly, the sweep stops, the finished points stay."""


@dataclass(frozen=True)
class _LawLoop:
    """The plant, graph and law of a design.json, as designer.sampled_data takes them."""

    A: np.ndarray
    B: np.ndarray
    law: object
    laplacian: np.ndarray


def theory(scenario: Scenario, design: DesignedLaw) -> dict:
    """The continuous exact margin (or stable interval), the sampled-data margin at the run's rate
    with the scenario's interpolation and phases, and the certified bounds."""
    from designer.sampled_data import sampled_data_margin

    sc = scenario
    stable = design.stable_delays
    horizon = 1.5 * (stable[1] if stable is not None and math.isfinite(stable[1]) else 1.0)
    phases = [sc.run.phase(i, sc.graph.n) for i in range(sc.graph.n)]
    loop = _LawLoop(sc.agent.A, sc.agent.B, design.law(), sc.graph.laplacian)
    sd = sampled_data_margin(loop, sc.run.rate_hz, interpolation=sc.delay.interpolation, phases=phases,
                             tau_max=horizon)
    bounds = {k: v for k, v in (design.document.get("delay_bounds") or {}).items() if k != "exact" and v is not None}
    return {"exact_margin": design.exact_margin, "stable_tau_interval": None if stable is None else list(stable),
            "window": not design.family.stable_without_delay,
            "sampled_data_margin": sd.tau, "sampled_data_intervals": [list(iv) for iv in sd.intervals],
            "delay_bounds": bounds, "rate_hz": sc.run.rate_hz, "interpolation": sc.delay.interpolation,
            "horizon": horizon}


def _run_points(spec: SweepSpec, design: Path, axis: str, values, duration, say, rows: list, save) -> None:
    """Every value of the axis (``jobs`` at a time), each row saved as it comes, with progress."""
    start, todo = time.monotonic(), list(values)

    def one(value: float) -> dict:
        return run_point(spec, design, axis, value, duration)

    with ThreadPoolExecutor(max_workers=max(1, spec.jobs)) as pool:
        for k, row in enumerate(pool.map(one, todo), 1):
            rows.append(row)
            save()
            elapsed = time.monotonic() - start
            left = elapsed / k * (len(todo) - k)
            say(f"[{k}/{len(todo)}] {axis} = {row['value']:g}: {'converges' if row['converged'] else 'does NOT converge'}"
                f", decay rate {_num(row['decay_rate'])} 1/s (reference {_num(row['reference']['decay_rate'])}), "
                f"{'verified' if row['verified'] else 'NOT verified'}, "
                + ("done before" if row.get("skipped") else f"{row['wall_s']:.0f} s")
                + (f"; about {left / 60:.1f} min left" if k < len(todo) else ""))
            if row.get("exit_code") == 130:
                raise SweepInterrupted(f"interrupted at {axis} = {row['value']:g}")


def _num(x) -> str:
    return "-" if x is None else f"{x:+.4f}"


def _interval(iv) -> str:
    """(lo, hi) of the stable delays, 4 significant digits ("-" without one)."""
    return "-" if not iv else f"({sig(iv[0])}, {sig(iv[1])})"


def _edge(spec: SweepSpec, design: Path, lo: float, hi: float, stable_below: bool, duration: float, say,
          rows: list, save) -> tuple[float, float]:
    """Bisection on live runs between lo and hi (the side of the stable delays given) to ``tol``:
    (the last delay that converged, the first that did not)."""
    while hi - lo > spec.tol:
        mid = round(0.5 * (lo + hi), 9)
        row = run_point(spec, design, "tau", mid, duration)
        rows.append(row)
        save()
        say(f"bisection [{lo:.4f}, {hi:.4f}] s: tau = {mid:.4f} s {'converges' if row['converged'] else 'does not'}"
            f" (decay rate {_num(row['decay_rate'])} 1/s, {'verified' if row['verified'] else 'NOT verified'})")
        if row["converged"] == stable_below:
            lo = mid
        else:
            hi = mid
    return (lo, hi) if stable_below else (hi, lo)


def find_margin(spec: SweepSpec, design: Path, th: dict, say, rows: list, save) -> dict:
    """The live margin: the bracket [converges, does not] of each edge of the stable delays, to tol.
    The brackets start from the continuous loop's margin and are checked live at both ends."""
    duration = spec.duration or MARGIN_RUN_S
    period = 1.0 / th["rate_hz"]
    interval = th["stable_tau_interval"] or [0.0, th["exact_margin"]]
    upper = interval[1]

    def converges(tau: float) -> bool:
        row = run_point(spec, design, "tau", round(tau, 9), duration)
        rows.append(row)
        save()
        say(f"bracket: tau = {tau:.4f} s {'converges' if row['converged'] else 'does not'}")
        return row["converged"]

    lo, hi = max(period, 0.5 * upper if interval[0] == 0 else 0.5 * (interval[0] + upper)), 1.2 * upper
    while not converges(lo) and lo > period:
        lo = max(period, 0.5 * lo)
    while converges(hi):
        lo, hi = hi, 1.25 * hi
    top = _edge(spec, design, lo, hi, True, duration, say, rows, save)
    out = {"live_margin": top[1], "live_margin_bracket": list(top), "live_stable_from": None}
    if th["window"]:  # stable on a window: its lower edge too (below it the loop does not converge)
        low = max(period, 0.25 * interval[0])
        if converges(low):
            out["live_stable_from"] = low  # down to the smallest delay tried: no lower edge above it
        else:
            bottom = _edge(spec, design, low, lo, False, duration, say, rows, save)
            out["live_stable_from"], out["live_lower_bracket"] = bottom[0], [bottom[1], bottom[0]]
    out["margin_run_s"] = duration
    return out


def _design(spec: SweepSpec, say) -> tuple[Scenario, DesignedLaw, Path]:
    """SWEEPDIR/design.json (designed once, with every certified bound; reused when it fits)."""
    scenario = apply_overrides(load(spec.config), spec.overrides())
    path = spec.sweep_dir / "design.json"
    if path.exists():
        try:
            return scenario, load_design(path, scenario), path
        except ScenarioError:
            pass  # another scenario's: designed again
    say(f"designing {scenario.name} (every certified bound; once per sweep directory)")
    doc = run_design(scenario, say)
    spec.sweep_dir.mkdir(parents=True, exist_ok=True)
    write_design(path, doc)
    return scenario, DesignedLaw(scenario, doc), path


def sweep(spec: SweepSpec, say) -> dict:
    """The sweep of the module docstring; returns the sweep.json document."""
    start = time.monotonic()
    scenario, design, design_path = _design(spec, say)
    th = theory(scenario, design)
    say(f"theory at {th['rate_hz']:g} Hz ({th['interpolation']}): sampled-data margin {th['sampled_data_margin']:.4f} s, "
        f"exact (continuous) margin {sig(th['exact_margin'])} s, stable delays {_interval(th['stable_tau_interval'])} s")
    rows: list[dict] = []
    doc = {"config": str(spec.config), "scenario": scenario.name, "axis": spec.axis, "rate_hz": th["rate_hz"],
           "duration_s": spec.duration or scenario.run.duration, "jobs": spec.jobs, "points": rows,
           "live_margin": None, **{k: th[k] for k in ("sampled_data_margin", "exact_margin", "delay_bounds")},
           "theory": th}

    def save() -> None:
        write_json(spec.sweep_dir / "sweep.json", {**doc, "wall_s": time.monotonic() - start})

    try:
        if spec.axis is not None:
            _run_points(spec, design_path, spec.axis, spec.values, spec.duration, say, rows, save)
        if spec.find_margin:
            say(f"finding the live margin to {1e3 * spec.tol:g} ms ({spec.duration or MARGIN_RUN_S:g} s runs)")
            doc.update(find_margin(spec, design_path, th, say, rows, save))
    except (SweepInterrupted, KeyboardInterrupt) as exc:
        doc["interrupted"] = str(exc) or "interrupted"
        say(f"interrupted: {len(rows)} points kept in {spec.sweep_dir}; run the sweep again to go on")
    doc["wall_s"] = time.monotonic() - start
    save()
    _figure(spec, doc, scenario, design, th)
    return doc


def _figure(spec: SweepSpec, doc: dict, scenario: Scenario, design: DesignedLaw, th: dict) -> None:
    from agents import figures
    from designer.sampled_data import LiftedLoop

    curves = None
    taus = [r["value"] for r in doc["points"] if r["axis"] == "tau"]
    if taus:
        loop = LiftedLoop(scenario.agent.A, scenario.agent.B, design.law(), scenario.graph.laplacian,
                          th["rate_hz"], th["interpolation"], [scenario.run.phase(i, scenario.graph.n)
                                                               for i in range(scenario.graph.n)])
        grid = np.linspace(max(1e-3, 0.8 * min(taus)), max(taus) * 1.05, 120)
        curves = {"tau": grid, "continuous": [loop.continuous_rate(t) for t in grid],
                  "sampled": [loop.rate(t) for t in grid]}
    figures.live_sweep_plot(doc, curves, spec.sweep_dir / "sweep.png")
