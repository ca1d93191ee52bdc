"""``zennet replay RUN --verify``: re-execute a live run from its MCAP files and score it.

Checks (all must hold for ``verified``):
1. control law: u_k recomputed from the logged state and the logged samples used equals the logged
   u_k (max |du| at float round-off);
2. plant: re-integrating each plant (ZOH over the logged step) from the logged inputs reproduces
   the logged states;
3. causality: no sample was used earlier than its target delay (age >= target); a linear read's
   two samples bracket t - target. The applied delay error |age - target| is reported
   (p50/p99/max) with the late and stale counts;
4. integrity: every sample used exists in its sender's own log with the same sample time and value
   (a linear read: both samples, and the value on the line between them at t - target), and in the
   wire log (wire.mcap) with the same payload; samples the receivers never got (lost)
   are counted. One exception, reported and not held against it: a sample a killed sender
   published as it died can reach a neighbour and neither the recorder nor the sender's own file
   (SIGKILL between its sends). Such a sample is after every record of its sender's
   dying process, before that process's "lost" event; ``losses`` counts it as
   ``samples_used_but_in_no_log``;
5. fidelity: against the exact model of the loop the agents run (the reference for a live run,
   :func:`designer.sampled_data.simulate_ticks`: ZOH at the tick rate, the delay line's reads, the
   same delay realisation, an ideal network), the largest position deviation relative to the
   initial spread, within ``FIDELITY_TOL``: what late, lost or stale samples and a wall clock under
   load did to the trajectory. ``sampled_data`` is the same comparison to round-off
   (``SAMPLED_DATA_TOL``), judged on runs at "deadline" whose every sample came in time: it catches
   what 2 % lets through, such as a delay off by one tick. The deviation from the continuous loop
   (the reference simulator, ``zennet simulate``) is reported as ``continuous_deviation``: what
   sampling costs the design, largest near the sampled-data margin, not a check of the run;
6. complete: every agent logged every tick (a killed agent, a truncated file or an interrupted run
   fail this check, and ``losses`` says exactly what is missing: ticks, the time of the last one,
   samples others used that its own log lost and the wire log still holds, stale reads).
"""

from __future__ import annotations

import json
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from agents.designs import load_design
from agents.recording import MessageScan, read_agent, segment_paths
from agents.launch import load_run_scenario
from designer import graphs, metrics
from designer.discretize import ZohPlant
from zennet import codec

#: 2 % of the initial spread: room for what the network did (late, lost and stale samples) and for a
#: wall clock under load, against the exact model of the loop (a run with every sample in time is
#: that model, to the bit). For scale: the thesis ring at 200 Hz differs from its continuous loop by
#: 0.0035 of the spread, and a delay off by one tick moves the run by 0.0087 of it from that loop.
FIDELITY_TOL = 0.02
#: the live run against its exact sampled-data model: the same arithmetic, so round-off at most
SAMPLED_DATA_TOL = 1e-9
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


@dataclass
class _Run:
    """What every check reads: the run's scenario, law, agents' logs and wire log."""

    rundir: Path
    scenario: object
    design: object
    law: object  # the control law on outputs, as the agents ran it
    wire: WireLog | None
    all_logs: dict[int, dict | None]
    lost_times: dict[int, list[float]]
    x_init: np.ndarray

    @property
    def logs(self) -> dict[int, dict]:
        return {i: log for i, log in self.all_logs.items() if log is not None}

    @property
    def n(self) -> int:
        return self.scenario.graph.n


@dataclass
class _Tally:
    """The per-sample findings of the checks, over every agent."""

    du_max: float = 0.0
    dx_max: float = 0.0
    errors: array = field(default_factory=lambda: array("d"))
    early: int = 0
    stale: int = 0
    stale_by_sender: dict[int, int] = field(default_factory=dict)
    integrity_bad: int = 0
    not_in_wire: int = 0
    wire_only: dict[int, set] = field(default_factory=dict)  # sender -> seqs only the wire log kept
    in_no_log: dict[int, set] = field(default_factory=dict)  # sender -> seqs sent as it was killed, on no record
    gaps: list[dict] = field(default_factory=list)
    beyond_t: set[float] = field(default_factory=set)  # tick times whose target delay exceeded the exact margin
    beyond_max: float | None = None


