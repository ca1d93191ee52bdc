"""Real Zenoh, several processes on loopback, bounded in time (each run a few seconds)."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.conftest import report_line
from tests.processes import seconds_to_exit_after_sigterm
from agents.bench.probe import run_probes

RATE = 200.0


def ring(n):
    return {i: sorted({(i - 1) % n, (i + 1) % n}) for i in range(n)}


def stats(reports):
    errors = np.concatenate([np.array(r["errors_ms"]) for r in reports.values()])
    lat = np.concatenate([np.array(link["latency_s"]) for r in reports.values() for link in r["links"].values()])
    return errors, 1e6 * lat


def check_complete(reports, neighbours):
    for i, r in reports.items():
        for j in neighbours[i]:
            link = r["links"][str(j)]
            assert link["gaps"] == 0 and link["out_of_order"] == 0, (i, j, link["gaps"])
            # every sample the neighbour published arrived, but perhaps its very last (in flight at shutdown)
            assert link["received"] >= reports[j]["published"] - 1, (i, j)


@pytest.mark.parametrize("n", [2, 5])
def test_exchange_at_200_hz_without_loss_and_with_the_target_delay(tmp_path, n):
    neighbours = ring(n) if n > 2 else {0: [1], 1: [0]}
    reports = run_probes(neighbours, tmp_path, rate=RATE, duration=3.0)
    assert set(reports) == set(neighbours)
    check_complete(reports, neighbours)
    errors, lat = stats(reports)
    report_line(f"transport n={n} @200 Hz, fixed tau 0.1 s: delay error p50 {np.percentile(errors, 50):.3f} ms, "
                f"p99 {np.percentile(errors, 99):.3f} ms; latency p50 {np.percentile(lat, 50):.0f} us, "
                f"p99 {np.percentile(lat, 99):.0f} us")
    assert np.percentile(errors, 99) < 5.0  # target 2 ms; generous so that a loaded CI is not flaky
    # none late on an idle machine (latency ~1 ms, the delay 100 ms); a loaded CI may stall a probe
    late = sum(r["links"][k]["late"] for r in reports.values() for k in r["links"])
    received = sum(r["links"][k]["received"] for r in reports.values() for k in r["links"])
    assert late <= 0.01 * received, f"{late} of {received} samples late"


@pytest.mark.parametrize("delay", [
    {"kind": "sinusoid", "mean": 0.1, "amplitude": 0.05, "omega": 1.0},
    {"kind": "uniform", "low": 0.05, "high": 0.15, "hold": 0.05, "seed": 3},
])
def test_time_varying_delays_are_realised_in_order(tmp_path, delay):
    neighbours = {0: [1], 1: [0]}
    reports = run_probes(neighbours, tmp_path, rate=RATE, duration=3.0, delay=delay)
    check_complete(reports, neighbours)
    errors, _ = stats(reports)
    report_line(f"transport {delay['kind']} delay: error p50 {np.percentile(errors, 50):.3f} ms, "
                f"p99 {np.percentile(errors, 99):.3f} ms")
    assert np.percentile(errors, 99) < 5.0


def test_killed_neighbour_goes_stale_and_the_others_carry_on(tmp_path):
    neighbours = {0: [1], 1: [0, 2], 2: [1]}
    reports = run_probes(neighbours, tmp_path, rate=RATE, duration=3.0, delay={"kind": "fixed", "tau": 0.05}, kill={2: 1.0})
    assert 2 not in reports and {0, 1} <= set(reports)
    link = reports[1]["links"]["2"]
    assert link["stale"] > 0 and link["received"] < reports[1]["published"]
    assert reports[1]["links"]["0"]["stale"] == 0


def test_late_joining_neighbour(tmp_path):
    neighbours = {0: [1], 1: [0]}
    reports = run_probes(neighbours, tmp_path, rate=RATE, duration=3.0, delay={"kind": "fixed", "tau": 0.05}, join={1: 1.0})
    assert reports[1]["first_tick"] > 150  # started a second (or more, on a loaded machine) late
    link = reports[0]["links"]["1"]
    # it never replays the ticks it missed, and what it published from its first tick on arrived
    assert link["seqs"][0] >= reports[1]["first_tick"]
    assert link["received"] >= reports[1]["published"] - 1 > 0 and link["gaps"] == 0


GARBAGE = r"""
import json, sys, time, zenoh
from zennet import codec, keys
from zennet.session import loopback, open_session
run, port, seed, until = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
with open_session(loopback(port, seed)) as s:
    pub = s.declare_publisher(keys.output(run, 1))
    bad = [b"\xff\x00garbage", b"{}", b"x" * (codec.MAX_BYTES + 10),
           codec.encode(codec.Sample("other-run", 1, 10**9, 1.0, 1, (0.0, 0.0), 1.0)),
           json.dumps({"v": 1, "run": run, "sender": 1, "seq": 5, "t": 1.0, "tick": 1, "y": [1e400], "sent": 1.0}).encode()]
    n = 0
    while time.monotonic() < until:
        pub.put(bad[n % len(bad)]); n += 1
        time.sleep(0.01)
    pub.undeclare()
