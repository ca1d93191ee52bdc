from pathlib import Path

import numpy as np
import pytest

from agents.scenario import ScenarioError, load, parse

ROOT = Path(__file__).resolve().parents[2]
GOOD = (ROOT / "configs" / "ch3_ring5.toml").read_text()


def with_(old: str, new: str) -> str:
    assert old in GOOD, old
    return GOOD.replace(old, new)


def test_every_config_loads():
    for path in sorted((ROOT / "configs").glob("*.toml")):
        sc = load(path)
        assert sc.name == path.stem


def test_thesis_scenario():
    sc = parse(GOOD)
    assert sc.graph.n == 5 and sc.graph.topology == "ring"
    np.testing.assert_array_equal(sc.design.Q1, 10 * np.eye(4))
    assert sc.analysis.methods == ("implicit", "discretized", "descriptor", "exact")
    assert sc.analysis.n_parts == (1, 2)


@pytest.mark.parametrize("text,field", [
    (with_('topology = "ring"', 'topology = "edges"\nedges = [[0, 1], [2, 3], [3, 4]]'), "graph"),  # disconnected
    (with_('topology = "ring"', 'topology = "laplacian"\nlaplacian = [[1,-1,0,0,0],[0,1,-1,0,0],'
                                '[0,0,1,-1,0],[0,0,0,1,-1],[-1,0,0,0,1]]'), "graph"),  # directed
    (with_('model = "double_integrator_2d"', 'A = [[0, 1], [0, 0], [1, 1]]\nB = [[0], [1], [0]]'), "agent.A"),
    (with_('model = "double_integrator_2d"', 'A = [[0, 1], [0, 0]]\nB = [[0], [1], [1]]'), "agent.B"),
    (with_('model = "double_integrator_2d"', 'A = [[0, 1], [0, 0]]\nB = [[1], [0]]'), "agent"),  # uncontrollable
    (with_("Q1 = 10.0", "Q1 = -1.0"), "design.Q1"),
    (with_("Q2 = 25.0", "Q2 = [[1, 2, 0, 0], [2, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]"), "design.Q2"),
    (with_("R = 1.0", "R = 0.0"), "design.R"),
    (with_("R = 1.0", "R = [[1, 0], [0, 1], [0, 0]]"), "design.R"),
    (with_("R = 1.0", "R = 1.0\nRR = 2.0"), "design.RR"),  # unknown key
    (with_("n = 5", "n = 1"), "graph.n"),
    (with_("n = 5", 'n = "five"'), "graph.n"),
    (with_('topology = "ring"', 'topology = "rnig"'), "graph.topology"),
    (with_('method = "lqr_two_step"', 'method = "lqr_three_step"'), "design.method"),
    (with_('method = "lqr_two_step"', 'method = "delay_independent"'), "design.Q1"),  # keys of another method
    (with_('n_parts = [1, 2]', 'n_parts = [0]'), "analysis.n_parts"),
    (with_('"exact"]', '"exakt"]'), "analysis.methods"),
    ("name = 'x'\n[agent\n", "not valid TOML"),
    (GOOD + "\n[extra]\nx = 1\n", "extra"),
])
def test_rejections_are_one_line_and_name_the_field(text, field):
    with pytest.raises(ScenarioError) as err:
        parse(text)
    msg = str(err.value)
    assert "\n" not in msg
    assert field in msg


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load(tmp_path / "nope.toml")


