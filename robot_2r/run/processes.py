"""Running the suite as one OS process per node, each its console script started with
``--ros-args --params-file`` (the run's parameters written to a temporary file).

Supervision: every node is polled every 20 ms. A node that dies ends the run (in
free-running mode a dead trajectory_generator or impedance_controller does not: the
plant's watchdog covers for it); so does a stop signal, or the plant reporting a failure.
Then :func:`stop_all` stops the rest in order, and a recorder that died without closing its
bag has the bag rebuilt from its complete chunks (:mod:`robot_2r.recover`). Each node runs
in a session of its own (a Ctrl-C at the terminal reaches the runner only) and gets SIGTERM
from the kernel should the runner itself die (PR_SET_PDEATHSIG).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.domain import ros_environment
from robot_2r.errors import Robot2RError
from robot_2r.fastdds import fastdds_profile
from robot_2r.run.in_process import PROGRESS_PERIOD, RECORDER_GRACE, progress_line
from robot_2r.run.plan import WATCHDOG_COVERS
from robot_2r.run.result import RunResult, StopRequest, stop_reason
from robot_2r.run.runfile import read_json, write_run_file

__all__ = ['RECORDER_GRACE', 'STOP_GRACE', 'executable', 'run_processes', 'stop_all']

STOP_GRACE = 5.0       # s of wall time a node may take to stop on SIGINT before it gets SIGKILL
POLL = 0.02            # s of wall time between checks of the node processes


def executable(name: str) -> list[str]:
    """The command of node ``name``: its console script beside this Python, or on PATH,
    else ``python -m robot_2r.nodes.<name>``."""
    beside = Path(sys.executable).parent / name
    if beside.exists():
        return [str(beside)]
    found = shutil.which(name)
    if found:
        return [found]
    return [sys.executable, '-m', f'robot_2r.nodes.{name}']


def _die_with_parent(parent: int):
    """A preexec_fn: the child gets SIGTERM from the kernel when the runner dies, however
    it dies (Linux PR_SET_PDEATHSIG), so no node outlives the run. prctl is looked up here,
    in the parent: between fork and exec the child only calls it (no dlopen/dlsym, whose
    locks another thread of the parent may have held at the fork). None off Linux."""
    try:
        import ctypes
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None  # not Linux: the nodes are still stopped by the runner itself
    sigterm = int(signal.SIGTERM)

    def preexec() -> None:
        prctl(1, sigterm, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the parent died before prctl took effect
            os.kill(os.getpid(), sigterm)
    return preexec


def how(code: int) -> str:
    """A child's return code as words: 'signal 9' or 'exit code 1'."""
    return f'signal {-code}' if code < 0 else f'exit code {code}'


class _Supervisor:
    """Watches the node processes of one run until it is over; ``failure`` says why it
    ended early, ``late_failure`` names a death the watchdog covered for."""

    def __init__(self, procs, nodes, config, summary_path: Path, *, quiet: bool, stop_event):
        self.procs = procs  # filled as the nodes start
        self.summary_path = summary_path
        self.duration = config['plant']['duration']
        self.real_time = config['plant']['real_time_factor']
        self.free_running = self.real_time > 0
        self.recording = 'bag_recorder' in nodes and config['bag_recorder']['expected_steps'] > 0
        self.quiet = quiet
        self.stop_event = stop_event
        self.failure: str | None = None
        self.late_failure: str | None = None
        self.covered: set[str] = set()

    def watch(self, wall0: float) -> None:
        next_report = wall0 + PROGRESS_PERIOD
        plant_done_at = None
        while self.failure is None:
            if self.stop_event is not None and self.stop_event.is_set():
                self.failure = stop_reason(self.stop_event)
                return
            self.failure = self._dead_node()
            if self.failure is not None:
                return
            now = time.monotonic()
            if plant_done_at is None and self.summary_path.is_file():
                plant_done_at = now
                if read_json(self.summary_path).get('failure'):
                    return  # a stall, say: nothing more will come
            if plant_done_at is not None:
                if not self.recording or self.procs['bag_recorder'].poll() == 0:
                    return
                if now - plant_done_at > RECORDER_GRACE:
                    self.failure = (f'bag_recorder still missing messages {RECORDER_GRACE:g} s '
                                    'after the last step')
                    return
            if now >= next_report and not self.quiet:
                self._progress(now - wall0)
                next_report = now + PROGRESS_PERIOD
            time.sleep(POLL)

    def _dead_node(self) -> str | None:
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is None or name in self.covered or (name == 'bag_recorder' and self.recording and code == 0):
                continue
            if self.free_running and name in WATCHDOG_COVERS:
                self.covered.add(name)
                self.late_failure = self.late_failure or f'node {name} died ({how(code)})'
                print(f'robot-2r-sim: node {name} died ({how(code)}); the plant\'s watchdog '
                      'holds the arm for the rest of the run', file=sys.stderr, flush=True)
                continue
            return f'node {name} died ({how(code)})'
        return None

    def _progress(self, wall: float) -> None:
        """Show the plant's own progress file (it lives in another process)."""
        try:
            progress = json.loads(Path(str(self.summary_path) + '.progress').read_text())
        except (OSError, ValueError):
            print(f'  starting ({wall:.0f} s wall)', file=sys.stderr, flush=True)
            return
        progress_line(progress['sim_time'], self.duration, progress['wall_time'],
                      progress.get('pace_asked', self.real_time), progress.get('lag'))


