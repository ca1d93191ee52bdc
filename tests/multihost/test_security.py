"""Security inside the emulated hosts: loopback-only defaults, TLS with the user's certificates, and
access control so that only the run's credentialed agents may publish on its keys."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import report_line
from tests.multihost.netns import three_hosts, unavailable_reason

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "ch3_ring5.toml"
REASON = unavailable_reason()
pytestmark = pytest.mark.skipif(REASON is not None, reason=f"multi-host emulation unavailable: {REASON}")


@pytest.fixture(scope="module")
def hosts():
    with three_hosts() as h:
        yield h


def _listening(h, ns: str) -> list[str]:
    """Local addresses of every listening TCP/UDP socket in a namespace."""
    out = subprocess.run(h.cmd(ns, "ss", "-ltunH"), capture_output=True, text=True, check=True).stdout
    return [line.split()[4] for line in out.splitlines() if line.strip()]


def test_a_default_run_listens_on_loopback_only(hosts, tmp_path):
    h = hosts  # host a has a routable address (10.77.1.2); the embedded default must not use it
    proc = subprocess.Popen(h.cmd(h.a, sys.executable, "-m", "agents.cli", "launch", str(CONFIG), "-o",
                                  str(tmp_path / "run"), "--duration", "8", "-q"), cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: set[str] = set()
    deadline = time.monotonic() + 60
    while proc.poll() is None and time.monotonic() < deadline:
        seen.update(_listening(h, h.a))
        time.sleep(0.5)
    proc.communicate(timeout=120)
    assert len(seen) >= 6  # the launcher, the recorder, the viewer and five agents each listen
    assert all(addr.startswith("127.0.0.1:") for addr in seen), seen
    report_line(f"default run: {len(seen)} listening sockets seen, all on 127.0.0.1")


def test_the_rerun_viewer_we_start_binds_loopback(hosts):
    from agents.rerun_view import viewer_command

    h = hosts
    proc = subprocess.Popen(h.cmd(h.a, *viewer_command(9876, headless=True)), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        addrs: list[str] = []
        for _ in range(40):
            addrs = [a for a in _listening(h, h.a) if a.endswith(":9876")]
            if addrs:
                break
            time.sleep(0.25)
        assert addrs and all(a.startswith("127.0.0.1:") for a in addrs), addrs
    finally:
        proc.kill()
        proc.wait()


def _certificates(d: Path, ips: list[str]) -> dict:
    """A CA of the user's and a router certificate for ``ips`` signed by it (openssl)."""
    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], check=True, capture_output=True, cwd=d)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=zennet test CA")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "router.key", "-out", "router.csr", "-subj", "/CN=router")
    (d / "san.ext").write_text("subjectAltName=" + ",".join(f"IP:{ip}" for ip in ips) + "\n")
    run("x509", "-req", "-in", "router.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
        "-out", "router.pem", "-days", "2", "-extfile", "san.ext")
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "other.key", "-out", "other.pem", "-days", "2",
        "-subj", "/CN=someone else")
    return {k: str(d / f) for k, f in (("ca", "ca.pem"), ("cert", "router.pem"), ("key", "router.key"),
                                        ("other_ca", "other.pem"))}


def _client(path: Path, endpoint: str, ca: str, user: str | None, password: str | None = None) -> Path:
    cfg = {"mode": "client", "connect": {"endpoints": [endpoint]}, "scouting": {"multicast": {"enabled": False}},
           "transport": {"link": {"tls": {"root_ca_certificate": ca}}}}
    if user:
        cfg["transport"]["auth"] = {"usrpwd": {"user": user, "password": password or f"{user}-secret"}}
    path.write_text(json.dumps(cfg))
    return path


def _shipped(name: str, path: Path, replacements: dict[str, str]) -> Path:
    """configs/secure/<name> as a user adapts it: the placeholder addresses and paths replaced."""
    text = (ROOT / "configs" / "secure" / name).read_text()
    for old, new in replacements.items():
        assert old in text, f"configs/secure/{name} no longer has {old!r}"
        text = text.replace(old, new)
    path.write_text(text)
    return path


def test_tls_and_access_control_keep_uncredentialed_sessions_out_of_a_run(hosts, tmp_path):
    # The router and the agents run the shipped configs/secure/*.json5, with the placeholders replaced
    h = hosts
    certs = _certificates(tmp_path, [h.router_a, h.router_b])
    (tmp_path / "users.txt").write_text("zennet-agent:change-me\nguest:guest-secret\n")
    endpoint, endpoint_b = f"tls/{h.router_a}:7448", f"tls/{h.router_b}:7448"
    _shipped("router.json5", tmp_path / "router.json5", {
        '["tls/192.0.2.1:7447"]': json.dumps([endpoint, endpoint_b]), "/etc/zennet/router.pem": certs["cert"],
        "/etc/zennet/router.key": certs["key"], "/etc/zennet/users.txt": str(tmp_path / "users.txt")})
    router = subprocess.Popen(h.cmd(h.router, sys.executable, "-m", "agents.cli", "router", "--config",
                                    str(tmp_path / "router.json5")), cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in router.stdout.readline(), router.stderr.read()
        key = "zennet/secure/agent/1/y"
        listener = _shipped("client.json5", tmp_path / "listener.json5",  # host a
                            {'["tls/192.0.2.1:7447"]': json.dumps([endpoint]), "/etc/zennet/ca.pem": certs["ca"]})
        agent = _shipped("client.json5", tmp_path / "agent.json5",  # host b
                         {'["tls/192.0.2.1:7447"]': json.dumps([endpoint_b]), "/etc/zennet/ca.pem": certs["ca"]})
        intruder = _client(tmp_path / "intruder.json5", endpoint_b, certs["ca"], None)
        wrong_ca = _client(tmp_path / "wrong-ca.json5", endpoint_b, certs["other_ca"], "zennet-agent", "change-me")
        guest = _client(tmp_path / "guest.json5", endpoint_b, certs["ca"], "guest")  # valid login, not in the ACL
        zc = [sys.executable, "-m", "tests.multihost.zclient"]
        sub = subprocess.Popen(h.cmd(h.a, *zc, str(listener), "sub", key, "10"), cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        assert json.loads(sub.stdout.readline()).get("ready"), sub.stderr.read()
        outcomes = {}
        for name, cfg in (("intruder", intruder), ("wrong_ca", wrong_ca), ("guest", guest), ("agent", agent)):
            pub = subprocess.run(h.cmd(h.b, *zc, str(cfg), "pub", key, "20", name), cwd=ROOT,
                                 capture_output=True, text=True, timeout=60)
            outcomes[name] = json.loads(pub.stdout.strip().splitlines()[-1]) if pub.stdout.strip() else {}
        got = json.loads(sub.communicate(timeout=30)[0].strip().splitlines()[-1])
    finally:
        router.terminate()
        router.wait(timeout=10)
    assert got["payloads"] == ["agent"], (got, outcomes)  # only the credentialed agent's samples arrived
    assert got["received"] == 20
    assert "error" in outcomes["intruder"] and "error" in outcomes["wrong_ca"]  # refused at the handshake
    assert outcomes["guest"] == {"sent": 20}  # logged in and published: the ACL dropped every sample
    report_line(f"TLS + usrpwd + ACL: no credentials and a wrong CA refused at connect; a logged-in user outside "
                f"the ACL published 20, none arrived; the agent's {got['received']} all arrived")
