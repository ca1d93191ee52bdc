"""The Rerun view of a run, one entity layout for live runs and replays of any layout-1 MCAP.

Entities (timeline ``sim_time``, a duration in seconds on the run clock, shared by all agents):

- ``world/agent/<i>``: the agent's position as a 2-D point (1-D positions are drawn on y = 0);
  the blueprint shows the last ``TRAIL_SECONDS`` of them, which draws the trails;
- ``plots/input/<i>/u<k>``: input component k of agent i (scalar plot);
- ``plots/delay_age/<i>/<j>``: age of the sample of neighbour j that agent i used, in ms;
- ``design`` (static text): method, the certified delay bounds and the exact margin.

Everything is logged on a grid of about ``VIEW_HZ`` per second (decimated), so that a live view
does not take the control loop's time; replays send whole columns (``send_columns``), and so does
the live view, once a second (:class:`LiveColumns`).
Sinks (``--rerun``): ``save`` (a file, default), ``spawn`` (a local viewer, also saved),
``connect=URL`` (a running viewer, also saved), ``off``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.fields import ScenarioError

VIEW_HZ = 50.0
LIVE_FLUSH_S = 1.0  # the live view's rows go out as columns this often (s)
TRAIL_SECONDS = 3.0
TIMELINE = "sim_time"
APP_ID = "zennet"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"


class RerunModeError(ScenarioError):
    """A --rerun value that cannot be used (names the fix)."""


@dataclass(frozen=True)
class RerunMode:
    kind: str  # off | save | spawn | connect
    url: str | None = None


def parse_mode(text: str) -> RerunMode:
    """``off``, ``save``, ``spawn`` or ``connect[=URL]``."""
    kind, _, arg = text.partition("=")
    if kind in ("off", "save", "spawn") and not arg:
        if kind == "spawn" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise RerunModeError("--rerun spawn: no display here; use --rerun save (run.rrd) or connect=URL")
        return RerunMode(kind)
    if kind == "connect":
        url = arg or DEFAULT_URL
        if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")) or not url.endswith("/proxy"):
            raise RerunModeError(f"--rerun connect={url}: give a viewer URL like {DEFAULT_URL}")
        return RerunMode(kind, url)
    raise RerunModeError(f"--rerun {text}: use off, save, spawn or connect=URL")


def agent_entity(i: int) -> str:
    return f"world/agent/{i}"


def input_entity(i: int, k: int) -> str:
    return f"plots/input/{i}/u{k}"


def age_entity(i: int, j: int) -> str:
    return f"plots/delay_age/{i}/{j}"


def sdk_env() -> dict[str, str]:
    """Environment for a process that streams to Rerun for a whole run (the viewer). The Rerun
    bindings bring their own allocator (mimalloc), which keeps freed pages for later by default:
    measured in a recorder-like loop (10 agents at 50 Hz, 8 min), +181 KiB/min row by row and
    +51 KiB/min with columns, against -13 and +0 KiB/min with ``MIMALLOC_PURGE_DELAY=0`` (freed
    pages go back to the system at once). A value the user set is kept."""
    return {"MIMALLOC_PURGE_DELAY": os.environ.get("MIMALLOC_PURGE_DELAY", "0")}


def open_stream(mode: RerunMode, path: Path, run_id: str, footer: bool = True):
    """A RecordingStream with recording id ``run_id`` (one per run) on the mode's sinks, with the
    view's blueprint; None for ``off``. ``footer=False`` for long live streams: the file sink's
    footer keeps per-chunk metadata in memory for the whole run (measured: the recorder grew by
    MBs per minute); `rerun rrd optimize` can add it afterwards."""
    if mode.kind == "off":
        return None
    import rerun as rr

    rec = rr.RecordingStream(APP_ID, recording_id=run_id)
    rec.set_log_time_enabled(False)  # one timeline, sim_time, for live and replayed data alike
    rec.set_log_tick_enabled(False)
    sinks = [rr.FileSink(str(path), write_footer=footer)]
    if mode.kind == "spawn":  # our own viewer process, bound to loopback (rerun's default is 0.0.0.0)
        import subprocess

        from zennet.session import free_port

        port = free_port()
        subprocess.Popen(viewer_command(port), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
    elif mode.kind == "connect":
        sinks.append(rr.GrpcSink(mode.url))
    rec.set_sinks(*sinks, default_blueprint=blueprint())
    return rec


def viewer_command(port: int, headless: bool = False) -> list[str]:
    """The Rerun viewer (from the rerun-sdk wheel) listening on 127.0.0.1:port only; ``headless``
    serves gRPC without a window."""
    import sys

    cmd = [sys.executable, "-m", "rerun", "--bind", "127.0.0.1", "--port", str(port)]
    return cmd + ["--serve-grpc", "--headless"] if headless else cmd


def blueprint():
    import rerun.blueprint as rrb

    trail = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_SECONDS),
                                 end=rrb.TimeRangeBoundary.cursor_relative())
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(name="positions", origin="/world", time_ranges=[trail]),
        rrb.Vertical(rrb.TimeSeriesView(name="inputs u", origin="/plots/input"),
                     rrb.TimeSeriesView(name="delay ages [ms]", origin="/plots/delay_age"),
                     rrb.TextDocumentView(name="design", origin="/design")),
        column_shares=[3, 2]))


def design_text(doc: dict) -> str:
    """The design's certified bounds and exact margin, as markdown."""
    lines = [f"# {doc.get('scenario', 'run')}", f"method: `{doc.get('method')}`"]
    if doc.get("method") == "delayed_output_feedback":
        lines.append(f"- designed delay tau = {doc.get('tau')} s, k1 = {doc.get('k1')}, k2 = {doc.get('k2')}")
        lines.append(f"- decay rate certified {doc.get('alpha_certified')}, exact {doc.get('alpha_exact')}")
        if doc.get("stable_tau_interval"):
            lo, hi = doc["stable_tau_interval"]
            lines.append(f"- stable for fixed tau in [{lo:.4f}, {hi:.4f}] s")
    for key, val in (doc.get("delay_bounds") or {}).items():
        label = "exact delay margin" if key == "exact" else f"certified bound ({key})"
        lines.append(f"- {label}: {val} s")
    return "\n".join(lines)