def _open_run(rundir: Path) -> _Run:
    scenario = load_run_scenario(rundir)
    design = load_design(rundir / "design.json", scenario)
    wire = wire_log(rundir)
    lost_times: dict[int, list[float]] = {}
    for e in (wire.events if wire else []):
        if e["kind"] == "lost":
            lost_times.setdefault(e["agent"], []).append(e["t"])
    n = scenario.graph.n
    x_init = scenario.run.initial_states(n, scenario.agent.A.shape[0], scenario.agent.positions)
    return _Run(rundir, scenario, design, design.law().on_outputs(scenario.agent.C), wire, _agent_logs(rundir, n),
                lost_times, x_init)


def _check_delays(run: _Run, tally: _Tally, i: int, log: dict, used: list[list[dict]]) -> None:
    """3. causality: no sample used before its target delay; the delay error, stale reads and
    targets beyond the exact margin are measured on the way."""
    margin = run.design.exact_margin
    t = log["t"]
    for k, samples in enumerate(used):
        for s in samples:
            if s["sender"] == i:
                continue
            tally.errors.append(abs(s["age"] - s["target"]))
            if margin is not None and s["target"] > margin:
                tally.beyond_t.add(round(float(t[k]), 9))
                tally.beyond_max = max(tally.beyond_max or 0.0, s["target"])
            if "later_seq" in s:  # interpolated: the two samples must bracket t - target
                theta = float(t[k]) - s["target"]
                tally.early += not (s["sample_time"] <= theta + ROUND_OFF <= s["later_time"] + 2 * ROUND_OFF
                                    and s["sample_time"] < s["later_time"])
            else:
                tally.early += s["age"] < s["target"] - ROUND_OFF
            if s.get("stale"):
                tally.stale += 1
                tally.stale_by_sender[s["sender"]] = tally.stale_by_sender.get(s["sender"], 0) + 1


def _check_integrity(run: _Run, tally: _Tally, i: int, times: np.ndarray, used: list[list[dict]]) -> None:
    """4. integrity: every sample used is in its sender's own log (same time, same value held) and
    in the wire log (same payload); the initial-state history is the scenario's x(0)."""
    c, logs, wire = run.scenario.agent.C, run.logs, run.wire
    for t, samples in zip(times, used):
        for s in samples:
            if s["seq"] is None:  # the initial-state history x(theta) = x(0), theta < 0
                tally.integrity_bad += not (s["sample_time"] < 0 and np.array_equal(
                    c @ run.x_init[s["sender"]], np.asarray(s["value"])))
                continue
            seq, sender = s["seq"], logs.get(s["sender"])
            row = None if sender is None else sender["row"].get(seq)
            in_sender = row is not None
            if in_sender:
                ok = sender["t"][row] == s["sample_time"]
                if ok and "later_seq" in s:
                    ok = _interpolation_holds(c, sender, row, s, float(t) - s["target"])
                elif ok:  # held samples are used as sent, bit for bit
                    ok = np.array_equal(c @ sender["x"][row], np.asarray(s["value"]))
                tally.integrity_bad += not ok
            if s["sender"] != i and wire is not None:
                _check_on_wire(run, tally, s, sender, in_sender)
            elif not in_sender:
                tally.integrity_bad += 1


def _interpolation_holds(c: np.ndarray, sender: dict, row: int, s: dict, theta: float) -> bool:
    """An interpolated read: its later sample is in the sender's log too, and the value used is
    the line between the two logged outputs at theta = t - target (to round-off)."""
    later = sender["row"].get(s["later_seq"])
    if later is None or sender["t"][later] != s["later_time"]:
        return False
    a, b = c @ sender["x"][row], c @ sender["x"][later]
    w = (theta - s["sample_time"]) / (s["later_time"] - s["sample_time"])
    return bool(np.allclose(np.asarray(s["value"]), a + w * (b - a), rtol=1e-12, atol=1e-12))


