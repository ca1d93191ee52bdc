"""A forked child that draws a run's PNG figures, so that importing matplotlib (about 0.4 s) and
drawing overlap the simulation and the MCAP write on a second core."""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import tempfile

from designer.errors import ZennetError


class FigureError(ZennetError, RuntimeError):
    """The figure process died or failed with an error that could not be sent back."""

    label = "figures failed"
    exit_code = 1


class FigureWorker:
    """Start it before the work whose result is drawn; :meth:`draw` hands the child one call of
    :mod:`agents.figures` and :meth:`wait` returns its result or raises its error (an OSError
    stays one, for the command line's one-line report). Leaving the ``with`` block without
    :meth:`wait` stops the child (at once if it had nothing to draw, else it is killed after a
    second); Ctrl-C reaches the parent only.

    The call's arguments (a trajectory of a few MB) go through an unlinked file that both
    processes hold, and only their size through the pipe: sent through the pipe, they would stall
    the parent until the child, still importing matplotlib, read them."""

    def __init__(self) -> None:
        ctx = multiprocessing.get_context("fork")
        self._spill = tempfile.TemporaryFile()
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, self._conn, self._spill.fileno()), daemon=True,
                                 name="zennet-figures")
        self._proc.start()
        child.close()
        self._sent = False

    def __enter__(self) -> "FigureWorker":
        return self

    def __exit__(self, *exc) -> None:
        self._conn.close()  # a child still waiting for work reads end-of-file and returns
        self._proc.join(timeout=1.0 if self._sent else 0.0)  # with nothing to draw it may still be importing
        if self._proc.is_alive():  # still drawing, or importing for nothing: stop it
            self._proc.kill()
            self._proc.join()
        self._spill.close()

    def draw(self, function: str, *args) -> None:
        """Hand the child ``figures.<function>(*args)``, once; returns without waiting for it."""
        data = pickle.dumps((function, args), protocol=pickle.HIGHEST_PROTOCOL)
        self._spill.seek(0)
        self._spill.write(data)
        self._spill.flush()
        self._sent = True
        try:
            self._conn.send(len(data))
        except (BrokenPipeError, ConnectionError):
            pass  # the child is gone: wait() says so

    def wait(self):
        try:
            status, value = self._conn.recv()
        except (EOFError, ConnectionError):
            self._proc.join()
            raise FigureError(f"the figure process died (exit code {self._proc.exitcode}); the run's other "
                              "files are written, --no-figures skips the figures") from None
        self._proc.join()
        if status != "ok":
            raise value
        return value


def _serve(conn, parent_end, spill: int) -> None:
    parent_end.close()  # the fork's copy: with it open, the parent's close would not reach recv
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops this child
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the handlers of the process it forked from
    from agents import figures  # the import that overlaps the parent's work

    try:
        size = conn.recv()
    except EOFError:
        return  # the parent stopped before it had anything to draw
    function, args = pickle.loads(os.pread(spill, size, 0))
    try:
        conn.send(("ok", getattr(figures, function)(*args)))
    except Exception as exc:  # sent to the parent, which raises it
        try:
            conn.send(("error", exc))
        except (pickle.PicklingError, TypeError, AttributeError):
            conn.send(("error", FigureError(f"{type(exc).__name__}: {exc}")))
