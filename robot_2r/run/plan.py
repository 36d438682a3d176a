"""Planning a run: its configuration resolved and checked, which nodes run, and the
parameters that wire them together (expected readers, the recorder's topics and bag).

Nothing here starts a node: a bad configuration stops the run here, naming the field.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import step_ns

__all__ = ['DIAGNOSTIC_NODES', 'NODE_ORDER', 'OPTIONAL_NODES', 'WATCHDOG_COVERS', 'awaited_topics', 'plan',
           'prepare_bag', 'recorded_topics', 'resolve', 'step_count']

# Start order: the recorder first (it must hear everything), the plant last.
NODE_ORDER = ('bag_recorder', 'trajectory_generator', 'impedance_controller', 'contact_emulator', 'arm_display',
              'plant')
# The nodes a run may leave out so that the user's own take their role.
OPTIONAL_NODES = ('trajectory_generator', 'impedance_controller', 'contact_emulator')
# In free-running mode the plant's watchdog covers for these nodes going silent.
WATCHDOG_COVERS = ('trajectory_generator', 'impedance_controller')
# Each of these nodes has a publish_diagnostics parameter for its per-step extras.
DIAGNOSTIC_NODES = ('plant', 'impedance_controller', 'contact_emulator')


def _positive(field: str, value: float | None, what: str) -> None:
    if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise Robot2RError(f'{field}: must be a positive {what}, got {value!r}')


def resolve(scenario_or_config: str | cfg.Config = 'free', *, duration: float | None = None,
            real_time: float | None = None, diagnostics: bool = True,
            params_files: tuple[str, ...] | list[str] = (),
            without: tuple[str, ...] | list[str] = (), wait_for_readers: bool = False) -> cfg.Config:
    """The run's validated configuration: a scenario (name in config/ or YAML file) with
    ``params_files`` on top, or a configuration from :func:`robot_2r.config.load`; then
    ``duration`` (s), ``real_time`` (free-running factor), ``diagnostics`` and
    ``wait_for_readers`` (true sets ``/**: wait_for_readers``; lockstep only)."""
    if duration is not None and not (isinstance(duration, (int, float)) and math.isfinite(duration)
                                     and duration >= 0):
        raise Robot2RError(f'--duration: must be a number of seconds >= 0 (0: until stopped), got {duration!r}')
    _positive('--real-time', real_time, 'factor')
    overrides: cfg.Config = {'plant': {}}
    if duration is not None:
        overrides['plant']['duration'] = duration
    if real_time is not None:
        overrides['plant']['real_time_factor'] = real_time
    if wait_for_readers:
        overrides[cfg.SHARED] = {'wait_for_readers': True}
    if not diagnostics:
        for node in DIAGNOSTIC_NODES:
            overrides.setdefault(node, {})['publish_diagnostics'] = False
    if isinstance(scenario_or_config, dict):
        layers = [cfg.read_params_file(Path(p), '--params-file') for p in params_files]
        config = cfg.validate(cfg.merge(scenario_or_config, *layers, overrides))
    else:
        config = cfg.load(scenario=scenario_or_config, params_files=params_files, overrides=overrides)
    if config[cfg.SHARED]['wait_for_readers'] and config['plant']['real_time_factor'] > 0:
        raise Robot2RError('--wait-for-readers: paces a lockstep run; free-running (--real-time) '
                           'follows the wall clock')
    unknown = [n for n in without if n not in OPTIONAL_NODES]
    if unknown:
        raise Robot2RError(f'--without: {unknown[0]!r} is not one of {", ".join(OPTIONAL_NODES)}')
    return config


def step_count(config: cfg.Config) -> int:
    """Lockstep steps in the run: duration / dt, in whole nanoseconds."""
    return round(config['plant']['duration'] * 1e9) // step_ns(config[cfg.SHARED]['dt'])


def plan(config: cfg.Config, *, bag: str | None, record: bool, scenario: str,
         without: tuple[str, ...] | list[str] = (), display: bool = False) -> tuple[list[str], cfg.Config]:
    """Which nodes run (in start order), and the parameters that wire them together;
    ``display`` adds the arm display (its deliveries every step cost the loop ~10 %)."""
    use_contact = config['plant']['use_contact']
    nodes = [n for n in NODE_ORDER if (n != 'contact_emulator' or use_contact)
             and (n != 'bag_recorder' or record) and (n != 'arm_display' or display) and n not in without]
    config = cfg.merge(config)
    # The suite's nodes, and any of the user's own that plant.expect_nodes names (each must
    # publish a readiness report on /robot_2r/ready, see nodes/common.py).
    if 'arm_display' in nodes:
        config['arm_display']['show_contact_force'] = bool(use_contact)
    suite = [n for n in nodes if n != 'plant']
    config['plant']['expect_nodes'] = suite + [n for n in config['plant']['expect_nodes'] if n not in suite]
    if record:
        _plan_recorder(config, nodes, bag=bag, scenario=scenario)
    return nodes, config


def awaited_topics(without) -> list[str]:
    """The contract topics the nodes left out (``without``) publish: what a run waits for
    from the user's own nodes."""
    return [t for n in OPTIONAL_NODES if n in without for t in topics.PUBLISHES[n] if t in topics.CONTRACT]


def _plan_recorder(config: cfg.Config, nodes: list[str], *, bag: str | None, scenario: str) -> None:
    """The recorder's topics: ``bag_recorder.topics`` when the configuration gives a list
    (a node of the user's diagnostics, a topic left out), else :func:`recorded_topics`."""
    rec = config['bag_recorder']
    rec['topics'] = list(rec['topics']) or recorded_topics(config, nodes)
    free_running = config['plant']['real_time_factor'] > 0
    rec['expected_steps'] = 0 if free_running else step_count(config)
    stem = Path(scenario).stem
    rec['bag_path'] = str(bag or rec['bag_path'] or f'bags/{stem}-{time.strftime("%Y%m%d-%H%M%S")}')
    run_config = {n: v for n, v in config.items() if n != 'bag_recorder'}
    # The nodes that ran: robot-2r-analyze tells the suite's contact object from a user's.
    rec['run_config'] = json.dumps({'scenario': stem, 'nodes': nodes, **run_config}, sort_keys=True)


def recorded_topics(config: cfg.Config, nodes: list[str]) -> list[str]:
    """The topics a run records unless told: the contract's, and the extras of the suite's
    nodes that run (a node of the user's taking a role publishes the contract topics only)."""
    use_contact = config['plant']['use_contact']
    recorded = list(topics.STEP_TOPICS_CORE)
    if 'impedance_controller' in nodes and config['impedance_controller']['publish_diagnostics']:
        recorded += topics.STEP_TOPICS_DIAGNOSTICS
    if use_contact:
        recorded.append(topics.CONTACT_WRENCH)
        if 'contact_emulator' in nodes and config['contact_emulator']['publish_diagnostics']:
            recorded.append(topics.CONTACT_STATE)
        if config['plant']['publish_diagnostics']:
            recorded.append(topics.EXTERNAL_EFFORT)
        if 'contact_emulator' in nodes:
            recorded.append(topics.CONTACT_MARKERS)
    if 'arm_display' in nodes:  # the arm's frames, and the latched ellipse they go with
        recorded.append(topics.ARM_MARKERS)
        if 'trajectory_generator' in nodes:
            recorded.append(topics.TARGET_MARKERS)
    recorded.append(topics.PARAMETER_CHANGES)   # live changes, when there are any
    return recorded


def prepare_bag(path: str | Path) -> Path:
    """Check that the bag folder is new and can be written, and create its parent; raise
    naming --bag if not."""
    from robot_2r.arguments import writable_folder
    bag = writable_folder('--bag', path, new=True)
    bag.parent.mkdir(parents=True, exist_ok=True)   # tried just now
    return bag