def run_processes(config: cfg.Config, nodes: list[str], *, domain_id: int, quiet: bool = False,
                  stop_event=None, run_file: str | None = None,
                  executables: Mapping[str, Sequence[str]] | None = None, locks: Sequence = (),
                  plant_env: Mapping[str, str] | None = None) -> RunResult:
    """Run the planned ``nodes`` as processes on ROS domain ``domain_id`` until the plant
    is done and the recorder has closed its bag, a node dies, or ``stop_event`` is set.
    ``executables`` replaces a node's command (argv before ``--ros-args``); ``plant_env``
    is added to the plant's environment alone (the view's pacing channel). Every node
    inherits the file of each of ``locks`` (robot_2r.domain: the run's domain and run
    locks), so the domain stays taken until the last node has exited, whatever befalls
    the runner."""
    env = ros_environment(domain_id)
    workdir = Path(tempfile.mkdtemp(prefix='robot_2r-run-'))
    fastdds_profile(env, workdir)
    summary_path = workdir / 'plant_summary.json'
    config = cfg.merge(config)
    config['plant']['summary_path'] = str(summary_path)
    params_file = workdir / 'params.yaml'
    params_file.write_text(cfg.to_params_yaml(config))
    procs: dict[str, subprocess.Popen] = {}
    supervisor = _Supervisor(procs, nodes, config, summary_path, quiet=quiet, stop_event=stop_event)
    recorder_path = Path(config['bag_recorder']['bag_path']) if 'bag_recorder' in nodes else None
    wall0 = time.monotonic()
    recovered = None
    preexec = _die_with_parent(os.getpid())
    commands = {n: list((executables or {}).get(n) or executable(n)) for n in nodes}
    inherited = tuple(fd for fd in (lock.fileno() for lock in locks) if fd is not None)
    try:
        for name in nodes:
            procs[name] = subprocess.Popen(
                commands[name] + ['--ros-args', '--params-file', str(params_file)]
                + (['--log-level', 'warn'] if quiet else []),
                env={**env, **(plant_env or {})} if name == 'plant' else env, stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=preexec,
                pass_fds=inherited)
        write_run_file(run_file, mode='processes', domain_id=domain_id, bag=recorder_path,
                       nodes={n: p.pid for n, p in procs.items()}, workdir=str(workdir),
                       params_file=str(params_file))
        supervisor.watch(wall0)
    finally:
        killed = stop_all(procs)
        if recorder_path is not None and 'bag_recorder' in procs:
            recovered = _recover_if_unclosed(recorder_path, config, procs['bag_recorder'].returncode)
        plant = read_json(summary_path)
        shutil.rmtree(workdir, ignore_errors=True)
    failure = supervisor.failure
    if killed and failure is None:
        failure = f'node {killed[0]} did not stop within {STOP_GRACE:g} s of SIGINT and was killed'
    failure = plant.get('failure') or failure or supervisor.late_failure
    if recovered and failure:
        failure = f'{failure}; {recovered}'
    stopped = isinstance(stop_event, StopRequest) and stop_event.is_set()
    return RunResult(steps=plant.get('steps', 0), sim_time=plant.get('sim_time', 0.0),
                     wall_time=plant.get('wall_time', time.monotonic() - wall0), bag=recorder_path,
                     domain_id=domain_id, failure=failure, plant=plant, recovered=recovered,
                     signal=stop_event.signum if stopped else None)


def stop_all(procs: dict[str, subprocess.Popen], grace: float = STOP_GRACE) -> list[str]:
    """Stop every node still running, in two stages: first the plant and the nodes that
    answer it, together (the plant takes no step after its signal; each node stops between
    callbacks, so every step it answered is answered whole, and before exiting it waits
    until its readers have acknowledged everything it published), then, once every
    publisher is gone, the recorder, which takes what the middleware still holds for it and
    closes the bag. Each gets SIGINT (and SIGCONT, in case it was stopped); one still
    running ``grace`` s later gets SIGKILL. Returns the nodes that had to be killed."""
    stages = [[n for n in procs if n != 'bag_recorder'], [n for n in procs if n == 'bag_recorder']]
    killed = []
    for stage in stages:
        live = [n for n in stage if procs[n].poll() is None]
        for name in live:
            procs[name].send_signal(signal.SIGINT)
            procs[name].send_signal(signal.SIGCONT)
        deadline = time.monotonic() + grace
        for name in live:
            try:
                procs[name].wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                procs[name].kill()
                procs[name].wait()
                killed.append(name)
    return killed


def _recover_if_unclosed(bag: Path, config: cfg.Config, code: int | None) -> str | None:
    """After the recorder died without closing its bag: rebuild the bag from its complete
    chunks. Returns a line saying what was done, or None when the bag was closed."""
    if (bag / 'metadata.yaml').is_file() or not bag.is_dir():
        return None
    from robot_2r.recover import recover_bag
    run_config = config['bag_recorder'].get('run_config') or ''
    try:
        result = recover_bag(bag, custom_data={topics.BAG_CONFIG_KEY: run_config} if run_config else None,
                             reason=f'bag_recorder died ({how(code if code is not None else 0)})')
    except (Robot2RError, OSError) as err:
        return f'its bag could not be recovered: {err}'
    return (f'bag recovered from its complete chunks: {result.messages} messages, the last '
            f'<= 1 MiB the recorder still held is lost')
