"""ROS domains for isolated runs, and the environment a run's processes get.

Unless ``ROS_DOMAIN_ID`` is set, each run (and each test Context of
:mod:`robot_2r.testing`) holds a ROS domain of its own: the first free one from 100 down,
held by an exclusive ``flock`` on ``robot_2r-domain-<N>.lock`` in the temp folder for the
run's life, so two runs at once on one machine never hear each other. A lock file that
cannot be opened (another user's, say) counts as taken.
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

from robot_2r.errors import Robot2RError

__all__ = ['DOMAIN_RANGE', 'DomainLock', 'lock_dir', 'ros_environment']

DOMAIN_RANGE = range(100, 0, -1)


def lock_dir() -> Path:
    """The folder of the domain lock files (the temp folder)."""
    return Path(tempfile.gettempdir())


class DomainLock:
    """Holds a ROS domain for a run: the user's ``ROS_DOMAIN_ID``, or the first free one.

    ``use_env=False`` ignores ``ROS_DOMAIN_ID`` (tests always take a free domain). Call
    :meth:`release` (or use it as a context manager) when the run is over.
    """

    def __init__(self, *, use_env: bool = True, domains=DOMAIN_RANGE):
        self._file = None
        env = os.environ.get('ROS_DOMAIN_ID') if use_env else None
        if env:
            if not (env.strip().isdigit() and 0 <= int(env) <= 232):
                raise Robot2RError(f'ROS_DOMAIN_ID: must be a whole number 0..232, got {env!r}')
            self.domain_id = int(env)
            return
        folder = lock_dir()
        for domain in domains:
            try:
                f = open(folder / f'robot_2r-domain-{domain}.lock', 'a')
            except OSError:  # another user's lock file, say: that domain is taken
                continue
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            self._file = f
            self.domain_id = domain
            return
        raise Robot2RError('no free ROS domain for an isolated run; set ROS_DOMAIN_ID')

    def release(self) -> None:
        """Let the domain go (safe to call twice)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> DomainLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def ros_environment(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a run's processes: ``base`` (default ``os.environ``) on
    ``domain_id``, discovery on this machine and Fast DDS unless the user chose otherwise."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    return env
