import numpy as np
import pytest

from designer import chapter5 as c5
from designer import graphs
from designer.lmi import Verdict
from designer.output_feedback import Chapter5Spec, design_chapter5
from designer.simulator import DelayInput, simulate_law as simulate


def plant_5_3() -> c5.OutputPlant:
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    b = np.zeros((4, 2))
    b[1, 0] = b[3, 1] = 1.0
    c = np.zeros((2, 4))
    c[0, 0] = c[1, 2] = 1.0
    return c5.OutputPlant(a, b, c)


LAP = graphs.laplacian("ring", 4)
EIG = c5.modal_eigenvalues(graphs.spectrum(LAP, "ring").values, 0.1)
SQUARE = np.array([[3.0, 3.0], [-3.0, 3.0], [-3.0, -3.0], [3.0, -3.0]])


def targets() -> np.ndarray:
    x = np.zeros((4, 4))
    x[:, [0, 2]] = SQUARE
    return x


def test_thesis_points_are_certified_and_below_the_exact_rate():
    check = c5.Proposition531(plant_5_3(), EIG, 1)
    for k1, k2, tau, alpha in [(10 + 10 * 5 / 6, 11.2963, 1 / 6, 1.0),  # (5.59), readings.md#c5-direct
                               (7.9936, 4.8889, 0.29136, 0.7915)]:  # (5.61)
        assert check(k1, k2, tau, alpha)[0] is Verdict.FEASIBLE
        assert alpha <= c5.exact_decay_rate(plant_5_3(), EIG, k1, k2, tau)


@pytest.mark.parametrize("seed", range(3))
def test_points_near_the_thesis_designs_certify_just_below_the_exact_rate_and_never_above(seed):
    # Around (5.59) and (5.61), where Prop 5.3.1 is nearly tight: each point certifies 0.85 of its
    # exact decay rate (0.89 to 1.0 of it is certifiable there), and none 1.01 of it (the oracle).
    rng = np.random.default_rng(100 + seed)
    check = c5.Proposition531(plant_5_3(), EIG, 1)
    for k1, k2, tau in [(18.3333, 11.2963, 1 / 6), (7.9936, 4.8889, 0.29136)]:
        k1, k2, tau = (v * rng.uniform(0.97, 1.03) for v in (k1, k2, tau))
        exact = c5.exact_decay_rate(plant_5_3(), EIG, k1, k2, tau)
        assert check(k1, k2, tau, 0.85 * exact)[0] is Verdict.FEASIBLE, (k1, k2, tau, exact)
        assert check(k1, k2, tau, 1.01 * exact)[0] is not Verdict.FEASIBLE, (k1, k2, tau, exact)


@pytest.mark.parametrize("seed", range(4))
def test_certified_alpha_never_exceeds_the_exact_decay_rate(seed):
    rng = np.random.default_rng(seed)
    check = c5.Proposition531(plant_5_3(), EIG, 1)
    k1, k2, tau = rng.uniform(5, 20), rng.uniform(3, 12), rng.uniform(0.1, 0.4)
    exact = c5.exact_decay_rate(plant_5_3(), EIG, k1, k2, tau)
    for alpha in (0.2, 0.5, 0.8, 1.0, 1.3):
        if check(k1, k2, tau, alpha)[0] is Verdict.FEASIBLE:
            assert alpha <= exact + 1e-9


def test_offsets_make_the_square_the_equilibrium_not_its_mirror():
    plant = plant_5_3()
    k1, k2, beta = 7.9936, 4.8889, 0.1
    d = c5.formation_offsets(plant, k1, k2, beta, LAP, targets())
    # (5.20) with the sign of readings.md#c5-offsets: d_i = (k1/k2 - 1) p_i - beta z_i(p)
    expected = (k1 / k2 - 1) * SQUARE - beta * (LAP @ SQUARE)
    np.testing.assert_allclose(d, expected, atol=1e-12)
    law = plant.law(k1, k2, beta, d)
    traj = simulate(plant.A, plant.B, law, LAP, targets(), 5.0, 1e-3, DelayInput.fixed(0.29136))
    np.testing.assert_allclose(traj.x[-1], targets(), atol=1e-9)  # starts at the formation, stays