def _check_on_wire(run: _Run, tally: _Tally, s: dict, sender: dict | None, in_sender: bool) -> None:
    wire, j, seq = run.wire, s["sender"], s["seq"]
    w = wire.find(j, seq)
    if w is None and not in_sender and died_unrecorded(
            sender, wire.seqs.get(j, ()), run.lost_times.get(j, []), seq, s["sample_time"]):
        tally.in_no_log.setdefault(j, set()).add(seq)
    elif w is None:
        tally.not_in_wire += 1
    else:
        interpolated = "later_seq" in s  # its value is checked against the sender's log
        tally.integrity_bad += not wire.ok[j][w] or wire.t[j][w] != s["sample_time"] or (
            not interpolated and not np.array_equal(wire.y[j][w], s["value"]))
        if interpolated and wire.find(j, s["later_seq"]) is None:
            tally.not_in_wire += 1
        if not in_sender:  # the sender's log lost it (killed writer); the wire kept it
            tally.wire_only.setdefault(j, set()).add(seq)


def _check_law(run: _Run, tally: _Tally, i: int, log: dict, used: list[list[dict]]) -> None:
    """1. control law: u_k recomputed from the logged state and samples, through the law's one
    step (:meth:`designer.laws.LinearDelayLaw.input`), equals the logged u_k."""
    law = run.law
    offset = law.offset(i)
    x, u = log["x"], log["u"]
    dim = run.scenario.agent.C.shape[0]
    for k, samples in enumerate(used):
        z = np.zeros(dim)
        own_d, pairs = None, {}
        for s in samples:
            if s["for"] == "own":
                own_d = np.asarray(s["value"])
            else:
                pairs.setdefault(s["for"], {})["own" if s["sender"] == i else "nb"] = s["value"]
        for p in pairs.values():
            if "own" in p and "nb" in p:
                z += np.subtract(p["own"], p["nb"])
        u_re = law.input(x[k], z, own_d, offset)
        tally.du_max = max(tally.du_max, float(np.max(np.abs(u_re - u[k]))))


def _check_plant(run: _Run, tally: _Tally, i: int, log: dict) -> None:
    """2. plant: each logged step re-integrated (ZOH of the logged input over the logged step);
    a restart's gap in the ticks is reported, not integrated across."""
    plant = ZohPlant(run.scenario.agent.A, run.scenario.agent.B)
    t, x, u, tick = log["t"], log["x"], log["u"], log["tick"]
    for k in range(len(t) - 1):
        if tick[k + 1] != tick[k] + 1:  # a restart: the gap
            tally.gaps.append({"agent": i, "from_t": float(t[k]), "to_t": float(t[k + 1]),
                               "ticks_missing": int(tick[k + 1] - tick[k] - 1)})
            continue
        x_re = plant.step(x[k], u[k], t[k + 1] - t[k])
        tally.dx_max = max(tally.dx_max, float(np.max(np.abs(x_re - x[k + 1])) / max(1.0, np.max(np.abs(x[k])))))


def _losses(run: _Run, counters: dict, tally: _Tally, expected: int) -> dict:
    """6. complete: per agent that did not log every tick (or wrote no counters), what is missing."""
    losses = {}
    for i in range(run.n):
        log = run.all_logs.get(i)
        got = 0 if log is None else len(log["t"])
        if got >= expected and i in counters:
            continue
        losses[str(i)] = {
            "ticks_logged": got, "ticks_expected": expected,
            "last_tick_time": None if not got else float(log["t"][-1]),
            "file": "missing" if i not in run.all_logs else ("truncated, recovered" if log and log["recovered"]
                                                            else "complete"),
            "counters_written": i in counters,
            "segments": 0 if not log else log["segments"],
            "stopped": counters.get(i, {}).get("stopped"),
            "samples_used_by_others_only_in_wire_log": len(tally.wire_only.get(i, ())),
            "samples_used_but_in_no_log": len(tally.in_no_log.get(i, ())),
            "stale_reads_by_neighbours": tally.stale_by_sender.get(i, 0),
        }
    return losses


