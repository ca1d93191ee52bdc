"""The viewer process's handling: telemetry rows reach run.rrd, malformed telemetry is counted and
dropped, and an agent lost mid-run (not one that finished) is marked on the timeline."""

import json

import pytest

from agents import rerun_view as rv
from agents.viewer import _handle


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # as the viewer writes it
def test_telemetry_and_losses_reach_the_view_and_bad_telemetry_is_counted(tmp_path):
    from tests.agents.test_rerun_view import _layout

    path = tmp_path / "run.rrd"
    rec, _ = rv.open_stream(rv.RerunMode("save"), path, "r1", footer=False)
    view = rv.ViewStream(rec, _layout(2), period=3600.0)
    stats = {"telemetry": 0, "before_start": 0, "rejected": 0, "lost_events": 0}

    def tele(doc, received=0.5):
        data = doc if isinstance(doc, bytes) else json.dumps(doc).encode()
        _handle(("tele", "zennet/r1/agent/0/telemetry", data, received), view, 10.0, stats)
    good = {"agent": 0, "k": 0, "t": 0.0, "p": [1.0, 2.0], "u": [0.5], "ages": {"1": 0.02}}
    tele(good, received=None)  # before t0: not shown
    for k in range(50):
        tele({**good, "k": k, "t": 0.02 * k})
    for bad in (b"{not json", {"agent": 0}, {**good, "ages": [0.02]}, {**good, "p": []}, {**good, "agent": "x"}):
        tele(bad)
    for key, what, t in (("zennet/r1/alive/1", b"lost", 3.0), ("zennet/r1/alive/0", b"lost", 10.0),
                         ("zennet/r1/alive/1", b"alive", 4.0)):
        _handle(("event", key, what, t), view, 10.0, stats)
    view.flush()
    rec.flush()
    rec.disconnect()
    assert stats == {"telemetry": 50, "before_start": 1, "rejected": 5, "lost_events": 1}
    rows = rv.entity_rows(path)
    assert {k: rows[k] for k in ("/world/agent/0", "/plots/input/0/u0", "/plots/delay_age/0/1", "/events")} == \
        {"/world/agent/0": 50, "/plots/input/0/u0": 50, "/plots/delay_age/0/1": 50, "/events": 2}  # lost, rejoined
