"""robot-2r-sim: start the node suite without ``launch``, run it to --duration simulated
seconds, close the bag and print a summary.

    robot-2r-sim --scenario free --duration 10 --bag bags/free
    robot-2r-sim --scenario contact_wall --mode processes
    robot-2r-sim --scenario free --real-time 1.0          # free-running, paced by the wall clock

Isolation: unless ROS_DOMAIN_ID is set, each run takes a ROS domain of its own (the lowest
free one from 100 down, held by a lock file for the run's life), so two runs at once on one
machine do not hear each other; discovery stays on this machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the user sets that variable. Set
ROS_DOMAIN_ID yourself to join a run with your own tools; the summary prints the domain.

Exit codes: 0 done; 1 the run failed (a node died, stalled or the bag is short); 2 bad
configuration, arguments or environment, reported in one line (``robot-2r-sim: error:
<field>: <reason>``) before any node starts; 128 + N when stopped by signal N (130 for
Ctrl-C / SIGINT, 143 for SIGTERM, 129 for SIGHUP), with the one line ``robot-2r-sim:
stopped by a signal (SIGINT) ...``. Every failure ends in one such line on stderr.

Stopping: SIGINT, SIGTERM or SIGHUP to robot-2r-sim stops the run cleanly: the plant stops
stepping, every node finishes the callback it is in and waits until its readers have
acknowledged what it published, and the recorder, stopped last, takes what the middleware
still holds for it and closes the bag (metadata.yaml counts = the messages in the mcap;
the bag holds the plant's last state and every answer sent to it). In ``--mode
processes`` the nodes run in sessions of their own (a Ctrl-C at the terminal reaches
robot-2r-sim only, which stops them in that order), and each gets SIGTERM from the kernel
should robot-2r-sim itself die (PR_SET_PDEATHSIG), so no node outlives it. A second signal
while stopping is ignored: the stop is bounded anyway (SIGKILL 5 s after SIGINT).

Faults (``--mode processes``): a node that dies stops the run; the others are stopped as
above within a few seconds (SIGINT, then SIGKILL after 5 s) and the last line names the
node, e.g. ``robot-2r-sim: run failed: node impedance_controller died (signal 9)``. In
free-running mode (``--real-time``) a dead trajectory_generator or impedance_controller
does not stop the run: the plant's watchdog holds the arm (gravity compensated, joints
braked) for the rest of it, a line says so at once, and the run still ends with exit 1
naming the node. A recorder killed without closing its bag (SIGKILL) leaves an mcap file
without footer or metadata.yaml that no reader opens; robot-2r-sim then rebuilds the bag in
place from its complete chunks (robot_2r.recover; by hand: ``python -m robot_2r.recover
BAG``). The chunk the recorder was still filling (<= 1 MiB, about a second of simulated
time) is lost; the line says how many messages were recovered.

Run file: ``--run-file PATH`` (or the environment variable ROBOT_2R_RUN_FILE) makes
robot-2r-sim write, once every node is started, a JSON file: {"pid", "mode", "domain_id",
"bag", "nodes": {node: pid}, "state": "running"}; it is rewritten with "state": "done" and
"exit_code" at the end. In-process, every node's pid is robot-2r-sim's own. Tools and tests
use it to find a run's processes.

Free-running without a node: ``--without impedance_controller`` (with ``--real-time``) does
not start that node, so your own can take its place on the run's ROS domain; until its
commands arrive the plant's watchdog holds the arm.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.errors import Robot2RError
from robot_2r.domain import DomainLock, ros_environment  # noqa: F401 - part of this module's API until it splits
from robot_2r.fastdds import fastdds_profile

NODE_ORDER = ('bag_recorder', 'trajectory_generator', 'impedance_controller', 'contact_emulator', 'plant')
PROGRESS_PERIOD = 2.0  # s of wall time between progress lines
RECORDER_GRACE = 10.0  # s of wall time the recorder may take to catch up after the last step
STOP_GRACE = 5.0       # s of wall time a node may take to stop on SIGINT before it gets SIGKILL
SIGNAL_POLL = 0.1      # s of wall time between checks for a stop signal while spinning
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
RUN_FILE_ENV = 'ROBOT_2R_RUN_FILE'
# In free-running mode the plant's watchdog covers for these nodes going silent.
WATCHDOG_COVERS = ('trajectory_generator', 'impedance_controller')
OPTIONAL_NODES = ('trajectory_generator', 'impedance_controller', 'contact_emulator')
# Each of these nodes has a publish_diagnostics parameter for its per-step extras (--no-diagnostics).
DIAGNOSTIC_NODES = ('plant', 'impedance_controller', 'contact_emulator')


class StopRequest(threading.Event):
    """Set by robot-2r-sim's signal handler; ``signum`` is the signal that asked."""

    signum: int | None = None

    def request(self, signum: int) -> None:
        if self.signum is None:
            self.signum = signum
        self.set()

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else 'a signal'


