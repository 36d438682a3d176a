"""The process environment the suite's commands need, checked (and mended) before rclpy loads.

The ROS wheels' ``ros_wheels_bootstrapper.pth`` re-executes Python once at start-up with
``LD_LIBRARY_PATH`` holding this environment's ROS libraries (``<prefix>/lib`` and the
``ros_*.libs`` folders of its site-packages) and marks it done with
``_ROS_WHEELS_BOOTSTRAP_COMPLETE=1``. A command started by a process of *another* ROS-wheels
environment inherits that mark and the other environment's library path, the bootstrapper
does nothing, and rclpy (or a message package's type support) fails to load or loads the
other environment's libraries. :func:`prepare` notices and re-executes the command once with
this environment's folders first; it also drops what a sourced ROS 2 of another distro put
on the paths (this environment does not use it), and :func:`check_rmw` refuses a
``RMW_IMPLEMENTATION`` that is not installed before any node starts (rcl would exit the
process with code 102 at the first Context).

The suite runs on the ROS 2 distributions of :data:`SUPPORTED` (:func:`ros_distro` tells
which one this process uses: the wheels' own, or a sourced system ROS 2's); on any other,
:func:`check_distro` stops every command before any node starts, in one line.
"""
from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

from robot_2r.errors import Robot2RError

__all__ = ['COMMANDS', 'SUPPORTED', 'check_distro', 'check_rmw', 'installed_rmws', 'mended_environment',
           'check_ros', 'prepare', 'prepare_command', 'quiet_start', 'ros_distro']

# The distributions the suite runs on, with the end of their support.
SUPPORTED = {'jazzy': 'LTS, to May 2029', 'kilted': 'to December 2026'}
# rclpy's major version in each distribution (the wheels name no distro but in their version).
RCLPY_MAJOR = {3: 'humble', 5: 'iron', 7: 'jazzy', 9: 'kilted'}
_GUARD = '_ROS_WHEELS_BOOTSTRAP_COMPLETE'
_REEXEC = '_ROBOT_2R_ENVIRONMENT_MENDED'  # set on the re-executed process: never twice
# The suite's console commands (setup.py): robot_2r/__init__.py mends their environment.
COMMANDS = ('robot-2r-sim', 'robot-2r-analyze', 'robot-2r-replay', 'robot-2r-ros', 'robot-2r-sweep', 'robot-2r-tune',
            'robot-2r-view', 'robot-2r-recover', 'plant', 'trajectory_generator', 'impedance_controller',
            'contact_emulator', 'arm_display', 'bag_recorder')
_NO_ROS = ('robot-2r-analyze', 'robot-2r-recover')  # they load no ROS middleware


def _site_packages() -> Path:
    return Path(sys.prefix) / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / 'site-packages'


def _wheels() -> bool:
    """Whether this environment runs the ROS wheels (with their bootstrapper)."""
    return (_site_packages() / 'ros_wheels_bootstrapper.pth').is_file()


def _wheels_distro() -> str | None:
    """The distribution of this environment's ROS wheels (by rclpy's version), or None."""
    from importlib import metadata
    try:
        version = metadata.version('ros-rclpy')
    except metadata.PackageNotFoundError:
        return None
    major = version.split('.')[0]
    return RCLPY_MAJOR.get(int(major), f'rclpy {version}') if major.isdigit() else f'rclpy {version}'


def ros_distro(env: dict[str, str] | None = None) -> str | None:
    """The ROS 2 distribution whose rclpy this process uses: the ROS wheels' (named by
    rclpy's version: ``jazzy`` for 7.x, ``kilted`` for 9.x) where this environment has
    them, else the sourced one's ``ROS_DISTRO``; None when neither tells."""
    env = os.environ if env is None else env
    if _wheels():
        return _wheels_distro()
    return env.get('ROS_DISTRO') or None


def check_distro(env: dict[str, str] | None = None) -> None:
    """Robot2RError (one line naming the supported ones) when this process's rclpy is of a
    distribution the suite does not run on."""
    distro = ros_distro(env)
    if distro is not None and distro not in SUPPORTED:
        names = ' and '.join(f'{name} ({when})' for name, when in SUPPORTED.items())
        raise Robot2RError(f'ROS 2 {distro} is not supported: robot_2r runs on {names}')


def _own_library_dirs() -> list[str]:
    dirs = [str(Path(sys.prefix) / 'lib')]
    dirs += sorted(str(p.resolve()) for p in _site_packages().glob('ros_*.libs') if p.is_dir())
    return dirs


def _parts(value: str | None) -> list[str]:
    return [p for p in (value or '').split(os.pathsep) if p]


