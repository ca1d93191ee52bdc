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