def _stop_reason(stop_event) -> str:
    name = stop_event.name if isinstance(stop_event, StopRequest) else 'a signal'
    return f'stopped by a signal ({name})'


@dataclass
class RunResult:
    steps: int
    sim_time: float
    wall_time: float
    bag: Path | None
    domain_id: int
    failure: str | None = None
    plant: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    signal: int | None = None       # the stop signal, when one stopped the run
    recovered: str | None = None    # how the bag was rebuilt after its recorder died

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else float('nan')


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one Robot2RError line, not usage text and exit."""

    def error(self, message: str):
        raise Robot2RError(message)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    paragraphs = __doc__.split('\n\n')
    parser = _Parser(prog='robot-2r-sim', description=paragraphs[0],
                     epilog='\n\n'.join(p for p in paragraphs if p.startswith(('Exit codes', 'Run file'))),
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='free', help='scenario name in config/ or a YAML file (default: free)')
    parser.add_argument('--duration', type=float, help='simulated seconds (default: the config, 10 s)')
    parser.add_argument('--bag', help='bag folder to write (default: bags/<scenario>-<time>)')
    parser.add_argument('--no-bag', action='store_true', help='run without recording')
    parser.add_argument('--no-diagnostics', action='store_true',
                        help='lean graph for batch runs: only the contract topics each step (no '
                        f'{", ".join(topics.STEP_TOPICS_EXTRAS)}); robot-2r-analyze recomputes the contact '
                        'state from q')
    parser.add_argument('--mode', choices=('in-process', 'processes'), default='in-process')
    parser.add_argument('--real-time', type=float, metavar='FACTOR', default=None,
                        help='free-running, paced by the wall clock at FACTOR x real time')
    parser.add_argument('--params-file', action='append', default=[], metavar='FILE',
                        help='ROS 2 parameter file with overrides (repeatable)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--run-file', metavar='PATH', default=os.environ.get(RUN_FILE_ENV) or None,
                        help=f'write the run\'s pids and domain here as JSON (default: ${RUN_FILE_ENV})')
    parser.add_argument('--without', action='append', default=[], choices=OPTIONAL_NODES, metavar='NODE',
                        help=f'free-running only: do not start NODE ({", ".join(OPTIONAL_NODES)}), '
                        'bring your own on the run\'s domain; repeatable')
    return parser.parse_args(argv)


def resolve(args: argparse.Namespace) -> cfg.Config:
    overrides: cfg.Config = {'plant': {}}
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise Robot2RError(f'--duration: must be a positive number of seconds, got {args.duration!r}')
        overrides['plant']['duration'] = args.duration
    if args.real_time is not None:
        if not (math.isfinite(args.real_time) and args.real_time > 0):
            raise Robot2RError(f'--real-time: must be a positive factor, got {args.real_time!r}')
        overrides['plant']['real_time_factor'] = args.real_time
    if getattr(args, 'no_diagnostics', False):
        for node in DIAGNOSTIC_NODES:
            overrides.setdefault(node, {})['publish_diagnostics'] = False
    config = cfg.load(scenario=args.scenario, params_files=args.params_file, overrides=overrides)
    if config['plant']['duration'] <= 0:
        raise Robot2RError('plant.duration: robot-2r-sim needs a positive duration')
    if getattr(args, 'without', None) and config['plant']['real_time_factor'] <= 0:
        raise Robot2RError(f'--without: needs --real-time (in lockstep the plant would wait for '
                           f'{args.without[0]} forever)')
    return config


def plan(config: cfg.Config, *, bag: str | None, record: bool, scenario: str,
         without: tuple[str, ...] | list[str] = ()) -> tuple[list[str], cfg.Config]:
    """Which nodes run, and the parameters that wire them together for this run."""
    use_contact = config['plant']['use_contact']
    nodes = [n for n in NODE_ORDER if (n != 'contact_emulator' or use_contact)
             and (n != 'bag_recorder' or record) and n not in without]
    config = cfg.merge(config)
    # The suite's nodes, and any of the user's own that plant.expect_nodes names (each must
    # publish a readiness report on /robot_2r/ready, see nodes/_common.py).
    suite = [n for n in nodes if n != 'plant']
    config['plant']['expect_nodes'] = suite + [n for n in config['plant']['expect_nodes'] if n not in suite]
    if record:
        recorded = list(topics.STEP_TOPICS_CORE)
        if config['impedance_controller']['publish_diagnostics']:
            recorded += topics.STEP_TOPICS_DIAGNOSTICS
        if use_contact:
            recorded.append(topics.CONTACT_WRENCH)
            if config['contact_emulator']['publish_diagnostics']:
                recorded.append(topics.CONTACT_STATE)
            if config['plant']['publish_diagnostics']:
                recorded.append(topics.EXTERNAL_EFFORT)
            recorded += topics.LATCHED_TOPICS
        steps = round(config['plant']['duration'] * 1e9) // round(config[cfg.SHARED]['dt'] * 1e9)
        rec = config['bag_recorder']
        rec['topics'] = recorded
        free_running = config['plant']['real_time_factor'] > 0
        rec['expected_steps'] = 0 if free_running else steps
        stem = Path(scenario).stem
        rec['bag_path'] = str(bag or rec['bag_path'] or f'bags/{stem}-{time.strftime("%Y%m%d-%H%M%S")}')
        run_config = {n: v for n, v in config.items() if n != 'bag_recorder'}
        rec['run_config'] = json.dumps({'scenario': stem, **run_config}, sort_keys=True)
    return nodes, config


def _progress(quiet: bool, sim_t: float, duration: float, wall: float) -> None:
    if not quiet:
        rtf = sim_t / wall if wall > 0 else 0.0
        print(f'  t = {sim_t:7.2f} / {duration:g} s   real-time factor {rtf:5.2f}', file=sys.stderr, flush=True)


# --- in-process ---------------------------------------------------------------------------
def run_in_process(config: cfg.Config, nodes: list[str], *, domain_id: int, quiet: bool = False,
                   stop_event=None, run_file: str | None = None) -> RunResult:
    """All nodes in one process and one executor (the events executor where available)."""
    import rclpy
    from rclpy.clock import Clock as SteadyClock, ClockType
    from rclpy.parameter import Parameter
    from rclpy.task import Future

    from robot_2r.nodes import NODE_CLASSES
    from robot_2r.nodes._common import lean_garbage_collection
    from robot_2r.nodes.base import make_executor

    os.environ.update({k: v for k, v in ros_environment(domain_id).items()
                       if k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION')})
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    instances = {}
    executor = None
    try:
        for name in nodes:
            params = cfg.node_parameters(config, name)
            overrides = [Parameter(k, value=v) for k, v in params.items() if v != []]
            instances[name] = NODE_CLASSES[name](context=context, parameter_overrides=overrides)
        executor = make_executor(context)
        for node in instances.values():
            executor.add_node(node)
        plant = instances['plant']
        recorder = instances.get('bag_recorder')
        duration = config['plant']['duration']
        wall0 = time.monotonic()
        _write_run_file(run_file, mode='in-process', domain_id=domain_id,
                        bag=recorder.path if recorder else None, nodes={n: os.getpid() for n in instances})
        # The executor spins in C++ until this future completes, rather than returning to a
        # Python loop after every callback (that loop cost a fifth of each step).
        done = Future()

        def check_done() -> None:
            if plant.failure or (plant.finished and (recorder is None or recorder.finished
                                                     or recorder.expected == 0)):
                if not done.done():
                    done.set_result(True)
        plant.on_finished.append(check_done)
        if recorder is not None:
            recorder.on_finished.append(check_done)
        # While messages flow, spin_until_future_complete does not come back at its timeout,
        # so a wall-clock timer in the executor checks for a stop signal (the handler only
        # sets a flag) and prints the progress lines.
        next_report = [wall0 + PROGRESS_PERIOD]

        def supervise() -> None:
            if stop_event is not None and stop_event.is_set():
                if not done.done():
                    done.set_result(True)
            elif time.monotonic() >= next_report[0]:
                _progress(quiet, plant.k * plant.settings.dt, duration, time.monotonic() - wall0)
                next_report[0] += PROGRESS_PERIOD
        supervisor = plant.create_timer(SIGNAL_POLL, supervise, clock=SteadyClock(clock_type=ClockType.STEADY_TIME))
        with lean_garbage_collection():
            while context.ok() and not done.done():
                executor.spin_until_future_complete(done, timeout_sec=SIGNAL_POLL)
                if stop_event is not None and stop_event.is_set():
                    break
        plant.destroy_timer(supervisor)
        stopped = stop_event is not None and stop_event.is_set()
        if stopped:
            plant.finish()  # no step after the signal; the answers to its last state still land
        if recorder is not None and (recorder.expected == 0 or stopped):
            _drain(executor, recorder)
        summary = plant.summary()
        failure = plant.failure
        if stopped:
            failure = failure or _stop_reason(stop_event)
        if recorder is not None:
            recorder.close()
            if recorder.failure:
                failure = failure or recorder.failure
        return RunResult(steps=summary['steps'], sim_time=summary['sim_time'],
                         wall_time=summary['wall_time'], bag=recorder.path if recorder else None,
                         domain_id=domain_id, failure=failure, plant=summary,
                         counts=dict(recorder.counts) if recorder else {},
                         signal=stop_event.signum if stopped and isinstance(stop_event, StopRequest) else None)
    finally:
        for node in instances.values():
            close = getattr(node, 'close', None)
            if close is not None:
                close()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in instances.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def _drain(executor, recorder, quiet_for: float = 0.3, limit: float = 5.0) -> None:
    """Spin until the recorder has heard nothing new for ``quiet_for`` s (free-running)."""
    deadline = time.monotonic() + limit
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        total = sum(recorder.counts.values())
        if total != last:
            last, since = total, time.monotonic()
        elif time.monotonic() - since > quiet_for:
            return


# --- processes ------------------------------------------------------------------------------
def executable(name: str) -> list[str]:
    """The node's console script beside this Python, or on PATH."""
    beside = Path(sys.executable).parent / name
    if beside.exists():
        return [str(beside)]
    found = shutil.which(name)
    if found:
        return [found]
    return [sys.executable, '-m', f'robot_2r.nodes.{name}']