def mended_environment(env: dict[str, str]) -> dict[str, str] | None:
    """``env`` as this ROS-wheels environment needs it, or None when it is fine already (or
    this environment does not run the wheels: a sourced system ROS 2 is then the one used).

    Mended: this environment's library folders put first on ``LD_LIBRARY_PATH`` when one
    is missing from it; a sourced ROS
    2 of another distro (``ROS_DISTRO`` not the wheels' own) taken off ``AMENT_PREFIX_PATH``,
    ``PYTHONPATH`` and ``LD_LIBRARY_PATH`` (the entries under its prefixes)."""
    if not _wheels():
        return None
    own = _own_library_dirs()
    ld = _parts(env.get('LD_LIBRARY_PATH'))
    out = dict(env)
    changed = False
    distro = env.get('ROS_DISTRO')
    prefixes = _parts(env.get('AMENT_PREFIX_PATH'))
    if distro and distro != _wheels_distro() and prefixes:
        def foreign(path: str) -> bool:
            return any(path == p or path.startswith(p.rstrip('/') + '/') for p in prefixes)
        for key in ('PYTHONPATH', 'LD_LIBRARY_PATH'):
            kept = [p for p in _parts(out.get(key)) if not foreign(p)]
            if kept != _parts(out.get(key)):
                changed = True
                if kept:
                    out[key] = os.pathsep.join(kept)
                else:
                    out.pop(key, None)
        out.pop('AMENT_PREFIX_PATH', None)
        changed = True
        ld = _parts(out.get('LD_LIBRARY_PATH'))
    if not set(own) <= set(ld):
        out['LD_LIBRARY_PATH'] = os.pathsep.join(own + [p for p in ld if p not in own])
        changed = True
    if not changed:
        return None
    out[_GUARD] = '1'   # what the bootstrapper would have set, with the right path
    return out


def prepare(prog: str, *, reexec: bool = True) -> None:
    """First thing in a console command of the suite, before rclpy is imported: with
    ``reexec``, re-execute the command once in the environment :func:`mended_environment`
    gives (a no-op when nothing is wrong). Robot2RError if it cannot be mended."""
    if not reexec or 'rclpy' in sys.modules:
        return
    env = mended_environment(dict(os.environ))
    if env is None:
        return
    if os.environ.get(_REEXEC):
        return  # mended once already: go on, and let a real problem speak for itself
    env[_REEXEC] = '1'
    try:
        os.execve(sys.executable, sys.orig_argv, env)
    except OSError as err:
        raise Robot2RError(f'cannot restart {prog} with this environment\'s ROS libraries: {err}') from err


def quiet_start(prog: str) -> None:
    """Until the command's ``main()`` is called, a Ctrl-C (SIGINT) ends it with one line,
    ``PROG: stopped by a signal (SIGINT) while starting``, and exit code 130 (as a Ctrl-C
    during its run), instead of the traceback of whatever module Python was importing.
    From ``main()`` on (a frame named ``main`` on the stack) SIGINT is Python's
    KeyboardInterrupt again, which the commands handle."""
    def interrupted(signum, frame) -> None:
        f = frame
        while f is not None:
            if f.f_code.co_name == 'main':
                signal.default_int_handler(signum, frame)
            f = f.f_back
        print(f'{prog}: stopped by a signal (SIGINT) while starting', file=sys.stderr)
        raise SystemExit(130)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not where SIGINT is ignored
        signal.signal(signal.SIGINT, interrupted)


def prepare_command() -> None:
    """When this process is one of the suite's console commands (``sys.argv[0]``), make a
    Ctrl-C while it starts quiet (:func:`quiet_start`), run :func:`prepare` and
    :func:`check_ros` for it; a line and exit 2 if its environment cannot be mended or its
    distribution is not supported."""
    prog = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ''
    if prog not in COMMANDS:
        return
    quiet_start(prog)
    try:
        prepare(prog)
        if prog not in _NO_ROS:
            check_ros()
    except Robot2RError as err:
        print(f'{prog}: error: {err}', file=sys.stderr)
        raise SystemExit(2) from err


def installed_rmws(env: dict[str, str] | None = None) -> list[str]:
    """The middlewares (``rmw_*``) installed here: the ament index of this environment
    and of ``AMENT_PREFIX_PATH``, each with its library on this environment's or the
    library path."""
    env = os.environ if env is None else env
    prefixes = [Path(sys.prefix)] + [Path(p) for p in _parts(env.get('AMENT_PREFIX_PATH'))]
    lib_dirs = [p / 'lib' for p in prefixes] + [Path(p) for p in _parts(env.get('LD_LIBRARY_PATH'))]
    names = set()
    for prefix in prefixes:
        index = prefix / 'share' / 'ament_index' / 'resource_index' / 'rmw_typesupport'
        if index.is_dir():
            names.update(p.name for p in index.iterdir() if p.name.startswith('rmw_')
                         and p.name != 'rmw_implementation')
    return sorted(n for n in names if any((d / f'lib{n}.so').is_file() for d in lib_dirs))


def check_rmw(env: dict[str, str] | None = None) -> None:
    """Robot2RError (one line) when ``RMW_IMPLEMENTATION`` names a middleware that is not
    installed here."""
    env = os.environ if env is None else env
    name = env.get('RMW_IMPLEMENTATION')
    if not name:
        return
    installed = installed_rmws(env)
    if name not in installed:
        raise Robot2RError(f'RMW_IMPLEMENTATION={name} is not installed here (installed: '
                           f'{", ".join(installed) or "none found"}); unset it or install that middleware')


def check_ros(env: dict[str, str] | None = None) -> None:
    """Before any Context: :func:`check_distro` and :func:`check_rmw` (librcl checks the
    middleware as it loads, and exits the process with code 102)."""
    check_distro(env)
    check_rmw(env)