print(n)
"""


def test_garbage_on_the_keys_is_counted_and_dropped(tmp_path):
    neighbours = {0: [1], 1: [0]}
    # the garbage publisher joins the mesh through probe 0's port once the probes run
    import threading

    result = {}

    def probes():
        result.update(run_probes(neighbours, tmp_path, rate=RATE, duration=3.0, delay={"kind": "fixed", "tau": 0.05}, run_id="g"))

    th = threading.Thread(target=probes)
    th.start()
    time.sleep(2.5)
    seeds = set(_probe_seed_ports())
    assert len(seeds) == 1, seeds
    proc = subprocess.run([sys.executable, "-c", GARBAGE, "g", "0", str(seeds.pop()),
                           repr(time.monotonic() + 2.0)], capture_output=True, text=True, timeout=30)
    th.join()
    assert proc.returncode == 0, proc.stderr
    drops = result[0]["drops"]
    assert sum(drops.values()) > 20 and {"malformed", "schema", "oversized", "run"} <= set(drops)
    check_complete(result, neighbours)  # the real samples still all arrived


def _probe_seed_ports():
    out = subprocess.run(["ps", "-ww", "-eo", "args"], capture_output=True, text=True).stdout
    for line in out.splitlines():
        if "agents.bench.probe" in line and "--run g" in line:
            parts = line.split()
            yield int(parts[parts.index("--seed-port") + 1])


def test_probe_exits_promptly_after_sigterm(tmp_path):
    from zennet.session import free_port

    port = free_port()
    out = tmp_path / "p.json"
    proc = subprocess.Popen([sys.executable, "-m", "agents.bench.probe", "--run", "s", "--id", "0", "--port", str(port),
                             "--seed-port", str(port), "--neighbours", "1", "--duration", "60",
                             "--t0", repr(time.monotonic() + 0.5), "--out", str(out)])
    elapsed = seconds_to_exit_after_sigterm(proc, settle=3.0)
    report_line(f"probe exit after SIGTERM: {elapsed * 1e3:.0f} ms")
    # well under a second on an idle machine; 3 s leaves a loaded 2-core CI its margin
    assert elapsed < 3.0, f"the probe took {elapsed:.2f} s to exit after SIGTERM"
    assert json.loads(out.read_text())["published"] > 100  # its report was written on the way out


def test_clients_talk_through_a_zennet_router(tmp_path):
    from zennet.session import NetworkConfig, free_port, open_session

    port = free_port()
    router = subprocess.Popen([sys.executable, "-m", "agents.cli", "router", "--listen", f"tcp/127.0.0.1:{port}"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert "listening" in router.stdout.readline()
        client = NetworkConfig("client", (), (f"tcp/127.0.0.1:{port}",))
        got = []
        with open_session(client) as a, open_session(client) as b:
            sub = a.declare_subscriber("zennet/r/agent/0/y", lambda s: got.append(s.payload.to_bytes()))
            time.sleep(0.5)
            b.put("zennet/r/agent/0/y", b"hello")
            deadline = time.monotonic() + 5
            while not got and time.monotonic() < deadline:
                time.sleep(0.05)
            sub.undeclare()
        assert got == [b"hello"]
    finally:
        router.send_signal(signal.SIGTERM)
        assert router.wait(timeout=5) == 0


def test_agents_estimate_their_clock_offset_and_keep_the_delay(tmp_path):
    neighbours = {0: [1], 1: [0], 2: [1]}
    reports = run_probes(neighbours, tmp_path, rate=RATE, duration=2.0, sync_clock=True)
    for i in (1, 2):
        r = reports[i]
        # one machine: the true offset is 0; the estimate must be within its own error bound
        assert abs(r["clock_offset_s"]) <= r["clock_error_bound_s"] + 1e-4
        assert r["clock_error_bound_s"] < 0.005
    errors, _ = stats(reports)
    report_line(f"transport with clock offsets: bound {max(reports[i]['clock_error_bound_s'] for i in (1, 2)) * 1e3:.3f} ms, "
                f"delay error p99 {np.percentile(errors, 99):.3f} ms")
    assert np.percentile(errors, 99) < 5.0
