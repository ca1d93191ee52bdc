"""The forked figure process: its result and its errors come back to the parent."""

import numpy as np
import pytest

from agents.figure_worker import FigureWorker
from designer.simulator import Trajectory


def _trajectory() -> Trajectory:
    t = np.linspace(0.0, 1.0, 11)
    x = np.stack([np.outer(np.exp(-t), [1.0, 0.0, -1.0, 0.0]), np.outer(np.exp(-t), [0.0, 1.0, 0.0, 1.0])], axis=1)
    return Trajectory(t=t, x=x, u=x[:, :, :2], z=x, tau=np.zeros_like(t))


def test_the_figures_drawn_in_the_child_are_written(tmp_path):
    with FigureWorker() as worker:
        worker.draw("trajectory_figures", _trajectory(), [0, 2], tmp_path, "two agents", None)
        paths = worker.wait()
    assert sorted(p.name for p in paths) == ["control_0.png", "control_1.png", "paths.png", "positions.png"]
    assert all(p.stat().st_size > 5000 and p.read_bytes()[:4] == b"\x89PNG" for p in paths)


def test_handing_over_a_large_trajectory_does_not_wait_for_the_child(tmp_path):
    """The parent goes on while the child is busy (here: stopped); the child then draws it all."""
    import os
    import signal
    import threading

    t = np.linspace(0.0, 10.0, 100_001)  # 10 MB of states: many pipe buffers' worth
    x = np.repeat(np.exp(-t)[:, None, None], 3, axis=1) * np.arange(1.0, 5.0)
    big = Trajectory(t=t, x=x, u=x[:, :, :2], z=x, tau=np.zeros_like(t))
    with FigureWorker() as worker:
        os.kill(worker._proc.pid, signal.SIGSTOP)
        try:
            handed = threading.Thread(target=worker.draw, args=("trajectory_figures", big, [0, 2], tmp_path, "big", None),
                                      daemon=True)
            handed.start()
            handed.join(timeout=30)
            assert not handed.is_alive(), "draw() waited for the stopped child"
        finally:
            os.kill(worker._proc.pid, signal.SIGCONT)
        paths = worker.wait()
    assert len(paths) == 4 and all(p.stat().st_size > 5000 for p in paths)


def test_an_error_in_the_child_is_raised_in_the_parent_as_itself(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with FigureWorker() as worker:
        worker.draw("trajectory_figures", _trajectory(), [0, 2], blocker, "x", None)
        with pytest.raises(OSError):
            worker.wait()


def test_leaving_without_waiting_stops_the_child():
    with FigureWorker() as worker:
        proc = worker._proc
    assert not proc.is_alive() and proc.exitcode is not None


def test_a_child_that_dies_is_one_error_naming_the_way_out(tmp_path):
    from agents.figure_worker import FigureError

    with FigureWorker() as worker:
        worker.draw("trajectory_figures", _trajectory(), [0, 2], tmp_path, "x", None)
        worker._proc.kill()
        with pytest.raises(FigureError, match="--no-figures"):
            worker.wait()


def test_the_child_stops_even_where_the_parent_catches_sigterm():
    """A process that installed a SIGTERM handler (the agents do) must not leave a child waiting."""
    import signal

    previous = signal.signal(signal.SIGTERM, lambda *_: None)
    try:
        with FigureWorker() as worker:
            proc = worker._proc
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert not proc.is_alive()
