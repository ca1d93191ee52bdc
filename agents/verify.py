"""``zennet replay RUN --verify``: re-execute a live run from its MCAP files and score it.

Checks (all must hold for ``verified``):
1. control law: u_k recomputed from the logged state and the logged samples used equals the logged
   u_k (max |du| at float round-off);
2. plant: re-integrating each plant (ZOH over the logged step) from the logged inputs reproduces
   the logged states;
3. causality: no sample was used earlier than its target delay (age >= target); the applied
   delay error |age - target| is reported (p50/p99/max) with the late and stale counts;
4. integrity: every sample used exists in its sender's own log with the same sample time and value,
   and in the wire log (wire.mcap) with the same payload; samples the receivers never got (lost)
   are counted. One exception, reported and not held against it: a sample a killed sender
   published as it died can reach a neighbour and neither the recorder nor the sender's own file
   (SIGKILL between its sends; seen in CI). Such a sample is after every record of its sender's
   dying process, before that process's "lost" event; ``losses`` counts it as
   ``samples_used_but_in_no_log``;
5. fidelity: against the reference simulator on the same scenario and delay realisation, the
   largest position deviation relative to the initial spread, within ``FIDELITY_TOL``;
6. complete: every agent logged every tick (a killed agent, a truncated file or an interrupted run
   fail this check, and ``losses`` says exactly what is missing: ticks, the time of the last one,
   samples others used that its own log lost and the wire log still holds, stale reads).
"""

from __future__ import annotations

import json
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from agents.designs import load_design
from agents.recording import MessageScan, read_agent, segment_paths
from agents.launch import load_run_scenario
from designer import graphs, metrics
from designer.discretize import ZohPlant
from zennet import codec

#: Live runs are sampled-data (ZOH at rate_hz) with real jitter; the offline reference integrates the
#: continuous loop. Measured on the thesis ring (200 Hz, tau = 0.14 s, 6 s): 0.0035 of the initial
#: spread, largest in the first transient. The tolerance leaves a factor of about 6.
FIDELITY_TOL = 0.02
ROUND_OFF = 1e-9


def _agent_logs(rundir: Path, n: int) -> dict[int, dict]:
    """Per agent, its segments' ticks in order as arrays (None: files without a complete tick).
    The samples each tick used are not kept (they are most of a log's memory): :func:`_used`
    reads them again, one agent at a time."""
    out = {}
    for i in range(n):
        got = read_agent(rundir, i)
        if got is None:
            continue
        rec, parts = got
        if i not in rec.t:
            out[i] = None
            continue
        out[i] = {"t": rec.t[i], "x": rec.x[i], "u": rec.u[i], "z": rec.z[i], "tick": rec.tick[i],
                  "recovered": rec.recovered, "segments": parts,
                  "row": {int(k): row for row, k in enumerate(rec.tick[i])}}
    return out


def _used(rundir: Path, i: int, ticks: int) -> list[list[dict]]:
    """The samples agent i used at each of its logged ticks (its files read again)."""
    used = read_agent(rundir, i)[0].used[i]
    if len(used) != ticks:
        raise RuntimeError(f"agent-{i}'s files changed during the verification ({ticks} ticks, then {len(used)})")
    return used


def _counters(rundir: Path, i: int) -> dict | None:
    """agent-<i>.json, summed over the agent's segments (None: none written)."""
    docs = [json.loads(p.read_text()) for p in segment_paths(rundir, i, "json")]
    if not docs:
        return None
    merged = dict(docs[-1])
    for key in ("ticks", "late_ticks", "cpu_seconds"):
        merged[key] = sum(d.get(key) or 0 for d in docs)
    links: dict = {}
    for d in docs:
        for j, link in d.get("links", {}).items():
            links[j] = {k: links.get(j, {}).get(k, 0) + v for k, v in link.items()}
    merged["links"], merged["segments_written"] = links, len(docs)
    return merged


@dataclass(frozen=True)
class WireLog:
    """wire.mcap, compact: per sender its sorted seqs and, row for row, each sample's payload
    decoded once (its time and values; ``ok`` False where the payload does not decode or has
    another length than the sender's first). About 40 bytes a sample instead of about 1.1 KB as
    message dicts, so that long runs verify in far less memory. A seq logged twice keeps its last
    record."""

    seqs: dict[int, np.ndarray]
    t: dict[int, np.ndarray]
    y: dict[int, np.ndarray]
    ok: dict[int, np.ndarray]
    latency_ms: np.ndarray  # receive - stamp of every sample, ms
    events: list[dict]
    recovered: bool

    @property
    def samples(self) -> int:
        return sum(len(v) for v in self.seqs.values())

    def find(self, sender: int, seq: int) -> int | None:
        """The row of (sender, seq), or None when the wire log does not hold it."""
        seqs = self.seqs.get(sender)
        if seqs is None:
            return None
        k = int(np.searchsorted(seqs, seq))
        return k if k < len(seqs) and seqs[k] == seq else None


