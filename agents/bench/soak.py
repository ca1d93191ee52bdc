"""``zennet bench soak``: a long live run under random kills and restarts.

10 agents at 100 Hz for 10 minutes (``--quick``: 5 agents, 2 minutes; ``--duration S`` for
longer, to see where the memory levels off); every 30 s one agent,
chosen at random (seeded), is SIGKILLed and the launcher restarts it (``restart`` option: it
rejoins and the replay marks the gap). Every second (``SAMPLE_EVERY_S``) the resident memory of
every process of the run is sampled from /proc, and every process that ends normally reports its own samples (every 5 s:
RSS, the C heap in use and what the C allocator holds for it, see :mod:`agents.memory`).
Reported: per process the slope of each (least squares after the first minute of each process's
life, KiB per minute), whether every agent was still ticking at the end (no deadlock: each agent's last segment
reaches the last tick), and the verification of the run directory (every check but completeness,
which the kills break on purpose). A flat live heap under a growing RSS is not a leak of the C
heap: if what the allocator holds grows, it is the allocator's retention; if that is flat too, the
growth lies outside the C allocator (Python's arenas, first touches, the Rerun bindings' own
allocator). All three are printed so that the reader can tell. The verdict ``memory_flat``
judges the RSS slope of each process after its warm-up (``WARM_UP_S``), for every process that
lived at least ``MIN_WINDOW_S`` past it, against ``FLAT_KIB_PER_MIN``, and only in a soak of at
least ``VERDICT_DURATION_S`` (30 minutes, decided before the runs it judges); a shorter soak is a
smoke test that reports the slopes and gives no verdict (null).
"""

from __future__ import annotations

import json
import os
import random
import signal
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
#: "stays flat": the RSS slope after a process's warm-up is at most this (3.75 MiB an hour, under
#: 3 % of an agent's ~140 MiB an hour). Fixed before the measurement it judges, not fitted to it.
FLAT_KIB_PER_MIN = 64.0
#: a process's warm-up, not judged: every process's resident size rises by 0.2 to 0.5 MiB over its
#: first minutes and then levels off (never-killed agents: +62 to +114 KiB/min from minute 1 to 6
#: of their life, +6 to +31 after). Judging a fixed half of the run instead put a process
#: restarted midway on its warm-up, and the verdict went either way on the same seed
#: (docs/notes/soak.md). Decided before the runs that this rule judges.
WARM_UP_S = 360.0
#: the shortest judged window after the warm-up (3 minutes of 1 s samples: standard errors of
#: about 5 to 15 KiB/min); a process that lives less past its warm-up is reported, not judged
MIN_WINDOW_S = 180.0
#: the soak that gives the memory verdict (``--duration 1800``); shorter ones report slopes only
VERDICT_DURATION_S = 1800.0
#: the shortest soak (``--duration``): kills every 30 s and slopes from each process's second
#: minute on; the memory verdict needs ``WARM_UP_S + MIN_WINDOW_S`` (null in a shorter soak)
MIN_DURATION_S = 120.0
#: the watcher's sampling period. The resident sizes scatter by 95 to 195 KiB around their trend,
#: nearly independently from one sample to the next (lag-1 autocorrelation -0.1 to +0.3 for the
#: agents and the recorder): every 5 s, a restarted agent's late slope had a standard error of up
#: to 27 KiB/min against the verdict's 64; five times the samples cut that by up to sqrt(5).
SAMPLE_EVERY_S = 1.0
#: the run's listening processes besides the agents (the viewer only with a live view)
LISTENERS = ("recorder", "viewer")


def _run_pids(rundir: Path) -> dict[str, int]:
    """PIDs of the run's agent, recorder and viewer processes, by role (agent-<i>, recorder, viewer)."""
    out = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            args = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        argv = [a.decode(errors="replace") for a in args]
        if str(rundir) not in argv:
            continue
        if "agents.agent" in argv:
            out[f"agent-{argv[argv.index('--id') + 1]}"] = int(proc.name)
        elif "agents.recorder" in argv:
            out["recorder"] = int(proc.name)
        elif "agents.viewer" in argv:
            out["viewer"] = int(proc.name)
    return out


def _own_samples(rundir: Path) -> dict[str, list[list]]:
    """The memory samples the run's processes wrote themselves: {agent-<i>.<segment> | recorder | viewer: samples}."""
    out = {}
    for path in sorted(rundir.glob("agent-*.json")) + [rundir / f"{name}.json" for name in LISTENERS]:
        try:
            mem = json.loads(path.read_text()).get("memory") or {}
        except (OSError, ValueError):
            continue
        if mem.get("samples"):
            out[path.stem] = mem["samples"]
    return out


