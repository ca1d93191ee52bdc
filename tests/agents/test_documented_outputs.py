"""What the docs say the commands write, checked on what they write: every design.json key of
docs/design.md (both ways), and chapter 3's summary.json and sweep against closed forms."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from agents import simulate as sim
from agents.cli import main
from agents.designs import load_design
from agents.recording import read_run
from agents.scenario import load

ROOT = Path(__file__).resolve().parents[2]
DESIGN_MD = (ROOT / "docs" / "design.md").read_text()
CH3 = ROOT / "configs" / "ch3_ring5.toml"


def documented_keys(heading: str) -> set[str]:
    """The backticked names in the first column of the key table under ``### heading``."""
    section = DESIGN_MD.split(f"### {heading}\n", 1)[1].split("\n#", 1)[0]
    keys: set[str] = set()
    for row in re.findall(r"^\| ([^|]+) \|", section, flags=re.M):
        keys |= set(re.findall(r"`([^`]+)`", row))
    return keys


SHARED = documented_keys("Keys shared by chapters 3 and 4")
ONLY = {"delay_independent": {"stable_for_all_delays"},
        "delay_dependent_fixed": {"alpha0", "alpha1", "search_alpha"},
        "delay_dependent_varying": {"tau_max"}}


def design(tmp_path: Path, config: Path, edit=lambda text: text) -> dict:
    cfg = tmp_path / config.name
    cfg.write_text(edit(config.read_text()))
    out = tmp_path / "design.json"
    assert main(["design", str(cfg), "-o", str(out), "-q"]) == 0
    return json.loads(out.read_text())


def test_chapter_3_design_json_has_exactly_the_documented_keys(tmp_path):
    doc = design(tmp_path, CH3)
    expected = documented_keys("`lqr_two_step`") | SHARED | {"scenario"}
    assert set(doc) == expected, (set(doc) - expected, expected - set(doc))


@pytest.mark.parametrize("method,config", [("delay_independent", "ch4_ring5_independent.toml"),
                                           ("delay_dependent_fixed", "ch4_ring5_fixed.toml"),
                                           ("delay_dependent_varying", "ch4_ring5_varying.toml")])
def test_chapter_4_design_json_has_exactly_the_documented_keys(tmp_path, method, config):
    doc = design(tmp_path, ROOT / "configs" / config)
    table = documented_keys("`delay_independent`, `delay_dependent_fixed`, `delay_dependent_varying`")
    others = set().union(*(keys for m, keys in ONLY.items() if m != method))
    expected = (table | SHARED | {"scenario"}) - others - set(ONLY) - {"Theorem 4.3.1", "Theorem 4.3.2",
                                                                     "Theorem 4.3.3"}
    if method == "delay_dependent_varying":
        expected -= {"tau"}  # documented for 4.3.1 and 4.3.2 only
    assert doc["method"] == method
    assert set(doc) == expected, (set(doc) - expected, expected - set(doc))


@pytest.mark.parametrize("objective", ["lmi", "exact"])
def test_chapter_5_design_json_has_exactly_the_documented_keys(tmp_path, objective):
    doc = design(tmp_path, ROOT / "configs" / "ch5_square4_caseA.toml",
                 lambda t: t.replace("max_evaluations = 300", "max_evaluations = 40")
                 .replace('objective = "lmi"', f'objective = "{objective}"'))
    table = documented_keys("`delayed_output_feedback`") - {"delayed_output_feedback", "A", "B", "lmi", "exact",
                                                             "feasible", "rejected", "x", "verdict", "detail",
                                                             "seconds", "direct_lmi", "direct_exact",
                                                             "ground_truth", "null", "true"}
    expected = table | {"scenario"}
    if objective == "lmi":
        expected -= {"lmi_design"}
    assert set(doc) == expected, (set(doc) - expected, expected - set(doc))
    assert set(doc["timings"]) <= {"direct_lmi", "direct_exact", "ground_truth"}
    assert set(doc["evaluation_log"][0]) == {"x", "objective", "verdict", "detail", "seconds"}


def network_cost_at_zero_delay(design_doc: dict, x0: np.ndarray, relative: bool = True) -> float:
    """J (3.8) over [0, inf) of the ring's closed loop at tau = 0, X0' P X0 with P from a Lyapunov
    equation of the whole network (I (x) (A - BK) - L (x) B Phi K)."""
    from designer import graphs, models

    A, B = models.double_integrator_2d()
    L = graphs.laplacian("ring", 5)
    K, PhiK = np.array(design_doc["K"]), np.array(design_doc["Phi_K"]) * relative
    I5 = np.eye(5)
    Kn = np.kron(I5, K) + np.kron(L, PhiK)  # U = -Kn X
    Acl = np.kron(I5, A) - np.kron(I5, B) @ Kn
    Qn = np.kron(I5, 10.0 * np.eye(4)) + np.kron(L, 25.0 * np.eye(4)) + Kn.T @ np.kron(I5, np.eye(2)) @ Kn
    P = solve_continuous_lyapunov(Acl.T, -Qn)
    X0 = x0.reshape(-1)
    return float(X0 @ P @ X0)


def test_chapter_3_summary_against_the_closed_loop_lyapunov_cost(tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", str(CH3), "-o", str(out), "--tau", "0", "--duration", "20", "-q", "--no-figures"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    rec = read_run(out / "trajectory.mcap")
    x0 = np.array([rec.x[i][0] for i in range(5)])
    expected = network_cost_at_zero_delay(json.loads((out / "design.json").read_text()), x0)
    assert summary["cost"] == pytest.approx(expected, rel=1e-4)
    # settling: the last tick where the largest distance to the origin exceeds 1 % of its start
    t = np.asarray(rec.t[0])
    dev = np.max([np.linalg.norm(np.asarray(rec.x[i])[:, :2], axis=1) for i in range(5)], axis=0)
    last_out = np.flatnonzero(dev > 0.01 * dev[0])[-1]
    assert summary["converged"] is True
    assert t[last_out] < summary["settling_time"] <= t[last_out + 1] + 1e-12


def test_simulate_sweep_delay_through_the_command_line(tmp_path):
    out = tmp_path / "sweep"
    assert main(["simulate", str(CH3), "-o", str(out), "--sweep-delay", "0:0.24:0.04", "-q"]) == 0
    sweep = json.loads((out / "sweep.json").read_text())
    assert (out / "sweep.png").stat().st_size > 10_000
    rows = {round(r["tau"], 6): r for r in sweep["rows"]}
    assert sorted(rows) == [0.0, 0.04, 0.08, 0.12, 0.16, 0.2, 0.24]
    scenario = load(CH3)
    designed = load_design(out / "design.json", scenario)
    x0 = sim.run(scenario, designed, tau=0.0, duration=0.01).x[0]  # the scenario's initial states
    # at tau = 0, and for the plain LQR line, the cost is the Lyapunov cost (the runs last 10 s)
    assert rows[0.0]["cost"] == pytest.approx(network_cost_at_zero_delay(designed.document, x0), rel=1e-3)
    assert sweep["cost_without_relative"] == pytest.approx(
        network_cost_at_zero_delay(designed.document, x0, relative=False), rel=1e-3)
    exact = designed.document["delay_bounds"]["exact"]
    assert sweep["exact_margin"] == pytest.approx(exact)
    assert all(rows[t]["converged"] for t in rows if t <= 0.16)  # 0.2 s decays too slowly for 10 s
    assert not rows[0.24]["converged"] and rows[0.24]["cost"] > rows[0.16]["cost"]  # beyond the margin
    assert 0.08 < sweep["crossover_tau"] < 0.14  # Fig. 3.22: about 0.11 s
