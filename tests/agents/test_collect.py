"""agents.collect: a joining launcher's agent files reach the primary's run directory, checked."""

import hashlib
import json
import threading
import time

import pytest

from agents import collect
from zennet.session import free_port, loopback, open_session


@pytest.fixture
def two_sessions():
    a_port = free_port()
    with open_session(loopback(a_port)) as a, open_session(loopback(0, a_port)) as b:
        time.sleep(0.5)  # the peers find each other
        yield a, b


def _files(d, agents) -> set[str]:
    """An agent's files as its processes name them: a first process and a restarted one."""
    from agents.recording import segment_name

    d.mkdir()
    names = set()
    for i in agents:
        (d / segment_name(i, 0, "mcap")).write_bytes(bytes(range(256)) * (400 * (i + 1)))  # 100-300 KiB
        for seg in (0, 1):
            (d / segment_name(i, seg, "json")).write_text(json.dumps({"id": i, "segment": seg}))
            (d / segment_name(i, seg, "log")).write_text(f"agent {i} segment {seg}\n")
        (d / segment_name(i, 1, "mcap")).write_bytes(b"segment %d" % i)
        names |= {segment_name(i, seg, ext) for seg in (0, 1) for ext in ("mcap", "json", "log")}
    (d / "agent-9.mcap").write_bytes(b"not served")  # another agent's file on the same disk
    return names


def test_files_arrive_once_the_joiners_agents_have_ended_byte_for_byte(two_sessions, tmp_path):
    a, b = two_sessions
    names = _files(tmp_path / "b", [2, 3])
    assert "agent-2.r1.mcap" in names  # a restarted agent's second process
    (tmp_path / "a").mkdir()
    server = collect.FileServer(b, "r1", tmp_path / "b", [2, 3])
    threading.Timer(1.5, server.ready).start()  # its agents end 1.5 s after the primary starts asking
    got = collect.collect(a, "r1", tmp_path / "a", {2, 3}, lambda _m: None)
    server.close()
    assert got["missing"] == [] and got["agents"] == [2, 3] and got["rejected"] == {}
    assert server.served.is_set()
    for p in collect.agent_files(tmp_path / "b", [2, 3]):
        assert (tmp_path / "a" / p.name).read_bytes() == p.read_bytes()
    assert set(got["files"]) == names  # every segment of every agent, and only theirs
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert not (tmp_path / "a" / "agent-9.mcap").exists()


def test_hostile_names_and_corrupt_files_are_rejected_and_nothing_lands_outside(two_sessions, tmp_path, monkeypatch):
    a, b = two_sessions
    monkeypatch.setattr(collect, "COLLECT_TIMEOUT_S", 3.0)  # agent 3 never arrives whole
    (tmp_path / "a").mkdir()
    good = b"fine"

    def on_query(query):
        files = {"../escape.mcap": b"x", "agent-0.mcap": b"mine", "agent-2.mcap": good, "agent-3.mcap": b"cut"}
        digests = {n: hashlib.sha256(v).hexdigest() for n, v in files.items()}
        digests["agent-3.mcap"] = hashlib.sha256(b"the whole file").hexdigest()
        manifest = {"agents": [2, 3, 4], "ready": True, "files": digests}  # agent 4: listed, no file
        query.reply("zennet/r2/files/evil/manifest", json.dumps(manifest).encode())
        for n, v in files.items():
            if "/" not in n:
                query.reply(f"zennet/r2/files/evil/{n}", v)

    q = b.declare_queryable("zennet/r2/files/evil/**", on_query)
    (tmp_path / "a" / "agent-0.mcap").write_bytes(b"the primary's own")
    try:
        got = collect.collect(a, "r2", tmp_path / "a", {2, 3, 4}, lambda _m: None)
    finally:
        q.undeclare()
    assert got["agents"] == [2] and got["missing"] == [3, 4]  # agent 3's one file arrived corrupt, 4 had none
    assert (tmp_path / "a" / "agent-2.mcap").read_bytes() == good
    assert (tmp_path / "a" / "agent-0.mcap").read_bytes() == b"the primary's own"  # not overwritten
    assert not (tmp_path / "escape.mcap").exists() and not (tmp_path / "a" / "agent-3.mcap").exists()
    assert set(got["rejected"]) == {"evil/../escape.mcap", "evil/agent-0.mcap", "evil/agent-3.mcap"}


def test_nobody_answering_ends_the_wait_and_names_the_missing(two_sessions, tmp_path, monkeypatch):
    a, _ = two_sessions
    monkeypatch.setattr(collect, "NOBODY_S", 1.0)
    t = time.monotonic()
    got = collect.collect(a, "r3", tmp_path, {2, 3, 4}, lambda _m: None)
    assert got["missing"] == [2, 3, 4] and got["files"] == []
    assert time.monotonic() - t < 15.0
