"""The thesis ring across emulated hosts: network namespaces, a Zenoh router between them, real
netem delays. Skipped (with the reason) where namespaces cannot be made."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import report_line
from tests.multihost.netns import delayed_link_b, three_hosts, unavailable_reason

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "ch3_ring5.toml"
REASON = unavailable_reason()
pytestmark = pytest.mark.skipif(REASON is not None, reason=f"multi-host emulation unavailable: {REASON}")


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    from agents.cli import main

    out = tmp_path_factory.mktemp("d") / "design.json"
    cfg = out.parent / "ring.toml"
    cfg.write_text(CONFIG.read_text().replace('methods = ["implicit", "discretized", "descriptor", "exact"]',
                                              'methods = ["exact"]'))
    assert main(["design", str(cfg), "-o", str(out), "-q"]) == 0
    return out


@pytest.fixture(scope="module")
def hosts():
    with three_hosts() as h:
        router = subprocess.Popen(h.cmd(h.router, sys.executable, "-m", "agents.cli", "router",
                                        "--listen", f"tcp/{h.router_a}:7447", "--listen", f"tcp/{h.router_b}:7447"),
                                  cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert "listening" in router.stdout.readline()
        yield h
        router.terminate()
        router.wait(timeout=10)


def split_run(h, design: Path, workdir: Path, run_id: str, duration: float = 5.0, b_endpoint: str | None = None,
              rate_hz: float | None = None) -> dict:
    """Agents 0-1 on host a (primary launcher), 2-4 on host b; a collects b's files and verifies."""
    common = ["--design", str(design), "--run-id", run_id, "--duration", str(duration), "-q", "--rerun", "off"]
    if rate_hz is not None:
        common += ["--rate", f"{rate_hz:g}"]
    a = subprocess.Popen(h.cmd(h.a, sys.executable, "-m", "agents.cli", "launch", str(CONFIG), "-o",
                               str(workdir / "a"), "--only-agents", "0,1", "--network", f"tcp/{h.router_a}:7447",
                               *common), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    b = subprocess.Popen(h.cmd(h.b, sys.executable, "-m", "agents.cli", "launch", str(CONFIG), "-o",
                               str(workdir / "b"), "--only-agents", "2,3,4", "--join", "--network",
                               b_endpoint or f"tcp/{h.router_b}:7447", *common),
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out_b, err_b = b.communicate(timeout=180)
    _, err_a = a.communicate(timeout=180)
    # b's agents ran; a collected b's files over the network (byte for byte) and verified the whole run
    assert b.returncode == 0 and "collected by the primary launcher" in out_b, (err_a, err_b)
    assert json.loads((workdir / "a" / "launch.json").read_text())["collected"]["agents"] == [2, 3, 4], err_a
    for i in (2, 3, 4):
        for ext in ("mcap", "json"):
            assert (workdir / "a" / f"agent-{i}.{ext}").read_bytes() == (workdir / "b" / f"agent-{i}.{ext}").read_bytes()
    report = json.loads((workdir / "a" / "report.json").read_text())
    assert a.returncode == (0 if report["verified"] else 1), err_a
    return report


def test_ring_across_hosts_converges_and_verifies(hosts, design, tmp_path):
    report = split_run(hosts, design, tmp_path, "mh", duration=7.0)  # settles at 5.3 s
    assert report["verified"] and report["converged"], report["checks"]
    bounds = [c["bound_ms"] for c in report["clock"].values()]
    offsets = [abs(c["offset_ms"]) for c in report["clock"].values()]
    # one kernel, one CLOCK_MONOTONIC: the true offsets are 0, and every estimate is within its bound
    assert len(bounds) == 5 and all(o <= b + 1e-3 for o, b in zip(offsets, bounds))
    assert report["delay_error_ms"]["max"] < 1e-6 and report["late_samples"] == 0
    report_line(f"across 3 namespaces via a router: fidelity {report['fidelity_deviation']:.4f}, clock bounds "
                f"max {max(bounds):.3f} ms (true applied delay error <= {2 * max(bounds):.3f} ms), "
                f"wire latency p99 {report['wire']['latency_ms']['p99']:.2f} ms")


def _all_links(report_dir: Path) -> dict:
    """Every link's counters, keyed (receiver, sender)."""
    return {(i, int(j)): link for i in range(5)
            for j, link in json.loads((report_dir / f"agent-{i}.json").read_text())["links"].items()}


#: a run in which more than this share of the agents' ticks woke over half a period late did not
#: keep soft real time: a sample published that late is late however well the delay line works
LATE_TICK_SHARE_MAX = 0.10
#: the below-tau case's tick rate: what it judges (a delay below tau absorbed exactly) does not
#: depend on the rate, and at the scenario's 200 Hz a 2-core machine does not keep real time beside
#: the router and the delay relay (17 to 91 % of the ticks late; at 100 Hz 13 to 53 %, at 50 Hz
#: none). tau = 140 ms is 7 periods at 50 Hz, as it is 28 at 200 Hz.
RATE_HZ = 50.0


def _late_tick_share(report_dir: Path) -> float:
    docs = [json.loads((report_dir / f"agent-{i}.json").read_text()) for i in range(5)]
    return sum(d["late_ticks"] for d in docs) / sum(d["ticks"] for d in docs)


def test_a_delay_below_tau_is_absorbed_exactly(hosts, design, tmp_path):
    """At ``RATE_HZ``, and judged only on a run that kept real time: where more ticks are late
    than ``LATE_TICK_SHARE_MAX``, the samples were late at their source, and the test skips,
    saying so (as it does at 200 Hz on a 2-core machine)."""
    h = hosts
    # 40 ms each way (symmetric: the clock estimate stays unbiased); host b's clients reach each other
    # through the router, twice across the link: 80 ms, still well below tau = 140 ms
    for attempt in ("first", "again"):
        work = tmp_path / attempt
        with delayed_link_b(h, 40) as (endpoint, how):
            report = split_run(h, design, work, f"mh40{attempt}", b_endpoint=endpoint, rate_hz=RATE_HZ)
        links = _all_links(work / "a")
        share = _late_tick_share(work / "a")
        # a late sample between agents 0 and 1 (host a, no delay, 140 ms to spare) means the whole
        # machine stalled (a latency of ~200 ms on loopback): run once more.
        # Late samples only on the delayed links fail at once, as does a second stall.
        if share <= LATE_TICK_SHARE_MAX and links[(0, 1)]["late"] == 0 and links[(1, 0)]["late"] == 0:
            break
        report_line(f"{how}: the {attempt} run stalled (late samples on host a's undelayed link, or "
                    f"{share:.0%} of the ticks late)")
    if share > LATE_TICK_SHARE_MAX:
        pytest.skip(f"this machine did not keep real time in two runs ({share:.0%} of the agents' ticks late, "
                    f"limit {LATE_TICK_SHARE_MAX:.0%}): the delay line's exactness cannot be judged here")
    latency = report["wire"]["latency_ms"]
    assert latency["p50"] > 35  # the recorder (host a) sees b's samples 40 ms late ... (a's: ~0)
    assert all(link["late"] == 0 for link in links.values())  # ... but 40 and 80 ms < tau = 140 ms
    assert report["verified"] and report["delay_error_ms"]["max"] < 1e-6, report["checks"]
    report_line(f"{how}, 40 ms each way < tau: late samples 0, delay error max {report['delay_error_ms']['max']:.1e} ms, "
                f"verified {report['verified']}, {share:.0%} of the ticks late")


def test_a_delay_above_tau_is_detected_as_late_samples(hosts, design, tmp_path):
    h = hosts
    with delayed_link_b(h, 200) as (endpoint, how):
        report = split_run(h, design, tmp_path, "mh200", b_endpoint=endpoint)
    links = _all_links(tmp_path / "a")
    via_b = {k: v for k, v in links.items() if 2 in k or 3 in k or 4 in k}  # b's clients reach even each
    assert all(link["late"] > 0.9 * link["received"] for link in via_b.values())  # other through the router
    assert links[(0, 1)]["late"] == 0 and links[(1, 0)]["late"] == 0  # both on host a: undelayed
    assert report["late_samples"] == sum(link["late"] for link in via_b.values())
    assert report["delay_error_ms"]["max"] > 50  # an older sample had to stand in (about 200 - 140 ms)
    assert report["checks"]["causality"]  # late, never early
    report_line(f"{how}, 200 ms > tau: {report['late_samples']} late samples on the links through host b, "
                f"delay error p99/max {report['delay_error_ms']['p99']:.1f}/{report['delay_error_ms']['max']:.1f} ms")
