"""Running the suite: :func:`simulate` plans a run, takes a ROS domain, runs the nodes
(in one process or one process each), releases the domain and returns a
:class:`RunResult`: exactly what ``robot-2r-sim`` does, in one call.

    >>> import robot_2r
    >>> result = robot_2r.simulate('free', duration=0.05, record=False)  # doctest: +SKIP
    >>> result.steps, result.ok                                          # doctest: +SKIP
    (50, True)
"""
from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.arguments import writable_file
from robot_2r.domain import DomainLock, RunLock, check_no_run
from robot_2r.environment import SUPPORTED, check_ros, ros_distro
from robot_2r.errors import Robot2RError
from robot_2r.fastdds import use_suite_profile
from robot_2r.run.plan import awaited_topics, plan, prepare_bag, resolve
from robot_2r.run.result import RunResult, StopRequest, stop_reason

__all__ = ['MODES', 'RunResult', 'StopRequest', 'simulate']

MODES = ('in-process', 'processes')


def simulate(scenario_or_config: str | cfg.Config = 'free', *, mode: str = 'in-process',
             duration: float | None = None, bag: str | Path | None = None, record: bool = True,
             extra_nodes: Sequence[Callable] = (), domain_id: int | None = None, quiet: bool = True,
             real_time: float | None = None, diagnostics: bool = True,
             params_files: Sequence[str] = (), without: Sequence[str] = (),
             display: bool = False, node_classes: Mapping[str, Callable] | None = None,
             executables: Mapping[str, Sequence[str]] | None = None,
             stop_event: StopRequest | None = None, run_file: str | None = None,
             parameter_schedule: Mapping[float, Mapping[str, Mapping]] | None = None,
             view=False, wait_for_readers: bool = False) -> RunResult:
    """Run the node suite once and return what happened.

    Args:
        scenario_or_config: a scenario name in ``config/`` (``'free'``, ``'contact_wall'``...),
            a scenario YAML file, or a configuration from :func:`robot_2r.config.load`.
        mode: ``'in-process'`` (one executor) or ``'processes'`` (one process per node).
        duration: simulated seconds (default: the configuration's ``plant.duration``).
        bag: the bag folder to write (default ``bags/<scenario>-<time>``); must not exist.
        record: False runs without the recorder (no bag).
        extra_nodes: the user's own nodes, in-process: callables taking ``context=`` (a
            ``rclpy.node.Node`` subclass, say), built on the run's Context and spun in the
            run's executor.
        domain_id: the ROS domain; default ``ROS_DOMAIN_ID``, else the first free one.
        quiet: False prints a header and progress lines on stderr.
        real_time: free-running at this real-time factor instead of lockstep.
        diagnostics: False leaves out the per-step diagnostic topics (``--no-diagnostics``).
        params_files: ROS 2 parameter files layered on the scenario.
        display: also run the arm display (``/robot_2r/arm_markers`` for RViz and Foxglove).
        without: suite nodes not to start (``trajectory_generator``, ``impedance_controller``,
            ``contact_emulator``), so that the user's own take their role.
        node_classes: in-process, a node's class replaced (``{'plant': MyPlant}``).
        executables: in processes, a node's command replaced (argv before ``--ros-args``).
        stop_event: set it (from a signal handler, say) to stop the run between steps.
        run_file: write the run's pids and domain to this JSON file.
        parameter_schedule: in-process, scripted live changes ``{t_s: {node: {name: value}}}``,
            each applied from the step whose t_k == t_s (a time off the step grid or outside
            the run, a read-only parameter or a bad value is refused before the run).
        view: True (or a :class:`robot_2r.view.ViewSettings`): serve the run's page in the
            browser (robot_2r.view.live, in processes robot_2r.view.remote; address on
            stderr unless quiet), a lockstep run paced at 1x real time by default; with
            ``linger`` (the default) the page stays up after the last step until
            ``stop_event`` is set or Ctrl-C.
        wait_for_readers: lockstep paced to the slowest reader: every 500 steps the run's
            writers wait until every matched reader, outside the run too, has acknowledged
            all they wrote, so a slow reliable reader loses nothing (a stopped one fails the
            run after ``stall_timeout``); ``robot-2r-sim --wait-for-readers``.

    Returns:
        The run's :class:`RunResult`; ``result.failure`` says why, when it failed.

    Raises:
        Robot2RError: a bad configuration or argument, before any node starts (the message
            names the field).
    """
    check_ros()  # before any Context: rcl exits the process on a middleware it lacks
    if mode not in MODES:
        raise Robot2RError(f'--mode: must be one of {", ".join(MODES)}, got {mode!r}')
    if mode == 'in-process':
        # Fast DDS reads its profile at this process's first participant, which may be
        # check_no_run's: the run's nodes get it only if it is in os.environ by then.
        use_suite_profile()
    if extra_nodes and mode != 'in-process':
        raise Robot2RError("extra_nodes: runs in the run's own executor, so needs mode='in-process'")
    config = resolve(scenario_or_config, duration=duration, real_time=real_time,
                     diagnostics=diagnostics, params_files=params_files, without=without,
                     wait_for_readers=wait_for_readers)
    scenario = scenario_or_config if isinstance(scenario_or_config, str) else 'run'
    nodes, config = plan(config, bag=None if bag is None else str(bag), record=record,
                         scenario=scenario, without=without, display=display)
    schedule = None
    if parameter_schedule:
        if mode != 'in-process':
            raise Robot2RError("parameter_schedule: needs mode='in-process' (in processes, use each "
                               "node's set_parameters service)")
        from robot_2r.run.schedule import check_schedule
        schedule = check_schedule(config, nodes, parameter_schedule)
    if run_file:
        writable_file('--run-file', run_file)
    settings = _view_settings(view)
    if record:
        prepare_bag(config['bag_recorder']['bag_path'])
    lock = DomainLock() if domain_id is None else None
    domain = lock.domain_id if lock is not None else _checked_domain(domain_id)
    run_lock = live = None
    try:
        # One run a domain: another run of this machine holds its run lock; on a domain
        # the user chose, the graph also shows a run started elsewhere (docs/design.md 7).
        run_lock = RunLock(domain)
        if lock is None or lock.chosen:
            check_no_run(domain)
        if stop_event is not None and stop_event.is_set():
            return RunResult(steps=0, sim_time=0.0, wall_time=0.0, bag=None, domain_id=domain,
                             failure=f'{stop_reason(stop_event)} before the run started',
                             signal=stop_event.signum)
        if not quiet:
            left_out = f', without {", ".join(without)}' if without else ''
            length = f'{config["plant"]["duration"]:g} s' if config['plant']['duration'] > 0 else 'until stopped'
            distro = ros_distro()
            support = f' ({SUPPORTED[distro]})' if distro in SUPPORTED else ''
            print(f'robot-2r-sim: {Path(scenario).stem}, {length}, '
                  f'{mode}{left_out}, ROS 2 {distro or "(distribution unknown)"}{support}, ROS_DOMAIN_ID={domain}',
                  file=sys.stderr, flush=True)
            awaited = [t for t in awaited_topics(without)
                       if t != topics.CONTACT_WRENCH or config['plant']['use_contact']]
            if awaited and not extra_nodes:
                print(f'robot-2r-sim: waiting for a publisher on {", ".join(awaited)}: start your '
                      f'{" and ".join(without)} on ROS_DOMAIN_ID={domain}', file=sys.stderr, flush=True)
        extra = {'schedule': schedule} if schedule else {}
        if settings is not None:
            live = _make_view(settings, config, nodes, mode, domain=domain, quiet=quiet,
                              title=f'robot_2r: {Path(scenario).stem}')
            extra.update({'view': live} if mode == 'in-process' else {'plant_env': live.plant_environment()})
        if mode == 'processes':  # the nodes inherit the locks: the domain is taken until they have gone
            extra['locks'] = [held for held in (lock, run_lock) if held is not None]
        result = _run(config, nodes, mode, domain=domain, quiet=quiet, stop_event=stop_event,
                      run_file=run_file, node_classes=node_classes, executables=executables,
                      extra_nodes=extra_nodes, **extra)
        if settings is not None and mode == 'processes':
            live.finish()
        if settings is not None and settings.linger:
            _linger(stop_event)
    finally:
        if live is not None:
            live.close()
        if run_lock is not None:
            run_lock.release()
        if lock is not None:
            lock.release()
    return _summarise(result, config)


