"""``zennet bench network``: the transport's latency floor and applied-delay error on loopback."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from agents.bench.machine import machine

def _network_row(label: str, neighbours: dict, rate: float, delay: dict, duration: float, say) -> dict:
    import tempfile

    from agents.bench.probe import run_probes

    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        reports = run_probes(neighbours, Path(tmp), rate=rate, duration=duration, delay=delay)
    lat = np.concatenate([np.array(link["latency_s"]) for r in reports.values() for link in r["links"].values()])
    err = np.concatenate([np.array(r["errors_ms"]) for r in reports.values()])
    gaps = sum(link["gaps"] for r in reports.values() for link in r["links"].values())
    late = sum(link["late"] for r in reports.values() for link in r["links"].values())
    row = {"setting": label, "processes": len(neighbours), "rate_hz": rate, "delay": delay,
           "latency_p50_us": 1e6 * float(np.percentile(lat, 50)), "latency_p99_us": 1e6 * float(np.percentile(lat, 99)),
           "delay_error_p50_ms": float(np.percentile(err, 50)), "delay_error_p99_ms": float(np.percentile(err, 99)),
           "delay_error_max_ms": float(err.max()), "gaps": int(gaps), "late_samples": int(late),
           "late_ticks": int(sum(r["late_ticks"] for r in reports.values())), "reports": len(reports),
           "load_avg_before": load}
    say(f"  {label:34s} lat p50 {row['latency_p50_us']:7.0f} us p99 {row['latency_p99_us']:7.0f} us  "
        f"delay err p50 {row['delay_error_p50_ms']:.3f} p99 {row['delay_error_p99_ms']:.3f} ms  gaps {gaps} "
        f"late {late}  load {load[0]:.2f}")
    return row


def bench_network(quick: bool, say) -> dict:
    """Latency floor and applied-delay error of the transport on loopback (real Zenoh processes)."""
    duration = 2.0 if quick else 5.0
    pair = {0: [1], 1: [0]}
    fixed = {"kind": "fixed", "tau": 0.1}
    rows = []
    for rate in (100.0, 200.0, 1000.0):
        rows.append(_network_row(f"2 processes, {rate:g} Hz, fixed", pair, rate, fixed, duration, say))
    for delay in ({"kind": "sinusoid", "mean": 0.1, "amplitude": 0.05, "omega": 1.0},
                  {"kind": "uniform", "low": 0.05, "high": 0.15, "hold": 0.05, "seed": 1}):
        rows.append(_network_row(f"2 processes, 200 Hz, {delay['kind']}", pair, 200.0, delay, duration, say))
    for n in ((5, 10) if quick else (5, 10, 20)):
        ring = {i: sorted({(i - 1) % n, (i + 1) % n}) for i in range(n)}
        rows.append(_network_row(f"{n} processes (ring), 200 Hz, fixed", ring, 200.0, fixed, duration, say))
    top = next(r for r in rows if r["setting"] == "2 processes, 200 Hz, fixed")
    return {"suite": "network", "quick": quick, "machine": machine(),
            **{k: top[k] for k in ("latency_p50_us", "latency_p99_us", "delay_error_p50_ms", "delay_error_p99_ms")},
            "rows": rows}