def _die_with_parent(parent: int):
    """A preexec_fn: the child gets SIGTERM from the kernel when robot-2r-sim dies, however
    it dies (Linux PR_SET_PDEATHSIG), so no node outlives the run. prctl is looked up here,
    in the parent: between fork and exec the child only calls it (no dlopen/dlsym, whose
    locks another thread of the parent may have held at the fork). None off Linux."""
    try:
        import ctypes
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None  # not Linux: the nodes are still stopped by robot-2r-sim itself
    sigterm = int(signal.SIGTERM)

    def preexec() -> None:
        prctl(1, sigterm, 0, 0, 0)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # the parent died before prctl took effect
            os.kill(os.getpid(), sigterm)
    return preexec


def _how(code: int) -> str:
    """A child's return code as words: 'signal 9' or 'exit code 1'."""
    return f'signal {-code}' if code < 0 else f'exit code {code}'


def run_processes(config: cfg.Config, nodes: list[str], *, domain_id: int, quiet: bool = False,
                  stop_event=None, run_file: str | None = None) -> RunResult:
    """One OS process per node, each its console script with --ros-args --params-file.

    Supervision: every node is polled every 20 ms. A node that dies ends the run (in
    free-running mode a dead trajectory_generator or impedance_controller does not: the
    plant's watchdog covers for it); so does a stop signal, or the plant reporting a failure.
    Then :func:`_stop_all` stops the rest in order and a recorder that died unclosed has its
    bag rebuilt (robot_2r.recover)."""
    env = ros_environment(domain_id)
    workdir = Path(tempfile.mkdtemp(prefix='robot_2r-run-'))
    fastdds_profile(env, workdir)
    summary_path = workdir / 'plant_summary.json'
    config = cfg.merge(config)
    config['plant']['summary_path'] = str(summary_path)
    params_file = workdir / 'params.yaml'
    params_file.write_text(cfg.to_params_yaml(config))
    procs: dict[str, subprocess.Popen] = {}
    failure = None
    late_failure = None  # a death the watchdog covered for: reported at the end
    covered: set[str] = set()
    recorder_path = Path(config['bag_recorder']['bag_path']) if 'bag_recorder' in nodes else None
    free_running = config['plant']['real_time_factor'] > 0
    wall0 = time.monotonic()
    recovered = None
    preexec = _die_with_parent(os.getpid())
    try:
        for name in nodes:
            procs[name] = subprocess.Popen(
                executable(name) + ['--ros-args', '--params-file', str(params_file)],
                env=env, stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=preexec)
        _write_run_file(run_file, mode='processes', domain_id=domain_id, bag=recorder_path,
                        nodes={n: p.pid for n, p in procs.items()}, workdir=str(workdir),
                        params_file=str(params_file))
        recording = 'bag_recorder' in nodes and config['bag_recorder']['expected_steps'] > 0
        next_report = wall0 + 2.0
        plant_done_at = None
        while failure is None:
            if stop_event is not None and stop_event.is_set():
                failure = _stop_reason(stop_event)
                break
            for name, proc in procs.items():
                code = proc.poll()
                if code is None or name in covered or (name == 'bag_recorder' and recording and code == 0):
                    continue
                if free_running and name in WATCHDOG_COVERS:
                    covered.add(name)
                    late_failure = late_failure or f'node {name} died ({_how(code)})'
                    print(f'robot-2r-sim: node {name} died ({_how(code)}); the plant\'s watchdog '
                          'holds the arm for the rest of the run', file=sys.stderr, flush=True)
                    continue
                failure = f'node {name} died ({_how(code)})'
                break
            if failure is not None:
                break
            now = time.monotonic()
            if plant_done_at is None and summary_path.is_file():
                plant_done_at = now
                if _read_json(summary_path).get('failure'):
                    break  # a stall, say: nothing more will come
            if plant_done_at is not None:
                if not recording or procs['bag_recorder'].poll() == 0:
                    break
                if now - plant_done_at > RECORDER_GRACE:
                    failure = (f'bag_recorder still missing messages {RECORDER_GRACE:g} s '
                               'after the last step')
                    break
            if now >= next_report and not quiet:
                _progress_from_file(summary_path, config['plant']['duration'], now - wall0)
                next_report = now + PROGRESS_PERIOD
            time.sleep(0.02)
    finally:
        killed = _stop_all(procs)
        if recorder_path is not None and 'bag_recorder' in procs:
            recovered = _recover_if_unclosed(recorder_path, config, procs['bag_recorder'].returncode)
        plant = _read_json(summary_path)
        shutil.rmtree(workdir, ignore_errors=True)
    if killed and failure is None:
        failure = f'node {killed[0]} did not stop within {STOP_GRACE:g} s of SIGINT and was killed'
    failure = plant.get('failure') or failure or late_failure
    if recovered and failure:
        failure = f'{failure}; {recovered}'
    return RunResult(steps=plant.get('steps', 0), sim_time=plant.get('sim_time', 0.0),
                     wall_time=plant.get('wall_time', time.monotonic() - wall0), bag=recorder_path,
                     domain_id=domain_id, failure=failure, plant=plant, recovered=recovered,
                     signal=stop_event.signum if isinstance(stop_event, StopRequest) and stop_event.is_set() else None)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _progress_from_file(summary_path: Path, duration: float, wall: float) -> None:
    """Show the plant's own progress file (it lives in another process)."""
    try:
        progress = json.loads(Path(str(summary_path) + '.progress').read_text())
    except (OSError, ValueError):
        print(f'  starting ({wall:.0f} s wall)', file=sys.stderr, flush=True)
        return
    _progress(False, progress['sim_time'], duration, progress['wall_time'])