def log_design(rec, doc: dict) -> None:
    import rerun as rr

    rec.log("design", rr.TextDocument(design_text(doc), media_type=rr.MediaType.MARKDOWN), static=True)


def plane(p: np.ndarray) -> np.ndarray:
    """Positions as 2-D points: (T, 1) -> (T, 2) with y = 0; more than 2 axes: the first two."""
    p = np.atleast_2d(np.asarray(p, float))
    if p.shape[1] == 1:
        return np.hstack([p, np.zeros_like(p)])
    return p[:, :2]


def decimate(t: np.ndarray, hz: float = VIEW_HZ) -> np.ndarray:
    """Indices of the first sample at or after each point k/hz of the grid from t[0] to t[-1]
    (a staggered first sample stands for the grid point just before it)."""
    if len(t) == 0:
        return np.zeros(0, int)
    grid = np.arange(np.floor(t[0] * hz + 1e-6), np.floor(t[-1] * hz + 1e-6) + 1) / hz
    idx = np.searchsorted(t, grid - 1e-9)
    return np.unique(idx[idx < len(t)])


def send_column(rec, entity: str, times, values) -> int:
    """One entity's rows in one ``send_columns``: values of shape (T, 2) are 2-D points, of shape
    (T,) scalars, at durations ``times`` on the ``sim_time`` timeline; returns T."""
    import rerun as rr

    values = np.asarray(values, float)
    index = [rr.TimeColumn(TIMELINE, duration=np.asarray(times, float))]
    column = rr.Points2D.columns(positions=values) if values.ndim == 2 else rr.Scalars.columns(scalars=values)
    rec.send_columns(entity, indexes=index, columns=column)
    return len(values)


