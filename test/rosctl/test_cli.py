"""robot-2r-ros (robot_2r/rosctl/cli.py) against a live run: the installed command, as a
real process, on the ROS_DOMAIN_ID a real robot-2r-sim run (its own process, free-running
at 1x with the arm display, recording) wrote in its --run-file, as a user would find it.

Each verb's output is read as ros2's shape and checked against the run: the suite's
nodes, the contract's topics with their types, a message whose fields parse, the rate in
simulated time, the parameters the run was configured with, a refused set, and an
accepted set that the recorded run shows, step by step, from the step it applied."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')

import robot_2r  # noqa: E402
from robot_2r import topics  # noqa: E402

BIN = Path(sys.executable).parent
ROS = BIN / 'robot-2r-ros'
RUN_WAIT = 120.0     # s for the run to start, loaded machine included
CLI_TIMEOUT = 120.0  # s for one command, loaded machine included
ZERO = [0.0, 0.0, 0.0, 0.0]


class LiveRun:
    """robot-2r-sim in a process of its own, free-running, until :meth:`stop`."""

    def __init__(self, folder: Path):
        self.bag = folder / 'bag'
        self.run_file = folder / 'run.json'
        env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}  # a domain of its own
        self.proc = subprocess.Popen(
            [str(BIN / 'robot-2r-sim'), '--scenario', 'free', '--real-time', '1.0', '--duration', '600',
             '--display', '--bag', str(self.bag), '--run-file', str(self.run_file), '--quiet'],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + RUN_WAIT
        info = {}
        while info.get('state') != 'running':
            assert self.proc.poll() is None, self.proc.communicate()
            assert time.monotonic() < deadline, 'the run did not start'
            time.sleep(0.1)
            try:
                info = json.loads(self.run_file.read_text())
            except (OSError, ValueError):
                info = {}
        self.domain_id = info['domain_id']
        self.code: int | None = None

    def stop(self) -> tuple[int, str, str]:
        """Ctrl-C, as a user stops it: (exit code, stdout, stderr)."""
        if self.code is None:
            self.proc.send_signal(signal.SIGINT)
            self.out, self.err = self.proc.communicate(timeout=120)
            self.code = self.proc.returncode
        return self.code, self.out, self.err


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    live = LiveRun(tmp_path_factory.mktemp('rosctl'))
    try:
        yield live
    finally:
        if live.proc.poll() is None:
            live.stop()


def ros(run: LiveRun | int, *args: str, check: bool = True, env: dict | None = None):
    """robot-2r-ros ARGS on the run's domain (or the domain given): (stdout, stderr, code).
    Never a traceback; with ``check``, exit 0."""
    domain = run if isinstance(run, int) else run.domain_id
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), **(env or {}))
    done = subprocess.run([str(ROS), *args], env=env, capture_output=True, text=True, timeout=CLI_TIMEOUT)
    assert 'Traceback' not in done.stderr, done.stderr
    if check:
        assert done.returncode == 0, (args, done.stdout, done.stderr)
    return done.stdout, done.stderr, done.returncode


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_node_list_shows_the_suite_s_nodes_and_not_itself(run):
    out, _, _ = ros(run, 'node', 'list', '--spin-time', '3')
    names = out.split()
    assert {'/plant', '/trajectory_generator', '/impedance_controller', '/arm_display',
            '/bag_recorder'} <= set(names), out
    assert names == sorted(names) and not any(n.split('/')[-1].startswith('_') for n in names)
    count, _, _ = ros(run, 'node', 'list', '-c', '--spin-time', '3')
    assert int(count) >= 5


def test_topic_list_shows_the_contract_with_its_types(run):
    out, _, _ = ros(run, 'topic', 'list', '-t', '--spin-time', '3')
    lines = set(out.splitlines())
    expected = topics.STEP_TOPICS_CORE + topics.STEP_TOPICS_DIAGNOSTICS + (
        topics.ARM_MARKERS, topics.TARGET_MARKERS, topics.PARAMETER_CHANGES)
    for topic in expected:
        assert f'{topic} [{topics.TYPES[topic]}]' in lines, (topic, out)
    plain, _, _ = ros(run, 'topic', 'list', '--spin-time', '3')
    assert set(topics.CONTRACT) - {topics.CONTACT_WRENCH} <= set(plain.split())
    verbose, _, _ = ros(run, 'topic', 'list', '-v', '--spin-time', '3')
    published, subscribed = verbose.split('Subscribed topics:\n')
    assert published.startswith('Published topics:\n')
    assert f' * {topics.CLOCK} [{topics.TYPES[topics.CLOCK]}] 1 publisher' in published.splitlines()
    assert f' * {topics.EFFORT_COMMAND} [{topics.TYPES[topics.EFFORT_COMMAND]}] 2 subscribers' in \
        subscribed.splitlines()   # the plant and the recorder


def test_echo_once_prints_a_joint_state_whose_fields_parse(run):
    out, _, _ = ros(run, 'topic', 'echo', topics.JOINT_STATES, '--once')
    body, end = out.rsplit('---\n', 1)
    assert end == ''
    msg = yaml.safe_load(body)
    assert list(msg) == ['header', 'name', 'position', 'velocity', 'effort']
    assert msg['name'] == ['joint1', 'joint2']
    for field in ('position', 'velocity', 'effort'):
        assert len(msg[field]) == 2 and all(math.isfinite(v) for v in msg[field])
    stamp = msg['header']['stamp']
    assert stamp['sec'] >= 0 and stamp['nanosec'] % 1_000_000 == 0   # on the 1 ms step grid
    field, _, _ = ros(run, 'topic', 'echo', topics.TARGET_POSE, '--once', '--field', 'pose.position')
    position = yaml.safe_load(field.rsplit('---\n', 1)[0])
    assert set(position) == {'x', 'y', 'z'} and position['z'] == 0.0


def test_echo_once_gets_a_latched_topic_s_last_message(run):
    out, _, _ = ros(run, 'topic', 'echo', topics.TARGET_MARKERS, '--once', '--no-arr')
    assert yaml.safe_load(out.rsplit('---\n', 1)[0]) == {
        'markers': '<sequence type: visualization_msgs/msg/Marker, length: 1>'}


def test_a_stopped_echo_does_not_hold_up_the_run(run):
    """An echo stopped with Ctrl-Z (SIGSTOP) acknowledges nothing: read reliably, as
    ``ros2 topic echo`` reads a reliable topic, it fills the plant's keep-all writer within
    seconds and its publish fails the run. Read best effort, the run goes on."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(run.domain_id))
    proc = subprocess.Popen([str(ROS), 'topic', 'echo', topics.JOINT_STATES, '--no-arr'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == 'header:\n'   # it is reading
        proc.send_signal(signal.SIGSTOP)
        time.sleep(10.0)   # what a stopped reliable reader takes to fail a run, and more
        assert run.proc.poll() is None, run.stop()
        out, _, _ = ros(run, 'topic', 'echo', topics.CLOCK, '--once')
        assert yaml.safe_load(out.rsplit('---\n', 1)[0])['clock']['sec'] >= 0
        proc.send_signal(signal.SIGCONT)
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, proc.stderr.read()


def _rates(out: str) -> list[tuple[float, int]]:
    """(rate, window) of each report of ros2's shape."""
    lines = out.splitlines()
    found = []
    for first, second in zip(lines, lines[1:]):
        if first.startswith('average rate: '):
            assert second.startswith('\tmin: ') and ' std dev: ' in second, second
            found.append((float(first.split()[-1]), int(second.split()[-1])))
    return found


def _hz(run: LiveRun, *args: str, window: int) -> tuple[float, int]:
    """robot-2r-ros topic hz ARGS until a report over at least ``window`` intervals (a
    report a second: slower on a loaded machine), then Ctrl-C (exit 0): its (rate, window)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(run.domain_id))
    proc = subprocess.Popen([str(ROS), 'topic', 'hz', *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines = []
    try:
        deadline = time.monotonic() + CLI_TIMEOUT
        while not any(n >= window for _, n in _rates(''.join(lines))):
            assert time.monotonic() < deadline and proc.poll() is None, (lines, proc.poll())
            lines.append(proc.stdout.readline())
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        # read on from the same buffered reader (communicate() would skip what it holds)
        out, err = proc.stdout.read(), proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0 and 'Traceback' not in err, err
    rates = _rates(''.join(lines) + out)
    assert rates == sorted(rates, key=lambda r: r[1])   # the window grows, report by report
    return next(r for r in rates if r[1] >= window)


def test_hz_in_simulated_time_gives_the_step_rate(run):
    """-s: /joint_states once a step, dt = 1 ms of simulated time, however fast the run."""
    rate, _ = _hz(run, topics.JOINT_STATES, '-s', window=2000)
    assert rate == pytest.approx(1000.0, rel=0.05)


def test_hz_of_the_arm_display_is_30_hz_of_simulated_time(run):
    rate, _ = _hz(run, topics.ARM_MARKERS, '-s', window=60)
    assert rate == pytest.approx(1000.0 / 33, rel=0.05)   # every 33rd step of 1 ms


def test_param_list_get_and_dump_give_the_run_s_configuration(run):
    loaded = robot_2r.load(scenario='free')
    config = {**loaded['/**'], **loaded['impedance_controller']}   # its own and the shared ones
    out, _, _ = ros(run, 'param', 'list', '/impedance_controller')
    names = [line.strip() for line in out.splitlines()]
    assert all(line.startswith('  ') for line in out.splitlines())
    assert set(config) <= set(names) and names == sorted(names)
    every, _, _ = ros(run, 'param', 'list', '--filter', 'stiff')   # every node's, each under its name
    assert every.split('\n/')[0].startswith('/') and '/impedance_controller:\n  stiffness\n' in every
    assert '/plant:' not in every   # no parameter of its matches
    typed, _, _ = ros(run, 'param', 'list', '/impedance_controller', '--param-type')
    assert '  stiffness (type: double array)' in typed.splitlines()
    assert '  publish_diagnostics (type: boolean)' in typed.splitlines()
    out, _, _ = ros(run, 'param', 'get', '/impedance_controller', 'stiffness')
    assert out == f'Double values are: {[float(v) for v in config["stiffness"]]}\n'
    out, _, _ = ros(run, 'param', 'get', 'impedance_controller', 'm1')   # ros2 takes it without a slash
    assert out == f'Double value is: {float(config["m1"])}\n'
    out, _, _ = ros(run, 'param', 'get', '/impedance_controller', 'publish_diagnostics', '--hide-type')
    assert out == 'True\n'
    dumped, _, _ = ros(run, 'param', 'dump', '/impedance_controller')
    tree = yaml.safe_load(dumped)
    assert list(tree) == ['/impedance_controller'] and list(tree['/impedance_controller']) == ['ros__parameters']
    values = tree['/impedance_controller']['ros__parameters']
    assert {k: values[k] for k in config} == {k: v for k, v in config.items()}
    assert values['use_sim_time'] is True


def test_unknown_node_topic_and_parameter_are_one_line_and_exit_1(run, tmp_path):
    _, err, code = ros(run, 'param', 'get', '/no_such_node', 'm1', '--timeout', '1', check=False)
    assert code == 1 and 'node /no_such_node not found' in one_line(err) and '/plant' in err
    _, err, code = ros(run, 'param', 'get', '/plant', 'no_such_parameter', check=False)
    assert code == 1 and one_line(err) == 'robot-2r-ros: error: node /plant has no parameter no_such_parameter'
    _, err, code = ros(run, 'topic', 'echo', '/no_such_topic', '--spin-time', '1', check=False)
    assert code == 1 and 'topic /no_such_topic not found' in one_line(err)
    _, err, code = ros(run, 'topic', 'echo', topics.JOINT_STATES, '--once', '--field', 'nope', check=False)
    assert code == 1 and "invalid field 'nope'" in one_line(err)


def test_on_an_empty_domain_the_error_names_the_run_s_domain(run):
    """A user on the wrong ROS_DOMAIN_ID is told where this machine's run is."""
    from robot_2r.domain import DomainLock
    with DomainLock(use_env=False) as empty:
        _, err, code = ros(empty.domain_id, 'param', 'get', '/plant', 'm1', '--timeout', '1', check=False)
    assert code == 1
    line = one_line(err)
    assert f'not found on ROS_DOMAIN_ID={empty.domain_id}' in line
    assert f'ROS_DOMAIN_ID={run.domain_id} (pid {run.proc.pid})' in line


@pytest.mark.parametrize('args, env, message', [
    (('topic', 'hz'), {}, 'the following arguments are required'),
    (('node', 'list', '--spin-time', '-1'), {}, '--spin-time: expected seconds >= 0'),
    (('param', 'list', '--filter', '('), {}, '--filter: not a regular expression'),
    (('node', 'list'), {'ROS_DOMAIN_ID': 'abc'}, 'ROS_DOMAIN_ID: must be a whole number'),
])
def test_bad_arguments_exit_2(args, env, message):
    done = subprocess.run([str(ROS), *args], env=dict(os.environ, **env), capture_output=True,
                          text=True, timeout=CLI_TIMEOUT)
    assert done.returncode == 2 and message in done.stderr and 'Traceback' not in done.stderr, done.stderr

# ros2cli 0.32 (Jazzy) and 0.37 (Kilted), ros2param/verb/get.py: the label of each type, and
# the value printed as Python prints it (integer and double arrays as lists since 0.23,
# ros2cli#804; Humble's 0.18 printed array('d', [...])).
ROS2_GET_LABELS = {bool: 'Boolean value is:', int: 'Integer value is:', float: 'Double value is:',
                   str: 'String value is:'}
ROS2_GET_ARRAY_LABELS = {bool: 'Boolean values are:', int: 'Integer values are:', float: 'Double values are:',
                         str: 'String values are:'}


def test_param_get_prints_every_type_as_ros2_of_this_distribution(run):
    """Each of the plant's parameters (booleans, integers, doubles, strings, double and
    string arrays) as ros2 param get prints it, its value the one param dump gives."""
    dumped = yaml.safe_load(ros(run, 'param', 'dump', '/plant')[0])['/plant']['ros__parameters']
    flat = {}

    def walk(tree, prefix=''):
        for key, value in tree.items():
            if isinstance(value, dict):
                walk(value, f'{prefix}{key}.')
            else:
                flat[prefix + key] = value
    walk(dumped)
    kinds = set()
    for name, value in flat.items():
        if isinstance(value, list):
            label = ROS2_GET_ARRAY_LABELS[type(value[0])]
            kinds.add(('array', type(value[0])))
        else:
            label = ROS2_GET_LABELS[type(value)]
            kinds.add(type(value))
        out, _, _ = ros(run, 'param', 'get', '/plant', name)
        assert out == f'{label} {value!r}\n' if isinstance(value, list) else f'{label} {value}\n', (name, out)
        assert "array('" not in out
    assert {bool, int, float, str, ('array', float), ('array', str)} <= kinds, kinds
    out, _, _ = ros(run, 'param', 'get', '/plant', 'friction', '--hide-type')
    assert out == f'{flat["friction"]}\n'


def test_refused_sets_name_the_parameter_and_the_types_in_words(run):
    """rclpy's own refusals (Wrong parameter type, expected 'Type.DOUBLE' got 'Type.INTEGER'
    on Jazzy, expected '3' got '2' on Kilted; Invalid access to undeclared parameter(s): [];
    Trying to set a read-only parameter) read as what they mean; the value is unchanged."""
    refusals = {
        ('/impedance_controller', 'stiffness', '[1, 0, 0, 1]'):
            '/impedance_controller stiffness takes a double array, and [1, 0, 0, 1] is an integer array '
            '(write [1.0, 0.0, 0.0, 1.0])',
        ('/impedance_controller', 'stiffness', '600.0'):
            '/impedance_controller stiffness takes a double array, and 600.0 is a double',
        ('/plant', 'torque_limit', 'high'): '/plant torque_limit takes a double array, and high is a string',
        ('/plant', 'watchdog_timeout', '1'): '/plant watchdog_timeout takes a double, and 1 is an integer (write 1.0)',
        ('/plant', 'no_such_parameter', '5'): 'node /plant has no parameter no_such_parameter',
        ('/plant', 'm2', '3.0'): '/plant m2 is read-only (it is set before the node starts: --params-file)',
    }
    for (node, name, value), reason in refusals.items():
        _, err, code = ros(run, 'param', 'set', node, name, value, check=False)
        assert code == 1 and one_line(err) == f'Setting parameter failed: {reason}', (name, value, err)
        assert 'Type.' not in err and "'3'" not in err and '[]' not in err
    loaded = robot_2r.load(scenario='free')
    stiffness = [float(v) for v in loaded['impedance_controller']['stiffness']]
    assert ros(run, 'param', 'get', '/impedance_controller', 'stiffness')[0] == f'Double values are: {stiffness}\n'
    assert ros(run, 'param', 'get', '/plant', 'm2')[0] == 'Double value is: 2.0\n'


def test_param_describe_prints_type_description_and_constraints(run):
    """As ros2 param describe: the node's own descriptors (the suite's describe each
    parameter with its unit), read-only ones marked."""
    out, _, _ = ros(run, 'param', 'describe', '/plant', 'm1', 'torque_limit')
    blocks = out.split('Parameter name: ')[1:]
    assert [b.splitlines()[0] for b in blocks] == ['m1', 'torque_limit']
    m1 = blocks[0].splitlines()
    assert m1[1] == '  Type: double' and m1[2].startswith('  Description: kg, ')
    assert m1[3:] == ['  Constraints:', '    Read only: true']
    limit = blocks[1].splitlines()
    assert limit[1] == '  Type: double array' and limit[-1] == '  Constraints:'   # live: no read-only line
    _, err, code = ros(run, 'param', 'describe', '/plant', 'm1', 'no_such_parameter', check=False)
    assert code == 1 and one_line(err) == 'robot-2r-ros: error: node /plant has no parameter no_such_parameter'


def test_topic_info_counts_and_verbose_endpoints_are_the_run_s(run):
    """/effort_command: one publisher (the controller), the plant and the recorder
    subscribed; -v names each with ros2's fields, a GID each, reliable QoS."""
    out, _, _ = ros(run, 'topic', 'info', topics.EFFORT_COMMAND)
    assert out == (f'Type: {topics.TYPES[topics.EFFORT_COMMAND]}\nPublisher count: 1\nSubscription count: 2\n')
    out, _, _ = ros(run, 'topic', 'info', topics.EFFORT_COMMAND, '-v')
    head, publishers, subscriptions = out.split('count: ')
    assert head == f'Type: {topics.TYPES[topics.EFFORT_COMMAND]}\n\nPublisher '
    endpoints = [block for block in (publishers + subscriptions).split('\n\n') if block.startswith('Node name: ')]
    fields = [dict(line.split(': ', 1) for line in block.splitlines() if ': ' in line) for block in endpoints]
    ends = [(f['Node name'], f['Endpoint type']) for f in fields]
    assert ends[0] == ('impedance_controller', 'PUBLISHER')
    assert sorted(ends[1:]) == [('bag_recorder', 'SUBSCRIPTION'), ('plant', 'SUBSCRIPTION')]
    for f in fields:
        assert f['Topic type'] == topics.TYPES[topics.EFFORT_COMMAND] and f['Node namespace'] == '/'
        assert f['Topic type hash'].startswith('RIHS01_') and f['  Reliability'] == 'RELIABLE'
        assert len(f['GID'].split('.')) >= 16
    assert len({f['GID'] for f in fields}) == 3
    assert publishers.startswith('1\n\nNode name: ') and subscriptions.startswith('2\n\nNode name: ')
    assert out.endswith('\n\n')
    _, err, code = ros(run, 'topic', 'info', '/no_such_topic', '--spin-time', '1', check=False)
    assert code == 1 and 'topic /no_such_topic not found' in one_line(err)


def test_node_info_lists_what_the_node_subscribes_publishes_and_serves(run):
    """/impedance_controller as ros2 node info prints it: the contract's inputs and
    outputs of the controller, its parameter services, and empty sections as blank lines."""
    out, _, _ = ros(run, 'node', 'info', 'impedance_controller')
    lines = out.splitlines()
    assert lines[0] == '/impedance_controller'
    titles = ['  Subscribers:', '  Publishers:', '  Service Servers:', '  Service Clients:',
              '  Action Servers:', '  Action Clients:']
    at = [lines.index(t) for t in titles]
    assert at == sorted(at)
    section = {t: lines[a + 1:b] for t, a, b in zip(titles, at, at[1:] + [len(lines)])}
    subscribed = dict(line.strip().split(': ') for line in section['  Subscribers:'])
    published = dict(line.strip().split(': ') for line in section['  Publishers:'])
    for topic in (topics.JOINT_STATES, topics.TARGET_POSE, topics.TARGET_TWIST):
        assert subscribed[topic] == topics.TYPES[topic]
    for topic in topics.PUBLISHES['impedance_controller']:
        assert published[topic] == topics.TYPES[topic]
    servers = dict(line.strip().split(': ') for line in section['  Service Servers:'])
    assert servers['/impedance_controller/set_parameters'] == 'rcl_interfaces/srv/SetParameters'
    assert section['  Action Servers:'] == [''] and section['  Action Clients:'] == ['']
    assert all(line.startswith('    ') for t in titles for line in section[t] if line)
    _, err, code = ros(run, 'node', 'info', '/no_such_node', '--timeout', '1', check=False)
    assert code == 1 and 'node /no_such_node not found' in one_line(err)


def _forces_without_stiffness(run_data) -> np.ndarray:
    """F = D (v~ - v) of eq. 3.11 with K = 0, at every step, from the recorded states."""
    from robot_2r.model.arm import jacobian
    D = np.diag([100.0, 100.0])
    v = np.array([jacobian(q, run_data.arm) @ qd for q, qd in zip(run_data.q, run_data.qd)])
    return (D @ (run_data.v_target - v).T).T


def test_param_set_refuses_read_only_and_bad_values_and_applies_a_live_one(run):
    """The refused sets change nothing; the accepted one applies from one step on, and the
    recorded run shows it (the change on /robot_2r/parameter_changes, then the K = 0 law)."""
    _, err, code = ros(run, 'param', 'set', '/plant', 'm1', '5.0', check=False)
    assert code == 1 and one_line(err).startswith('Setting parameter failed: ') and 'read-only' in err
    _, err, code = ros(run, 'param', 'set', '/impedance_controller', 'damping', '[-1.0, 0.0, 0.0, -1.0]',
                       check=False)
    assert code == 1 and 'must be positive definite' in one_line(err)
    assert ros(run, 'param', 'get', '/plant', 'm1')[0] == 'Double value is: 2.0\n'
    out, _, _ = ros(run, 'param', 'set', '/impedance_controller', 'stiffness', '[0.0, 0.0, 0.0, 0.0]')
    assert out == 'Set parameter successful\n'
    assert ros(run, 'param', 'get', '/impedance_controller', 'stiffness')[0] == f'Double values are: {ZERO}\n'
    out, _, _ = ros(run, 'topic', 'echo', topics.JOINT_STATES, '--once')   # the run goes on
    code, _, err = run.stop()
    assert code == 130, err

    from robot_2r.analysis.bag import load_run
    data = load_run(run.bag)
    [change] = [c for c in data.parameter_changes if c['node'] == 'impedance_controller']
    assert (change['name'], change['new']) == ('stiffness', ZERO)
    assert not any(c['node'] == 'plant' or c['name'] == 'damping' for c in data.parameter_changes)
    k = change['step']
    assert 0 < k < data.n - 1
    after = _forces_without_stiffness(data)
    answered = np.isfinite(data.force).all(axis=1)   # free-running: a step the controller missed
    assert answered[k:].sum() > 0.9 * (data.n - k)
    np.testing.assert_allclose(data.force[k:][answered[k:]], after[k:][answered[k:]], rtol=0, atol=1e-9)
    before = answered[:k]
    assert np.abs(data.force[:k][before] - after[:k][before]).max() > 1e-3   # there K = 600 held



STRANGER_EFFORT = [12.5, -7.25]


def test_topic_pub_once_on_a_run_s_input_is_counted_and_kept_out_of_the_bag(tmp_path):
    """A user's ``topic pub --once /effort_command`` (printed as ros2's) on a recording run
    of its own: the plant logs and counts the stranger and the bag holds none of its
    message, every command in it the controller's (its torque terms beside it), on the
    step grid from t = 0 on, in order. Kilted: the
    run goes on, recorded. Jazzy (its messages name no publisher): the run goes on, or, if
    the message reached the recorder while both writers were matched, the run stops at
    once, exit 1, with the line saying so (before the fix it went on unrecorded, and its
    Ctrl-C line hid why the bag ended there)."""
    from robot_2r.testing import read_bag_messages
    from test.markers import NAMES_PUBLISHER
    live = LiveRun(tmp_path)
    try:
        values = f'{{header: auto, name: [joint1, joint2], effort: {STRANGER_EFFORT}}}'
        # --keep-alive 1.5: the stranger stays in the graph past the nodes' 0.5 s look at it
        out, _, _ = ros(live, 'topic', 'pub', '--once', '--keep-alive', '1.5', topics.EFFORT_COMMAND,
                        topics.TYPES[topics.EFFORT_COMMAND], values)
        lines = out.splitlines()
        assert 'publisher: beginning loop' in lines and lines[-1] == '', out
        [published] = [line for line in lines if line.startswith('publishing #1: sensor_msgs.msg.JointState(')]
        assert f'effort={STRANGER_EFFORT})' in published
        assert all(line == 'Waiting for at least 1 matching subscription(s)...'
                   for line in lines[:lines.index('publisher: beginning loop')])
        deadline = time.monotonic() + 5.0   # a failed recording stops the run within this
        while live.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        going_on = live.proc.poll() is None
        if going_on:
            after = yaml.safe_load(ros(live, 'topic', 'echo', topics.JOINT_STATES, '--once')[0].rsplit('---\n', 1)[0])
    finally:
        code, stdout, stderr = live.stop()
    assert 'Traceback' not in stderr
    assert 'a stranger on /effort_command (publisher ' in stderr
    [strangers] = [line for line in stdout.splitlines() if line.startswith('strangers ')]
    assert int(strangers.split()[1]) >= 1, stdout
    bag = read_bag_messages(live.bag)
    commands = [m for _, m in bag[topics.EFFORT_COMMAND]]
    assert len(commands) > 100 and not any(list(m.effort) == STRANGER_EFFORT for m in commands)

    def stamps(topic):
        return [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in bag[topic]]
    commanded = stamps(topics.EFFORT_COMMAND)
    assert commanded == sorted(set(commanded)) and all(s % 1_000_000 == 0 for s in commanded)   # the grid
    assert commanded[0] == 0
    # each command the controller's: it publishes its torque terms with every answer
    assert commanded == stamps(topics.CONTROLLER_TERMS)
    if NAMES_PUBLISHER or going_on:
        assert going_on and code == 130, stderr[-2000:]
        assert commanded[-1] >= after['header']['stamp']['sec'] * 10**9   # recorded past the stranger
    else:
        assert code == 1, stderr[-2000:]
        last = stderr.strip().splitlines()[-1]
        assert last.startswith('robot-2r-sim: run failed: not recorded: ') and 'cannot be told' in last, last


@pytest.mark.parametrize('args, message', [
    (('std_msgs/msg/String', 'dat: 1'), "Failed to populate field: String has no field 'dat'"),
    (('std_msgs/msg/String', 'data: 5'), "Failed to populate field: field 'data' takes a string, got 5"),
    (('std_msgs/msg/String', '[1, 2]'), 'the passed value needs to be a dictionary in YAML format'),
    (('std_msgs/msg/NoSuchType',), 'message type std_msgs/msg/NoSuchType: not installed here'),
])
def test_topic_pub_refuses_what_does_not_fit_in_one_line(args, message):
    from robot_2r.domain import DomainLock
    with DomainLock(use_env=False) as empty:
        _, err, code = ros(empty.domain_id, 'topic', 'pub', '--once', '/robot_2r_test_note', *args, check=False)
    assert code == 1 and message in one_line(err), err


def test_topic_pub_gives_up_waiting_after_max_wait_time_secs():
    from robot_2r.domain import DomainLock
    with DomainLock(use_env=False) as empty:
        out, err, code = ros(empty.domain_id, 'topic', 'pub', '-1', '/robot_2r_test_note', 'std_msgs/msg/String',
                             '--max-wait-time-secs', '1', check=False)
    assert code == 1 and one_line(err) == ('robot-2r-ros: error: Timed out waiting for subscribers: '
                                           'Expected 1 subscribers but only got 0 subscribers')
    assert out.startswith('Waiting for at least 1 matching subscription(s)...\n')
