"""``zennet bench``: benchmarks measured as ratios within one run, printed and written as JSON."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from agents.scenario import MODELS
from designer import graphs
from designer.delay_bounds import NetworkDelayTest, exact_margin, lmi_delay_bound
from designer.design import Chapter3Spec, design_chapter3
from designer.modal import ModalSystem

THESIS_METHODS = (("implicit", 1), ("discretized", 1), ("discretized", 2), ("descriptor", 1))


def _key(method: str, n_parts: int) -> str:
    return f"discretized_np{n_parts}" if method == "discretized" else method


def _thesis_spec(n: int = 5, vertices: bool = False) -> Chapter3Spec:
    a, b = MODELS["double_integrator_2d"]()
    return Chapter3Spec(A=a, B=b, laplacian=graphs.laplacian("ring", n), Q1=10 * np.eye(4),
                        Q2=25 * np.eye(4), R=np.eye(2), topology="ring", vertices=vertices)


def _machine() -> dict:
    return {"cpus": os.cpu_count(), "load_avg": os.getloadavg(), "python": platform.python_version(),
            "machine": platform.machine()}


def bench_modal_vs_network(quick: bool, say) -> dict:
    """Per method: the same bisection (same interval and tolerance) on per-mode and Nn x Nn LMIs."""
    spec = _thesis_spec()
    start = time.perf_counter()
    full = design_chapter3(spec)
    thesis_seconds = time.perf_counter() - start
    say(f"thesis example, Table 3.3 (3 LMI methods, n_p = 1, 2) + exact: {thesis_seconds:.2f} s")
    system = ModalSystem(F=spec.A - spec.B @ full.K, G=spec.B @ full.Phi @ full.K, spectrum=full.spectrum)
    exact = exact_margin(system).tau
    tol = 2e-3  # coarse: the network-level solves take seconds to minutes each
    rows = []
    for method, n_parts in THESIS_METHODS:
        key = _key(method, n_parts)
        t0 = time.perf_counter()
        modal = lmi_delay_bound(NetworkDelayTest(system, method, n_parts, "modal"), exact, tol)
        t_modal = time.perf_counter() - t0
        net_test = NetworkDelayTest(system, method, n_parts, "network", spec.laplacian)
        if quick or n_parts > 1:  # one network solve at the modal bound's own first step
            tau = modal.steps[0].tau
            t0 = time.perf_counter()
            net_test(tau)
            per_net = time.perf_counter() - t0
            t0 = time.perf_counter()
            NetworkDelayTest(system, method, n_parts, "modal")(tau)
            per_modal = time.perf_counter() - t0
            row = {"method": key, "mode": "one check", "tau": tau, "modal_s": per_modal,
                   "network_s": per_net, "ratio": per_net / per_modal, "bound_modal": modal.tau,
                   "bound_network": None, "dof_modal": modal_dof(system, method, n_parts),
                   "dof_network": net_test.decision_variables}
        else:
            t0 = time.perf_counter()
            net = lmi_delay_bound(net_test, exact, tol)
            t_net = time.perf_counter() - t0
            row = {"method": key, "mode": "bisection", "tau": None, "modal_s": t_modal, "network_s": t_net,
                   "ratio": t_net / t_modal, "bound_modal": modal.tau, "bound_network": net.tau,
                   "dof_modal": modal_dof(system, method, n_parts),
                   "dof_network": net_test.decision_variables}
        rows.append(row)
        say(f"  {key:16s} {row['mode']:9s} modal {row['modal_s']:8.3f} s  network {row['network_s']:8.2f} s"
            f"  ratio {row['ratio']:7.1f}x  bounds {_f(row['bound_modal'])} / {_f(row['bound_network'])}")
    return {"thesis_table_3_3_seconds": thesis_seconds, "exact_margin": exact, "tolerance": tol,
            "bounds_full_design": full.delay_bounds(spec), "rows": rows}


def modal_dof(system: ModalSystem, method: str, n_parts: int) -> int:
    return NetworkDelayTest(system, method, n_parts, "modal").decision_variables


def _f(x) -> str:
    return "-" if x is None else f"{x:.4f}"


def bench_scaling(quick: bool, say) -> list[dict]:
    """Ring of N agents, vertex design (3.54) and vertex delay certificates, per-mode exact margin."""
    rows = []
    for n in ((5, 50, 500) if quick else (5, 50, 500, 5000)):
        spec = _thesis_spec(n, vertices=True)
        t0 = time.perf_counter()
        d = design_chapter3(spec)
        seconds = time.perf_counter() - t0
        bounds = d.delay_bounds(spec)
        rows.append({"n": n, "seconds": seconds, "timings": d.timings, "bounds": bounds,
                     "certificate": d.certificate, "distinct_modes": len(d.spectrum.values),
                     "cost_bound": d.cost_bound, "cost_closed_loop": d.cost_closed_loop})
        say(f"  N = {n:5d}: {seconds:7.2f} s  exact {_f(bounds['exact'])}  implicit {_f(bounds['implicit'])}"
            f"  np1 {_f(bounds['discretized_np1'])}  np2 {_f(bounds['discretized_np2'])}"
            f"  descriptor {_f(bounds['descriptor'])}  ({d.certificate} certificate, "
            f"{len(d.spectrum.values)} distinct modes for the exact margin)")
    return rows


def bench_designer(quick: bool, say) -> dict:
    say(f"machine: {_machine()}")
    say("modal vs network-level formulation (thesis example, ring of 5):")
    comparison = bench_modal_vs_network(quick, say)
    say("design + all bounds for a ring of N agents (vertex variant):")
    scaling = bench_scaling(quick, say)
    return {"suite": "designer", "quick": quick, "machine": _machine(), "modal_vs_network": comparison,
            "scaling": scaling}


def main(args: argparse.Namespace) -> int:
    say = print
    result = bench_designer(args.quick, say)
    out = Path(args.output or f"bench-{args.suite}.json")
    out.write_text(json.dumps(result, indent=2, default=float) + "\n")
    say(f"wrote {out}")
    return 0
