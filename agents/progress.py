"""Progress on the terminal: one updating line on a TTY, plain milestone lines otherwise."""

from __future__ import annotations

import sys
from typing import TextIO


class Progress:
    """Callable sink for designer progress messages.

    Messages starting with two spaces are fine-grained steps (bisection steps): on a terminal they
    overwrite one status line; in a log (not a TTY) they are shown only with ``verbose``.
    """

    def __init__(self, stream: TextIO | None = None, verbose: bool = False, quiet: bool = False) -> None:
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.verbose, self.quiet = verbose, quiet
        self._status = False

    def __call__(self, message: str) -> None:
        if self.quiet:
            return
        detail = message.startswith("  ")
        if detail and not self.verbose:
            if self.tty:
                self.stream.write("\r\x1b[2K" + message.strip()[:120])
                self.stream.flush()
                self._status = True
            return
        self.clear()
        self.stream.write(message + "\n")
        self.stream.flush()

    def clear(self) -> None:
        if self._status:
            self.stream.write("\r\x1b[2K")
            self.stream.flush()
            self._status = False