def case_spec(case: str, evals: int, objective: str = "lmi") -> Chapter5Spec:
    if case == "A":
        return Chapter5Spec(plant_5_3(), LAP, targets(), 0.1, "A",
                            {"k1": (10, 20), "k2": (10, 20), "tau": (0.1, 0.5)}, alpha=1.0,
                            max_evaluations=evals, objective=objective, topology="ring")
    return Chapter5Spec(plant_5_3(), LAP, targets(), 0.1, "B",
                        {"k1": (1, 15), "k2": (1, 15), "tau": (0.1, 0.3), "alpha": (0.5, 1.5)},
                        weights=(0.1, 0.1, 1.0), max_evaluations=evals, objective=objective, topology="ring")


def test_case_a_reaches_the_thesis_objective_within_150_evaluations():
    doc = design_chapter5(case_spec("A", 150)).to_dict()
    assert doc["objective"] <= 29.8  # thesis: k1 = 18.33, k2 = 11.29, tau = 0.1667 -> J = 29.80
    assert doc["objective"] == pytest.approx(doc["k1"] + doc["k2"] + doc["tau"], rel=1e-12)  # (5.55)
    recheck = c5.Proposition531(plant_5_3(), EIG, 1)  # the returned point, checked anew
    assert recheck(doc["k1"], doc["k2"], doc["tau"], 1.0)[0] is Verdict.FEASIBLE
    assert 1.0 <= c5.exact_decay_rate(plant_5_3(), EIG, doc["k1"], doc["k2"], doc["tau"])
    assert doc["evaluations"] == len(doc["evaluation_log"]) == 150
    best = min((e for e in doc["evaluation_log"] if e["verdict"] == "feasible"), key=lambda e: e["objective"])
    assert best["x"][:3] == [doc["k1"], doc["k2"], doc["tau"]]  # the best point comes from our log
    assert doc["alpha_certified"] == 1.0 <= doc["alpha_exact"]
    lo, hi = doc["stable_tau_interval"]
    assert lo <= doc["tau"] <= hi


def test_case_b_capped_and_the_exact_objective():
    doc = design_chapter5(case_spec("B", 120, objective="exact")).to_dict()
    assert doc["feasibility"] == "exact" and "lmi_design" in doc
    assert doc["alpha"] <= doc["alpha_exact"] + 1e-12  # the exact search's own constraint
    if doc["alpha_certified"] is not None:
        assert doc["alpha_certified"] <= doc["alpha_exact"] + 1e-9
    lmi = doc["lmi_design"]
    assert lmi["alpha_certified"] <= lmi["alpha_exact"]
    # (5.56) from the returned gains: J = (0.1 k1 + 0.1 k2 + tau) / alpha
    assert doc["objective"] == pytest.approx((0.1 * doc["k1"] + 0.1 * doc["k2"] + doc["tau"]) / doc["alpha"],
                                             rel=1e-12)


@pytest.mark.slow
def test_case_b_full_budget_reproduces_the_thesis():
    doc = design_chapter5(case_spec("B", 3000)).to_dict()
    # (5.61): k1 = 7.9936, k2 = 4.8889, tau = 0.2913, alpha = 0.7915 -> objective 1.9957
    assert doc["objective"] <= 1.99573 + 1e-5
    assert doc["objective"] == pytest.approx((0.1 * doc["k1"] + 0.1 * doc["k2"] + doc["tau"]) / doc["alpha"],
                                             rel=1e-12)
    assert c5.Proposition531(plant_5_3(), EIG, 1)(doc["k1"], doc["k2"], doc["tau"], doc["alpha"])[0] \
        is Verdict.FEASIBLE
    assert doc["alpha_certified"] <= doc["alpha_exact"]