def _stop_all(procs: dict[str, subprocess.Popen], grace: float = STOP_GRACE) -> list[str]:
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
                             reason=f'bag_recorder died ({_how(code if code is not None else 0)})')
    except (Robot2RError, OSError) as err:
        return f'its bag could not be recovered: {err}'
    return (f'bag recovered from its complete chunks: {result.messages} messages, the last '
            f'<= 1 MiB the recorder still held is lost')


def _write_run_file(path: str | None, **info) -> None:
    """Write the run file atomically (see the module docstring); nothing without a path."""
    if not path:
        return
    info = {'pid': os.getpid(), 'state': 'running', **info}
    info = {k: (str(v) if isinstance(v, Path) else v) for k, v in info.items()}
    tmp = f'{path}.tmp{os.getpid()}'
    with open(tmp, 'w') as f:
        json.dump(info, f)
    os.replace(tmp, path)


def _finish_run_file(path: str | None, code: int) -> None:
    if not path or not os.path.isfile(path):
        return
    info = _read_json(Path(path))
    info.update(state='done', exit_code=code)
    _write_run_file(path, **{k: v for k, v in info.items() if k != 'pid'})


# --- summary ----------------------------------------------------------------------------------
def tracking_rms(bag: Path) -> float | None:
    """RMS of |p~ - p| over the run, p recomputed from the recorded joint states."""
    from robot_2r.analysis.quick import rms_tracking_error
    return rms_tracking_error(bag)


