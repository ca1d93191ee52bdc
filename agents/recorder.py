"""The run's recorder process: the wire view (``wire.mcap``) and the live Rerun view.

    python -m agents.recorder --rundir RUN --port P --seed-port S --run-id R [--rerun MODE]

It subscribes to every output sample of the run and writes each one as received (its payload
bytes, the sender's stamp = publish time, the receive time on its own run clock) to wire.mcap;
it watches the agents' liveliness and records each appearance and disappearance as an event; and
it stops with the launcher (SIGTERM, or its liveliness token gone); it logs the agents' decimated telemetry (position, input, delay ages, about 50 Hz) to Rerun,
so that no agent spends its control period on visualisation. Zenoh callbacks only enqueue; the
main thread writes. It stops on SIGTERM (sent by the launcher after the agents end) and always
finishes its files.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
from pathlib import Path

from agents.launch import StartSignal, load_run_scenario
from agents.memory import MemoryMonitor
from agents.recording import EVENTS_TOPIC, WIRE_CHUNK_SIZE, McapFile, wire_topic
from agents import rerun_view
from zennet import codec, keys
from zennet.clock import RunClock
from zennet.session import install_signal_handlers, open_session


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m agents.recorder")
    p.add_argument("--rundir", required=True)
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--seed-port", type=int, required=True)
    p.add_argument("--run-id", required=True)
    p.add_argument("--rerun", default="save", help="off | save | spawn | connect=URL")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    install_signal_handlers()
    rundir = Path(args.rundir)
    scenario = load_run_scenario(rundir)
    design_doc = json.loads((rundir / "design.json").read_text())
    run, n = args.run_id, scenario.graph.n
    end = scenario.run.duration - 1.0 / scenario.run.rate_hz  # an agent gone after this has finished
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    signal = StartSignal()
    stats = {"wire_samples": 0, "telemetry": 0, "before_start": 0, "rejected": 0, "events": 0}

    def now() -> float | None:
        return None if signal.t0 is None else RunClock(t0=signal.t0).now()

    def on_output(sample) -> None:
        inbox.put(("y", str(sample.key_expr), sample.payload.to_bytes(), now()))

    def on_telemetry(sample) -> None:
        inbox.put(("tele", str(sample.key_expr), sample.payload.to_bytes(), now()))

    def on_alive(sample) -> None:
        import zenoh

        kind = "alive" if sample.kind == zenoh.SampleKind.PUT else "lost"
        inbox.put(("event", str(sample.key_expr), kind.encode(), now()))

    mode = rerun_view.parse_mode(args.rerun)
    topics = {wire_topic(j): "zennet.WireSample" for j in range(n)}
    topics[EVENTS_TOPIC] = "zennet.Event"
    wire = McapFile(rundir / "wire.mcap", "wire", run, range(n), topics, scenario.source, design_doc,
                    clock="recorder's run clock: seconds since t0 on CLOCK_MONOTONIC", chunk_size=WIRE_CHUNK_SIZE)
    rec = rerun_view.open_stream(mode, rundir / "run.rrd", run, footer=False)
    view = None
    if rec is not None:
        rerun_view.log_design(rec, design_doc)
        view = rerun_view.LiveColumns(rec)
    net = scenario.network.session_config(args.port, args.seed_port)
    memory = MemoryMonitor().start()
    try:
        with open_session(net) as session:
            subs = [*signal.declare(session, run),
                    session.declare_subscriber(keys.all_outputs(run), on_output),
                    session.declare_subscriber(keys.all_telemetry(run), on_telemetry),
                    session.liveliness().declare_subscriber(keys.all_alive(run), on_alive, history=True)]
            token = session.liveliness().declare_token(keys.recorder_alive(run))
            try:
                while not signal.launcher_gone.is_set():  # a killed launcher would leave us running forever
                    try:
                        item = inbox.get(timeout=0.2)
                    except queue.Empty:
                        if view is not None:
                            view.flush_if_due()
                        continue
                    _handle(item, run, wire, rec, view, end, stats)
            except SystemExit:
                pass
            except OSError as exc:  # a full disk: stop recording; the agents' own files go on
                stats["error"] = f"cannot write wire.mcap ({exc.strerror or exc})"
                print(f"recorder: {stats['error']}; stopping", file=sys.stderr)
            finally:
                while "error" not in stats:  # what already arrived is written too
                    try:
                        _handle(inbox.get_nowait(), run, wire, rec, view, end, stats)
                    except (queue.Empty, OSError):
                        break
                token.undeclare()
                for s in subs:
                    s.undeclare()
    finally:
        memory.stop()
        try:
            wire.close()
        except Exception as exc:  # what is on disk stays readable (recovery); the counters are still written
            stats.setdefault("error", f"cannot finish wire.mcap ({getattr(exc, 'strerror', None) or exc})")
            print(f"recorder: {stats['error']}", file=sys.stderr)
        try:
            (rundir / "recorder.json").write_text(json.dumps({**stats, "memory": memory.summary()}) + "\n")
        except OSError as exc:
            print(f"recorder: cannot write recorder.json ({exc.strerror or exc})", file=sys.stderr)
        if rec is not None:
            try:
                view.flush()
            finally:
                rec.flush()
                rec.disconnect()
    return 1 if "error" in stats else 0


def _handle(item, run: str, wire: McapFile, rec, view, end: float, stats: dict) -> None:
    kind, key, data, received = item
    if kind == "event":
        agent = int(key.rsplit("/", 1)[-1])
        t = -1.0 if received is None else received  # before t0: the start-up barrier
        what = data.decode()
        if what == "lost" and t >= end:
            what = "finished"  # gone after its last tick: the normal end
        wire.write(EVENTS_TOPIC, {"t": t, "kind": what, "agent": agent, "detail": key}, max(t, 0.0),
                   sequence=stats["events"])
        stats["events"] += 1
        if rec is not None and what == "lost":
            rerun_view.log_event(rec, t, f"agent {agent} lost (liveliness) at t = {t:.3f} s")
        return
    if received is None:
        stats["before_start"] += 1
        return
    if kind == "y":
        try:
            s = codec.decode(data, run=run)
        except codec.CodecError:
            stats["rejected"] += 1
            return
        wire.write(wire_topic(s.sender), {"key": key, "sender": s.sender, "seq": s.seq, "t": s.t, "stamp": s.sent,
                                          "receive": received, "payload": data.decode()},
                   received, sequence=s.seq, publish_t=s.sent)
        stats["wire_samples"] += 1
        return
    try:  # telemetry: for the view only
        doc = json.loads(data)
        stats["telemetry"] += 1
        if view is not None:
            view.add(int(doc["agent"]), float(doc["t"]), doc["p"], doc["u"], doc["ages"])
    except (ValueError, KeyError, TypeError):
        stats["rejected"] += 1


if __name__ == "__main__":
    sys.exit(main())