def _continuous_deviation(run: _Run) -> float | None:
    """The largest position deviation from the reference simulator, the continuous loop (same
    scenario, same delay schedule), relative to the initial spread: what sampling costs the design."""
    from agents import simulate as sim

    logs = run.logs
    if not logs:
        return None
    traj = sim.run(run.scenario, run.design, relative=True)
    pos = list(run.scenario.agent.positions)
    spread = float(np.max(np.abs(traj.x[0][:, pos])))
    dev = 0.0
    for i, log in logs.items():
        idx = np.clip(np.round(log["t"] / traj.dt).astype(int), 0, len(traj.t) - 1)
        dev = max(dev, float(np.max(np.abs(log["x"][:, pos] - traj.x[idx, i][:, pos]))) / spread)
    return dev


def _model_deviations(run: _Run) -> tuple[float, float]:
    """Against the exact model of the loop the agents run (:func:`designer.sampled_data.simulate_ticks`,
    an ideal network): (the largest position deviation relative to the initial spread, the largest
    state deviation relative to max(1, |x|)), tick for tick on a complete run."""
    from agents.simulate import link_delays
    from designer.sampled_data import simulate_ticks

    sc = run.scenario
    delays = link_delays(sc, run.design.design_tau)
    phases = [sc.run.phase(i, run.n) for i in range(run.n)]
    model = simulate_ticks(sc.agent.A, sc.agent.B, sc.agent.C, run.design.law(), sc.graph.laplacian, run.x_init,
                           sc.run.rate_hz, sc.run.duration, lambda i, j, t: delays(i, j)(t),
                           sc.delay.interpolation, phases)
    pos = list(sc.agent.positions)
    spread = float(np.max(np.abs(model.x[0][:, pos])))
    dev_pos = dev_x = 0.0
    for i, log in run.logs.items():
        x = model.x[:len(log["x"]), i]
        dev_pos = max(dev_pos, float(np.max(np.abs(log["x"][:, pos] - x[:, pos]))) / spread)
        dev_x = max(dev_x, float(np.max(np.abs(log["x"] - x) / np.maximum(1.0, np.abs(x)))))
    return dev_pos, dev_x


def _run_figures(run: _Run) -> dict:
    """The run's own converged, settling time, cost, max |u| and decay rate, on the ticks every
    agent logged."""
    logs, n = run.logs, run.n
    if not logs or len(logs) < n:
        return {}
    k_common = min(len(log["t"]) for log in logs.values())
    tt = logs[0]["t"][:k_common]
    xx = np.stack([logs[i]["x"][:k_common] for i in range(n)], axis=1)
    uu = np.stack([logs[i]["u"][:k_common] for i in range(n)], axis=1)
    d, pos, targets = run.scenario.design, list(run.scenario.agent.positions), run.design.targets
    return metrics.summary(tt, xx, uu, d.Q1, d.Q2, d.R, run.scenario.graph.laplacian, pos,
                           None if targets is None else targets[:, pos])


def _percentiles(values) -> dict[str, float]:
    return {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
            "max": float(np.max(values))}