def _line(text: str) -> None:
    """One line on stderr, whatever the message holds."""
    print('robot-2r-sim: ' + ' '.join(str(text).splitlines()), file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    stop_event = StopRequest()

    def on_signal(signum, _frame):
        stop_event.request(signum)  # acted on by the runner's loop, never here

    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    try:
        return _main(argv, stop_event)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def _main(argv: list[str] | None, stop_event: StopRequest) -> int:
    try:
        args = parse_args(argv)
        config = resolve(args)
        nodes, config = plan(config, bag=args.bag, record=not args.no_bag, scenario=args.scenario,
                             without=args.without)
        if not args.no_bag:
            bag = Path(config['bag_recorder']['bag_path'])
            if bag.exists():
                raise Robot2RError(f'--bag: {bag} exists already')
            try:
                bag.parent.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise Robot2RError(f'--bag: cannot create the folder {str(bag.parent)!r}: {err.strerror}') from err
        lock = DomainLock()
    except Robot2RError as err:
        _line(f'error: {err}')
        return 2
    try:
        if stop_event.is_set():  # a signal while the configuration was being read
            _line(f'{_stop_reason(stop_event)} before the run started')
            return 128 + stop_event.signum
        runner = run_in_process if args.mode == 'in-process' else run_processes
        if not args.quiet:
            without = f', without {", ".join(args.without)}' if args.without else ''
            print(f'robot-2r-sim: {Path(args.scenario).stem}, {config["plant"]["duration"]:g} s, '
                  f'{args.mode}{without}, ROS_DOMAIN_ID={lock.domain_id}', file=sys.stderr, flush=True)
        try:
            result = runner(config, nodes, domain_id=lock.domain_id, quiet=args.quiet,
                            stop_event=stop_event, run_file=args.run_file)
        except Robot2RError as err:
            _line(f'run failed: {err}')
            _finish_run_file(args.run_file, 1)
            return 1
    finally:
        lock.release()
    code = report(result, config, as_json=args.json)
    _finish_run_file(args.run_file, code)
    return code


def _bag_counts(bag: Path) -> dict[str, int]:
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def report(result: RunResult, config: cfg.Config, *, as_json: bool) -> int:
    """Print the summary (stdout) and, when the run failed, one line saying why (stderr).
    Returns the exit code."""
    expected = config['bag_recorder'].get('expected_steps', 0) if result.bag else 0
    failure = result.failure
    rms = None
    if result.bag is not None and (result.bag / 'metadata.yaml').is_file():
        try:
            rms = tracking_rms(result.bag)
            if not result.plant:  # the plant died before it could say how far it got
                result.steps = max(_bag_counts(result.bag).get(topics.CLOCK, 0) - 1, 0)
                result.sim_time = result.steps * config[cfg.SHARED]['dt']
        except Exception as err:  # noqa: BLE001 - any reader error means the same to the user
            failure = failure or f'bag unreadable: {" ".join(str(err).splitlines())}'
    elif result.bag is not None:
        failure = failure or f'bag {result.bag} was not closed'
    if failure is None and expected and result.steps != expected:
        failure = f'ran {result.steps} steps, expected {expected}'
    summary = {
        'steps': result.steps, 'sim_time': result.sim_time, 'wall_time': result.wall_time,
        'real_time_factor': result.real_time_factor, 'bag': str(result.bag) if result.bag else None,
        'rms_tracking_error': rms, 'domain_id': result.domain_id,
        'rejected': result.plant.get('rejected', {}), 'saturated_steps': result.plant.get('saturated_steps', 0),
        'watchdog_steps': result.plant.get('watchdog_steps', 0), 'failure': failure,
        'signal': signal.Signals(result.signal).name if result.signal else None,
        'bag_recovered': result.recovered,
        'q': result.plant.get('q'), 'qd': result.plant.get('qd'),
    }
    if as_json:
        print(json.dumps(summary), flush=True)
    else:
        print(f'steps             {result.steps}')
        print(f'simulated time    {result.sim_time:.3f} s in {result.wall_time:.2f} s wall')
        print(f'real-time factor  {result.real_time_factor:.2f}')
        print(f'bag               {result.bag if result.bag else "(none)"}')
        if rms is not None:
            print(f'RMS tracking err  {rms * 1000:.3f} mm')
        if summary['rejected']:
            print(f'rejected messages {summary["rejected"]}')
        if summary['saturated_steps']:
            print(f'saturated steps   {summary["saturated_steps"]}')
        if summary['watchdog_steps']:
            print(f'watchdog steps    {summary["watchdog_steps"]}')
        sys.stdout.flush()
    if result.signal:
        closed = result.bag is not None and (result.bag / 'metadata.yaml').is_file()
        _line(f'{failure} at t = {result.sim_time:.3f} s' + (f'; bag {result.bag} closed' if closed else ''))
        return 128 + result.signal
    if failure:
        _line(f'run failed: {failure}')
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
