"""End to end: robot-2r-sim runs the real node suite over DDS; the bag is read back message by
message and checked against the pure-model references (issue 3)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from scipy.integrate import solve_ivp

from robot_2r import config as cfg
from robot_2r import sim, topics
from robot_2r.model.arm import forward_dynamics, forward_kinematics
from robot_2r.model.closed_loop import PlantSettings, simulate
from robot_2r.model.control import impedance_control
from robot_2r.model.simtime import NS_PER_S
from robot_2r.model.trajectory import target
from robot_2r.testing import message_fields as fields
from robot_2r.testing import read_bag_messages as read_bag

DT_NS = 1_000_000


def stamp(msg) -> int:
    t = msg.clock if hasattr(msg, 'clock') else msg.header.stamp
    return t.sec * NS_PER_S + t.nanosec


def run_sim(tmp_path: Path, name: str, *args: str) -> Path:
    bag = tmp_path / name
    code = sim.main(['--bag', str(bag), '--quiet', *args])
    assert code == 0
    return bag


@pytest.fixture(scope='module')
def free_messages(free_bag) -> dict[str, list]:
    return read_bag(free_bag)


def arrays(messages) -> dict[str, np.ndarray]:
    states = [m for _, m in messages[topics.JOINT_STATES]]
    return {
        'q': np.array([m.position for m in states]),
        'qd': np.array([m.velocity for m in states]),
        'applied': np.array([m.effort for m in states]),
        'tau': np.array([m.effort for _, m in messages[topics.EFFORT_COMMAND]]),
        'p_target': np.array([(m.pose.position.x, m.pose.position.y) for _, m in messages[topics.TARGET_POSE]]),
    }


def test_every_topic_holds_one_message_per_step_with_exact_stamps(free_bag, free_messages):
    steps = 10_000
    expected = topics.STEP_TOPICS_CORE + topics.STEP_TOPICS_DIAGNOSTICS
    assert sorted(free_messages) == sorted(expected)  # no display, no parameter change
    with AnyReader([free_bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
    meta = (free_bag / 'metadata.yaml').read_text()
    assert 'version: 9' in meta and 'storage_identifier: mcap' in meta
    for topic in expected:
        assert types[topic] == topics.TYPES[topic]
        msgs = free_messages[topic]
        assert len(msgs) == steps, topic
        stamps = np.array([stamp(m) for _, m in msgs])
        bag_times = np.array([ns for ns, _ in msgs])
        np.testing.assert_array_equal(stamps, np.arange(steps) * DT_NS)
        np.testing.assert_array_equal(bag_times, stamps)
    for topic in (topics.JOINT_STATES, topics.EFFORT_COMMAND):
        assert all(list(m.name) == ['joint1', 'joint2'] for _, m in free_messages[topic])
    assert all(len(m.position) == 2 and len(m.velocity) == 2 and len(m.effort) == 2
               for _, m in free_messages[topics.JOINT_STATES])
    assert all(m.header.frame_id == 'base' and m.pose.position.z == 0.0 and m.pose.orientation.w == 1.0
               for _, m in free_messages[topics.TARGET_POSE])
    assert all(list(m.name) == list(topics.TERM_NAMES) for _, m in free_messages[topics.CONTROLLER_TERMS])


def test_state_effort_is_the_command_of_the_step_before(free_messages):
    a = arrays(free_messages)
    np.testing.assert_array_equal(a['applied'][0], [0.0, 0.0])
    np.testing.assert_array_equal(a['applied'][1:], a['tau'][:-1])


def reference_settings(config) -> tuple:
    arm = cfg.arm_parameters(config[cfg.SHARED])
    settings = PlantSettings(arm=arm, dt_ns=DT_NS)
    return arm, settings, cfg.ellipse(config['trajectory_generator']), cfg.gains(config['impedance_controller'])


def test_path_equals_the_monolithic_discrete_closed_loop(free_messages):
    config = cfg.load(scenario='free')
    arm, settings, ellipse, gains = reference_settings(config)
    ref = simulate(settings=settings, ellipse=ellipse, gains=gains, steps=10_000)
    a = arrays(free_messages)
    p_bag = np.array([forward_kinematics(q, arm) for q in a['q']])
    p_ref = np.array([forward_kinematics(q, arm) for q in ref['q']])
    assert np.max(np.linalg.norm(p_bag - p_ref, axis=1)) <= 1e-9
    np.testing.assert_allclose(a['tau'], ref['tau'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a['p_target'], ref['p_target'], rtol=0, atol=1e-12)
    # the three torque terms add up to the command, and F is the controller's force
    terms = np.array([m.effort for _, m in free_messages[topics.CONTROLLER_TERMS]])
    np.testing.assert_allclose(terms[:, 0:2] + terms[:, 2:4] + terms[:, 4:6], a['tau'], rtol=0, atol=1e-9)
    force = np.array([(m.wrench.force.x, m.wrench.force.y) for _, m in free_messages[topics.CONTROLLER_FORCE]])
    np.testing.assert_allclose(force, ref['force'], rtol=0, atol=1e-9)


def test_path_stays_near_the_continuous_time_closed_loop(free_messages):
    """The 1 kHz sampled-and-held suite against the same loop in continuous time: within
    5 mm during the first-second transient (holding ~300 N m for 1 ms costs ~2 mm), then
    within 0.5 mm for the rest of 10 s."""
    config = cfg.load(scenario='free')
    arm, _, ellipse, gains = reference_settings(config)

    def rhs(t, x):
        q, qd = x[:2], x[2:]
        p_t, v_t = target(t, ellipse)
        tau = impedance_control(q, qd, p_t, v_t, arm, gains).tau
        return np.concatenate([qd, forward_dynamics(q, qd, tau, arm)])

    t_eval = np.arange(10_000) * 1e-3
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), np.zeros(4), method='DOP853', t_eval=t_eval,
                    rtol=1e-11, atol=1e-12)
    assert sol.success
    p_cont = np.array([forward_kinematics(q, arm) for q in sol.y[:2].T])
    p_bag = np.array([forward_kinematics(q, arm) for q in arrays(free_messages)['q']])
    err = np.linalg.norm(p_bag - p_cont, axis=1)
    first = t_eval < 1.0
    assert err[first].max() < 5e-3
    assert err[~first].max() < 5e-4
    assert err.max() > 1e-5  # the sampled loop really is a different system


def test_summary_reports_steps_and_tracking_error(tmp_path, capfd):
    bag = tmp_path / 'short'
    assert sim.main(['--scenario', 'free', '--duration', '0.5', '--bag', str(bag), '--quiet', '--json']) == 0
    summary = json.loads(capfd.readouterr().out.strip().splitlines()[-1])
    assert summary['steps'] == 500 and summary['bag'] == str(bag) and summary['failure'] is None
    assert summary['real_time_factor'] > 0 and 0.1 < summary['rms_tracking_error'] < 1.0


def payloads(messages) -> dict[str, list]:
    return {t: [(ns, fields(m)) for ns, m in msgs] for t, msgs in messages.items()}


@pytest.mark.parametrize('scenario', ['contact_wall'])
def test_processes_and_in_process_give_identical_messages(tmp_path, scenario):
    a = run_sim(tmp_path, 'a', '--scenario', scenario, '--duration', '1.5', '--mode', 'in-process')
    b = run_sim(tmp_path, 'b', '--scenario', scenario, '--duration', '1.5', '--mode', 'processes')
    c = run_sim(tmp_path, 'c', '--scenario', scenario, '--duration', '1.5', '--mode', 'in-process')
    pa, pb, pc = (payloads(read_bag(x)) for x in (a, b, c))
    assert len(pa[topics.JOINT_STATES]) == 1500
    assert pa == pb
    assert pa == pc
    contact = [m for _, m in read_bag(a)[topics.CONTACT_STATE]]
    assert any(m.vector.z == 1.0 for m in contact)  # the comparison covers a contact phase


def raw_bag(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """{topic: [(bag timestamp ns, CDR bytes as recorded), ...]}."""
    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, ns, data in reader.messages():
            out.setdefault(conn.topic, []).append((ns, bytes(data)))
    return out


def test_display_runs_record_the_same_bytes_in_every_mode(tmp_path):
    """With --display, two runs in one process and one in processes: every message the
    same bytes at the same bag time, the markers too (their CDR padding carried stray
    memory, and Fast DDS 2 padded a sample between processes to 4 bytes: 245 or 248)."""
    from robot_2r.msgtypes import typestore
    args = ('--scenario', 'contact_wall', '--duration', '0.5', '--display')
    a = raw_bag(run_sim(tmp_path, 'a', *args))
    b = raw_bag(run_sim(tmp_path, 'b', *args))
    c = raw_bag(run_sim(tmp_path, 'c', *args, '--mode', 'processes'))
    assert len(a[topics.ARM_MARKERS]) >= 10 and len(a[topics.CONTACT_MARKERS]) == 1
    assert len(a[topics.TARGET_MARKERS]) == 1
    for other in (b, c):
        assert sorted(other) == sorted(a)
        for topic, messages in a.items():
            assert len(other[topic]) == len(messages), topic
            first = next((i for i, (x, y) in enumerate(zip(messages, other[topic])) if x != y), None)
            assert first is None, f'{topic}: message {first} differs'
    store = typestore()
    for topic in (topics.ARM_MARKERS, topics.CONTACT_MARKERS, topics.TARGET_MARKERS):
        for _, data in a[topic]:  # zero padding: the bytes the typestore writes, padded to 4
            zeroed = bytes(store.serialize_cdr(store.deserialize_cdr(data, topics.TYPES[topic]), topics.TYPES[topic]))
            assert data == zeroed + bytes(-len(zeroed) % 4), topic


def test_bad_configuration_stops_before_any_node_starts(tmp_path, capfd):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    m1: -1.0\n')
    assert sim.main(['--params-file', str(bad), '--bag', str(tmp_path / 'never')]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert err == ['robot-2r-sim: error: /**.m1: must be positive, got -1.0']
    assert not (tmp_path / 'never').exists()


def test_no_diagnostics_records_the_contract_topics_and_the_same_run(tmp_path, wall_bag):
    """--no-diagnostics (here in --mode processes, each node given the flag through its
    parameter file): each step only the contract's core topics (and the latched object); every message
    equals the full in-process run's, and the analysis rebuilds /contact/state from q exactly."""
    from robot_2r.analysis.bag import load_run
    lean = run_sim(tmp_path, 'lean', '--scenario', 'contact_wall', '--duration', '1.5', '--no-diagnostics',
                   '--mode', 'processes')
    lean_msgs = payloads(read_bag(lean))
    assert set(lean_msgs) == set(topics.STEP_TOPICS_CORE) | {topics.CONTACT_WRENCH, topics.CONTACT_MARKERS}
    full_msgs = payloads(read_bag(wall_bag, topics=sorted(lean_msgs)))
    for topic, msgs in lean_msgs.items():
        assert len(msgs) == (1 if topic == topics.CONTACT_MARKERS else 1500)
        assert msgs == full_msgs[topic][:len(msgs)], topic
    run, ref = load_run(lean), load_run(wall_bag)
    assert run.recomputed == ('contact_state',) and ref.recomputed == ()
    assert np.array_equal(run.contact_state, ref.contact_state[:1500])
    assert run.contact_state[:, 2].sum() > 100  # the comparison covers a contact phase