def late_fits(samples: dict[str, list[tuple[float, float]]], warm_up: float = WARM_UP_S,
              min_window: float = MIN_WINDOW_S) -> dict[str, tuple[float, float]]:
    """Per process sampled for at least ``warm_up + min_window`` seconds: the least-squares RSS
    slope after its first ``warm_up`` seconds, and its standard error, KiB per minute
    (:func:`agents.bench.trend.slope_fit`)."""
    from agents.bench.trend import slope_fit

    out = {}
    for key, pts in samples.items():
        span = pts[-1][0] - pts[0][0] if pts else 0.0
        if span >= warm_up + min_window and (fit := slope_fit(pts, skip_s=warm_up)) is not None:
            out[key] = fit
    return out


def is_flat(late: dict[str, float], limit: float = FLAT_KIB_PER_MIN) -> bool | None:
    """Every judged process's slope after its warm-up within +-limit; None: no process to judge."""
    if not late:
        return None
    return all(abs(v) <= limit for v in late.values())


def _soak_scenario(quick: bool, duration: float | None):
    from agents.scenario import apply_overrides, load

    n, rate, default = (5, 100.0, 120.0) if quick else (10, 100.0, 600.0)
    overrides = {"agents": n, "rate_hz": rate, "duration": float(duration or default)}
    return apply_overrides(load(ROOT / "configs" / "ch3_ring5.toml"), overrides), overrides


def _watch(rundir: Path, n: int, duration: float, every: float, rng: random.Random, stop: threading.Event,
           samples: dict, kills: list, say) -> None:
    """Every SAMPLE_EVERY_S: each process's RSS; every ``every`` s a random agent SIGKILLed."""
    from agents.memory import rss_kib

    start = next_kill = None
    while not stop.wait(SAMPLE_EVERY_S):
        pids = _run_pids(rundir)
        if len([r for r in pids if r.startswith("agent-")]) < n:
            continue  # not started yet, or an agent between kill and restart
        start = start or time.monotonic()
        now = time.monotonic() - start
        for role, pid in pids.items():
            rss = rss_kib(pid)
            if rss is not None:
                samples.setdefault(f"{role}@{pid}", []).append((now, rss))
        next_kill = next_kill or every
        if now >= next_kill and now < duration - every / 2:
            victim = f"agent-{rng.randrange(n)}"
            os.kill(pids[victim], signal.SIGKILL)
            kills.append({"agent": victim, "run_time": now})
            say(f"  t = {now:5.0f} s: killed {victim}")
            next_kill += every


def _own_slopes(own: dict[str, list[list]]) -> dict[str, dict]:
    """Per process, from its own samples: the slopes of RSS, live C heap, what the allocator
    holds, Python blocks, and what each trim returned."""
    from agents.bench.trend import slope_per_minute

    out = {k: {"rss": slope_per_minute([(s[0], s[1]) for s in pts]),
               "heap": slope_per_minute([(s[0], s[2]) for s in pts]),
               # what the C allocator holds for that heap (jemalloc's resident bytes)
               "held": slope_per_minute([(s[0], s[5]) for s in pts if len(s) > 5]),
               "py_blocks": slope_per_minute([(s[0], s[3]) for s in pts]),  # Python objects per minute
               # what each trim handed back (freed since the last one: churn, re-touched later)
               "released_per_trim": float(np.mean([s[4] for s in pts[1:]])) if len(pts) > 1 else None}
           for k, pts in own.items()}
    return {k: v for k, v in out.items() if v["rss"] is not None}


