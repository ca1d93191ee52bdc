"""The recorder's and viewer's shared loop: the queue is handled in order, what arrived before the
stop is handled too, and a failing handler ends it at once."""

import threading
from types import SimpleNamespace

import pytest

from agents.launch import StartSignal
from agents.listener import Inbox, liveliness_event


def _sample(key: str, payload: bytes):
    return SimpleNamespace(key_expr=key, payload=SimpleNamespace(to_bytes=lambda: payload))


def test_items_queued_before_the_stop_are_all_handled_in_order():
    signal = StartSignal()
    inbox = Inbox(signal)
    put = inbox.callback("y")
    put(_sample("k/0", b"before t0"))
    signal.t0 = 0.0  # from now on items carry a receive time on the run clock
    for k in range(5):
        put(_sample(f"k/{k}", str(k).encode()))
    stop = threading.Event()
    stop.set()  # already stopped: serve only drains
    seen = []
    inbox.serve(seen.append, (stop,))
    assert [item[2] for item in seen] == [b"before t0", b"0", b"1", b"2", b"3", b"4"]
    assert seen[0][3] is None and all(item[3] > 0 for item in seen[1:])
    assert {item[0] for item in seen} == {"y"}


def test_serve_runs_until_stopped_and_idles_meanwhile():
    inbox = Inbox(StartSignal())
    stop = threading.Event()
    idles, seen = [], []
    put = inbox.callback("tele")

    def handle(item):
        seen.append(item)
        if len(seen) == 3:
            stop.set()
    threading.Timer(0.5, lambda: [put(_sample("t", b"x")) for _ in range(3)]).start()
    inbox.serve(handle, (threading.Event(), stop), idle=lambda: idles.append(1))  # any of them ends it
    assert len(seen) == 3 and idles  # it idled (every 0.2 s) before the items came


def test_a_failing_handler_ends_serve_without_draining():
    inbox = Inbox(StartSignal())
    put = inbox.callback("y")
    for _ in range(3):
        put(_sample("k", b"x"))
    calls = []

    def handle(item):
        calls.append(item)
        raise OSError(28, "No space left on device")
    with pytest.raises(OSError):
        inbox.serve(handle, (threading.Event(),))
    assert len(calls) == 1


def test_liveliness_events():
    assert liveliness_event("zennet/r/alive/3", b"alive", None, 10.0) == (3, -1.0, "alive")  # before t0
    assert liveliness_event("zennet/r/alive/3", b"lost", 4.0, 10.0) == (3, 4.0, "lost")
    assert liveliness_event("zennet/r/alive/12", b"lost", 10.0, 10.0) == (12, 10.0, "finished")  # after the last tick


def test_a_stop_request_ends_serve_at_the_next_poll():
    import os
    import signal

    from zennet.session import StopRequest

    inbox = Inbox(StartSignal())
    stop = StopRequest().install()
    try:
        threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM)).start()
        inbox.serve(lambda item: None, (threading.Event(), stop))  # returns: the SIGTERM was taken as a request
        assert stop.name == "SIGTERM"
    finally:
        stop.restore()
