"""The run's live view process: the agents' telemetry to Rerun (``run.rrd``, and a viewer with
``spawn`` or ``connect=URL``).

    python -m agents.viewer --rundir RUN [--port P] --seed-port S --run-id R [--rerun MODE]

Every agent publishes decimated telemetry (position, input, delay ages, about 50 Hz) that no
control law reads; this process sends it to Rerun as columns (:class:`agents.rerun_view.ViewStream`,
the replays' layout) and marks each agent lost or rejoined by liveliness on the timeline. It is its own process, apart from the
recorder, so that the Rerun SDK's threads and allocator (mimalloc, pyarrow's pool) neither share
the recorder's memory nor its GIL, and a viewer that stalls or dies costs the view only: the wire
log, and the verification that rests on it, go on (tested). The launcher starts it unless
``--rerun off``, with :func:`agents.rerun_view.sdk_env`. The loop, and the stop on SIGTERM or a
lost launcher, are :mod:`agents.listener`'s; it always flushes what it received.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from agents import listener, rerun_view
from agents.designs import load_design
from agents.launch import StartSignal, load_run_scenario
from agents.memory import MemoryMonitor
from agents.view_layout import layout_for
from zennet import jsonbytes, keys
from zennet.session import StopRequest


def main(argv=None) -> int:
    args = listener.parse_args("python -m agents.viewer", argv, rerun_default="save")
    stop = StopRequest().install()  # from now on a SIGTERM ends the loop between two writes
    rundir = Path(args.rundir)
    try:
        mode = rerun_view.parse_mode(args.rerun)
    except rerun_view.RerunModeError as exc:
        print(f"viewer: {exc}", file=sys.stderr)
        return 2
    if mode.kind == "off":
        print("viewer: --rerun off: nothing to view; the launcher does not start a viewer then", file=sys.stderr)
        return 2
    scenario = load_run_scenario(rundir)
    design = load_design(rundir / "design.json", scenario)
    layout = layout_for(scenario, design)
    run = args.run_id
    end = scenario.run.duration - 1.0 / scenario.run.rate_hz
    inbox = listener.Inbox(StartSignal())
    stats = {"telemetry": 0, "before_start": 0, "rejected": 0, "lost_events": 0}
    rec, url = rerun_view.open_stream(mode, rundir / "run.rrd", run, layout, footer=False)
    rerun_view.log_static(rec, layout, design.document, scenario.name, scenario.agent.B.shape[1])
    view = rerun_view.ViewStream(rec, layout)
    net = scenario.network.session_config(args.port, args.seed_port)
    memory = MemoryMonitor().start()
    try:
        listener.listen(net, run, inbox, keys.all_telemetry(run), "tele", keys.viewer_alive(run),
                        lambda item: _handle(item, view, end, stats), stop, idle=view.flush_if_due)
    finally:
        memory.stop()
        try:
            view.close()
        finally:
            rec.flush()
            rec.disconnect()
            try:
                (rundir / "viewer.json").write_text(json.dumps({**stats, "memory": memory.summary(), "url": url}) + "\n")
            except OSError as exc:
                print(f"viewer: cannot write viewer.json ({exc.strerror or exc})", file=sys.stderr)
    return 0


def _handle(item, view: rerun_view.ViewStream, end: float, stats: dict) -> None:
    kind, key, data, received = item
    if kind == "event":
        agent, t, what = listener.liveliness_event(key, data, received, end)
        if what in ("lost", "alive") and t >= 0:
            view.liveliness(agent, t, what)
            stats["lost_events"] += what == "lost"
        return
    if received is None:
        stats["before_start"] += 1
        return
    try:
        doc = jsonbytes.loads(data)
        view.add(int(doc["agent"]), float(doc["t"]), doc["p"], doc["u"], doc["ages"], int(doc.get("late_ticks", 0)),
                 int(doc.get("late", 0)), int(doc.get("lost", 0)), doc.get("stale", ()))
        stats["telemetry"] += 1
    except (ValueError, KeyError, TypeError, AttributeError):
        stats["rejected"] += 1


if __name__ == "__main__":
    sys.exit(main())
