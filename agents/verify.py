"""``zennet replay RUN --verify``: re-execute a live run from its MCAP files and score it.

Checks (all must hold for ``verified``):
1. control law: u_k recomputed from the logged state and the logged samples used equals the logged
   u_k (max |du| at float round-off);
2. plant: re-integrating each plant (ZOH over the logged step) from the logged inputs reproduces
   the logged states;
3. causality: no sample was used earlier than its target delay (age >= target); the applied
   delay error |age - target| is reported (p50/p99/max) with the late and stale counts;
4. integrity: every sample used exists in its sender's own log with the same sample time and value;
   samples the receivers never got (lost) are counted;
5. fidelity: against the reference simulator on the same scenario and fixed delay, the largest
   position deviation relative to the initial spread, within ``FIDELITY_TOL``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from agents.designs import load_design
from agents.recording import read_run
from agents.launch import load_run_scenario
from designer import graphs, metrics
from designer.discretize import ZohPlant

#: Live runs are sampled-data (ZOH at rate_hz) with real jitter; the offline reference integrates the
#: continuous loop. Measured on the thesis ring (200 Hz, tau = 0.14 s, 6 s): 0.0035 of the initial
#: spread, largest in the first transient. The tolerance leaves a factor of about 6.
FIDELITY_TOL = 0.02
ROUND_OFF = 1e-9


def _agent_logs(rundir: Path, n: int) -> dict[int, dict]:
    out = {}
    for i in range(n):
        path = rundir / f"agent-{i}.mcap"
        if path.exists():
            rec = read_run(path)
            out[i] = {"t": rec.t[i], "x": rec.x[i], "u": rec.u[i], "z": rec.z[i], "used": rec.used[i]}
    return out


def verify(rundir: Path) -> dict:
    from agents import simulate as sim

    scenario = load_run_scenario(rundir)
    design = load_design(rundir / "design.json", scenario)
    law = design.law()
    from agents.agent import output_law

    c = scenario.agent.C
    f1_out, g_out = output_law(law, c)
    n = scenario.graph.n
    logs = _agent_logs(rundir, n)
    plant = ZohPlant(scenario.agent.A, scenario.agent.B)
    du_max, dx_max, errors, early, stale, lost = 0.0, 0.0, [], 0, 0, 0
    missing = [i for i in range(n) if i not in logs]
    integrity_bad = 0
    interpolated = scenario.delay.interpolation == "linear"
    x_init = scenario.run.initial_states(n, scenario.agent.A.shape[0], scenario.agent.positions)
    for i, log in logs.items():
        offset = np.zeros(scenario.agent.B.shape[1]) if law.offsets is None else np.asarray(law.offsets[i])
        t, x, u, used = log["t"], log["x"], log["u"], log["used"]
        for k in range(len(t)):
            z = np.zeros(c.shape[0])
            own_d = None
            pairs: dict = {}
            for s in used[k]:
                if s["sender"] != i:
                    errors.append(abs(s["age"] - s["target"]))
                    early += s["age"] < s["target"] - ROUND_OFF
                    stale += bool(s.get("stale"))
                if s["for"] == "own":
                    own_d = np.asarray(s["value"])
                else:
                    pairs.setdefault(s["for"], {})["own" if s["sender"] == i else "nb"] = np.asarray(s["value"])
                sender = logs.get(s["sender"])
                if s["seq"] is None:  # the initial-state history x(theta) = x(0), theta < 0
                    integrity_bad += not (s["sample_time"] < 0 and np.array_equal(
                        c @ x_init[s["sender"]], np.asarray(s["value"])))
                elif sender is not None:
                    seq = s["seq"]
                    ok = seq < len(sender["t"]) and sender["t"][seq] == s["sample_time"]
                    if ok and not interpolated:  # held samples are used as sent, bit for bit
                        ok = np.array_equal(c @ sender["x"][seq], np.asarray(s["value"]))
                    integrity_bad += not ok
            for p in pairs.values():
                if "own" in p and "nb" in p:
                    z += p["own"] - p["nb"]
            u_re = -law.F0 @ x[k] - g_out @ z + offset
            if own_d is not None:
                u_re = u_re + f1_out @ own_d
            du_max = max(du_max, float(np.max(np.abs(u_re - u[k]))))
            if k + 1 < len(t):
                x_re = plant.step(x[k], u[k], t[k + 1] - t[k])
                dx_max = max(dx_max, float(np.max(np.abs(x_re - x[k + 1])) / max(1.0, np.max(np.abs(x[k])))))
    late_ticks = 0
    for i in logs:  # the agents' own counters
        path = rundir / f"agent-{i}.json"
        counters = json.loads(path.read_text()) if path.exists() else {}
        lost += sum(link.get("lost", 0) for link in counters.get("links", {}).values())
        late_ticks += counters.get("late_ticks", 0)
    err = np.array(errors) * 1e3 if errors else np.zeros(1)
    # 5. fidelity against the reference simulator (same scenario, same delay schedule)
    traj = sim.run(scenario, design, relative=True)
    pos = list(scenario.agent.positions)
    spread = float(np.max(np.abs(traj.x[0][:, pos])))
    dev = 0.0
    for i, log in logs.items():
        idx = np.clip(np.round(log["t"] / traj.dt).astype(int), 0, len(traj.t) - 1)
        dev = max(dev, float(np.max(np.abs(log["x"][:, pos] - traj.x[idx, i][:, pos]))) / spread)
    # the run's own figures, on the common ticks of all agents
    k_common = min(len(log["t"]) for log in logs.values()) if logs else 0
    summary = {}
    if logs and not missing:
        tt = logs[0]["t"][:k_common]
        xx = np.stack([logs[i]["x"][:k_common] for i in range(n)], axis=1)
        uu = np.stack([logs[i]["u"][:k_common] for i in range(n)], axis=1)
        targets = design.targets
        summary = metrics.summary(tt, xx, uu, scenario.design.Q1, scenario.design.Q2, scenario.design.R,
                                  scenario.graph.laplacian, pos, None if targets is None else targets[:, pos])
    checks = {
        "control_law": du_max <= 1e-9 * max(1.0, float(np.max(np.abs(np.concatenate([log["u"].ravel() for log in logs.values()]))))) if logs else False,
        "plant": dx_max <= 1e-9,
        "causality": early == 0,
        "integrity": integrity_bad == 0 and not missing,
        "fidelity": dev <= FIDELITY_TOL,
    }
    return {
        **{k: summary.get(k) for k in ("converged", "settling_time", "cost", "max_abs_u", "decay_rate")},
        "delay_error_ms": {"p50": float(np.percentile(err, 50)), "p99": float(np.percentile(err, 99)),
                           "max": float(err.max())},
        "late_ticks": late_ticks, "lost_samples": lost, "stale_reads": stale, "early_uses": early,
        "max_abs_du": du_max, "max_rel_dx": dx_max, "fidelity_deviation": dev, "fidelity_tolerance": FIDELITY_TOL,
        "missing_agents": missing, "checks": checks, "verified": all(checks.values()),
        "exact_margin": design.exact_margin, "agents": n,
        "degree": [len(graphs.neighbours(scenario.graph.laplacian, i)) for i in range(n)],
    }