def _view_settings(view):
    """The view's settings (None: no view), checked, its port tried, before any node."""
    if view is False or view is None:
        return None
    from robot_2r.view.live import ViewSettings
    settings = ViewSettings() if view is True else view
    if not isinstance(settings, ViewSettings):
        raise Robot2RError(f'view: True, False or a robot_2r.view.ViewSettings, got {view!r}')
    settings.check()
    return settings


def _make_view(settings, config, nodes, mode: str, *, domain: int, quiet: bool, title: str):
    """The run's page: fed by the plant's pacer in-process (robot_2r.view.live), drawn from
    the domain and pacing the plant's process over a channel of its own in processes
    (robot_2r.view.remote)."""
    if mode == 'in-process':
        from robot_2r.view.live import LiveView
        return LiveView(settings, config, nodes, domain_id=domain, quiet=quiet, title=title)
    from robot_2r.view.remote import RemoteView
    return RemoteView(settings, config, nodes, domain_id=domain, quiet=quiet, title=title)


def _linger(stop_event) -> None:
    """Keep the page up until ``stop_event`` is set (Ctrl-C, for robot-2r-sim)."""
    import threading
    event = stop_event if stop_event is not None else threading.Event()
    try:
        while not event.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass


def _checked_domain(domain_id) -> int:
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise Robot2RError(f'domain_id: must be a whole number 0..232, got {domain_id!r}')
    return domain_id


