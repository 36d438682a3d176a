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
configuration or arguments, reported in one line before any node starts.
"""
from __future__ import annotations

import argparse
import fcntl
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.errors import Robot2RError

NODE_ORDER = ('bag_recorder', 'trajectory_generator', 'impedance_controller', 'contact_emulator', 'plant')
DOMAIN_RANGE = range(100, 0, -1)
_LOCK_DIR = Path(tempfile.gettempdir())
RECORDER_GRACE = 10.0  # s of wall time the recorder may take to catch up after the last step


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

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else float('nan')


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='robot-2r-sim', description=__doc__.split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='free', help='scenario name in config/ or a YAML file (default: free)')
    parser.add_argument('--duration', type=float, help='simulated seconds (default: the config, 10 s)')
    parser.add_argument('--bag', help='bag folder to write (default: bags/<scenario>-<time>)')
    parser.add_argument('--no-bag', action='store_true', help='run without recording')
    parser.add_argument('--mode', choices=('in-process', 'processes'), default='in-process')
    parser.add_argument('--real-time', type=float, metavar='FACTOR', default=None,
                        help='free-running, paced by the wall clock at FACTOR x real time')
    parser.add_argument('--params-file', action='append', default=[], metavar='FILE',
                        help='ROS 2 parameter file with overrides (repeatable)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    return parser.parse_args(argv)


def resolve(args: argparse.Namespace) -> cfg.Config:
    overrides: cfg.Config = {'plant': {}}
    if args.duration is not None:
        overrides['plant']['duration'] = args.duration
    if args.real_time is not None:
        if not args.real_time > 0:
            raise Robot2RError(f'--real-time: must be positive, got {args.real_time!r}')
        overrides['plant']['real_time_factor'] = args.real_time
    config = cfg.load(scenario=args.scenario, params_files=args.params_file, overrides=overrides)
    if config['plant']['duration'] <= 0:
        raise Robot2RError('plant.duration: robot-2r-sim needs a positive duration')
    return config


def plan(config: cfg.Config, *, bag: str | None, record: bool, scenario: str) -> tuple[list[str], cfg.Config]:
    """Which nodes run, and the parameters that wire them together for this run."""
    use_contact = config['plant']['use_contact']
    nodes = [n for n in NODE_ORDER if (n != 'contact_emulator' or use_contact)
             and (n != 'bag_recorder' or record)]
    config = cfg.merge(config)
    config['plant']['expect_nodes'] = [n for n in nodes if n != 'plant']
    if record:
        recorded = list(topics.STEP_TOPICS_CORE)
        if config['impedance_controller']['publish_diagnostics']:
            recorded += topics.STEP_TOPICS_DIAGNOSTICS
        if use_contact:
            recorded += topics.STEP_TOPICS_CONTACT + topics.LATCHED_TOPICS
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


class DomainLock:
    """Holds a ROS domain for the run: the user's ROS_DOMAIN_ID, or the first free one."""

    def __init__(self, *, use_env: bool = True):
        self._file = None
        env = os.environ.get('ROS_DOMAIN_ID') if use_env else None
        if env:
            self.domain_id = int(env)
            return
        for domain in DOMAIN_RANGE:
            f = open(_LOCK_DIR / f'robot_2r-domain-{domain}.lock', 'w')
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
        if self._file is not None:
            self._file.close()
            self._file = None