def bench_soak(quick: bool, say, seed: int = 7, rerun: str = "save", duration: float | None = None) -> dict:
    from agents.bench.machine import machine
    from agents.bench.trend import slope_per_minute
    from agents.launch import LaunchOptions, launch
    from agents.recording import read_agent
    from agents.simulate import design_on_the_fly
    from agents.verify import verify

    scenario, overrides = _soak_scenario(quick, duration)
    n, rate, duration, every = scenario.graph.n, scenario.run.rate_hz, scenario.run.duration, 30.0
    design = design_on_the_fly(scenario, lambda _m: None)
    say(f"machine: {machine()}")
    say(f"soak: {n} agents at {rate:g} Hz for {duration:g} s, a random agent killed every {every:g} s; "
        f"the live view: --rerun {rerun}")
    samples: dict[str, list[tuple[float, float]]] = {}  # role -> (run seconds, RSS KiB), per process
    kills: list[dict] = []
    stop = threading.Event()
    with tempfile.TemporaryDirectory() as tmp:
        rundir = Path(tmp) / "soak"
        watcher = threading.Thread(target=_watch, args=(rundir, n, duration, every, random.Random(seed), stop,
                                                         samples, kills, say), daemon=True)
        watcher.start()
        t0 = time.perf_counter()
        info = launch(scenario, rundir, design.document, lambda _m: None, overrides,
                      LaunchOptions(rerun=rerun, restart=True, barrier_timeout=120.0))
        wall = time.perf_counter() - t0
        stop.set()
        watcher.join()
        report = verify(rundir)
        last_ticks = {i: int(read_agent(rundir, i)[0].tick[i][-1]) for i in range(n)}
        own = _own_samples(rundir)
    # each process from its own second minute on (warm-up excluded), KiB per minute
    slopes = {k: v for k, pts in samples.items() if (v := slope_per_minute(pts)) is not None}
    own_slopes = _own_slopes(own)
    fits = late_fits(samples)
    late = {k: v[0] for k, v in fits.items()}
    checks = {k: report["checks"][k] for k in ("control_law", "plant", "causality", "integrity")}
    result = {
        "suite": "soak", "quick": quick, "machine": machine(), "agents": n, "rate_hz": rate, "duration_s": duration,
        "kills": kills, "restarts": info.get("restarts", []), "wall_s": wall, "allocator": info.get("allocator"), "rerun": rerun,
        "memory_slope_kib_per_min": slopes, "rss_end_kib": {k: v[-1][1] for k, v in samples.items()},
        "own_memory_slope_kib_per_min": own_slopes,  # from the processes' own samples: RSS, live C heap, held
        "own_memory_samples": own,  # [s, rss, heap, Python blocks, returned by the trim, held by the allocator] per process
        "max_abs_slope_kib_per_min": max((abs(v) for v in slopes.values()), default=None),
        "memory_late_slope_kib_per_min": late,  # after each judged process's warm-up
        # the standard error of each of those slopes (the samples' scatter around the line)
        "memory_late_slope_stderr_kib_per_min": {k: v[1] for k, v in fits.items()},
        "flat_threshold_kib_per_min": FLAT_KIB_PER_MIN, "memory_warm_up_s": WARM_UP_S,
        "memory_min_window_s": MIN_WINDOW_S, "memory_verdict_duration_s": VERDICT_DURATION_S,
        # the processes too short-lived past their warm-up to be judged (their slopes above)
        "memory_not_judged": sorted(k for k in samples if k not in fits),
        "memory_flat": is_flat(late) if duration >= VERDICT_DURATION_S else None,
        "no_deadlock": all(v == int(round(duration * rate)) for v in last_ticks.values()), "last_ticks": last_ticks,
        "verification_checks": checks, "gaps": report["gaps"], "late_ticks": report["late_ticks"],
    }
    _say_soak(say, result, info, report, fits)
    return result


def _say_soak(say, result: dict, info: dict, report: dict, fits: dict) -> None:
    """The soak's figures on the terminal."""
    slopes, late, own_slopes = result["memory_slope_kib_per_min"], result["memory_late_slope_kib_per_min"], \
        result["own_memory_slope_kib_per_min"]
    say(f"allocator of the run's processes: {info.get('allocator')}")
    say(f"kills {len(result['kills'])}, restarts {len(result['restarts'])}, gaps {len(report['gaps'])}; every agent "
        f"ticking at the end: {result['no_deadlock']}; checks {result['verification_checks']}")
    agent_slopes = [v for k, v in slopes.items() if k.startswith("agent-")]
    if agent_slopes:
        say(f"memory slope per process after the first minute: agents median {np.median(agent_slopes):+.1f}, max |.| "
            f"{max(abs(v) for v in agent_slopes):.1f} KiB/min"
            + "".join(f"; {k.split('@')[0]} {v:+.1f}" for k, v in slopes.items() if k.split("@")[0] in LISTENERS)
            + " KiB/min")
    rule = (f"RSS slope after each process's first {WARM_UP_S / 60:g} minutes, of every process that lived "
            f"{MIN_WINDOW_S / 60:g} minutes more, |.| <= {FLAT_KIB_PER_MIN:g} KiB/min, in a soak of "
            f"{VERDICT_DURATION_S / 60:g} minutes or more")
    if late:
        worst = max(late, key=lambda k: abs(late[k]))
        verdict = result["memory_flat"] if result["memory_flat"] is not None else \
            f"not judged (a smoke test: run --duration {VERDICT_DURATION_S:g} for the verdict)"
        say(f"memory flat ({rule}): {verdict}; {len(late)} processes, worst "
            f"{worst.split('@')[0]} {late[worst]:+.1f} +- {fits[worst][1]:.1f} (standard error) KiB/min")
        say("  after the warm-up, each: " + ", ".join(f"{k.split('@')[0]} {v[0]:+.1f} +- {v[1]:.1f}"
                                                       for k, v in sorted(fits.items())))
    else:
        say(f"memory not judged ({rule}): no process lived {(WARM_UP_S + MIN_WINDOW_S) / 60:g} minutes")
    for kind, name, unit in (("rss", "RSS", "KiB/min"), ("heap", "live C heap", "KiB/min"),
                             ("held", "held by the C allocator", "KiB/min"),
                             ("py_blocks", "Python objects", "blocks/min"),
                             ("released_per_trim", "returned by each trim", "KiB")):
        vals = {k: v[kind] for k, v in own_slopes.items() if v[kind] is not None}
        agents_ = [v for k, v in vals.items() if k.startswith("agent-")]
        if agents_:
            say(f"{name}, from the processes' own samples (every 5 s): agents median "
                f"{np.median(agents_):+.1f}, max |.| {max(map(abs, agents_)):.1f} {unit}"
                + "".join(f"; {k} {vals[k]:+.1f}" for k in LISTENERS if k in vals) + f" {unit}")
