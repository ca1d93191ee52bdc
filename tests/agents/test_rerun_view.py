"""The Rerun view: modes, decimation, and what an .rrd holds when read back (RrdReader)."""

import numpy as np
import pytest

from agents import rerun_view as rv
from agents.recording import RunRecord


def test_each_run_is_its_own_rerun_application():
    assert rv.app_id("ch3_ring5-20261217-120000") == "zennet-ch3_ring5-20261217-120000"
    assert rv.app_id("sweep tau=0.14") == "zennet-sweep_tau_0_14"  # what Rerun takes, unchanged by it


def test_modes():
    assert rv.parse_mode("save") == rv.RerunMode("save")
    assert rv.parse_mode("off").kind == "off"
    assert rv.parse_mode("connect").url == rv.DEFAULT_URL
    assert rv.parse_mode("connect=rerun+http://10.0.0.2:9876/proxy").url.startswith("rerun+http://10.0.0.2")
    for bad in ("nope", "connect=http://x", "save=1"):
        with pytest.raises(rv.RerunModeError, match="--rerun"):
            rv.parse_mode(bad)


def test_spawn_needs_a_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(rv.RerunModeError, match="no display"):
        rv.parse_mode("spawn")


def test_decimation_picks_the_first_sample_on_each_grid_point():
    t = np.arange(0, 2001) * 0.001  # 2 s at 1 kHz
    idx = rv.decimate(t, 50.0)
    assert len(idx) == 101
    np.testing.assert_allclose(t[idx], np.arange(101) * 0.02, atol=1e-12)
    t_live = 0.001 + np.arange(401) * 0.005  # a staggered phase: the first sample after each point
    idx = rv.decimate(t_live, 50.0)
    assert np.all(np.diff(t_live[idx]) > 0.019) and t_live[idx][0] == pytest.approx(0.001)


def _layout(n: int = 3):
    from agents.view_layout import ViewLayout

    return ViewLayout(n=n, positions=(0, 1), edges=tuple(sorted({tuple(sorted((i, (i + 1) % n))) for i in range(n)})),
                      targets=np.zeros((n, 2)), formation=False, bounds=((-2.0, 2.0), (-2.0, 2.0)), spread=1.0,
                      delay_lines=(("target delay", 0.1), ("exact margin", 0.204)), applied=0.1, duration=2.0,
                      design_rows=(("method", "`lqr_two_step`"),))


def _record(n_t: int = 1001, n: int = 3):
    t = np.arange(n_t) * 0.002
    x = {i: np.column_stack([np.cos(t + i) * np.exp(-t), np.sin(t + i) * np.exp(-t), 0 * t, 0 * t]) for i in range(n)}
    u = {i: np.column_stack([t, -t]) for i in range(n)}
    used = {i: [[{"sender": (i + 1) % n, "age": 0.1 + 1e-15, "stale": False},
                 {"sender": i, "age": 0.1, "stale": False}] for _ in t] for i in range(n)}
    return RunRecord({}, {i: t for i in range(n)}, x, u, {i: x[i] for i in range(n)}, used, {})


def test_columns_read_back_with_their_rows_and_values(tmp_path):
    record, layout = _record(), _layout()
    path = tmp_path / "v.rrd"
    rec, _ = rv.open_stream(rv.RerunMode("save"), path, "test-run", layout)
    rv.log_static(rec, layout, {"method": "lqr_two_step", "delay_bounds": {"exact": 0.204}}, "test", 2)
    sent = rv.send_record(rec, record, layout)
    rec.flush()
    rec.disconnect()
    rows = rv.entity_rows(path)
    grid = int(round(record.t[0][-1] * rv.VIEW_HZ)) + 1
    assert {k: v for k, v in rows.items() if k != "/events"} == {"/" + k: v for k, v in sent.items()}
    assert rows["/world/agent/0"] == grid and rows["/plots/input/2/u1"] == grid
    per_agent = {f"/world/agent/{i}" for i in range(3)} | {f"/plots/input/{i}/u{k}" for i in range(3) for k in range(2)} \
        | {f"/plots/delay_age/{i}/{(i + 1) % 3}" for i in range(3)} | {f"/plots/convergence/{i}" for i in range(3)} \
        | {f"/plots/samples/{kind}/{i}" for kind in ("late", "lost") for i in range(3)} \
        | {f"/world/trail/{i}" for i in range(3)}  # own samples are not ages
    shared = {"/world/edges", "/world/centroid", "/plots/convergence/band", "/plots/delay_age/lines/target_delay",
              "/plots/delay_age/lines/exact_margin"}
    assert per_agent | shared <= set(rows) <= per_agent | shared | {"/plots/convergence/settled", "/events"}
    idx = rv.decimate(record.t[1])
    times, pos = rv.entity_values(path, "world/agent/1", "Points2D:positions")
    np.testing.assert_allclose(times, record.t[1][idx], atol=1e-9)
    np.testing.assert_allclose(np.array(pos)[:, 0], record.x[1][idx][:, :2], rtol=1e-6, atol=1e-7)  # float32
    _, u = rv.entity_values(path, "plots/input/2/u1", "Scalars:scalars")
    np.testing.assert_allclose(np.array(u)[:, 0], record.u[2][idx, 1])
    _, ages = rv.entity_values(path, "plots/delay_age/0/1", "Scalars:scalars")
    assert {a[0] for a in ages} == {100.0}  # 0.1 s + 1e-15: ms rounded to the microsecond reads 100
    _, conv = rv.entity_values(path, "plots/convergence/0", "Scalars:scalars")
    expected = np.log10(np.hypot(record.x[0][idx, 0], record.x[0][idx, 1]))
    np.testing.assert_allclose(np.array(conv)[:, 0], expected, atol=1e-9)
    _, edges = rv.entity_values(path, "world/edges", "LineStrips2D:strips")
    assert len(edges[0]) == 3  # the ring of three: three edges between the current positions
    assert rv.static_entities(path) >= {"/design", "/world/agent/0", "/plots/convergence/band", "/world/path/0"}