def test_no_diagnostics_free_running_without_the_controller(tmp_path, capfd):
    """--no-diagnostics with --real-time and --without impedance_controller: the flag only
    drops the extras; the run still paces, the plant still holds the arm, and each step
    records the contract topics of the nodes that run (no command topic has a message)."""
    lean = run_sim(tmp_path, 'lean', '--scenario', 'contact_wall', '--duration', '0.3', '--real-time', '2',
                   '--without', 'impedance_controller', '--no-diagnostics', '--json')
    summary = json.loads(capfd.readouterr().out.strip().splitlines()[-1])
    msgs = read_bag(lean)
    assert {t: len(m) for t, m in msgs.items()} == {
        topics.CLOCK: 300, topics.JOINT_STATES: 300, topics.TARGET_POSE: 300, topics.TARGET_TWIST: 300,
        topics.CONTACT_WRENCH: 300, topics.CONTACT_MARKERS: 1}
    assert summary['steps'] == summary['held_steps'] == 300 and summary['watchdog_steps'] == 0
    assert summary['real_time_factor'] <= 2.0 * 1.02   # paced: never ahead of the wall clock
    assert np.abs(summary['q']).max() < 1e-12           # held where it started


# --- help, quiet, --duration 0 and the pace of a free-running run (issue 20) -----------------
def test_help_documents_every_option_in_plain_text(capsys):
    with pytest.raises(SystemExit) as done:
        sim.parse_args(['--help'])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert '`' not in text and 'free-running only' not in text
    for action in sim._parser()._actions:   # noqa: SLF001 - every option the parser has
        assert action.help, action.option_strings


