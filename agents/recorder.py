"""The run's recorder process: the wire view (``wire.mcap``).

    python -m agents.recorder --rundir RUN [--port P] --seed-port S --run-id R

It subscribes to every output sample of the run and writes each one as received (its payload
bytes, the sender's stamp = publish time, the receive time on its own run clock) to wire.mcap,
and it watches the agents' liveliness and records each appearance and disappearance as an event.
The live Rerun view is another process (:mod:`agents.viewer`): what the run's verification rests
on does not share a process, a CPU core's worth of GIL, or its memory with the visualisation.
The loop, and the stop on SIGTERM or a lost launcher, are :mod:`agents.listener`'s; it always
finishes its file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from agents import listener
from agents.launch import StartSignal, load_run_scenario
from agents.memory import MemoryMonitor
from agents.recording import EVENTS_TOPIC, WIRE_CHUNK_SIZE, McapFile, wire_topic
from zennet import codec, keys
from zennet.session import StopRequest


def main(argv=None) -> int:
    args = listener.parse_args("python -m agents.recorder", argv)
    stop = StopRequest().install()  # from now on a SIGTERM ends the loop between two writes
    rundir = Path(args.rundir)
    scenario = load_run_scenario(rundir)
    design_doc = json.loads((rundir / "design.json").read_text())
    run, n = args.run_id, scenario.graph.n
    end = scenario.run.duration - 1.0 / scenario.run.rate_hz  # an agent gone after this has finished
    inbox = listener.Inbox(StartSignal())
    stats = {"wire_samples": 0, "before_start": 0, "rejected": 0, "events": 0}
    topics = {wire_topic(j): "zennet.WireSample" for j in range(n)}
    topics[EVENTS_TOPIC] = "zennet.Event"
    wire = McapFile(rundir / "wire.mcap", "wire", run, range(n), topics, scenario.source, design_doc,
                    clock="recorder's run clock: seconds since t0 on CLOCK_MONOTONIC", chunk_size=WIRE_CHUNK_SIZE)
    net = scenario.network.session_config(args.port, args.seed_port)
    memory = MemoryMonitor().start()
    try:
        listener.listen(net, run, inbox, keys.all_outputs(run), "y", keys.recorder_alive(run),
                        lambda item: _handle(item, run, wire, end, stats), stop)
    except OSError as exc:  # a full disk: stop recording; the agents' own files go on
        stats["error"] = f"cannot write wire.mcap ({exc.strerror or exc})"
        print(f"recorder: {stats['error']}; stopping", file=sys.stderr)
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
    return 1 if "error" in stats else 0


def _handle(item, run: str, wire: McapFile, end: float, stats: dict) -> None:
    kind, key, data, received = item
    if kind == "event":
        agent, t, what = listener.liveliness_event(key, data, received, end)
        wire.write(EVENTS_TOPIC, {"t": t, "kind": what, "agent": agent, "detail": key}, max(t, 0.0),
                   sequence=stats["events"])
        stats["events"] += 1
        return
    if received is None:
        stats["before_start"] += 1
        return
    try:
        s = codec.decode(data, run=run)
    except codec.CodecError:
        stats["rejected"] += 1
        return
    wire.write(wire_topic(s.sender), {"key": key, "sender": s.sender, "seq": s.seq, "t": s.t, "stamp": s.sent,
                                      "receive": received, "payload": data.decode()},
               received, sequence=s.seq, publish_t=s.sent)
    stats["wire_samples"] += 1


if __name__ == "__main__":
    sys.exit(main())