def test_the_settling_is_marked_once_every_agent_is_inside_the_band(tmp_path):
    record, layout = _record(2001), _layout()
    path = tmp_path / "s.rrd"
    rec, _ = rv.open_stream(rv.RerunMode("save"), path, "s", layout)
    view = rv.ViewStream(rec, layout, period=3600.0)
    idx = rv.decimate(record.t[0])
    for k in idx:
        for i in range(3):
            view.add(i, record.t[i][k], record.x[i][k][:2], record.u[i][k], {})
    view.flush()
    rec.flush()
    rec.disconnect()
    dist = np.max([np.hypot(record.x[i][idx, 0], record.x[i][idx, 1]) for i in range(3)], axis=0)
    first = record.t[0][idx][np.flatnonzero(dist <= 0.02 * layout.spread)[0]]  # exp(-t) <= 0.02: t = 3.91 s
    assert view.settled_at == pytest.approx(first, abs=1e-9)
    times, _ = rv.entity_values(path, "plots/convergence/settled", "Scalars:scalars")
    assert list(times) == pytest.approx([first])


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # as the viewer writes it
def test_live_rows_are_sent_once_and_a_malformed_one_is_rejected(tmp_path):
    path = tmp_path / "live.rrd"
    layout = _layout()
    rec, _ = rv.open_stream(rv.RerunMode("save"), path, "live-run", layout, footer=False)
    view = rv.ViewStream(rec, layout, period=3600.0)  # nothing is due: only the explicit flushes send
    for k in range(120):
        for i in range(3):
            view.add(i, 0.02 * k, [np.cos(k), np.sin(k), 9.0], [0.1 * k], {str((i + 1) % 3): 0.01})
        if k == 59:
            view.flush()
    for bad in ([], "x", None):
        with pytest.raises((ValueError, TypeError)):
            view.add(0, 2.5, bad, [0.0], {})
    with pytest.raises(ValueError):
        view.add(1, 2.5, [0.0], [0.0], {"not-an-id": 0.01})
    view.flush()
    rec.flush()
    rec.disconnect()
    rows = rv.entity_rows(path)
    for i in range(3):
        assert rows[f"/world/agent/{i}"] == rows[f"/plots/input/{i}/u0"] == rows[f"/plots/delay_age/{i}/{(i + 1) % 3}"] == 120
    assert rows["/world/edges"] == 120  # once per grid time, with every agent's position


def test_a_finished_live_file_passes_rerun_verify_and_holds_the_verdict(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "run.rrd"
    layout = _layout()
    rec, _ = rv.open_stream(rv.RerunMode("save"), path, "r", layout, footer=False)
    rv.log_static(rec, layout, {"method": "lqr_two_step"}, "test", 1)
    view = rv.ViewStream(rec, layout)
    for k in range(50):
        view.add(0, 0.02 * k, [1.0, 0.0], [0.0], {})
    view.flush()
    rec.flush()
    rec.disconnect()
    report = {"verified": True, "checks": {"control_law": True, "fidelity": None}, "late_ticks": 0}
    rv.finish_file(path, "r", layout, "test", report)
    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    texts = [c.to_record_batch().to_pydict() for c in __import__("rerun.chunk", fromlist=["RrdReader"]).RrdReader(
        str(path)).stream() if c.entity_path == "/design"]
    text = " ".join(str(v) for d in texts for v in d.get("TextDocument:text", []))
    assert "verification" in text and "not judged" in text and "**verified**" in text
    reader = __import__("rerun.chunk", fromlist=["RrdReader"]).RrdReader(str(path))
    assert {e.application_id for e in reader.recordings() + reader.blueprints()} == {"zennet-r"}  # the run's own


def test_the_viewer_returns_freed_pages_unless_the_user_says_otherwise(monkeypatch):
    monkeypatch.delenv("MIMALLOC_PURGE_DELAY", raising=False)
    assert rv.sdk_env() == {"MIMALLOC_PURGE_DELAY": "0"}
    monkeypatch.setenv("MIMALLOC_PURGE_DELAY", "250")
    assert rv.sdk_env() == {"MIMALLOC_PURGE_DELAY": "250"}


def test_a_long_live_view_keeps_bounded_paths(tmp_path):
    layout = _layout(1)
    rec, _ = rv.open_stream(rv.RerunMode("off"), tmp_path / "x.rrd", "x")  # off: nothing is written
    assert rec is None
    view = rv.ViewStream(type("Rec", (), {"send_columns": lambda *a, **k: None, "log": lambda *a, **k: None,
                                          "set_time": lambda *a, **k: None})(), layout, period=3600.0)
    for k in range(10 * 1800):  # half an hour of telemetry, one row per path step
        view.add(0, 0.1 * k, [np.cos(k / 100), np.sin(k / 100)], [0.0], {})
        if k % 2000 == 0:
            view.flush()
    assert 0.5 * rv.PATH_POINTS <= len(view._path[0]) <= rv.PATH_POINTS + 1
    assert len(view._recent[0]) <= rv.TRAIL_SECONDS * rv.PATH_HZ + 2