def wire_log(rundir: Path) -> WireLog | None:
    """wire.mcap as a :class:`WireLog`; None without a wire log."""
    path = rundir / "wire.mcap"
    if not path.exists():
        return None
    scan = MessageScan(path)  # one message at a time: the log's message dicts are never all held
    cols: dict[int, tuple[array, array, array, list]] = {}  # sender -> seq, t, latency, payload values
    events = []
    for _log_time, schema, _topic, doc in scan:
        if schema == "zennet.Event":
            events.append(doc)
        elif schema == "zennet.WireSample":
            seq, t, latency, ys = cols.setdefault(doc["sender"], (array("q"), array("d"), array("d"), []))
            try:
                got = codec.decode(doc["payload"].encode())
            except codec.CodecError:
                got = None
            seq.append(doc["seq"])
            t.append(got.t if got else np.nan)
            latency.append(1e3 * (doc["receive"] - doc["stamp"]))
            ys.append(got.y if got else None)
    out: dict[str, dict[int, np.ndarray]] = {"seqs": {}, "t": {}, "y": {}, "ok": {}, "latency": {}}
    for sender, (seq, t, latency, ys) in cols.items():
        seq_a = np.frombuffer(seq, dtype=np.int64)
        _, first = np.unique(seq_a[::-1], return_index=True)  # np.unique sorts by seq
        keep = len(seq_a) - 1 - first  # of each seq its last record
        dim = next((len(v) for v in ys if v is not None), 0)
        y, ok = np.full((len(keep), dim), np.nan), np.zeros(len(keep), bool)
        for r, k in enumerate(keep):
            if ys[k] is not None and len(ys[k]) == dim:
                y[r], ok[r] = ys[k], True
        out["seqs"][sender], out["y"][sender], out["ok"][sender] = seq_a[keep], y, ok
        out["t"][sender] = np.frombuffer(t, dtype=float)[keep]
        out["latency"][sender] = np.frombuffer(latency, dtype=float)[keep]
    lat = np.concatenate(list(out["latency"].values())) if cols else np.zeros(0)
    return WireLog(out["seqs"], out["t"], out["y"], out["ok"], lat, events, scan.recovered)


def died_unrecorded(log: dict | None, wire_seqs: Sequence[int] | np.ndarray, lost_times: list[float], seq: int,
                    sample_time: float) -> bool:
    """Whether an unrecorded sample (sender's ``seq``) was sent by a process of its sender as it was
    killed: the sender's file was cut (``recovered``), no seq after ``seq`` is on record until the
    sender's next process starts (a restart's gap in its ticks) or at all, and the sender's
    liveliness was lost (``lost_times``, recorder's clock) at or after ``sample_time``."""
    if log is None or not log["recovered"] or not any(t >= sample_time for t in lost_times):
        return False
    ticks = log["tick"]
    k = int(np.searchsorted(ticks, seq, side="right"))  # the first own tick after seq
    nxt = int(ticks[k]) if k < len(ticks) else None
    if nxt is not None and (k == 0 or int(ticks[k - 1]) == nxt - 1):
        return False  # no restart between seq and the next own tick: that process was alive
    w = int(np.searchsorted(wire_seqs, seq, side="right"))  # the first wire seq after seq
    return w == len(wire_seqs) or (nxt is not None and wire_seqs[w] >= nxt)


