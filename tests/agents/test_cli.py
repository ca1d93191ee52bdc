import json
import subprocess
import sys
from pathlib import Path

from agents.cli import design_table, main

ROOT = Path(__file__).resolve().parents[2]


def test_design_writes_the_documented_keys(tmp_path, capsys):
    cfg = tmp_path / "ring.toml"
    cfg.write_text((ROOT / "configs" / "ch3_ring5.toml").read_text().replace(
        'methods = ["implicit", "discretized", "descriptor", "exact"]', 'methods = ["implicit", "exact"]'))
    out = tmp_path / "out" / "design.json"
    assert main(["design", str(cfg), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    for key in ("method", "K", "Phi", "laplacian_eigenvalues", "cost_bound", "cost_closed_loop",
                "cost_centralized", "cost_borrelli_keviczky", "delay_bounds", "timings", "solver"):
        assert key in doc, key
    assert set(doc["delay_bounds"]) == {"implicit", "discretized_np1", "discretized_np2", "descriptor", "exact"}
    assert doc["delay_bounds"]["discretized_np1"] is None  # not asked for
    assert 0 < doc["delay_bounds"]["implicit"] < doc["delay_bounds"]["exact"]
    assert len(doc["laplacian_eigenvalues"]) == 5
    printed = capsys.readouterr().out
    assert "exact delay margin" in printed and str(out) in printed
    assert "delay bound implicit" in design_table(doc)


def test_bad_config_is_one_line_exit_2(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text((ROOT / "configs" / "ch3_ring5.toml").read_text().replace("n = 5", "n = 1"))
    proc = subprocess.run([sys.executable, "-m", "agents.cli", "design", str(cfg), "-o", str(tmp_path / "d.json")],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "graph.n" in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "d.json").exists()


def test_chapter4_infeasible_design_exits_2_naming_the_mode(tmp_path):
    out = tmp_path / "d.json"
    proc = subprocess.run([sys.executable, "-m", "agents.cli", "design", str(ROOT / "configs" / "ch4_ring5_fixed_h2.toml"),
                           "-o", str(out), "-q"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "lambda = 3.618" in lines[0] and "lower H" in lines[0]
    assert not out.exists()


def test_chapter4_design_document(tmp_path):
    out = tmp_path / "d.json"
    assert main(["design", str(ROOT / "configs" / "ch4_ring5_varying.toml"), "-o", str(out), "-q"]) == 0
    doc = json.loads(out.read_text())
    for key in ("K", "H", "cost_bound", "delay_bounds", "tau_max"):
        assert key in doc
    assert doc["delay_bounds"]["exact"] > doc["tau_max"]


def test_chapter5_design_document_and_progress(tmp_path, capsys):
    cfg = tmp_path / "a.toml"
    cfg.write_text((ROOT / "configs" / "ch5_square4_caseA.toml").read_text().replace(
        "max_evaluations = 300", "max_evaluations = 60"))
    out = tmp_path / "d.json"
    assert main(["design", str(cfg), "-o", str(out), "-v"]) == 0
    doc = json.loads(out.read_text())
    for key in ("k1", "k2", "tau", "beta", "alpha_certified", "alpha_exact", "stable_tau_interval", "offsets",
                "objective", "evaluations", "timings"):
        assert key in doc, key
    assert doc["evaluations"] == 60 and len(doc["evaluation_log"]) == 60
    err = capsys.readouterr().err
    assert "60/60 best" in err  # the progress bar with the best objective so far


def _one_line_error(*args: str) -> str:
    proc = subprocess.run([sys.executable, "-m", "agents.cli", *args], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_launch_and_replay_flags_fail_in_one_line(tmp_path):
    cfg = str(ROOT / "configs" / "ch3_ring5.toml")
    assert "--rerun" in _one_line_error("launch", cfg, "--rerun", "fancy", "-o", str(tmp_path / "r"))
    assert "--run-id" in _one_line_error("launch", cfg, "--only-agents", "0,1", "-o", str(tmp_path / "r"))
    assert "--only-agents" in _one_line_error("launch", cfg, "--only-agents", "0,9", "--run-id", "x")
    assert "--agents" in _one_line_error("launch", str(ROOT / "configs" / "ch5_square4_caseB.toml"), "--agents", "6")
    assert "--network" in _one_line_error("launch", cfg, "--network", "localhost")
    assert not (tmp_path / "r").exists()  # nothing started, nothing written
    assert "not a run directory" in _one_line_error("replay", str(tmp_path / "nope"), "--verify")
    (tmp_path / "empty").mkdir()
    assert "no agent-*.mcap" in _one_line_error("replay", str(tmp_path / "empty"), "--rerun", "save")
    assert "say what to do" in _one_line_error("replay", str(tmp_path / "empty"))
    assert "only the soak suite" in _one_line_error("bench", "designer", "--rerun", "off")
    assert "use off, save" in _one_line_error("bench", "soak", "--rerun", "bogus", "-o", str(tmp_path / "b.json"))
    assert "only the soak suite" in _one_line_error("bench", "network", "--duration", "900")
    assert "at least 120 s" in _one_line_error("bench", "soak", "--duration", "30", "-o", str(tmp_path / "b.json"))
    assert not (tmp_path / "b.json").exists()


def test_memory_benchmarks_without_proc_say_so_in_one_line(tmp_path, monkeypatch, capsys):
    import agents.cli

    monkeypatch.setattr(agents.cli, "PROC_STATUS", tmp_path / "no-proc" / "status")
    for suite in ("soak", "peers"):
        assert main(["bench", suite, "-o", str(tmp_path / "b.json")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "/proc" in err[0] and "Linux" in err[0], err
    assert not (tmp_path / "b.json").exists()
