"""The Rerun view of a run: one layout for live runs, replays and ``zennet simulate``.

Entities (timeline ``sim_time``, a duration in seconds on the run clock):

- ``world/agent/<i>``: agent i's position, labelled "agent i" in its colour, in a positions view
  with fixed bounds from the initial spread; ``world/trail/<i>`` its last ``TRAIL_SECONDS`` and
  ``world/path/<i>`` (static, once the run's data is all there) its whole path, faint;
- ``world/edges``: the communication graph between the current positions; ``world/centroid``
  (chapters 3 and 4: the rendezvous) or ``world/slots`` (chapter 5: the formation, static);
  ``world/reference/<i>`` (``--reference``): the reference simulator's path, faint, static;
- ``plots/convergence/<i>``: log10 of agent i's distance to its target, with ``.../band`` (2 % of
  the initial spread) and ``.../settled`` (the settling time, once reached);
- ``plots/delay_age/<i>/<j>``: age of the sample of neighbour j that agent i used, ms rounded to
  a microsecond, with ``plots/delay_age/lines/<name>`` (target, exact margin, certified bounds);
- ``plots/samples/late/<i>``, ``plots/samples/lost/<i>``: late and lost samples as counted;
- ``plots/input/<i>/u<k>``: input component k of agent i;
- ``events``: agents lost and rejoined, stale links, delays beyond the margin, late-tick bursts,
  the settling, the verification; ``design``: the design and verification panel.

Everything is logged on a grid of about ``VIEW_HZ`` per second (decimated) and sent as columns
(:class:`ViewStream`), live once a second. Sinks (``--rerun``): ``save`` (a file, default),
``spawn`` (a local viewer, also saved), ``connect=URL`` (a running viewer, also saved), ``off``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.fields import ScenarioError
from agents.view_layout import ViewLayout, markdown_table, plane2, sig, verification_rows

VIEW_HZ = 50.0
LIVE_FLUSH_S = 1.0  # the live view's rows go out as columns this often (s)
TRAIL_SECONDS = 3.0
TRANSIENT_SECONDS = 4.0  # the inputs view opens on the first seconds, where the action is
TIMELINE = "sim_time"
APP_ID = "zennet"
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
EVENTS, DESIGN, EDGES, CENTROID, SLOTS = "events", "design", "world/edges", "world/centroid", "world/slots"
BAND, SETTLED = "plots/convergence/band", "plots/convergence/settled"
#: a late-tick burst: this share of a second's ticks of one agent late within a second
BURST = 0.1
#: the trails and the whole paths are drawn from positions this often (Hz): light enough for a soak
PATH_HZ = 10.0
#: the whole path keeps at most this many points per agent (every other one is dropped when full),
#: so that a long live run's viewer does not grow with it
PATH_POINTS = 2000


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


def trail_entity(i: int) -> str:
    return f"world/trail/{i}"


def path_entity(i: int) -> str:
    return f"world/path/{i}"


def convergence_entity(i: int) -> str:
    return f"plots/convergence/{i}"


def line_entity(label: str) -> str:
    return "plots/delay_age/lines/" + label.replace(" ", "_").replace("(", "").replace(")", "")


def sdk_env() -> dict[str, str]:
    """Environment for a process that streams to Rerun for a whole run (the viewer). The Rerun
    bindings bring their own allocator (mimalloc), which keeps freed pages for later by default:
    measured in a recorder-like loop (10 agents at 50 Hz, 8 min), +181 KiB/min row by row and
    +51 KiB/min with columns, against -13 and +0 KiB/min with ``MIMALLOC_PURGE_DELAY=0`` (freed
    pages go back to the system at once). A value the user set is kept."""
    return {"MIMALLOC_PURGE_DELAY": os.environ.get("MIMALLOC_PURGE_DELAY", "0")}


def open_stream(mode: RerunMode, path: Path, run_id: str, layout: ViewLayout | None = None,
                footer: bool = True) -> tuple[object, str | None]:
    """(a RecordingStream with recording id ``run_id`` on the mode's sinks, with the view's
    blueprint, and the URL of the live viewer it streams to); (None, None) for ``off``.
    ``footer=False`` for long live streams: the file sink's footer keeps per-chunk metadata in
    memory for the whole run (measured: the recorder grew by MBs per minute); :func:`finish_file`
    adds it at the end."""
    if mode.kind == "off":
        return None, None
    import rerun as rr

    rec = _recording(run_id)
    sinks = [rr.FileSink(str(path), write_footer=footer)]
    url = mode.url
    if mode.kind == "spawn":  # our own viewer process, bound to loopback (rerun's default is 0.0.0.0)
        import subprocess

        from zennet.session import free_port

        port = free_port()
        subprocess.Popen(viewer_command(port), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
    if url is not None:
        sinks.append(rr.GrpcSink(url))
    rec.set_sinks(*sinks, default_blueprint=blueprint(layout))
    return rec, url


def app_id(run_id: str) -> str:
    """The run's own Rerun application: the viewer keeps one blueprint per application, and a
    run's view titles name its delay and margins, so two runs opened together keep their own.
    (Rerun takes letters, digits, ``_`` and ``-`` in an application id.)"""
    import re

    return f"{APP_ID}-{re.sub(r'[^A-Za-z0-9_-]', '_', run_id)}"


def _recording(run_id: str):
    """A RecordingStream of the run with one timeline, sim_time, for live and replayed data alike."""
    import rerun as rr

    rec = rr.RecordingStream(app_id(run_id), recording_id=run_id)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def viewer_command(port: int, headless: bool = False) -> list[str]:
    """The Rerun viewer (from the rerun-sdk wheel) listening on 127.0.0.1:port only; ``headless``
    serves gRPC without a window."""
    import sys

    cmd = [sys.executable, "-m", "rerun", "--bind", "127.0.0.1", "--port", str(port)]
    return cmd + ["--serve-grpc", "--headless"] if headless else cmd


def blueprint(layout: ViewLayout | None = None):
    """Positions and events on the left; convergence, inputs and late and lost samples in the
    middle; the delays against the bounds and the design and verification panel on the right."""
    import rerun.blueprint as rrb

    transient = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                     end=rrb.TimeRangeBoundary.absolute(seconds=TRANSIENT_SECONDS))
    bounds = None if layout is None else rrb.VisualBounds2D(x_range=layout.bounds[0], y_range=layout.bounds[1])
    ages_axis = None
    if layout is not None and layout.delay_lines:
        top = max(v for _, v in layout.delay_lines if math.isfinite(v))
        ages_axis = rrb.ScalarAxis(range=(0.0, 1.3e3 * top), zoom_lock=False)
    slots = "formation slots" if layout is not None and layout.formation else "centroid"
    positions = rrb.Spatial2DView(name=f"positions [m]: agents, last {TRAIL_SECONDS:g} s, graph, {slots}",
                                  origin="/world", visual_bounds=bounds)
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(positions, rrb.TextLogView(name="events", origin="/events"), row_shares=[3, 1]),
        rrb.Vertical(
            rrb.TimeSeriesView(name="convergence: log10 distance to target [m]", origin="/plots/convergence",
                               plot_legend=rrb.PlotLegend(rrb.Corner2D.RightTop, visible=True)),
            rrb.TimeSeriesView(name="inputs u [m/s² for the double integrators]", origin="/plots/input",
                               time_ranges=[transient], plot_legend=rrb.PlotLegend(rrb.Corner2D.RightTop,
                                                                                   visible=False)),
            rrb.TimeSeriesView(name="late and lost samples [count]", origin="/plots/samples",
                               plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop, visible=False)),
            row_shares=[3, 3, 1]),
        rrb.Vertical(
            rrb.TimeSeriesView(name=_delay_title(layout), origin="/plots/delay_age", axis_y=ages_axis,
                               plot_legend=rrb.PlotLegend(rrb.Corner2D.RightBottom, visible=False)),
            rrb.TextDocumentView(name="design and verification", origin="/design"), row_shares=[1, 1]),
        column_shares=[4, 4, 3]), collapse_panels=True)


def _delay_title(layout: ViewLayout | None) -> str:
    """The delay view's title: the ages in the agents' colours, and what each line is (legend off:
    ten links' names would cover the plot)."""
    if layout is None or not layout.delay_lines:
        return "delay ages [ms]"
    named = {"target delay": "target (white)", "exact margin": "exact margin (red)", "stable from": "stable from (red)",
             "stable up to": "stable up to (red)"}
    lines = [f"{named.get(k, k.replace('bound ', ''))} {1e3 * v:.4g}" for k, v in layout.delay_lines]
    return "delay ages [ms] vs " + ", ".join(lines) + " (bounds grey)"


def log_static(rec, layout: ViewLayout, design_doc: dict, scenario_name: str, m: int) -> None:
    """What does not change during a run: each agent's colour and label in every view, the
    series' names and colours, the formation slots, the design panel."""
    import rerun as rr

    colors, labels = layout.colors, layout.labels
    for i in range(layout.n):
        rec.log(agent_entity(i), rr.Points2D.from_fields(colors=[colors[i]], labels=[labels[i]], show_labels=True,
                                                          radii=[0.012 * _width(layout)]), static=True)
        rec.log(convergence_entity(i), rr.SeriesLines(colors=[colors[i]], names=[labels[i]], widths=[1.5]), static=True)
        for k in range(m):
            rec.log(input_entity(i, k), rr.SeriesLines(colors=[colors[i]], names=[f"{labels[i]} u{k}"]), static=True)
        for kind in ("late", "lost"):
            rec.log(f"plots/samples/{kind}/{i}", rr.SeriesLines(colors=[colors[i]], names=[f"{labels[i]} {kind}"]),
                    static=True)
        rec.log(trail_entity(i), rr.LineStrips2D.from_fields(colors=[(*colors[i], 160)],
                                                              radii=[0.003 * _width(layout)]), static=True)
    for i, j in layout.edges:
        for a, b in ((i, j), (j, i)):
            rec.log(age_entity(a, b), rr.SeriesLines(colors=[colors[a]], names=[f"{a} ← {b}"], widths=[1.0]),
                    static=True)
    rec.log(BAND, rr.SeriesLines(colors=[(170, 170, 170)], names=["2 % of the initial spread"], widths=[1.0]),
            static=True)
    rec.log(SETTLED, rr.SeriesPoints(colors=[(235, 235, 235)], names=["settled (2 %)"], marker_sizes=[6.0]),
            static=True)
    for label, _ in layout.delay_lines:
        rec.log(line_entity(label), rr.SeriesLines(colors=[_line_color(label)], names=[label], widths=[2.0]),
                static=True)
    rec.log(EDGES, rr.LineStrips2D.from_fields(colors=[(150, 150, 150)], radii=[0.002 * _width(layout)]), static=True)
    if layout.formation:
        rec.log(SLOTS, rr.Points2D(layout.targets, colors=[(130, 130, 130, 150)], radii=[0.025 * _width(layout)],
                                   labels=[f"slot {i}" for i in range(layout.n)], show_labels=False), static=True)
    else:
        rec.log(CENTROID, rr.Points2D.from_fields(colors=[(235, 235, 235)], radii=[0.006 * _width(layout)]),
                static=True)
    log_design(rec, scenario_name, layout)


def _width(layout: ViewLayout) -> float:
    return layout.bounds[0][1] - layout.bounds[0][0]


def _line_color(label: str) -> tuple[int, int, int]:
    """On the viewer's dark background: the target white, the exact margin red, the bounds grey."""
    if label == "target delay":
        return (245, 245, 245)
    if label in ("exact margin", "stable up to", "stable from"):
        return (230, 60, 60)
    return (150, 150, 150)


def log_design(rec, title: str, layout: ViewLayout, report: dict | None = None) -> None:
    """The design and verification panel (markdown): the design's rows, then the verification."""
    import rerun as rr

    text = markdown_table(layout.design_rows, f"{title}: design", ("", "", "applied"))
    if report is not None:
        text += "\n\n" + markdown_table(verification_rows(report), "verification")
    rec.log(DESIGN, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def log_event(rec, t: float, text: str, level: str = "WARN") -> None:
    """A text annotation on the timeline (an agent lost or back, a stale link, a burst, ...)."""
    import rerun as rr

    rec.set_time(TIMELINE, duration=max(0.0, t))
    rec.log(EVENTS, rr.TextLog(text, level=level))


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
    (T,) scalars, a list of (E, 2, 2) arrays line strips (E per row), at durations ``times``."""
    import rerun as rr

    index = [rr.TimeColumn(TIMELINE, duration=np.asarray(times, float))]
    if isinstance(values, list) and values and np.ndim(values[0]) == 3:
        strips = [s for row in values for s in row]
        column = rr.LineStrips2D.columns(strips=strips).partition([len(row) for row in values])
    else:
        values = np.asarray(values, float)
        column = rr.Points2D.columns(positions=values) if values.ndim == 2 else rr.Scalars.columns(scalars=values)
    rec.send_columns(entity, indexes=index, columns=column)
    return len(values)


class ViewStream:
    """The view's rows, buffered per entity and sent as columns (:func:`send_column`) every
    ``period`` seconds of wall time (a live viewer lags by at most that), or at :meth:`flush`.

    Live telemetry and replays go through the same :meth:`add`, so they give the same entities and
    the same derived rows: the convergence distances, the edges and the centroid between current
    positions, the settling (every agent within the 2 % band), and the events (a link gone stale,
    a delay beyond the exact margin, a burst of late ticks). Measured in a recorder-like loop (10
    agents at 50 Hz, 8 min, without :func:`sdk_env`): row by row the process grew +181 KiB/min and
    wrote 124 MB; columns every second, +51 KiB/min and 35 MB, at about a tenth of the CPU."""

    def __init__(self, rec, layout: ViewLayout, period: float = LIVE_FLUSH_S) -> None:
        self.rec, self.layout, self.period = rec, layout, period
        self._rows: dict[str, tuple[list[float], list]] = {}  # entity -> (times, values)
        self._last = time.monotonic()
        self._latest: dict[int, tuple[float, np.ndarray, float]] = {}  # agent -> (t, position, log10 distance)
        self._edge_t = -math.inf
        self._late: dict[int, list[float]] = {}  # agent -> times of its recent late ticks
        self._recent: dict[int, list[tuple[float, float, float]]] = {}  # agent -> (t, x, y) of its trail
        self._path: dict[int, list[tuple[float, float, float]]] = {}  # agent -> (t, x, y) of its whole path
        self._path_step: dict[int, float] = {}
        self._ticks_late: dict[int, int] = {}
        self._flags: set[tuple] = set()  # (kind, agent, neighbour) currently raised
        self.settled_at: float | None = None
        self.sent: dict[str, int] = {}  # rows sent per entity
        self._t_max = 0.0
        margins = [v for k, v in layout.delay_lines if k in ("exact margin", "stable up to")]
        self.margin = margins[0] if margins else None
        self._lines(0.0)

    def _row(self, entity: str, t: float, value) -> None:
        times, values = self._rows.setdefault(entity, ([], []))
        times.append(t)
        values.append(value)

    def add(self, agent: int, t: float, position, u, ages: dict, late_ticks: int = 0, late: int = 0,
            lost: int = 0, stale=()) -> None:
        """One decimated row of one agent; sent at the next flush that is due. A malformed row
        raises ValueError/TypeError before anything of it is buffered."""
        p = np.asarray(position, float)
        if p.ndim != 1 or p.size == 0:
            raise ValueError(f"position {position!r}: expected a list of 1 or more coordinates")
        xy = plane2(p[None, :])[0]
        rows = [(agent_entity(agent), xy), (convergence_entity(agent), self.layout.distance(agent, xy))]
        rows += [(input_entity(agent, k), float(v)) for k, v in enumerate(u)]
        ages_ms = {int(j): round(1e3 * float(age), 3) for j, age in ages.items()}  # to the microsecond
        rows += [(age_entity(agent, j), a) for j, a in ages_ms.items()]
        rows += [(f"plots/samples/late/{agent}", float(late)), (f"plots/samples/lost/{agent}", float(lost))]
        t = float(t)
        for entity, value in rows:
            self._row(entity, t, value)
        self._t_max = max(self._t_max, t)
        self._latest[agent] = (t, xy, rows[1][1])
        self._trail(agent, t, xy)
        self._events(agent, t, ages_ms, int(late_ticks), {int(j) for j in stale})
        self._network(t)
        self.flush_if_due()

    def _trail(self, agent: int, t: float, xy: np.ndarray) -> None:
        """The agent's last TRAIL_SECONDS as one line strip, redrawn at PATH_HZ; and its whole path,
        at most PATH_POINTS points (halved in resolution whenever it fills)."""
        trail = self._recent.setdefault(agent, [])
        if trail and t < trail[-1][0] + 1.0 / PATH_HZ - 1e-9:
            return
        trail.append((t, float(xy[0]), float(xy[1])))
        while trail[0][0] < t - TRAIL_SECONDS - 1e-9:
            trail.pop(0)
        if len(trail) >= 2:
            self._row(trail_entity(agent), t, np.array([[p[1:] for p in trail]]))
        path = self._path.setdefault(agent, [])
        step = self._path_step.get(agent, 1.0 / PATH_HZ)
        if not path or t >= path[-1][0] + step - 1e-9:
            path.append(trail[-1])
            if len(path) > PATH_POINTS:
                path[:] = path[::2]
                self._path_step[agent] = 2 * step

    def _network(self, t: float) -> None:
        """Edges, centroid and settling, once per grid time at which every agent has a position."""
        if len(self._latest) < self.layout.n or t < self._edge_t + 0.5 / VIEW_HZ:
            return
        if any(lt < t - 0.5 / VIEW_HZ for lt, _, _ in self._latest.values()):
            return  # not every agent has reported this grid time yet
        self._edge_t = t
        pos = {i: v[1] for i, v in self._latest.items()}
        self._row(EDGES, t, np.array([[pos[i], pos[j]] for i, j in self.layout.edges]).reshape(-1, 2, 2))
        if not self.layout.formation:
            self._row(CENTROID, t, np.mean(list(pos.values()), axis=0))
        if self.settled_at is None and all(v[2] <= self.layout.band for v in self._latest.values()):
            self.settled_at = t
            self._row(SETTLED, t, self.layout.band)
            log_event(self.rec, t, f"settled: every agent within 2 % of the initial spread at t = {t:.2f} s", "INFO")

    def _events(self, agent: int, t: float, ages_ms: dict[int, float], late_ticks: int, stale: set[int]) -> None:
        """Stale links, delays beyond the margin and late-tick bursts, each when it starts."""
        for j in stale - {k for kind, a, k in self._flags if kind == "stale" and a == agent}:
            self._flags.add(("stale", agent, j))
            log_event(self.rec, t, f"agent {agent}: link from agent {j} is stale (nothing new arrived)")
        self._flags -= {("stale", agent, k) for kind, a, k in list(self._flags) if kind == "stale" and a == agent
                        and k not in stale}
        if self.margin is not None:
            for j, a in ages_ms.items():
                key = ("beyond", agent, j)
                if a > 1e3 * self.margin and key not in self._flags:
                    self._flags.add(key)
                    log_event(self.rec, t, f"agent {agent}: delay from agent {j} is {a:.1f} ms, beyond the "
                                           f"margin {1e3 * self.margin:.1f} ms")
                elif a <= 1e3 * self.margin:
                    self._flags.discard(key)
        new = late_ticks - self._ticks_late.get(agent, 0)
        self._ticks_late[agent] = late_ticks
        recent = [s for s in self._late.get(agent, []) if s > t - 1.0] + [t] * max(new, 0)
        self._late[agent] = recent
        burst = max(2, int(BURST * self.layout.rate_hz))
        if len(recent) >= burst and ("burst", agent, None) not in self._flags:
            self._flags.add(("burst", agent, None))
            log_event(self.rec, t, f"agent {agent}: {len(recent)} late ticks within a second ({late_ticks} so far)")
        elif len(recent) < burst:
            self._flags.discard(("burst", agent, None))

    def liveliness(self, agent: int, t: float, what: str) -> None:
        """An agent lost (its liveliness token gone) or back (it rejoined)."""
        if what == "lost":
            self._flags.add(("lost", agent, None))
            log_event(self.rec, t, f"agent {agent} lost (liveliness) at t = {t:.3f} s", "ERROR")
        elif what == "alive" and ("lost", agent, None) in self._flags:
            self._flags.discard(("lost", agent, None))
            log_event(self.rec, t, f"agent {agent} rejoined at t = {t:.3f} s", "INFO")

    def _lines(self, t: float) -> None:
        """The constant lines (delays against the bounds, the convergence band) drawn up to t."""
        for label, value in self.layout.delay_lines:
            self._row(line_entity(label), t, 1e3 * value)
        self._row(BAND, t, self.layout.band)

    def flush_if_due(self) -> None:
        if time.monotonic() - self._last >= self.period:
            self.flush()

    def flush(self) -> None:
        """Send every buffered row now (the constant lines extended to the latest time)."""
        self._last = time.monotonic()
        if self._t_max > 0:
            self._lines(self._t_max)
        for entity, (times, values) in sorted(self._rows.items()):
            self.sent[entity] = self.sent.get(entity, 0) + send_column(self.rec, entity, times, values)
        self._rows.clear()

    def close(self) -> None:
        """The last rows, and each agent's whole path, faint and static, under its point and trail."""
        import rerun as rr

        self.flush()
        for agent, path in sorted(self._path.items()):
            if len(path) >= 2:
                color = self.layout.colors[agent]
                self.rec.log(path_entity(agent), rr.LineStrips2D([np.array([p[1:] for p in path])], colors=[(*color, 70)],
                                                                 radii=[0.0015 * _width(self.layout)]), static=True)


def send_record(rec, record, layout: ViewLayout, events: list[dict] = (), hz: float = VIEW_HZ) -> dict[str, int]:
    """Send a RunRecord (live or simulated MCAP) through a :class:`ViewStream`, time by time as a
    live view receives it, with the run's liveliness events; returns rows per entity."""
    view = ViewStream(rec, layout, period=math.inf)
    feed = []
    for i in sorted(record.t):
        late_ticks = np.cumsum([bool((tm or {}).get("late")) for tm in record.timing.get(i, [])]) \
            if record.timing.get(i) else None
        for k in decimate(record.t[i], hz):
            feed.append((float(record.t[i][k]), i, k, None if late_ticks is None else int(late_ticks[k])))
    pending = sorted(events, key=lambda e: e["t"])
    for t, i, k, late_ticks in sorted(feed):
        while pending and pending[0]["t"] <= t:
            e = pending.pop(0)
            view.liveliness(e["agent"], e["t"], e["kind"])
        used = record.used[i][k]
        timing = (record.timing.get(i) or [None] * (k + 1))[k] or {}
        view.add(i, t, record.x[i][k][list(layout.positions)], record.u[i][k],
                 {str(s["sender"]): s["age"] for s in used if s["sender"] != i and s.get("for") != "own"},
                 late_ticks or 0, timing.get("late_samples", 0), timing.get("lost_samples", 0),
                 [s["sender"] for s in used if s.get("stale") and s["sender"] != i])
    for e in pending:
        view.liveliness(e["agent"], e["t"], e["kind"])
    view.close()
    return view.sent


def log_reference(rec, traj, layout: ViewLayout) -> None:
    """The reference simulator's paths, faint and static, under the live run's (``--reference``)."""
    import rerun as rr

    for i, color in enumerate(layout.colors):
        path = plane2(traj.x[:, i][:, list(layout.positions)])
        rec.log(f"world/reference/{i}", rr.LineStrips2D([path], colors=[(*color, 110)],
                                                        radii=[0.0025 * _width(layout)],
                                                        labels=[f"agent {i}, reference"], show_labels=False),
                static=True)


def finish_file(path: Path, run_id: str, layout: ViewLayout | None, title: str, report: dict | None) -> None:
    """Write the design and verification panel into an .rrd written without a footer, and give the
    file its footer and compacted chunks (``rerun rrd optimize``), atomically: the file then passes
    ``rerun rrd verify``, and the viewer kept no per-chunk metadata for it while it ran."""
    import subprocess
    import sys
    import tempfile

    import rerun as rr

    path = Path(path)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        extra = Path(tmp) / "summary.rrd"
        if layout is not None:
            rec = _recording(run_id)
            rec.set_sinks(rr.FileSink(str(extra)))
            log_design(rec, title, layout, report)
            if report is not None:
                log_event(rec, layout.duration, "verified" if report.get("verified") else
                          "NOT verified: " + ", ".join(k for k, ok in report["checks"].items() if ok is False),
                          "INFO" if report.get("verified") else "ERROR")
            rec.flush()
            rec.disconnect()
        inputs = [str(path)] + ([str(extra)] if extra.exists() else [])
        out = Path(tmp) / path.name
        subprocess.run([sys.executable, "-m", "rerun", "rrd", "optimize", *inputs, "-o", str(out)], check=True,
                       capture_output=True, timeout=300)
        os.replace(out, path)


def send_summary(url: str, run_id: str, layout: ViewLayout, title: str, report: dict) -> None:
    """The verification panel to a running viewer (``--rerun spawn|connect``), for the live view."""
    import rerun as rr

    rec = _recording(run_id)
    rec.set_sinks(rr.GrpcSink(url))
    log_design(rec, title, layout, report)
    rec.flush()
    rec.disconnect()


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


def entity_values(path: str | Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(times in s, values) of one component of one entity in an .rrd file, in time order: what a
    viewer would draw, read back for tests and checks (``component`` as "Points2D:positions")."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    rows = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path != "/" + entity.lstrip("/") or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names or TIMELINE not in batch.schema.names:
            continue
        # durations as integer nanoseconds: a live run's times are not whole microseconds, which
        # Python's timedelta cannot hold
        times = batch.column(TIMELINE).cast(pa.int64()).to_pylist()
        rows += [(1e-9 * t, v) for t, v in zip(times, batch.column(component).to_pylist()) if v is not None]
    rows.sort(key=lambda r: r[0])
    return np.array([r[0] for r in rows]), [r[1] for r in rows]