def ros_environment(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    return env


def _progress(quiet: bool, sim_t: float, duration: float, wall: float) -> None:
    if not quiet:
        rtf = sim_t / wall if wall > 0 else 0.0
        print(f'  t = {sim_t:7.2f} / {duration:g} s   real-time factor {rtf:5.2f}', file=sys.stderr, flush=True)


# --- in-process ---------------------------------------------------------------------------
def run_in_process(config: cfg.Config, nodes: list[str], *, domain_id: int, quiet: bool = False,
                   stop_event=None) -> RunResult:
    """All nodes in one process and one executor (the events executor where available)."""
    import rclpy
    from rclpy.parameter import Parameter

    from robot_2r.nodes import NODE_CLASSES
    from robot_2r.nodes._common import make_executor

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
        next_report = wall0 + 2.0
        while context.ok():
            executor.spin_once(timeout_sec=0.05)
            if plant.failure or (stop_event is not None and stop_event.is_set()):
                break
            if plant.finished and (recorder is None or recorder.finished or recorder.expected == 0):
                break
            now = time.monotonic()
            if now >= next_report:
                _progress(quiet, plant.k * plant.settings.dt, duration, now - wall0)
                next_report = now + 2.0
        if recorder is not None and recorder.expected == 0:
            _drain(executor, recorder)
        summary = plant.summary()
        failure = plant.failure
        if stop_event is not None and stop_event.is_set() and not plant.finished:
            failure = failure or 'stopped by a signal'
        if recorder is not None:
            recorder.close()
            if recorder.failure:
                failure = failure or recorder.failure
        return RunResult(steps=summary['steps'], sim_time=summary['sim_time'],
                         wall_time=summary['wall_time'], bag=recorder.path if recorder else None,
                         domain_id=domain_id, failure=failure, plant=summary,
                         counts=dict(recorder.counts) if recorder else {})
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
    import shutil
    found = shutil.which(name)
    if found:
        return [found]
    return [sys.executable, '-m', f'robot_2r.nodes.{name}']


def run_processes(config: cfg.Config, nodes: list[str], *, domain_id: int, quiet: bool = False,
                  stop_event=None) -> RunResult:
    """One OS process per node, each its console script with --ros-args --params-file."""
    env = ros_environment(domain_id)
    workdir = Path(tempfile.mkdtemp(prefix='robot_2r-run-'))
    summary_path = workdir / 'plant_summary.json'
    config = cfg.merge(config)
    config['plant']['summary_path'] = str(summary_path)
    params_file = workdir / 'params.yaml'
    params_file.write_text(cfg.to_params_yaml(config))
    procs: dict[str, subprocess.Popen] = {}
    failure = None
    recorder_path = Path(config['bag_recorder']['bag_path']) if 'bag_recorder' in nodes else None
    duration = config['plant']['duration']
    wall0 = time.monotonic()
    try:
        for name in nodes:
            procs[name] = subprocess.Popen(
                executable(name) + ['--ros-args', '--params-file', str(params_file)],
                env=env, stdin=subprocess.DEVNULL, start_new_session=True)
        recording = 'bag_recorder' in nodes and config['bag_recorder']['expected_steps'] > 0
        next_report = wall0 + 2.0
        plant_done_at = None
        while True:
            if stop_event is not None and stop_event.is_set():
                failure = 'stopped by a signal'
                break
            died = [(n, p.returncode) for n, p in procs.items() if p.poll() is not None
                    and not (n == 'bag_recorder' and recording and p.returncode == 0)]
            if died:
                name, code = died[0]
                how = f'signal {-code}' if code < 0 else f'exit code {code}'
                failure = f'node {name} died ({how})'
                break
            now = time.monotonic()
            if plant_done_at is None and summary_path.is_file():
                plant_done_at = now
            if plant_done_at is not None:
                if not recording or procs['bag_recorder'].poll() == 0:
                    break
                if now - plant_done_at > RECORDER_GRACE:
                    failure = (f'bag_recorder still missing messages {RECORDER_GRACE:g} s '
                               'after the last step')
                    break
            if now >= next_report and not quiet:
                print(f'  running ({now - wall0:.0f} s wall)', file=sys.stderr, flush=True)
                next_report = now + 5.0
            time.sleep(0.02)
    finally:
        _stop_all(procs)
    plant = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    failure = plant.get('failure') or failure
    return RunResult(steps=plant.get('steps', 0), sim_time=plant.get('sim_time', 0.0),
                     wall_time=plant.get('wall_time', time.monotonic() - wall0), bag=recorder_path,
                     domain_id=domain_id, failure=failure, plant=plant)


def _stop_all(procs: dict[str, subprocess.Popen], grace: float = 5.0) -> None:
    """SIGINT every node still running (the recorder last), then SIGKILL after ``grace``."""
    order = [n for n in procs if n != 'bag_recorder'] + [n for n in procs if n == 'bag_recorder']
    for name in order:
        proc = procs[name]
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


# --- summary ----------------------------------------------------------------------------------
def tracking_rms(bag: Path) -> float | None:
    """RMS of |p~ - p| over the run, p recomputed from the recorded joint states."""
    from robot_2r.analysis.quick import rms_tracking_error
    return rms_tracking_error(bag)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
        config = resolve(args)
        nodes, config = plan(config, bag=args.bag, record=not args.no_bag, scenario=args.scenario)
        if not args.no_bag and Path(config['bag_recorder']['bag_path']).exists():
            raise Robot2RError(f'--bag: {config["bag_recorder"]["bag_path"]} exists already')
        lock = DomainLock()
    except Robot2RError as err:
        print(f'robot-2r-sim: error: {err}', file=sys.stderr)
        return 2
    import threading
    stop_event = threading.Event()

    def on_signal(signum, _frame):
        stop_event.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        runner = run_in_process if args.mode == 'in-process' else run_processes
        if not args.quiet:
            print(f'robot-2r-sim: {Path(args.scenario).stem}, {config["plant"]["duration"]:g} s, '
                  f'{args.mode}, ROS_DOMAIN_ID={lock.domain_id}', file=sys.stderr, flush=True)
        result = runner(config, nodes, domain_id=lock.domain_id, quiet=args.quiet, stop_event=stop_event)
    except Robot2RError as err:
        print(f'robot-2r-sim: error: {err}', file=sys.stderr)
        return 1
    finally:
        lock.release()
        for s, handler in old.items():
            signal.signal(s, handler)
    return report(result, config, as_json=args.json)


def report(result: RunResult, config: cfg.Config, *, as_json: bool) -> int:
    expected = config['bag_recorder'].get('expected_steps', 0) if result.bag else 0
    failure = result.failure
    rms = None
    if result.bag is not None and (result.bag / 'metadata.yaml').is_file():
        try:
            rms = tracking_rms(result.bag)
        except Robot2RError as err:
            failure = failure or f'bag unreadable: {err}'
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
    }
    if as_json:
        print(json.dumps(summary))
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
    if failure:
        print(f'robot-2r-sim: run failed: {failure}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
