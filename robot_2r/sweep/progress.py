"""The progress line of a long command (robot-2r-sweep, robot-2r-tune) on stderr.

On a terminal the line is rewritten in place, at most every 0.5 s; anywhere else (a log, a
CI job) it is a new line every 10 s, so a log holds the progress without a flood.
"""
from __future__ import annotations

import sys
import time

__all__ = ['ProgressLine']


class ProgressLine:
    """A progress line; a subclass says what it holds (:meth:`text`) and calls :meth:`show`
    when its counts change. Disabled (``enabled`` False, a --quiet command): prints nothing."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.tty = enabled and sys.stderr.isatty()
        self.start = time.monotonic()
        self.last = 0.0

    def text(self) -> str:
        """The line, ``PROG: ...``."""
        raise NotImplementedError

    def show(self, *, force: bool = False) -> None:
        """Print the line if it is due (``force``: now)."""
        now = time.monotonic()
        if not self.enabled or (not force and now - self.last < (0.5 if self.tty else 10.0)):
            return
        self.last = now
        line = self.text()
        print(('\r' + line + '\033[K') if self.tty else line, end='' if self.tty else '\n',
              file=sys.stderr, flush=True)

    def end(self) -> None:
        """The last state, and the terminal's line ended."""
        if self.tty:
            self.show(force=True)
            print(file=sys.stderr, flush=True)
