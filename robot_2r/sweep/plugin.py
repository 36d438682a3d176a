"""The Dask worker plugin of the embedded cluster (imports distributed, so a module of its own)."""
from __future__ import annotations

import signal
import threading

from distributed import WorkerPlugin

__all__ = ['IgnoreInterrupt']


class IgnoreInterrupt(WorkerPlugin):
    """The embedded cluster's worker processes ignore SIGINT. A Ctrl-C at the terminal
    reaches the whole process group; the sweep's client stops the runs (between steps,
    through the stop event) and closes its workers itself. Workers of a cluster of yours
    keep their own handling.

    The embedded cluster starts its workers with SIGINT blocked (so that a Ctrl-C during
    their start waits instead of killing them); here it is ignored, which drops one
    waiting, and then unblocked, so that the threads and processes a worker starts from
    now on (the nodes of a ``processes`` run, which stop on SIGINT) get the usual mask."""

    name = 'robot_2r-ignore-interrupt'

    def setup(self, worker) -> None:
        """In the worker's main thread: SIGINT ignored from now on, and unblocked."""
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