def test_quiet_prints_no_info_line_in_either_mode(capfd):
    assert sim.main(['--duration', '0.05', '--no-bag']) == 0
    assert '[INFO] [' in capfd.readouterr().err          # without --quiet the nodes say what they do
    for mode in ('in-process', 'processes'):
        assert sim.main(['--duration', '0.05', '--no-bag', '--quiet', '--mode', mode]) == 0
        err = capfd.readouterr().err
        assert '[INFO]' not in err and err == '', (mode, err)


def test_duration_0_runs_until_ctrl_c_and_closes_the_bag(tmp_path):
    import signal
    import subprocess
    import sys
    bag = tmp_path / 'endless'
    proc = subprocess.Popen([str(Path(sys.executable).parent / 'robot-2r-sim'), '--duration', '0', '--bag', str(bag)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        header = proc.stderr.readline()
        assert ', until stopped, ' in header, header
        for line in proc.stderr:           # the first progress line: it is stepping
            if line.startswith('  t = '):
                assert '/ until stopped' in line
                break
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err.splitlines()[-1].startswith('robot-2r-sim: stopped by a signal (SIGINT) at t = ')
    steps = int(out.split()[1])
    assert steps > 0 and (bag / 'metadata.yaml').is_file()
    assert len(read_bag(bag)[topics.JOINT_STATES]) == steps + 1


def test_progress_line_says_how_far_behind_its_pace_a_run_is(capsys):
    from robot_2r.run.in_process import progress_line
    progress_line(2.0, 10.0, 2.01, 1.0)                  # 10 ms late: on pace
    progress_line(2.0, 10.0, 3.0, 1.0)                   # 1 s late
    progress_line(2.0, 0.0, 3.0, 0.0)                    # lockstep, until stopped
    assert capsys.readouterr().err.splitlines() == [
        '  t =    2.00 s / 10 s   real-time factor  1.00',
        '  t =    2.00 s / 10 s   real-time factor  0.67 (asked 1x: 1.00 s behind)',
        '  t =    2.00 s / until stopped   real-time factor  0.67']


def test_free_running_that_cannot_keep_its_pace_says_so(capfd):
    """1000x (1 us of wall time a step) cannot be kept here: the summary says so, and how far
    behind the run fell at worst (2000 steps: over 0.05 s behind at any step over 26 us)."""
    assert sim.main(['--duration', '2', '--no-bag', '--quiet', '--json', '--real-time', '1000']) == 0
    summary = json.loads(capfd.readouterr().out)
    assert summary['behind'] and summary['real_time_asked'] == 1000.0
    assert summary['worst_lag_s'] > 0.05 and summary['real_time_factor'] < 1000.0


@pytest.mark.parametrize('lag, line', [
    (0.004, 'pace              0.50x of the 1x asked: held, worst lag 0.004 s'),
    (0.400, 'pace              0.50x of the 1x asked: fell behind it, worst lag 0.400 s')])
def test_summary_gives_the_pace_of_a_free_running_run(capsys, lag, line):
    from robot_2r.run.result import RunResult
    result = RunResult(steps=1000, sim_time=1.0, wall_time=2.0, bag=None, domain_id=5,
                       plant={'real_time_factor': 1.0, 'worst_lag': lag, 'held_steps': 3})
    assert sim.report(result) == 0
    out = capsys.readouterr().out.splitlines()
    assert line in out and 'held steps        3 (before the first command)' in out
    lockstep = RunResult(steps=1000, sim_time=1.0, wall_time=2.0, bag=None, domain_id=5, plant={'worst_lag': 1.0})
    sim.report(lockstep)
    assert not any(x.startswith(('pace', 'held')) for x in capsys.readouterr().out.splitlines())