def _run(config, nodes, mode, *, domain, extra_nodes, node_classes, executables, **kwargs) -> RunResult:
    try:
        if mode == 'in-process':
            from robot_2r.run.in_process import run_in_process
            return run_in_process(config, nodes, domain_id=domain, node_classes=node_classes,
                                  extra_nodes=extra_nodes, **kwargs)
        from robot_2r.run.processes import run_processes
        return run_processes(config, nodes, domain_id=domain, executables=executables, **kwargs)
    except Robot2RError as err:  # a node refused to start, say
        bag = Path(config['bag_recorder']['bag_path']) if 'bag_recorder' in nodes else None
        return RunResult(steps=0, sim_time=0.0, wall_time=0.0, bag=bag, domain_id=domain,
                         failure=str(err), plant={'failure': str(err)})


def _summarise(result: RunResult, config: cfg.Config) -> RunResult:
    """The figures read back from the bag (RMS tracking error), and a short or unclosed
    bag turned into a failure."""
    if result.signal is not None and result.steps == 0 and result.bag is None:
        return result
    expected = config['bag_recorder'].get('expected_steps', 0) if result.bag else 0
    if result.bag is not None and (result.bag / 'metadata.yaml').is_file():
        try:
            from robot_2r.analysis.quick import rms_tracking_error
            result.rms_tracking_error = rms_tracking_error(result.bag)
            if not result.plant:  # the plant died before it could say how far it got
                result.steps = max(_bag_counts(result.bag).get(topics.CLOCK, 0) - 1, 0)
                result.sim_time = result.steps * config[cfg.SHARED]['dt']
        except Exception as err:  # noqa: BLE001 - any reader error means the same to the user
            result.failure = result.failure or f'bag unreadable: {" ".join(str(err).splitlines())}'
    elif result.bag is not None:
        result.failure = result.failure or f'bag {result.bag} was not closed'
    if result.failure is None and expected and result.steps != expected:
        result.failure = f'ran {result.steps} steps, expected {expected}'
    if result.failure is None and expected and result.rms_tracking_error is not None:
        result.failure = _short_topic(result.bag, config, expected)
    return result


def _short_topic(bag: Path, config: cfg.Config, expected: int) -> str | None:
    """A per-step topic of the run that the bag holds fewer than ``expected`` messages of
    (a recorder that matched a writer late), as a failure line; None if every one is whole.
    More is no failure: the recorder keeps what was on the wire, a stray's messages too."""
    counts = _bag_counts(bag)
    for entry in config['bag_recorder']['topics']:
        topic = topics.recorded_topic(entry)[0]
        if topic in topics.STEP_TOPICS and counts.get(topic, 0) < expected:
            return f'the bag holds {counts.get(topic, 0)} of {expected} messages on {topic}'
    return None


def _bag_counts(bag: Path) -> dict[str, int]:
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}