def test_oversized_file(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(GOOD + "#" * (1 << 20))
    with pytest.raises(ScenarioError, match="larger than"):
        load(big)


def test_network_section():
    assert parse(GOOD).network.embedded
    sc = parse(GOOD + '\n[network]\nmode = "client"\nconnect = ["tcp/192.0.2.1:7447"]\n')
    assert sc.network.mode == "client" and sc.network.connect == ("tcp/192.0.2.1:7447",)
    for bad, field in [('mode = "router"', "network.mode"), ('listen = ["192.0.2.1:7447"]', "network.listen"),
                       ('mode = "client"', "network.connect"), ('config = "/etc/zenoh.json5"', "network.config")]:
        with pytest.raises(ScenarioError, match=field):
            parse(GOOD + f"\n[network]\n{bad}\n")


def test_delay_line_options():
    sc = parse(with_("per_link = false", 'per_link = false\nloss = 0.05\nstale_after = 0.2\n'
                                         'stale_policy = "drop"\ninterpolation = "linear"'))
    d = sc.delay
    assert (d.loss, d.stale_after, d.stale_policy, d.interpolation) == (0.05, 0.2, "drop", "linear")
    for bad, field in [("loss = 1.5", "delay.loss"), ('stale_policy = "keep"', "delay.stale_policy"),
                       ("stale_after = 0", "delay.stale_after"), ('interpolation = "cubic"', "delay.interpolation")]:
        with pytest.raises(ScenarioError, match=field):
            parse(with_("per_link = false", f"per_link = false\n{bad}"))
    net = parse(GOOD).network.session_config(7001, 7000)
    assert net.listen == ("tcp/127.0.0.1:7001",) and net.connect == ("tcp/127.0.0.1:7000",)


def test_agents_override_resizes_named_topologies_only():
    from agents.scenario import apply_overrides
    from designer import graphs

    sc = apply_overrides(parse(GOOD), {"agents": 8})
    assert sc.graph.n == 8
    np.testing.assert_array_equal(sc.graph.laplacian, graphs.laplacian("ring", 8))
    assert sc.run.initial_states(8, 4, sc.agent.positions).shape == (8, 4)
    with pytest.raises(ScenarioError, match="--agents"):
        apply_overrides(parse(with_('topology = "ring"', 'topology = "edges"\nedges = [[0, 1], [1, 2], [2, 3], [3, 4]]')),
                        {"agents": 8})
    ch5 = load(ROOT / "configs" / "ch5_square4_caseB.toml")
    with pytest.raises(ScenarioError, match="formation"):
        apply_overrides(ch5, {"agents": 6})


def test_phase_stagger_is_a_fraction_of_the_period():
    sc = parse(with_("initial_spread = 10.0", "initial_spread = 10.0\nphase_stagger = 0.5\nrate_hz = 100"))
    assert sc.run.phase(0, 5) == 0.0
    assert sc.run.phase(4, 5) == pytest.approx(0.5 * 4 / 5 / 100)
    with pytest.raises(ScenarioError, match="run.phase_stagger"):
        parse(with_("initial_spread = 10.0", "initial_spread = 10.0\nphase_stagger = 1.5"))


def test_network_override_makes_every_process_a_client_of_the_router():
    from agents.scenario import apply_overrides

    sc = apply_overrides(parse(GOOD), {"connect": "tcp/10.0.0.1:7447"})
    assert sc.network.mode == "client" and sc.network.connect == ("tcp/10.0.0.1:7447",)
    with pytest.raises(ScenarioError, match="--network"):
        apply_overrides(parse(GOOD), {"connect": "10.0.0.1"})


@pytest.mark.parametrize("name,mode", [("client.json5", "client"), ("router.json5", "router")])
def test_the_shipped_secure_configs_load_as_zenoh_configs(tmp_path, name, mode):
    # What a user copies: configs/secure/*.json5 through [network] config (the client) or
    # `zennet router --config` (the router), parsed by Zenoh itself, with their TLS and logins.
    import json
    import shutil

    from zennet.session import NetworkConfig, zenoh_config

    shipped = Path(__file__).resolve().parents[2] / "configs" / "secure" / name
    shutil.copy(shipped, tmp_path / name)
    if mode == "client":
        toml = (Path(__file__).resolve().parents[2] / "configs" / "ch3_ring5.toml").read_text()
        (tmp_path / "s.toml").write_text(toml + f'\n[network]\nconfig = "{name}"\n')
        net = load(tmp_path / "s.toml").network.session_config(0, 0)
    else:
        net = NetworkConfig("router", (), (), str(tmp_path / name))
    cfg = zenoh_config(net)
    assert json.loads(cfg.get_json("mode")) == mode
    endpoints = json.loads(cfg.get_json("connect/endpoints" if mode == "client" else "listen/endpoints"))
    assert endpoints == ["tls/192.0.2.1:7447"]
    auth = json.loads(cfg.get_json("transport/auth/usrpwd"))
    assert auth["user"] == ("zennet-agent" if mode == "client" else "router")
    if mode == "router":
        assert json.loads(cfg.get_json("access_control/enabled")) is True
        assert json.loads(cfg.get_json("access_control/default_permission")) == "deny"