def verify(rundir: Path) -> dict:
    from agents import simulate as sim
    from agents.agent import output_law

    scenario = load_run_scenario(rundir)
    design = load_design(rundir / "design.json", scenario)
    law = design.law()
    c = scenario.agent.C
    f1_out, g_out = output_law(law, c)
    n = scenario.graph.n
    wire = wire_log(rundir)
    all_logs = _agent_logs(rundir, n)
    logs = {i: log for i, log in all_logs.items() if log is not None}
    lost_times: dict[int, list[float]] = {}
    for e in (wire.events if wire else []):
        if e["kind"] == "lost":
            lost_times.setdefault(e["agent"], []).append(e["t"])
    in_no_log: dict[int, set] = {}  # sender -> seqs sent as its process was killed, used, on no record
    plant = ZohPlant(scenario.agent.A, scenario.agent.B)
    du_max, dx_max, errors, early, stale = 0.0, 0.0, array("d"), 0, 0
    missing = [i for i in range(n) if i not in logs]
    integrity_bad, not_in_wire, wire_only = 0, 0, {}
    interpolated = scenario.delay.interpolation == "linear"
    x_init = scenario.run.initial_states(n, scenario.agent.A.shape[0], scenario.agent.positions)
    stale_by_sender: dict[int, int] = {}
    gaps: list[dict] = []
    margin = design.exact_margin
    beyond_t: set[float] = set()  # tick times whose target delay exceeded the exact margin
    beyond_max = None
    for i, log in logs.items():
        offset = np.zeros(scenario.agent.B.shape[1]) if law.offsets is None else np.asarray(law.offsets[i])
        t, x, u = log["t"], log["x"], log["u"]
        used = _used(rundir, i, len(t))
        for k in range(len(t)):
            z = np.zeros(c.shape[0])
            own_d = None
            pairs: dict = {}
            for s in used[k]:
                if s["sender"] != i:
                    errors.append(abs(s["age"] - s["target"]))
                    if margin is not None and s["target"] > margin:
                        beyond_t.add(round(float(t[k]), 9))
                        beyond_max = max(beyond_max or 0.0, s["target"])
                    early += s["age"] < s["target"] - ROUND_OFF
                    if s.get("stale"):
                        stale += 1
                        stale_by_sender[s["sender"]] = stale_by_sender.get(s["sender"], 0) + 1
                if s["for"] == "own":
                    own_d = np.asarray(s["value"])
                else:
                    pairs.setdefault(s["for"], {})["own" if s["sender"] == i else "nb"] = np.asarray(s["value"])
                if s["seq"] is None:  # the initial-state history x(theta) = x(0), theta < 0
                    integrity_bad += not (s["sample_time"] < 0 and np.array_equal(
                        c @ x_init[s["sender"]], np.asarray(s["value"])))
                    continue
                seq, sender = s["seq"], logs.get(s["sender"])
                row = None if sender is None else sender["row"].get(seq)
                in_sender = row is not None
                if in_sender:
                    ok = sender["t"][row] == s["sample_time"]
                    if ok and not interpolated:  # held samples are used as sent, bit for bit
                        ok = np.array_equal(c @ sender["x"][row], np.asarray(s["value"]))
                    integrity_bad += not ok
                if s["sender"] != i and wire is not None:
                    j = s["sender"]
                    w = wire.find(j, seq)
                    if w is None and not in_sender and died_unrecorded(
                            sender, wire.seqs.get(j, ()), lost_times.get(j, []), seq, s["sample_time"]):
                        in_no_log.setdefault(j, set()).add(seq)
                    elif w is None:
                        not_in_wire += 1
                    else:
                        integrity_bad += not wire.ok[j][w] or wire.t[j][w] != s["sample_time"] or (
                            not interpolated and not np.array_equal(wire.y[j][w], s["value"]))
                        if not in_sender:  # the sender's log lost it (killed writer); the wire kept it
                            wire_only.setdefault(s["sender"], set()).add(seq)
                elif not in_sender:
                    integrity_bad += 1
            for p in pairs.values():
                if "own" in p and "nb" in p:
                    z += p["own"] - p["nb"]
            u_re = -law.F0 @ x[k] - g_out @ z + offset
            if own_d is not None:
                u_re = u_re + f1_out @ own_d
            du_max = max(du_max, float(np.max(np.abs(u_re - u[k]))))
            if k + 1 < len(t) and log["tick"][k + 1] != log["tick"][k] + 1:  # a restart: the gap
                gaps.append({"agent": i, "from_t": float(t[k]), "to_t": float(t[k + 1]),
                             "ticks_missing": int(log["tick"][k + 1] - log["tick"][k] - 1)})
            elif k + 1 < len(t):
                x_re = plant.step(x[k], u[k], t[k + 1] - t[k])
                dx_max = max(dx_max, float(np.max(np.abs(x_re - x[k + 1])) / max(1.0, np.max(np.abs(x[k])))))
    counters = {}
    for i in range(n):  # the agents' own counters (a killed process wrote none)
        merged = _counters(rundir, i)
        if merged is not None:
            counters[i] = merged
    lost = sum(link.get("lost", 0) for cnt in counters.values() for link in cnt.get("links", {}).values())
    late_ticks = sum(cnt.get("late_ticks", 0) for cnt in counters.values())
    expected = int(round(scenario.run.duration * scenario.run.rate_hz)) + 1
    losses = {}
    for i in range(n):
        log = all_logs.get(i)
        got = 0 if log is None else len(log["t"])
        if got < expected or i not in counters:
            losses[str(i)] = {
                "ticks_logged": got, "ticks_expected": expected,
                "last_tick_time": None if not got else float(log["t"][-1]),
                "file": "missing" if i not in all_logs else ("truncated, recovered" if log and log["recovered"]
                                                            else "complete"),
                "counters_written": i in counters,
                "segments": 0 if not log else log["segments"],
                "stopped": counters.get(i, {}).get("stopped"),
                "samples_used_by_others_only_in_wire_log": len(wire_only.get(i, ())),
                "samples_used_but_in_no_log": len(in_no_log.get(i, ())),
                "stale_reads_by_neighbours": stale_by_sender.get(i, 0),
            }
    err = np.frombuffer(errors, dtype=float) * 1e3 if errors else np.zeros(1)
    complete = not losses
    # 5. fidelity against the reference simulator (same scenario, same delay schedule)
    dev = None
    if logs:
        traj = sim.run(scenario, design, relative=True)
        pos = list(scenario.agent.positions)
        spread = float(np.max(np.abs(traj.x[0][:, pos])))
        dev = 0.0
        for i, log in logs.items():
            idx = np.clip(np.round(log["t"] / traj.dt).astype(int), 0, len(traj.t) - 1)
            dev = max(dev, float(np.max(np.abs(log["x"][:, pos] - traj.x[idx, i][:, pos]))) / spread)
    # the run's own figures, on the common ticks of all agents
    summary = {}
    if logs and not missing:
        k_common = min(len(log["t"]) for log in logs.values())
        tt = logs[0]["t"][:k_common]
        xx = np.stack([logs[i]["x"][:k_common] for i in range(n)], axis=1)
        uu = np.stack([logs[i]["u"][:k_common] for i in range(n)], axis=1)
        targets = design.targets
        summary = metrics.summary(tt, xx, uu, scenario.design.Q1, scenario.design.Q2, scenario.design.R,
                                  scenario.graph.laplacian, pos, None if targets is None else targets[:, pos])
    u_scale = max([1.0] + [float(np.max(np.abs(log["u"]))) for log in logs.values()])
    latency = wire.latency_ms if wire is not None and len(wire.latency_ms) else None
    checks = {
        "control_law": bool(logs) and du_max <= 1e-9 * u_scale,
        "plant": dx_max <= 1e-9,
        "causality": early == 0,
        "integrity": integrity_bad == 0 and not missing and not_in_wire == 0,
        # a run cut short cannot be held against the full reference: fidelity is judged on complete runs
        "fidelity": complete and dev is not None and dev <= FIDELITY_TOL,
        "complete": complete,
    }
    return {
        **{k: summary.get(k) for k in ("converged", "settling_time", "cost", "max_abs_u", "decay_rate")},
        "delay_error_ms": {"p50": float(np.percentile(err, 50)), "p99": float(np.percentile(err, 99)),
                           "max": float(err.max())},
        "late_ticks": late_ticks, "lost_samples": lost, "stale_reads": stale, "early_uses": early,
        "max_abs_du": du_max, "max_rel_dx": dx_max, "fidelity_deviation": dev, "fidelity_tolerance": FIDELITY_TOL,
        "missing_agents": missing, "losses": losses, "gaps": gaps,
        "beyond_margin": {"ticks": len(beyond_t), "first_t": min(beyond_t, default=None),
                          "last_t": max(beyond_t, default=None), "max_target": beyond_max},
        "missing_reads": sum(link.get("missing", 0) for cnt in counters.values()
                             for link in cnt.get("links", {}).values()),
        "wire": None if wire is None else {
            "samples": wire.samples, "used_but_not_on_wire": not_in_wire, "recovered": wire.recovered,
            "used_in_no_log": {str(j): sorted(q) for j, q in sorted(in_no_log.items())},
            "events": wire.events,
            "latency_ms": None if latency is None else {"p50": float(np.percentile(latency, 50)),
                                                        "p99": float(np.percentile(latency, 99)),
                                                        "max": float(latency.max())}},
        "checks": checks, "verified": all(checks.values()),
        "exact_margin": design.exact_margin, "agents": n, "ticks_expected": expected,
        "cpu_seconds": {str(i): cnt.get("cpu_seconds") for i, cnt in counters.items()},
        # each agent's offset from the launcher's reference clock: the true applied delay error of a
        # link j -> i is the measured one plus at most bound_i + bound_j
        "clock": {str(i): {"offset_ms": 1e3 * cnt["clock_offset_s"], "bound_ms": 1e3 * cnt["clock_error_bound_s"]}
                  for i, cnt in counters.items() if cnt.get("clock_offset_s") is not None},
        "late_samples": sum(link.get("late", 0) for cnt in counters.values() for link in cnt.get("links", {}).values()),
        "degree": [len(graphs.neighbours(scenario.graph.laplacian, i)) for i in range(n)],
    }
