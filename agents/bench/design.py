"""``zennet bench designer``: the LMI formulations, the scaling in N, chapter 5 and the simulator."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from agents.bench.machine import machine
from designer import graphs
from designer.delay_bounds import NetworkDelayTest, exact_margin, lmi_delay_bound
from designer.distributed_lqr import Chapter3Spec, design_chapter3
from designer.modal import ModalSystem
from designer.models import MODELS

THESIS_METHODS = (("implicit", 1), ("discretized", 1), ("discretized", 2), ("descriptor", 1))


def _key(method: str, n_parts: int) -> str:
    return f"discretized_np{n_parts}" if method == "discretized" else method


def _thesis_spec(n: int = 5, vertices: bool = False) -> Chapter3Spec:
    a, b = MODELS["double_integrator_2d"]()
    return Chapter3Spec(A=a, B=b, laplacian=graphs.laplacian("ring", n), Q1=10 * np.eye(4),
                        Q2=25 * np.eye(4), R=np.eye(2), topology="ring", vertices=vertices)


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
            "bounds_full_design": full.delay_bounds(), "rows": rows}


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
        bounds = d.delay_bounds()
        rows.append({"n": n, "seconds": seconds, "timings": d.timings, "bounds": bounds,
                     "certificate": d.certificate, "distinct_modes": len(d.spectrum.values),
                     "cost_bound": d.cost_bound, "cost_closed_loop": d.cost_closed_loop})
        say(f"  N = {n:5d}: {seconds:7.2f} s  exact {_f(bounds['exact'])}  implicit {_f(bounds['implicit'])}"
            f"  np1 {_f(bounds['discretized_np1'])}  np2 {_f(bounds['discretized_np2'])}"
            f"  descriptor {_f(bounds['descriptor'])}  ({d.certificate} certificate, "
            f"{len(d.spectrum.values)} distinct modes for the exact margin)")
    return rows


def _chapter5_spec(case: str, evals: int):
    from designer.chapter5 import OutputPlant
    from designer.output_feedback import Chapter5Spec

    a, b = MODELS["double_integrator_2d_xv"]()
    c = np.eye(4)[[0, 2]]
    targets = np.zeros((4, 4))
    targets[:, [0, 2]] = [[3, 3], [-3, 3], [-3, -3], [3, -3]]
    lap = graphs.laplacian("ring", 4)
    if case == "A":
        return Chapter5Spec(OutputPlant(a, b, c), lap, targets, 0.1, "A",
                            {"k1": (10, 20), "k2": (10, 20), "tau": (0.1, 0.5)}, alpha=1.0,
                            max_evaluations=evals, topology="ring")
    return Chapter5Spec(OutputPlant(a, b, c), lap, targets, 0.1, "B",
                        {"k1": (1, 15), "k2": (1, 15), "tau": (0.1, 0.3), "alpha": (0.5, 1.5)},
                        weights=(0.1, 0.1, 1.0), max_evaluations=evals, topology="ring")


def bench_chapter5(quick: bool, say) -> dict:
    """Prop. 5.3.1 check time; best objective against evaluations; certified vs exact decay rate."""
    from designer import chapter5 as c5
    from designer.output_feedback import design_chapter5

    spec = _chapter5_spec("B", 1)
    eig = c5.modal_eigenvalues(graphs.spectrum(spec.laplacian, "ring").values, spec.beta)
    check = c5.Proposition531(spec.plant, eig, 1)
    check(7.9936, 4.8889, 0.2914, 0.7915)  # compile
    rng = np.random.default_rng(0)
    points = [(rng.uniform(1, 15), rng.uniform(1, 15), rng.uniform(0.1, 0.3), rng.uniform(0.5, 1.5))
              for _ in range(40)]
    times, feasible_times = [], []
    for p in points + [(7.9936, 4.8889, 0.2914, 0.7915)] * 10:
        t0 = time.perf_counter()
        verdict, _ = check(*p)
        dt = time.perf_counter() - t0
        times.append(dt)
        if verdict.value == "feasible":
            feasible_times.append(dt)
    per_check = {"mean_ms": 1e3 * float(np.mean(times)), "median_ms": 1e3 * float(np.median(times)),
                 "feasible_mean_ms": 1e3 * float(np.mean(feasible_times)) if feasible_times else None,
                 "modes": len(set(eig))}
    say(f"  Prop. 5.3.1 check (n_p = 1, {per_check['modes']} modes): mean {per_check['mean_ms']:.1f} ms, "
        f"median {per_check['median_ms']:.1f} ms, certified points {per_check['feasible_mean_ms']:.1f} ms")
    cases = {}
    # Case B at its full budget in both modes: the thesis's point (5.61), J = 1.99573, is its measure
    for case, budget in (("A", 300 if quick else 1000), ("B", 3000)):
        t0 = time.perf_counter()
        doc = design_chapter5(_chapter5_spec(case, budget)).to_dict()
        seconds = time.perf_counter() - t0
        best, curve = float("inf"), []
        for i, e in enumerate(doc["evaluation_log"], start=1):
            best = min(best, e["objective"])
            if i in (25, 50, 100, 200, 300, 600, 1000, 2000, 3000) or i == len(doc["evaluation_log"]):
                curve.append({"evaluations": i, "best_objective": best})
        cases[case] = {"seconds": seconds, "direct_seconds": doc["search_seconds"], "k1": doc["k1"], "k2": doc["k2"], "tau": doc["tau"],
                       "alpha": doc["alpha"], "objective": doc["objective"],
                       "alpha_certified": doc["alpha_certified"], "alpha_certified_max": doc["alpha_certified_max"],
                       "alpha_exact": doc["alpha_exact"], "best_vs_evaluations": curve}
        say(f"  case {case}: {budget} evaluations in {seconds:.1f} s (DIRECT {doc['search_seconds']:.1f} s) -> k1 {doc['k1']:.4f}, k2 {doc['k2']:.4f}, "
            f"tau {doc['tau']:.4f}, alpha {doc['alpha']:.4f}, objective {doc['objective']:.5f}; alpha certified "
            f"{doc['alpha_certified']:.4f} (max {doc['alpha_certified_max']:.4f}) vs exact {doc['alpha_exact']:.4f}")
        say("    best objective after " + ", ".join(f"{c['evaluations']}: {c['best_objective']:.4f}" for c in curve))
    return {"per_check": per_check, "cases": cases}


def bench_simulator(quick: bool, say) -> list[dict]:
    """Simulated seconds per wall second of the reference simulator, ring of N, dt = 1 ms."""
    from designer.laws import LinearDelayLaw
    from designer.simulator import DelayInput, simulate_law

    spec = _thesis_spec(5)
    d = design_chapter3(replace(spec, analysis_methods=()))
    law = LinearDelayLaw(F0=d.K, F1=np.zeros_like(d.K), G=d.Phi @ d.K)
    rows = []
    for n in (5, 50, 500):
        lap = graphs.laplacian("ring", n)
        x0 = np.zeros((n, 4))
        x0[:, :2] = np.random.default_rng(1).uniform(-5, 5, (n, 2))
        duration = 10.0 if n <= 50 else (1.0 if quick else 2.0)
        t0 = time.perf_counter()
        simulate_law(spec.A, spec.B, law, lap, x0, duration, 1e-3, DelayInput.fixed(0.14))
        wall = time.perf_counter() - t0
        rows.append({"n": n, "simulated_s": duration, "wall_s": wall, "sim_s_per_wall_s": duration / wall})
        say(f"  N = {n:4d}: {duration:g} s simulated in {wall:.2f} s -> {duration / wall:.1f} sim-s per wall-s")
    return rows


def bench_designer(quick: bool, say) -> dict:
    say(f"machine: {machine()}")
    say("modal vs network-level formulation (thesis example, ring of 5):")
    comparison = bench_modal_vs_network(quick, say)
    say("design + all bounds for a ring of N agents (vertex variant):")
    scaling = bench_scaling(quick, say)
    say("chapter 5 (ring of 4, beta = 0.1):")
    chapter5 = bench_chapter5(quick, say)
    say("reference simulator (thesis law, tau = 0.14 s, dt = 1 ms):")
    simulator = bench_simulator(quick, say)
    return {"suite": "designer", "quick": quick, "machine": machine(), "modal_vs_network": comparison,
            "scaling": scaling, "chapter5": chapter5, "simulator": simulator}
