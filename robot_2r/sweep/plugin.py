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
    keep their own handling."""

    name = 'robot_2r-ignore-interrupt'

    def setup(self, worker) -> None:
        """In the worker's main thread: SIGINT ignored from now on."""
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
