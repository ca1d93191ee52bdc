"""Emulated hosts for the tests: network namespaces joined by veth pairs (Linux, root, iproute2).

Topology (nothing outside these namespaces is touched; every address is in 10.77.0.0/16):

    zn-a (10.77.1.2) --veth-- zn-r (10.77.1.1, 10.77.2.1) --veth-- zn-b (10.77.2.2)

zn-r runs the Zenoh router; the agents run in zn-a and zn-b and reach each other only through it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from contextlib import contextmanager
from dataclasses import dataclass


@dataclass(frozen=True)
class Hosts:
    router: str
    a: str
    b: str
    router_a: str = "10.77.1.1"  # the router's address as host a sees it
    router_b: str = "10.77.2.1"
    addr_a: str = "10.77.1.2"
    addr_b: str = "10.77.2.2"
    veth_a: str = ""  # host a's end of its link (for tc netem)
    veth_b: str = ""

    def cmd(self, ns: str, *args: str) -> list[str]:
        return ["ip", "netns", "exec", ns, *args]


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def unavailable_reason() -> str | None:
    """Why the namespaces cannot be built here (None: they can)."""
    if not shutil.which("ip"):
        return "iproute2 ('ip') is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"zn-probe-{uuid.uuid4().hex[:6]}"
    try:
        subprocess.run(["ip", "netns", "add", probe], check=True, capture_output=True, text=True)
    except subprocess.CalledProcessError as exc:
        return f"'ip netns add' is not permitted here ({exc.stderr.strip()})"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


@contextmanager
def three_hosts():
    tag = uuid.uuid4().hex[:4]
    h = Hosts(f"zn-r-{tag}", f"zn-a-{tag}", f"zn-b-{tag}", veth_a=f"va{tag}", veth_b=f"vb{tag}")
    made: list[str] = []
    try:
        for ns in (h.router, h.a, h.b):
            _ip("netns", "add", ns)
            made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        for host, veth, peer, raddr, haddr in ((h.a, h.veth_a, f"ra{tag}", h.router_a, h.addr_a),
                                               (h.b, h.veth_b, f"rb{tag}", h.router_b, h.addr_b)):
            _ip("link", "add", veth, "netns", host, "type", "veth", "peer", "name", peer, "netns", h.router)
            _ip("-n", host, "addr", "add", f"{haddr}/24", "dev", veth)
            _ip("-n", h.router, "addr", "add", f"{raddr}/24", "dev", peer)
            _ip("-n", host, "link", "set", veth, "up")
            _ip("-n", h.router, "link", "set", peer, "up")
        yield h
    finally:
        for ns in made:  # deleting a namespace removes its veth ends and their peers
            subprocess.run(["ip", "netns", "pids", ns], capture_output=True)
            pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True).stdout.split()
            for pid in pids:
                subprocess.run(["kill", "-9", pid], capture_output=True)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def netem(h: Hosts, ns: str, dev: str, delay_ms: float | None) -> None:
    """Add (or with None remove) a fixed netem delay on one veth end."""
    if delay_ms is None:
        subprocess.run(h.cmd(ns, "tc", "qdisc", "del", "dev", dev, "root"), capture_output=True)
    else:
        subprocess.run(h.cmd(ns, "tc", "qdisc", "replace", "dev", dev, "root", "netem", "delay", f"{delay_ms}ms"),
                       check=True, capture_output=True, text=True)


def netem_available(h: Hosts) -> bool:
    """Whether the kernel has sch_netem (firecracker-style kernels often do not)."""
    ok = subprocess.run(h.cmd(h.b, "tc", "qdisc", "replace", "dev", "lo", "root", "netem", "delay", "1ms"),
                        capture_output=True).returncode == 0
    if ok:
        subprocess.run(h.cmd(h.b, "tc", "qdisc", "del", "dev", "lo", "root"), capture_output=True)
    return ok


@contextmanager
def delayed_link_b(h: Hosts, delay_ms: float):
    """Host b's traffic to and from the router delayed by ``delay_ms`` each way; yields the
    endpoint host b must connect to. tc netem on b's veth pair where the kernel has it, else a
    userspace TCP relay in the router's namespace (same effect for Zenoh over TCP)."""
    import sys

    if netem_available(h):
        peer = "rb" + h.veth_b[2:]
        try:
            netem(h, h.b, h.veth_b, delay_ms)
            netem(h, h.router, peer, delay_ms)
            yield f"tcp/{h.router_b}:7447", "tc netem"
        finally:
            netem(h, h.b, h.veth_b, None)
            netem(h, h.router, peer, None)
        return
    proxy = subprocess.Popen(h.cmd(h.router, sys.executable, "-m", "tests.multihost.delay_proxy", h.router_b, "7448",
                                   h.router_b, "7447", str(delay_ms)), stdout=subprocess.PIPE, text=True)
    try:
        assert "ready" in proxy.stdout.readline()
        yield f"tcp/{h.router_b}:7448", "TCP delay relay (no sch_netem in this kernel)"
    finally:
        proxy.kill()
        proxy.wait()
