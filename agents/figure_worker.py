"""A forked child that draws a run's PNG figures, so that importing matplotlib (about 0.4 s) and
drawing overlap the simulation and the MCAP write on a second core."""

from __future__ import annotations

import multiprocessing
import pickle
import signal


class FigureWorker:
    """Start it before the work whose result is drawn; :meth:`draw` hands the child one call of
    :mod:`agents.figures` and :meth:`wait` returns its result or raises its error (an OSError
    stays one, for the command line's one-line report). Leaving the ``with`` block without
    :meth:`wait` stops the child; Ctrl-C reaches the parent only."""

    def __init__(self) -> None:
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child,), daemon=True, name="zennet-figures")
        self._proc.start()
        child.close()

    def __enter__(self) -> "FigureWorker":
        return self

    def __exit__(self, *exc) -> None:
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
        self._conn.close()

    def draw(self, function: str, *args) -> None:
        self._conn.send((function, args))

    def wait(self):
        try:
            status, value = self._conn.recv()
        except EOFError:
            raise RuntimeError(f"the figure process died (exit code {self._proc.exitcode})") from None
        self._proc.join()
        if status != "ok":
            raise value
        return value


def _serve(conn) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops this child
    from agents import figures  # the import that overlaps the parent's work

    try:
        function, args = conn.recv()
    except EOFError:
        return  # the parent stopped before it had anything to draw
    try:
        conn.send(("ok", getattr(figures, function)(*args)))
    except Exception as exc:  # sent to the parent, which raises it
        try:
            conn.send(("error", exc))
        except (pickle.PicklingError, TypeError, AttributeError):
            conn.send(("error", RuntimeError(f"drawing the figures failed: {type(exc).__name__}: {exc}")))
