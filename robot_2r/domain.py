"""ROS domains for isolated runs, and the environment a run's processes get.

Unless ``ROS_DOMAIN_ID`` is set, each run (and each test Context of
:mod:`robot_2r.testing`) holds a ROS domain of its own: the first free one from 100 down,
held by an exclusive ``flock`` on ``robot_2r-domain-<N>.lock`` in the temp folder for the
run's life, so two runs at once on one machine never hear each other. A lock file that
cannot be opened (another user's, say) counts as taken.

Whatever the domain (``ROS_DOMAIN_ID`` too), a run also holds ``robot_2r-run-<N>.lock``
(:class:`RunLock`, holding its pid), and before a run on a domain the user chose
:func:`check_no_run` looks at the ROS graph: a second run on a domain that has one is
refused before any node starts, naming the other run. :func:`running_runs` tells a user's
tool which domains this machine's runs hold (from the kernel's table of held locks, without
touching a lock), and :func:`user_context` joins ``ROS_DOMAIN_ID`` as a run's nodes do.

In ``--mode processes`` each node process inherits both locks (:meth:`DomainLock.fileno`):
a domain is free again only once the last process of its run has gone, not as soon as
robot-2r-sim has (killed, its nodes take a moment to stop, and a run taking the domain
then would share it with them).
"""
from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

from robot_2r.errors import Robot2RError

__all__ = ['DOMAIN_RANGE', 'DomainLock', 'RunLock', 'check_no_run', 'lock_dir', 'ros_environment',
           'running_runs', 'user_context', 'user_domain_id']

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
        self.chosen = bool(env)  # the user's ROS_DOMAIN_ID, not a free domain of our own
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
        """Let the domain go (safe to call twice). A process that inherited the lock's
        file (:meth:`fileno`) holds the domain until it exits."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def fileno(self) -> int | None:
        """The lock's file descriptor, for a child process to inherit (``pass_fds``): the
        ``flock`` holds while any process has it open. None for the user's ROS_DOMAIN_ID."""
        return None if self._file is None else self._file.fileno()

    def __enter__(self) -> DomainLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


