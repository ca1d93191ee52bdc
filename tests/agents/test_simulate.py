import json
from pathlib import Path

import numpy as np
import pytest

from agents import simulate as sim
from agents.cli import main
from agents.designs import load_design
from agents.recording import read_run
from agents.scenario import ScenarioError, apply_overrides, load, parse

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "ch3_ring5.toml"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    assert main(["simulate", str(CONFIG), "-o", str(out), "--duration", "2", "-q", "--every-step"]) == 0
    return out


def test_outputs_and_summary_keys(short_run):
    for name in ("trajectory.mcap", "summary.json", "design.json", "paths.png", "positions.png",
                 "control_0.png", "control_1.png"):
        assert (short_run / name).stat().st_size > 0, name
    summary = json.loads((short_run / "summary.json").read_text())
    for key in ("converged", "settling_time", "cost", "max_abs_u", "decay_rate"):
        assert key in summary
    assert summary["tau"] == 0.14 and summary["duration"] == 2.0


def test_mcap_holds_the_reference_trajectory(short_run):
    scenario = load(CONFIG)
    design = load_design(short_run / "design.json", scenario)
    traj = sim.run(scenario, design, duration=2.0)
    rec = read_run(short_run / "trajectory.mcap")
    assert rec.metadata["kind"] == "simulated" and rec.metadata["layout_version"] == "1"
    assert json.loads(rec.metadata["agents"]) == [0, 1, 2, 3, 4]
    assert "ch3_ring5" in rec.metadata["scenario"]
    for i in range(5):
        np.testing.assert_array_equal(rec.t[i], traj.t)
        np.testing.assert_array_equal(rec.x[i], traj.x[:, i])  # JSON keeps float64 exactly
        np.testing.assert_array_equal(rec.u[i], traj.u[:, i])
        np.testing.assert_array_equal(rec.z[i], traj.z[:, i])
        first = rec.used[i][500]
        assert sorted(s["sender"] for s in first) == sorted({(i + 1) % 5, (i - 1) % 5})
        assert all(s["age"] == s["target"] == pytest.approx(0.14) for s in first)


def test_the_default_record_is_the_live_tick_grid(short_run, tmp_path):
    out = tmp_path / "grid"
    assert main(["simulate", str(CONFIG), "-o", str(out), "--design", str(short_run / "design.json"), "--duration",
                 "2", "-q", "--no-figures"]) == 0
    scenario = load(CONFIG)
    traj = sim.run(scenario, load_design(short_run / "design.json", scenario), duration=2.0)
    rec = read_run(out / "trajectory.mcap")
    every = int(round(1 / (scenario.run.rate_hz * scenario.run.dt)))  # 200 Hz over 1 ms steps: every 5th
    for i in range(5):
        np.testing.assert_array_equal(rec.t[i], traj.t[::every])  # the ticks a live run logs: k / rate_hz
        np.testing.assert_array_equal(rec.x[i], traj.x[::every, i])
        assert rec.tick[i].tolist() == list(range(len(traj.t[::every])))


def test_a_diverged_trajectory_keeps_its_nan_and_inf_in_the_mcap(short_run, tmp_path):
    """The record skips the NaN search only when the whole trajectory is finite."""
    scenario = load(CONFIG)
    design = load_design(short_run / "design.json", scenario)
    traj = sim.run(scenario, design, duration=0.5)
    traj.x[100:, 2, 1] = np.inf
    traj.u[200:, 3, 0] = np.nan
    sim.record(tmp_path / "t.mcap", scenario, design, traj, "r", every_step=True)
    rec = read_run(tmp_path / "t.mcap")
    np.testing.assert_array_equal(rec.x[2], traj.x[:, 2])  # inf read back as inf, not None
    np.testing.assert_array_equal(rec.u[3], traj.u[:, 3])  # NaN as NaN (assert_array_equal: NaN == NaN)
    assert all(s["seq"] is None for s in rec.used[0][0])


def test_design_file_and_on_the_fly_design_agree(short_run):
    scenario = load(CONFIG)
    from_file = load_design(short_run / "design.json", scenario).law()
    fresh = sim.design_on_the_fly(scenario, lambda _m: None).law()
    np.testing.assert_allclose(from_file.F0, fresh.F0)
    np.testing.assert_allclose(from_file.G, fresh.G)


def test_sweep_reproduces_the_shape_of_fig_3_22(tmp_path):
    scenario = load(CONFIG)
    design = sim.design_on_the_fly(scenario, lambda _m: None)
    curve = sim.sweep(scenario, design, sim.parse_sweep("0:0.2:0.02"), lambda _m: None)
    # relative information pays off at small delays and stops paying off below the exact margin
    assert curve["rows"][0]["cost"] < curve["cost_without_relative"]
    assert curve["crossover_tau"] is not None
    assert 0 < curve["crossover_tau"] < design.exact_margin
    assert 0.08 < curve["crossover_tau"] < 0.14  # the thesis reads "about 0.11 s"


