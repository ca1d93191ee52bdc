"""Signal handling of the run's processes: a StopRequest takes SIGTERM/SIGINT as a flag."""

import os
import signal

from zennet.session import StopRequest


def test_a_stop_request_takes_the_signal_as_a_flag_and_restores_the_old_handlers():
    before = signal.getsignal(signal.SIGTERM)
    stop = StopRequest().install()
    try:
        assert not stop.is_set() and stop.exit_code is None and stop.name is None
        os.kill(os.getpid(), signal.SIGTERM)  # handled at the next bytecode: no SystemExit
        for _ in range(1000):
            if stop.is_set():
                break
        assert stop.is_set() and stop.name == "SIGTERM" and stop.exit_code == 128 + signal.SIGTERM
    finally:
        stop.restore()
    assert signal.getsignal(signal.SIGTERM) == before


def test_peers_on_port_0_find_each_other_through_the_seed_and_keep_talking_without_it():
    """Peers that listen on port 0 (the kernel's pick, at bind) are reachable: gossip advertises
    the bound port, so two of them connect directly and go on after the seed has gone."""
    import time

    from zennet.session import free_port, loopback, open_session

    seed = free_port()
    got = []
    with open_session(loopback(seed, seed)) as s0, open_session(loopback(0, seed)) as a, \
            open_session(loopback(0, seed)) as b:
        sub = b.declare_subscriber("zennet/port0/y", lambda s: got.append(s.payload.to_bytes()))
        deadline = time.monotonic() + 10
        while a.info.zid() not in set(b.info.peers_zid()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert a.info.zid() in set(b.info.peers_zid())  # a direct link, not only through the seed
        s0.close()
        time.sleep(0.3)
        a.put("zennet/port0/y", b"after the seed")
        while not got and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
    assert got == [b"after the seed"]
