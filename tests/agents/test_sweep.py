"""``zennet sweep``: live points beside the reference, the live margin against the sampled-data
margin, resuming after a kill, and one-line errors."""

import json
import signal
import subprocess
import sys
import time

import pytest

from agents.cli import main
from tests.agents.conftest import CONFIG, ROOT


@pytest.mark.parametrize("args,message", [
    (["--tau", "0.2:0.1:0.01"], "--tau"), (["--loss", "0:1.2:0.1"], "--loss"), (["--jitter", "x"], "--jitter"),
    ([], "say what to sweep"), (["--tau", "0:0.1:0.05", "--loss", "0:0.1:0.05"], "one axis"),
    (["--find-margin", "--tol", "0"], "--tol"), (["--tau", "0:0.1:0.05", "--jobs", "0"], "--jobs"),
])
def test_bad_sweeps_fail_in_one_line_naming_the_flag(tmp_path, args, message):
    out = subprocess.run([sys.executable, "-m", "agents.cli", "sweep", str(CONFIG), "-o", str(tmp_path / "s"), *args],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.returncode == 2 and message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert not (tmp_path / "s" / "points").exists()


@pytest.mark.slow
def test_a_sweep_of_three_points_verifies_each_beside_the_reference(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", str(CONFIG), "-o", str(out), "--tau", "0.1:0.2:0.05", "--duration", "3", "--rate", "100",
                 "-q"]) == 0
    doc = json.loads((out / "sweep.json").read_text())
    assert [r["value"] for r in doc["points"]] == [0.1, 0.15, 0.2]
    for r in doc["points"]:
        assert r["verified"] and (out / "points" / f"tau={r['value']:g}" / "report.json").exists()
        assert r["reference"]["decay_rate"] is not None and r["decay_rate"] is not None
        assert abs(r["decay_rate"] - r["reference"]["decay_rate"]) < 0.1  # the same loop, sampled vs continuous
    assert doc["exact_margin"] == pytest.approx(0.2040, abs=1e-4)
    assert 0.19 <= doc["sampled_data_margin"] < doc["exact_margin"]  # 100 Hz, hold
    assert set(doc["delay_bounds"]) == {"implicit", "discretized_np1", "discretized_np2", "descriptor"}
    assert (out / "sweep.png").stat().st_size > 10_000


@pytest.mark.slow
def test_the_live_margin_is_the_sampled_data_margin_to_the_tolerance(tmp_path):
    out = tmp_path / "m"
    tol = 0.01  # half a period at 50 Hz
    assert main(["sweep", str(CONFIG), "-o", str(out), "--find-margin", "--agents", "3", "--rate", "50",
                 "--duration", "8", "--tol", str(tol), "-q"]) == 0
    doc = json.loads((out / "sweep.json").read_text())
    lo, hi = doc["live_margin_bracket"]
    assert hi - lo <= tol + 1e-12 and lo <= doc["sampled_data_margin"] < hi  # the jump of the hold loop
    assert abs(doc["live_margin"] - doc["sampled_data_margin"]) <= tol
    assert doc["sampled_data_margin"] < doc["exact_margin"]  # sampling and the hold cost delay margin
    assert all(r["verified"] for r in doc["points"])  # diverging runs verify too (fidelity not judged there)


@pytest.mark.slow
def test_a_killed_sweep_goes_on_where_it_stopped(tmp_path):
    out = tmp_path / "k"
    cmd = [sys.executable, "-m", "agents.cli", "sweep", str(CONFIG), "-o", str(out), "--tau", "0.1:0.14:0.02",
           "--duration", "2", "--rate", "100", "-q"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = out / "points" / "tau=0.1" / "point.json"
    deadline = time.monotonic() + 240
    while not first.exists() and time.monotonic() < deadline:
        time.sleep(0.5)
    assert first.exists(), "the first point never finished"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert subprocess.run(cmd, cwd=ROOT, timeout=300).returncode == 0
    doc = json.loads((out / "sweep.json").read_text())
    rows = {r["value"]: r for r in doc["points"]}
    assert sorted(rows) == [0.1, 0.12, 0.14] and rows[0.1].get("skipped")  # kept, not run again
    assert all(r["verified"] for r in rows.values())
