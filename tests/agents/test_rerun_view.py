"""The Rerun view: modes, decimation, and what an .rrd holds when read back (RrdReader)."""

import numpy as np
import pytest

from agents import rerun_view as rv
from agents.recording import RunRecord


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


def test_columns_read_back_with_their_rows(tmp_path):
    n_t = 1001
    t = np.arange(n_t) * 0.002
    x = {i: np.column_stack([np.cos(t + i), np.sin(t + i), 0 * t, 0 * t]) for i in range(3)}
    u = {i: np.column_stack([t, -t]) for i in range(3)}
    used = {i: [[{"sender": (i + 1) % 3, "age": 0.1}, {"sender": i, "age": 0.1}] for _ in t] for i in range(3)}
    record = RunRecord({}, {i: t for i in range(3)}, x, u, {i: x[i] for i in range(3)}, used, {})
    path = tmp_path / "v.rrd"
    rec = rv.open_stream(rv.RerunMode("save"), path, "test-run")
    rv.log_design(rec, {"method": "lqr_two_step", "delay_bounds": {"exact": 0.204}})
    sent = rv.send_record(rec, record, (0, 1))
    rec.flush()
    rec.disconnect()
    rows = rv.entity_rows(path)
    grid = int(round(t[-1] * rv.VIEW_HZ)) + 1
    assert rows == {"/" + k: v for k, v in sent.items()}
    assert rows["/world/agent/0"] == grid and rows["/plots/input/2/u1"] == grid
    assert set(rows) == ({f"/world/agent/{i}" for i in range(3)} | {f"/plots/input/{i}/u{k}" for i in range(3)
                                                                      for k in range(2)}
                         | {f"/plots/delay_age/{i}/{(i + 1) % 3}" for i in range(3)})  # own samples are not ages
    assert rv.static_entities(path) == {"/design"}


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # as the viewer writes it
def test_live_columns_send_every_row_once_and_reject_a_malformed_one(tmp_path):
    path = tmp_path / "live.rrd"
    rec = rv.open_stream(rv.RerunMode("save"), path, "live-run", footer=False)
    view = rv.LiveColumns(rec, period=3600.0)  # nothing is due: only the explicit flushes send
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
    assert rows == {**{f"/world/agent/{i}": 120 for i in range(3)}, **{f"/plots/input/{i}/u0": 120 for i in range(3)},
                    **{f"/plots/delay_age/{i}/{(i + 1) % 3}": 120 for i in range(3)}}


def test_the_viewer_returns_freed_pages_unless_the_user_says_otherwise(monkeypatch):
    monkeypatch.delenv("MIMALLOC_PURGE_DELAY", raising=False)
    assert rv.sdk_env() == {"MIMALLOC_PURGE_DELAY": "0"}
    monkeypatch.setenv("MIMALLOC_PURGE_DELAY", "250")
    assert rv.sdk_env() == {"MIMALLOC_PURGE_DELAY": "250"}
