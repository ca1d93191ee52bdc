"""The Rerun view of a finished run: replays of its MCAP files, and the live run.rrd made whole.

A replay sends every layout-1 MCAP of a run directory (live ``agent-<i>.mcap`` or simulated
``trajectory.mcap``) through the same :class:`agents.rerun_view.ViewStream` as the live view,
with the run's liveliness events (from ``wire.mcap``), its verification (``report.json``) and,
with ``reference``, the reference simulator's paths under the run's.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

from agents import rerun_view
from agents.designs import DesignedLaw
from agents.recording import MessageScan, live_agents, read_agent, read_run
from agents.scenario import ScenarioError, parse
from agents.view_layout import layout_for


def _records(rundir: Path):
    """The run's records merged into one, and the scenario and design they were made with."""
    ids = live_agents(rundir)
    files = [rundir / f"agent-{i}.mcap" for i in ids] or sorted(rundir.glob("trajectory.mcap"))
    if not files:
        raise ScenarioError(f"{rundir}: no agent-*.mcap or trajectory.mcap to replay")
    records = [read_agent(rundir, i)[0] for i in ids] if ids else [read_run(files[0])]
    meta = records[0].metadata
    if not meta:
        raise ScenarioError(f"{files[0]}: not a zennet MCAP (no zennet.run metadata)")
    try:
        scenario = parse(meta["scenario"], origin=str(files[0]), base_dir=rundir)
    except ScenarioError as exc:
        raise ScenarioError(f"{files[0]}: its recorded scenario no longer loads ({exc})") from exc
    merged = records[0]
    for r in records[1:]:
        merged = replace(merged, **{k: {**getattr(merged, k), **getattr(r, k)}
                                    for k in ("t", "x", "u", "z", "used", "timing", "tick")})
    return merged, meta, scenario, DesignedLaw(scenario, json.loads(meta.get("design") or "{}"))


def _events(rundir: Path) -> list[dict]:
    """The agents' liveliness events on the wire log (lost, alive again), after t0."""
    path = rundir / "wire.mcap"
    if not path.exists():
        return []
    return [doc for _t, schema, _topic, doc in MessageScan(path)
            if schema == "zennet.Event" and doc.get("kind") in ("lost", "alive") and doc.get("t", -1) >= 0]


def replay_to_rerun(rundir: Path, mode, out: Path, reference: bool = False) -> dict[str, int]:
    """Send the run to Rerun in the live view's layout; returns rows per entity."""
    record, meta, scenario, design = _records(rundir)
    layout = layout_for(scenario, design)
    rec, _url = rerun_view.open_stream(mode, out, f"{meta.get('run_id', rundir.name)}-replay", layout)
    if rec is None:
        return {}
    rerun_view.log_static(rec, layout, design.document, scenario.name, scenario.agent.B.shape[1])
    report_path = rundir / "report.json"
    if report_path.exists():
        rerun_view.log_design(rec, scenario.name, layout, json.loads(report_path.read_text()))
    if reference:
        from agents import simulate as sim

        rerun_view.log_reference(rec, sim.run(scenario, design), layout)
    rows = rerun_view.send_record(rec, record, layout, _events(rundir))
    rec.flush()
    rec.disconnect()
    return rows


def finish_live_view(rundir: Path, report: dict, run_id: str) -> None:
    """The live view's run.rrd, once the viewer has ended: the verification panel written in, and
    the footer the streaming viewer leaves out (``rerun rrd verify`` passes); a live viewer
    (``--rerun spawn|connect``) gets the verification too."""
    path = rundir / "run.rrd"
    if not path.exists():
        return
    from agents.designs import load_design
    from agents.launch import load_run_scenario

    scenario = load_run_scenario(rundir)
    layout = layout_for(scenario, load_design(rundir / "design.json", scenario))
    try:
        rerun_view.finish_file(path, run_id, layout, scenario.name, report)
    except (OSError, subprocess.SubprocessError) as exc:  # a view cut short: the run's record is the MCAPs
        print(f"zennet: run.rrd left as the viewer wrote it ({type(exc).__name__}); "
              "zennet replay RUN --rerun save rebuilds the view", file=sys.stderr)
    viewer = rundir / "viewer.json"
    url = json.loads(viewer.read_text()).get("url") if viewer.exists() else None
    if url:
        rerun_view.send_summary(url, run_id, layout, scenario.name, report)
