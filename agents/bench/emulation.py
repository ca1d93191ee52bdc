"""``zennet bench emulation``: how many live agents this machine keeps on time, against the floor.

For each tick rate (100 and 200 Hz) the thesis ring is launched live (real processes, Zenoh,
recorder and the viewer's Rerun file sink on, as ``zennet launch`` runs it) with N = 5, 10, ... agents until more
than ``LATE_LIMIT`` of the ticks wake late (more than half a period after their deadline); the
largest N under the limit is the answer for that rate. Before each, the floor (:mod:`agents.bench.floor`,
a bare Python Zenoh agent at the same N and rate) is measured in the same run; every row carries
its CPU per agent tick and its ratio to that floor (``cpu_ratio_to_floor``: ratios are what count,
absolute times move from machine to machine), with the applied delay error and the fidelity from
the run's own verification.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

LATE_LIMIT = 0.01
ROOT = Path(__file__).resolve().parents[2]


def emulation_row(n: int, rate: float, duration: float, workdir: Path, say, floor_ms: float | None = None) -> dict:
    import os

    from agents.launch import LaunchOptions, launch
    from agents.scenario import apply_overrides, load
    from agents.simulate import design_on_the_fly
    from agents.verify import verify

    overrides = {"agents": n, "rate_hz": rate, "duration": duration}
    scenario = apply_overrides(load(ROOT / "configs" / "ch3_ring5.toml"), overrides)
    design = design_on_the_fly(scenario, lambda _m: None)
    rundir = workdir / f"ring{n}-{rate:g}hz"
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    info = launch(scenario, rundir, design.document, lambda _m: None, overrides, LaunchOptions())
    wall = time.perf_counter() - t0
    report = verify(rundir)
    ticks = n * report["ticks_expected"]
    cpu = [c for c in report["cpu_seconds"].values() if c is not None]
    per_tick = 1e3 * sum(cpu) / ticks if cpu else None
    row = {"agents": n, "rate_hz": rate, "duration_s": duration, "late_ticks": report["late_ticks"],
           "late_fraction": report["late_ticks"] / ticks, "cpu_per_agent": sum(cpu) / len(cpu) / duration if cpu else None,
           "cpu_per_tick_ms": per_tick, "cpu_ratio_to_floor": None if not (per_tick and floor_ms) else per_tick / floor_ms,
           "delay_error_ms": report["delay_error_ms"], "fidelity_deviation": report["fidelity_deviation"],
           "verified": report["verified"], "barrier_s": info.get("barrier_seconds"), "wall_s": wall,
           "wire_latency_ms": (report["wire"] or {}).get("latency_ms"), "load_avg_before": load_before}
    d = row["delay_error_ms"]
    say(f"  N = {n:3d} @ {rate:5.0f} Hz: late {100 * row['late_fraction']:6.2f} %  CPU/tick "
        f"{row['cpu_per_tick_ms'] or 0:.3f} ms = {row['cpu_ratio_to_floor'] or 0:.2f} x the floor  delay err p50/p99/max {d['p50']:.3f}/{d['p99']:.3f}/"
        f"{d['max']:.3f} ms  fidelity {row['fidelity_deviation']:.4f}  verified {row['verified']}  "
        f"(barrier {row['barrier_s']:.1f} s)")
    return row


def bench_emulation(quick: bool, say) -> dict:
    from agents.bench.floor import run_floor
    from agents.bench.machine import machine

    duration = 5.0 if quick else 10.0
    sizes = (5, 10, 20) if quick else (5, 10, 15, 20, 30, 40, 60)
    always = sizes[:2]  # measured whatever the late ticks: the ratios at N = 5 and 10 are compared
    say(f"machine: {machine()}")
    say(f"live thesis ring, {duration:g} s per row, late tick = woke > T/2 after its deadline, limit "
        f"{100 * LATE_LIMIT:g} %:")
    rows, floors, largest = [], [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (100.0, 200.0):
            largest[f"{rate:g}"] = None
            for n in sizes:
                floor = run_floor(n, rate, duration)
                floors.append({**floor, "setting": "floor: bare Python Zenoh agent", "cpu_ratio_to_floor": 1.0})
                say(f"  N = {n:3d} @ {rate:5.0f} Hz: floor {floor['cpu_per_tick_ms']:.3f} ms per agent tick "
                    f"(late {100 * floor['late_ticks'] / floor['ticks']:.2f} %)")
                row = emulation_row(n, rate, duration, Path(tmp), say, floor["cpu_per_tick_ms"])
                rows.append(row)
                on_time = row["late_fraction"] <= LATE_LIMIT and row["verified"]
                if on_time and largest[f"{rate:g}"] == (sizes[sizes.index(n) - 1] if n != sizes[0] else None):
                    largest[f"{rate:g}"] = n
                if not on_time and n >= always[-1]:
                    break
    for rate, n in largest.items():
        say(f"largest N with < {100 * LATE_LIMIT:g} % late ticks at {rate} Hz: {n}"
            + (" (the largest size tried)" if n == sizes[-1] else ""))
    return {"suite": "emulation", "quick": quick, "machine": machine(), "late_limit": LATE_LIMIT,
            "largest_agents": largest, "floor_rows": floors, "rows": rows}