def send_record(rec, record, positions: tuple[int, ...], hz: float = VIEW_HZ) -> dict[str, int]:
    """Send a RunRecord (live or simulated MCAP) as columns; returns rows per entity."""
    rows: dict[str, int] = {}
    for i in sorted(record.t):
        idx = decimate(record.t[i], hz)
        if len(idx) == 0:
            continue
        times = record.t[i][idx]
        rows[agent_entity(i)] = send_column(rec, agent_entity(i), times, plane(record.x[i][idx][:, list(positions)]))
        for k in range(record.u[i].shape[1]):
            rows[input_entity(i, k)] = send_column(rec, input_entity(i, k), times, record.u[i][idx, k])
        ages: dict[int, list[tuple[float, float]]] = {}
        for k in idx:
            for s in record.used[i][k]:
                if s["sender"] != i:
                    ages.setdefault(s["sender"], []).append((record.t[i][k], 1e3 * s["age"]))
        for j, pairs in sorted(ages.items()):
            arr = np.array(pairs)
            rows[age_entity(i, j)] = send_column(rec, age_entity(i, j), arr[:, 0], arr[:, 1])
    return rows


class LiveColumns:
    """The live view's decimated rows (position, inputs, delay ages in ms), buffered per entity and
    sent as columns (:func:`send_column`) every ``period`` seconds of wall time: one chunk per
    entity per flush instead of one ``log`` call per row. Measured in a recorder-like loop (10
    agents at 50 Hz, 8 min, without :func:`sdk_env`): row by row the process grew +181 KiB/min and
    wrote 124 MB; columns every second, +51 KiB/min and 35 MB, at about a tenth of the CPU. A live
    viewer lags by at most ``period``."""

    def __init__(self, rec, period: float = LIVE_FLUSH_S) -> None:
        self.rec, self.period = rec, period
        self._rows: dict[str, tuple[list[float], list]] = {}  # entity -> (times, values)
        self._last = time.monotonic()

    def add(self, agent: int, t: float, position, u, ages: dict) -> None:
        """One decimated row of one agent; sent at the next flush that is due. A malformed row
        raises ValueError/TypeError before anything of it is buffered."""
        p = np.asarray(position, float)
        if p.ndim != 1 or p.size == 0:
            raise ValueError(f"position {position!r}: expected a list of 1 or more coordinates")
        rows = [(agent_entity(agent), plane(p[None, :])[0])]
        rows += [(input_entity(agent, k), float(v)) for k, v in enumerate(u)]
        rows += [(age_entity(agent, int(j)), 1e3 * float(age)) for j, age in ages.items()]
        t = float(t)
        for entity, value in rows:
            times, values = self._rows.setdefault(entity, ([], []))
            times.append(t)
            values.append(value)
        self.flush_if_due()

    def flush_if_due(self) -> None:
        if time.monotonic() - self._last >= self.period:
            self.flush()

    def flush(self) -> None:
        """Send every buffered row now."""
        self._last = time.monotonic()
        for entity, (times, values) in sorted(self._rows.items()):
            send_column(self.rec, entity, times, values)
        self._rows.clear()


def log_event(rec, t: float, text: str) -> None:
    """A text annotation on the timeline (an agent lost or back)."""
    import rerun as rr

    rec.set_time(TIMELINE, duration=max(0.0, t))
    rec.log("events", rr.TextLog(text, level=rr.TextLogLevel.WARN))


def entity_rows(path: str | Path) -> dict[str, int]:
    """Rows per entity path of the first recording in an .rrd file (static rows excluded)."""
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream():
        if chunk.is_static or chunk.entity_path.startswith("/__"):
            continue
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


def static_entities(path: str | Path) -> set[str]:
    from rerun.chunk import RrdReader

    return {c.entity_path for c in RrdReader(str(path)).stream() if c.is_static and not c.entity_path.startswith("/__")}