class RunLock:
    """The one run on ROS domain ``domain_id`` on this machine: a non-blocking exclusive
    ``flock`` on ``robot_2r-run-<N>.lock``, holding the run's pid. Robot2RError naming the
    other run if another holds it."""

    def __init__(self, domain_id: int):
        path = lock_dir() / f'robot_2r-run-{domain_id}.lock'
        try:
            f = open(path, 'a+')
        except OSError as err:
            raise Robot2RError(f'ROS_DOMAIN_ID={domain_id} already has a run (its lock file {path} is '
                               f'not ours: {err.strerror}); set another ROS_DOMAIN_ID') from err
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            f.seek(0)
            pid = f.read().strip() or '?'
            f.close()
            raise Robot2RError(f'ROS_DOMAIN_ID={domain_id} already has a run (pid {pid} in its lock file '
                               f'{path}); wait for it to end or set another ROS_DOMAIN_ID') from err
        f.truncate(0)
        f.write(str(os.getpid()))
        f.flush()
        self._file = f

    def release(self) -> None:
        """Let the domain's run lock go (safe to call twice); see :meth:`fileno`."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def fileno(self) -> int | None:
        """The lock's file descriptor, for a child process to inherit, as
        :meth:`DomainLock.fileno`; None once released."""
        return None if self._file is None else self._file.fileno()


RUN_TOPICS = ('/clock', '/joint_states')  # what only a run (or a replay of one) publishes


def check_no_run(domain_id: int, wait: float = 1.0) -> None:
    """Robot2RError unless ROS domain ``domain_id`` shows no publisher of /clock or
    /joint_states after ``wait`` s of discovery (a short-lived node of its own, with the
    discovery range a run's nodes get). Found, the line names its node when discovery
    tells it within another 0.5 s."""
    import time

    import rclpy
    for key, value in ros_environment(domain_id).items():
        if key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION'):
            os.environ.setdefault(key, value)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node('robot_2r_domain_check', context=context,
                                 enable_rosout=False, start_parameter_services=False)
        try:
            found = _run_publisher(node, time.monotonic() + wait)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        context.destroy()  # the participant goes now, not when collected
    if found:
        topic, who = found
        who = f'node {who}' if who else f'another publisher of {" or ".join(RUN_TOPICS)}'
        raise Robot2RError(f'ROS_DOMAIN_ID={domain_id} already has a run (a {topic} publisher: {who}); '
                           'wait for it to end or set another ROS_DOMAIN_ID')


def _run_publisher(node, deadline: float) -> tuple[str, str] | None:
    """(topic, node name or '') of a publisher of RUN_TOPICS seen before ``deadline``."""
    import time
    found = None
    while True:
        for topic in RUN_TOPICS:
            for info in node.get_publishers_info_by_topic(topic):
                name = '' if 'UNKNOWN' in info.node_name else \
                    f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                if name:
                    return topic, name
                if found is None:
                    found, deadline = (topic, ''), time.monotonic() + 0.5
        if time.monotonic() >= deadline:
            return found
        time.sleep(0.05)


def running_runs() -> list[tuple[int, int]]:
    """(domain, pid) of every run of this machine that holds its ``robot_2r-run-<N>.lock``
    now, by domain: the locks the kernel lists as held (``/proc/locks``) matched with the
    lock files by inode, so looking never takes a lock a starting run might want. The pid
    is the one the run wrote in its file. [] where ``/proc/locks`` cannot be read."""
    try:
        held = {int(fields[5].rsplit(':', 1)[1]) for fields in
                (line.split() for line in Path('/proc/locks').read_text().splitlines())
                if len(fields) > 5 and fields[1] == 'FLOCK' and ':' in fields[5]}
    except (OSError, ValueError):
        return []
    runs = []
    for path in lock_dir().glob('robot_2r-run-*.lock'):
        domain = path.stem.rsplit('-', 1)[1]
        try:
            if domain.isdigit() and path.stat().st_ino in held:
                pid = path.read_text().strip()
                runs.append((int(domain), int(pid) if pid.isdigit() else 0))
        except OSError:
            continue
    return sorted(runs)


def user_domain_id(env: dict[str, str] | None = None) -> int:
    """The ROS domain a user's tool joins: ``ROS_DOMAIN_ID`` (default 0, as in ROS 2).
    Robot2RError for one that is not a whole number 0..232."""
    value = (os.environ if env is None else env).get('ROS_DOMAIN_ID', '').strip()
    if not value:
        return 0
    if not (value.isdigit() and 0 <= int(value) <= 232):
        raise Robot2RError(f'ROS_DOMAIN_ID: must be a whole number 0..232, got {value!r}')
    return int(value)


def user_context(domain_id: int | None = None):
    """(an initialised rclpy Context on ``domain_id``, default :func:`user_domain_id`, that
    domain id) for a user's tool (robot-2r-replay, robot-2r-ros, the view): discovery and middleware as
    :func:`ros_environment` sets them for a run's nodes (``os.environ`` updated, the user's
    own settings kept), the suite's Fast DDS profile, and no rclpy signal handlers (the
    tool handles Ctrl-C). Robot2RError (one line) when ROS cannot start."""
    import rclpy

    from robot_2r.fastdds import use_suite_profile
    domain_id = user_domain_id() if domain_id is None else domain_id
    for key, value in ros_environment(domain_id).items():
        if key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION'):
            os.environ[key] = value
    use_suite_profile()  # what the suite's nodes run with
    context = rclpy.Context()
    try:
        rclpy.init(context=context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - a bad domain id, an rmw that will not load
        first = str(err).strip().splitlines()
        raise Robot2RError(f'cannot start ROS: {first[0] if first else type(err).__name__}') from err
    return context, domain_id


def ros_environment(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a run's processes: ``base`` (default ``os.environ``) on
    ``domain_id``, discovery on this machine and Fast DDS unless the user chose otherwise."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    return env