def test_per_link_uniform_delay_scenario(tmp_path):
    text = CONFIG.read_text().replace('kind = "fixed"', 'kind = "uniform"').replace(
        "tau = 0.14", "low = 0.05\nhigh = 0.15\nhold = 0.05\nseed = 4").replace("per_link = false", "per_link = true")
    scenario = parse(text)
    traj = sim.run(scenario, sim.design_on_the_fly(scenario, lambda _m: None), duration=1.0)
    assert traj.tau.shape == (1001, 10)  # one column per directed link of the ring
    assert traj.tau.min() >= 0.05 and traj.tau.max() <= 0.15
    assert not np.allclose(traj.tau[:, 0], traj.tau[:, 1])


def test_delay_section_rejections():
    with pytest.raises(ScenarioError, match="delay"):
        parse(CONFIG.read_text().replace('kind = "fixed"', 'kind = "sinusoid"').replace(
            "tau = 0.14", "mean = 0.1\namplitude = 0.05\nomega = 30.0"))
    with pytest.raises(ScenarioError, match="delay.tau"):
        parse(CONFIG.read_text().replace("tau = 0.14", "tau = -1.0"))
    with pytest.raises(ScenarioError, match="delay.file"):
        parse(CONFIG.read_text().replace('kind = "fixed"', 'kind = "trace"').replace(
            "tau = 0.14", 'file = "../../etc/passwd"'))
    with pytest.raises(ScenarioError, match="sweep"):
        sim.parse_sweep("0:0.3")


def test_chapter4_laws_converge_and_cost_about_the_plain_lqr(tmp_path):
    # docs/readings.md#c4-costs: only the ratios of the printed costs mean something: about 1.04 (Thm 4.3.2) and
    # 1.03 (Thm 4.3.3) against the plain LQR (4.102). Our initial conditions differ from the
    # thesis's (not printed), so the check is the shape: converged, a little above the plain LQR.
    for name in ("ch4_ring5_fixed", "ch4_ring5_varying"):
        out = tmp_path / name
        assert main(["simulate", str(ROOT / "configs" / f"{name}.toml"), "-o", str(out), "--no-figures",
                     "--duration", "8", "-q"]) == 0
        s = json.loads((out / "summary.json").read_text())
        ratio = s["cost"] / s["baseline_without_relative"]["cost"]
        assert s["converged"] and 1.0 < ratio < 1.1, (name, ratio)


def test_chapter5_case_b_reaches_the_square_not_its_mirror(tmp_path):
    text = (ROOT / "configs" / "ch5_square4_caseB.toml").read_text().replace(
        "max_evaluations = 3000", "max_evaluations = 200")
    cfg = tmp_path / "caseB.toml"
    cfg.write_text(text)
    out = tmp_path / "run"
    assert main(["simulate", str(cfg), "-o", str(out), "--no-figures", "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    square = np.array([[3, 3], [-3, 3], [-3, -3], [3, -3]], float)
    final = np.array(s["final_formation"])
    assert s["converged"]
    assert np.max(np.abs(final - square)) < 0.1
    assert np.max(np.abs(final + square)) > 5  # the mirrored formation of the printed "- d_i"
    design = json.loads((out / "design.json").read_text())
    assert s["tau"] == design["tau"]  # the designed artificial delay is the one applied
    lo, hi = design["stable_tau_interval"]
    assert lo <= design["tau"] <= hi
    # --tau moves chapter 5's delay (what zennet sweep --tau does): beyond the stable window the
    # loop does not converge, in the reference and in the agents' delay lines alike
    scenario = apply_overrides(load(cfg), {"tau": hi * 1.1})
    law = load_design(out / "design.json", scenario)
    assert sim.link_delays(scenario, law.design_tau)(0, 1)(0.0) == pytest.approx(hi * 1.1)
    assert sim.run(scenario, law).tau[0] == pytest.approx(hi * 1.1)
    assert not sim.score(scenario, law, sim.run(scenario, law, duration=20.0))["converged"]
    plain = load(cfg)
    assert sim.link_delays(plain, law.design_tau)(0, 1)(0.0) == pytest.approx(design["tau"])


def test_the_library_simulates_what_zennet_simulate_records(short_run, tmp_path):
    """distributed_lqr + simulate from Python give the trajectory `zennet simulate` writes for that design."""
    from designer import distributed_lqr, simulate

    sc = load(CONFIG)
    d = distributed_lqr(sc.agent.A, sc.agent.B, sc.graph.laplacian, sc.design.Q1, sc.design.Q2, sc.design.R)
    # the CLI's own design: the same Phi up to where Clarabel stops on the flat optimum (distributed_gain)
    np.testing.assert_allclose(d.Phi, json.loads((short_run / "design.json").read_text())["Phi"], atol=1e-4)
    (tmp_path / "design.json").write_text(json.dumps({"scenario": sc.name, **d.to_dict()}))
    out = tmp_path / "sim"
    assert main(["simulate", str(CONFIG), "--design", str(tmp_path / "design.json"), "-o", str(out),
                 "--duration", "2", "--no-figures", "-q"]) == 0
    x0 = sc.run.initial_states(sc.graph.n, 4, sc.agent.positions)
    traj = simulate(d, x0, 2.0, tau=0.14, dt=sc.run.dt)
    rec = read_run(out / "trajectory.mcap")
    for i in range(sc.graph.n):
        idx = np.round(rec.t[i] / traj.dt).astype(int)
        np.testing.assert_allclose(rec.x[i], traj.x[idx, i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(rec.u[i], traj.u[idx, i], rtol=0, atol=1e-12)