def verify(rundir: Path) -> dict:
    """Every check of the module docstring on a live run directory: the report.json document.

    A check that cannot be judged is None ("not judged"), never False: fidelity is only judged on
    a complete run. ``verified`` holds when every judged check holds and the run is complete."""
    run = _open_run(rundir)
    tally = _Tally()
    for i, log in run.logs.items():
        used = _used(rundir, i, len(log["t"]))
        _check_delays(run, tally, i, log, used)
        _check_integrity(run, tally, i, log["t"], used)
        _check_law(run, tally, i, log, used)
        _check_plant(run, tally, i, log)
    counters = {i: c for i in range(run.n) if (c := _counters(rundir, i)) is not None}
    links = [link for cnt in counters.values() for link in cnt.get("links", {}).values()]
    expected = int(round(run.scenario.run.duration * run.scenario.run.rate_hz)) + 1
    losses = _losses(run, counters, tally, expected)
    complete = not losses
    summary = _run_figures(run)
    late_samples = sum(link.get("late", 0) for link in links)
    lost = sum(link.get("lost", 0) for link in links)
    dev, model_dev = _model_deviations(run) if complete else (None, None)
    on_time = run.scenario.run.clock == "deadline" and late_samples == 0 and lost == 0 and tally.stale == 0
    logs, wire = run.logs, run.wire
    missing = [i for i in range(run.n) if i not in logs]
    u_scale = max([1.0] + [float(np.max(np.abs(log["u"]))) for log in logs.values()])
    checks = {
        "control_law": bool(logs) and tally.du_max <= 1e-9 * u_scale,
        "plant": tally.dx_max <= 1e-9,
        "causality": tally.early == 0,
        "integrity": tally.integrity_bad == 0 and not missing and tally.not_in_wire == 0,
        # a run cut short cannot be held against the whole model run: judged on complete runs
        "fidelity": (dev <= FIDELITY_TOL) if complete else None,
        # the same model, to round-off: judged where every sample came in time on a deadline clock
        "sampled_data": (model_dev <= SAMPLED_DATA_TOL) if complete and on_time else None,
        "complete": complete,
    }
    err = np.frombuffer(tally.errors, dtype=float) * 1e3 if tally.errors else np.zeros(1)
    latency = wire.latency_ms if wire is not None and len(wire.latency_ms) else None
    return {
        **{k: summary.get(k) for k in ("converged", "settling_time", "cost", "max_abs_u", "decay_rate")},
        "delay_error_ms": _percentiles(err),
        "late_ticks": sum(cnt.get("late_ticks", 0) for cnt in counters.values()),
        "lost_samples": lost, "stale_reads": tally.stale,
        "early_uses": tally.early, "max_abs_du": tally.du_max, "max_rel_dx": tally.dx_max,
        "fidelity_deviation": dev, "fidelity_tolerance": FIDELITY_TOL,
        "sampled_data_deviation": model_dev, "sampled_data_tolerance": SAMPLED_DATA_TOL,
        # against the continuous loop of the design (zennet simulate): what sampling costs, not a check
        "continuous_deviation": _continuous_deviation(run), "missing_agents": missing,
        "losses": losses, "gaps": tally.gaps,
        "beyond_margin": {"ticks": len(tally.beyond_t), "first_t": min(tally.beyond_t, default=None),
                          "last_t": max(tally.beyond_t, default=None), "max_target": tally.beyond_max},
        "missing_reads": sum(link.get("missing", 0) for link in links),
        "wire": None if wire is None else {
            "samples": wire.samples, "used_but_not_on_wire": tally.not_in_wire, "recovered": wire.recovered,
            "used_in_no_log": {str(j): sorted(q) for j, q in sorted(tally.in_no_log.items())},
            "events": wire.events, "latency_ms": None if latency is None else _percentiles(latency)},
        "checks": checks, "verified": all(v is not False for v in checks.values()) and complete,
        "run_clock": run.scenario.run.clock,  # [run] clock: which time each tick had (deadline | wall)
        "exact_margin": run.design.exact_margin, "agents": run.n, "ticks_expected": expected,
        "cpu_seconds": {str(i): cnt.get("cpu_seconds") for i, cnt in counters.items()},
        # each agent's offset from the launcher's reference clock: the true applied delay error of a
        # link j -> i is the measured one plus at most bound_i + bound_j
        "clock": {str(i): {"offset_ms": 1e3 * cnt["clock_offset_s"], "bound_ms": 1e3 * cnt["clock_error_bound_s"]}
                  for i, cnt in counters.items() if cnt.get("clock_offset_s") is not None},
        "late_samples": late_samples,
        "degree": [len(graphs.neighbours(run.scenario.graph.laplacian, i)) for i in range(run.n)],
    }
