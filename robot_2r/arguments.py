"""What the command-line tools share: path arguments checked before any work is done, help
text without reStructuredText markup, a parser whose refusals are one line, the one-line
messages on stderr, and the stop signals turned into a :class:`~robot_2r.run.result.StopRequest`.

Every path a command or node will write is tried here first, at the place it names: a
folder is created and removed again, a file opened (and removed, when it was not there), so
a path under a file, under a missing or read-only folder or in ``/proc`` is refused at once
in one line naming the argument (a :class:`~robot_2r.errors.Robot2RError`), never by a
traceback after the nodes have started. Checked by trying, not by ``os.access``, which
says yes to root for a folder nobody can write in.

    >>> plain_help('writes ``bags/free`` (:mod:`robot_2r.recover`)')
    'writes bags/free (robot_2r.recover)'
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from robot_2r.errors import Robot2RError

__all__ = ['STOP_SIGNALS', 'Parser', 'plain_help', 'readable_file', 'readable_params_files', 'refused', 'say',
           'stoppable', 'writable_file', 'writable_folder']

# The signals that stop a command's work between steps (and keep what it finished).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one Robot2RError line (the command's exit 2), not
    usage text and exit."""

    def error(self, message: str):
        """Raise the refusal as a Robot2RError (argparse would print usage and exit 2)."""
        raise Robot2RError(message)


def say(prog: str, text) -> None:
    """One line on stderr, ``PROG: text``, whatever line breaks the text holds."""
    print(f'{prog}: ' + ' '.join(str(text).split()), file=sys.stderr, flush=True)


def refused(prog: str, err: Robot2RError, stop, work: str) -> int:
    """Say why a command's work could not start and return its exit code: 2 and
    ``PROG: error: <err>``; but when a stop signal came first (the refusal is what the stop
    caused, such as a cluster's start cut short), the stop is the news:
    ``PROG: stopped by a signal (SIGINT) before any <work> ran`` and 128 + the signal."""
    if stop.is_set():
        say(prog, f'stopped by a signal ({stop.name}) before any {work} ran')
        return 128 + (stop.signum or signal.SIGINT)
    say(prog, f'error: {err}')
    return 2


def stoppable(body: Callable, argv, command: str | None = None) -> int:
    """``body(argv, stop)`` with ``stop`` a StopRequest that :data:`STOP_SIGNALS` set (in
    the main thread; acted on by the work's loop, never in the handler); the previous
    handlers are restored after. Returns what ``body`` returns (the exit code).

    ``command``: the console command this is (``robot-2r-sim``); run as that command (no
    ``argv`` given, ``sys.argv[0]`` its name), the process ends here once ``body`` has
    returned (:func:`leave`), without the interpreter's teardown."""
    from robot_2r.run.result import StopRequest
    stop = StopRequest()
    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, lambda signum, _frame: stop.request(signum)) for s in STOP_SIGNALS}
    try:
        code = body(argv, stop)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    if command is not None and argv is None and sys.argv and Path(sys.argv[0]).name == command:
        leave(code)
    return code


def leave(code: int) -> None:
    """End this process with ``code`` as a normal exit would, but for the interpreter's
    teardown of every module and object (0.2-0.7 s with rclpy, Dask, pandas and matplotlib
    loaded, after the work is done): the other non-daemon threads are joined, the exit
    handlers run (Dask's and multiprocessing's closing, logging's flush), the standard
    streams are flushed, then ``os._exit``."""
    import atexit
    for thread in threading.enumerate():
        if thread is not threading.current_thread() and not thread.daemon:
            thread.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a closed pipe: what was written is all there is
            pass
    os._exit(code)


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _missing_folders(path: Path) -> list[Path]:
    """The folders from ``path`` up that do not exist yet, deepest first; refuses when one
    of its ancestors is something other than a folder."""
    missing = []
    for folder in (path, *path.parents):
        if folder.is_dir():
            return missing
        if folder.exists() or folder.is_symlink():
            raise Robot2RError(f'{folder} is not a folder')
        missing.append(folder)
    return missing


def writable_folder(field: str, path: str | os.PathLike, *, new: bool = False) -> Path:
    """``path`` as a folder this process can create (``new``: it must not exist) or write
    in; tried by creating whatever is missing and removing it again. Raises Robot2RError
    ``'<field>: <path>: <reason>'``."""
    path = Path(path)
    if new and (path.exists() or path.is_symlink()):
        raise Robot2RError(f'{field}: {path} exists already')
    try:
        missing = _missing_folders(path)
    except Robot2RError as err:
        raise Robot2RError(f'{field}: {path}: {err}') from None
    try:
        for folder in reversed(missing):
            folder.mkdir()
        probe = path / f'.robot_2r-probe-{os.getpid()}'
        probe.touch()
        probe.unlink()
    except OSError as err:
        raise Robot2RError(f'{field}: cannot write in {path}: {_reason(err)}') from None
    finally:
        for folder in missing:
            try:
                folder.rmdir()
            except OSError:
                pass
    return path


def writable_file(field: str, path: str | os.PathLike) -> Path:
    """``path`` as a file this process can write, in a folder that exists; tried by opening
    it if it exists, and by creating (and removing) a probe beside it: never by creating
    ``path`` itself, which a reader of it (a run file's) would see empty. Raises
    Robot2RError naming ``field``."""
    path = Path(path)
    if path.is_dir():
        raise Robot2RError(f'{field}: {path} is a folder, not a file')
    folder = path.parent
    if not folder.is_dir():
        what = f'{folder} is not a folder' if folder.exists() else f'no such folder {folder}'
        raise Robot2RError(f'{field}: {path}: {what}')
    try:
        if path.exists():
            with open(path, 'a'):
                pass
        probe = folder / f'.{path.name}.probe{os.getpid()}'   # a new file there; it is replaced atomically
        probe.touch()
        probe.unlink()
    except OSError as err:
        raise Robot2RError(f'{field}: cannot write {path}: {_reason(err)}') from None
    return path


def readable_file(field: str, path: str | os.PathLike) -> Path:
    """``path`` as a file this process can read; Robot2RError ``'<field>: <reason> <path>'``."""
    file = Path(path)
    if not file.is_file():
        raise Robot2RError(f'{field}: {"not a file, a folder:" if file.is_dir() else "no such file"} {str(path)!r}')
    try:
        with open(file, 'rb'):
            pass
    except OSError as err:
        raise Robot2RError(f'{field}: cannot read {str(path)!r}: {_reason(err)}') from None
    return file


def readable_params_files(argv) -> None:
    """Every ``--params-file FILE`` after ``--ros-args`` in ``argv`` is a file this process
    can read (rcl would refuse it with a traceback); Robot2RError naming it if not."""
    argv = list(argv)
    ros = argv[argv.index('--ros-args') + 1:] if '--ros-args' in argv else []
    for flag, value in zip(ros, ros[1:]):
        if flag == '--params-file':
            readable_file('--params-file', value)


_ROLE = re.compile(r':[a-z]+:`~?([^`]+)`')


def plain_help(text: str) -> str:
    """``text`` (a docstring) as a terminal shows it: ``literal`` and :role:`target`
    markup dropped."""
    return _ROLE.sub(r'\1', text).replace('``', '')
