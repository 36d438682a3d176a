"""plant: the lockstep protocol, what it refuses to apply, saturation, contact, the
free-running watchdog and the stall / start-up failures.

The plant's peers are plain rclpy test nodes (``Peer``): they answer /joint_states with
commands (and wrenches) and publish a fake readiness report under the name the plant's
``expect_nodes`` waits for. Every state the plant publishes is checked against the pure
model's :func:`plant_step` fed the same valid inputs.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from robot_2r import topics  # noqa: E402
from robot_2r.model.arm import ArmParameters, external_torque, gravity_vector, jacobian  # noqa: E402
from robot_2r.model.closed_loop import PlantSettings, plant_step  # noqa: E402
from robot_2r.model.simtime import NS_PER_S  # noqa: E402
from robot_2r.nodes.plant import Plant  # noqa: E402

ARM = dict(m1=1.5, m2=1.2, l1=0.45, l2=0.35, g=9.7, I1=0.003, I2=0.002)
Q0, QD0 = [0.3, -0.5], [0.4, 0.2]


def ns_of(msg) -> int:
    stamp = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    return stamp.sec * NS_PER_S + stamp.nanosec


def command(ns: int, effort, names=('joint1', 'joint2')) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
    msg.name = list(names)
    msg.effort = [float(v) for v in effort]
    return msg


def wrench(ns: int, force, frame='base') -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
    msg.header.frame_id = frame
    msg.wrench.force.x, msg.wrench.force.y = float(force[0]), float(force[1])
    return msg


def settings_for(params) -> PlantSettings:
    """The plant's settings built independently from the parameters given to the node."""
    return PlantSettings(arm=ArmParameters(**{k: params.get(k, v) for k, v in
                                              ArmParameters().__dict__.items()}),
                         dt_ns=round(params.get('dt', 0.001) * NS_PER_S),
                         substeps=params.get('substeps', 1),
                         friction=np.array(params.get('friction', [0.0] * 4)).reshape(2, 2),
                         torque_limit=np.array(params.get('torque_limit', [1000.0, 1000.0])))


def policy(q, qd, k):
    """A deterministic command law of the test controller (any function of the state)."""
    arm = ArmParameters(**ARM)
    return gravity_vector(q, arm) - 2.0 * np.asarray(qd) + np.array([1.5 * math.sin(k), -0.7])


def state_of(msg: JointState):
    return np.array(msg.position), np.array(msg.velocity), np.array(msg.effort)


class Peer:
    """The plant's peer: listens to /clock, /joint_states (and /plant/external_effort),
    publishes /effort_command (and /contact/wrench); ``answer(state_msg)`` returns the
    messages to publish for a state, as [(publisher, msg), ...] in order (None: manual)."""

    def __init__(self, probe, *, contact=False, answer=None, name='test_peer', spinner=None):
        self.node = node = probe(name, spinner=spinner)
        self.answer = answer
        self.cmd = node.pub(topics.EFFORT_COMMAND, JointState)
        self.wrench = node.pub(topics.CONTACT_WRENCH, WrenchStamped) if contact else None
        self.clocks = node.listen(topics.CLOCK, Clock, with_info=spinner is not None)
        self.states = node.listen(topics.JOINT_STATES, JointState, callback=self._on_state,
                                  with_info=spinner is not None)
        self.external = node.listen(topics.EXTERNAL_EFFORT, JointState) if contact else []
        node.report_ready(list(node.subs), name=name)

    def _on_state(self, msg):
        if self.answer is not None:
            for pub, out in self.answer(msg):
                pub.publish(out)

    def answering(self, law=policy):
        """An answer function: one valid command per state, ``law(q, qd, k)``, k the index
        of the state among those received."""
        def answer(msg):
            q, qd, _ = state_of(msg)
            return [(self.cmd, command(ns_of(msg), law(q, qd, len(self.states) - 1)))]
        return answer


PLANT = dict(ARM, expect_nodes=['test_peer'], initial_position=Q0, initial_velocity=QD0)


def reference(params, steps, law=policy, forces=None):
    """The pure model's closed loop with the test controller's law: [(q, qd, applied,
    tau_ext, saturated)] for t_0 .. t_steps."""
    settings = settings_for(params)
    q, qd = np.array(params['initial_position']), np.array(params['initial_velocity'])
    out = [(q, qd, np.zeros(2), np.zeros(2), False)]
    for k in range(steps):
        force = None if forces is None else forces[k]
        q, qd, applied, ext, sat = plant_step(q, qd, law(q, qd, k), force, settings)
        out.append((q, qd, applied, ext, sat))
    return out


def assert_states_match(states, ref, dt_ns):
    assert [ns_of(m) for m in states] == [k * dt_ns for k in range(len(states))]
    for k, msg in enumerate(states):
        q, qd, effort = state_of(msg)
        assert list(msg.name) == ['joint1', 'joint2']
        assert q.tolist() == ref[k][0].tolist(), f'q at step {k}'
        assert qd.tolist() == ref[k][1].tolist(), f'qd at step {k}'
        assert effort.tolist() == ref[k][2].tolist(), f'effort at step {k}'


@pytest.fixture
def single_threaded(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ros_context)
    yield ex
    ex.shutdown(timeout_sec=1.0)


def test_publishes_clock_then_state_at_t0_and_waits_for_the_command(
        single_threaded, make_node, probe):
    """Publication order from the DDS source timestamps (the events executor hands out no
    MessageInfo, so this test spins a SingleThreadedExecutor)."""
    from robot_2r.testing import spin_until
    plant = make_node(Plant, spinner=single_threaded, duration=0.0, **PLANT)
    peer = Peer(probe, spinner=single_threaded)
    assert spin_until(single_threaded, lambda: peer.states and peer.clocks, max_spins=3000)
    assert plant.started and plant.k == 0
    assert ns_of(peer.clocks[0]) == 0 and ns_of(peer.states[0]) == 0
    clock_info, state_info = peer.node.info[topics.CLOCK][0], peer.node.info[topics.JOINT_STATES][0]
    assert clock_info['source_timestamp'] <= state_info['source_timestamp']
    q, qd, effort = state_of(peer.states[0])
    assert q.tolist() == Q0 and qd.tolist() == QD0 and effort.tolist() == [0.0, 0.0]
    for _ in range(30):      # no command: nothing new comes, t_0 at most announced again
        single_threaded.spin_once(timeout_sec=0.005)
    assert spin_until(single_threaded, lambda: len(peer.states) == len(peer.clocks) == plant.resends + 1,
                      max_spins=100)  # a re-announcement's clock can come a spin before its state
    assert plant.k == 0
    assert all(m == peer.states[0] for m in peer.states) and all(m == peer.clocks[0] for m in peer.clocks)
    first = len(peer.states) - 1         # the index of t_k is first + k from here on
    for k in range(3):
        peer.cmd.publish(command(k * 1_000_000, policy(*state_of(peer.states[first + k])[:2], k)))
        assert spin_until(single_threaded, lambda: len(peer.states) == first + k + 2
                          and len(peer.clocks) == first + k + 2)
        ci = peer.node.info[topics.CLOCK][first + k + 1]
        si = peer.node.info[topics.JOINT_STATES][first + k + 1]
        assert ci['source_timestamp'] <= si['source_timestamp']
        assert ns_of(peer.clocks[first + k + 1]) == ns_of(peer.states[first + k + 1]) == (k + 1) * 1_000_000
    assert plant.resends == first  # none once answered
    del peer.states[:first]
    assert_states_match(peer.states, reference(PLANT, 3), 1_000_000)


def test_steps_exactly_once_per_command(make_node, probe, spin, spin_idle, monkeypatch):
    # No re-announcement of t_0 while the test holds its first command back (10 idle spins
    # took over RESEND_FIRST, 50 ms, on a loaded machine): each state here is a step's.
    import robot_2r.nodes.plant as plant_module
    monkeypatch.setattr(plant_module, 'RESEND_FIRST', 60.0)
    params = dict(PLANT, dt=0.002)
    plant = make_node(Plant, duration=0.0, **params)
    peer = Peer(probe)                       # manual: the test sends each command
    spin(lambda: len(peer.states) == 1)
    ref = reference(params, 6)
    for k in range(6):
        spin_idle(10)
        assert len(peer.states) == len(peer.clocks) == k + 1 and plant.k == k
        peer.cmd.publish(command(k * 2_000_000, policy(ref[k][0], ref[k][1], k)))
        spin(lambda: len(peer.states) == k + 2 and len(peer.clocks) == k + 2)
        assert plant.k == k + 1
    assert [ns_of(c) for c in peer.clocks] == [k * 2_000_000 for k in range(7)]
    assert_states_match(peer.states, ref, 2_000_000)
    assert plant.rejections.counts == {} and plant.saturated_steps == 0


def test_runs_the_closed_loop_to_the_duration(make_node, probe, spin):
    params = dict(PLANT, dt=0.001, substeps=3, friction=[0.2, 0.05, 0.01, 0.1])
    plant = make_node(Plant, duration=0.04, **params)
    peer = Peer(probe)
    peer.answer = peer.answering()
    spin(lambda: plant.finished, what='40 steps')
    spin(lambda: len(peer.states) == 40)
    ref = reference(params, 40)
    assert plant.k == 40 and plant.failure is None
    assert_states_match(peer.states, ref, 1_000_000)   # t_0 .. t_39; t_40 is not published
    assert plant.q.tolist() == ref[40][0].tolist() and plant.qd.tolist() == ref[40][1].tolist()
    assert [ns_of(c) for c in peer.clocks] == [k * 1_000_000 for k in range(40)]
    # friction and sub-steps reached the model: without them the path differs.
    plain = reference(dict(PLANT, dt=0.001), 40)
    assert not np.allclose(plain[40][0], ref[40][0], rtol=0, atol=1e-12)
    assert plant.rejections.counts == {}
    summary = plant.summary()
    assert summary['steps'] == 40 and summary['failure'] is None


BAD_COMMANDS = {  # name -> (stamp offset in steps, effort, names)
    'past stamp': (-1, [1.0, 2.0], ('joint1', 'joint2')),
    'future stamp': (+1, [1.0, 2.0], ('joint1', 'joint2')),
    'far future stamp': (+1000, [1.0, 2.0], ('joint1', 'joint2')),
    'nan effort': (0, [math.nan, 2.0], ('joint1', 'joint2')),
    'inf effort': (0, [1.0, math.inf], ('joint1', 'joint2')),
    '-inf effort': (0, [-math.inf, 0.0], ('joint1', 'joint2')),
    'three efforts': (0, [1.0, 2.0, 3.0], ('joint1', 'joint2')),
    'one effort': (0, [1.0], ('joint1', 'joint2')),
    'no effort': (0, [], ('joint1', 'joint2')),
    'swapped names': (0, [1.0, 2.0], ('joint2', 'joint1')),
    'wrong names': (0, [1.0, 2.0], ('shoulder', 'elbow')),
    'missing names': (0, [1.0, 2.0], ()),
}


def test_bad_and_duplicate_commands_are_dropped_counted_never_applied(make_node, probe, spin):
    params = dict(PLANT, dt=0.001)
    plant = make_node(Plant, duration=0.008, **params)
    peer = Peer(probe)
    bad_at = (2, 3, 5)

    def answer(msg):
        k, ns = len(peer.states) - 1, ns_of(msg)
        q, qd, _ = state_of(msg)
        good = command(ns, policy(q, qd, k))
        if k not in bad_at:
            return [(peer.cmd, good)]
        bad = [command(ns + off * 1_000_000, effort, names)
               for off, effort, names in BAD_COMMANDS.values()]
        # ... then the valid one, then a duplicate for the same stamp with other values.
        return [(peer.cmd, m) for m in bad] + [(peer.cmd, good),
                                              (peer.cmd, command(ns, [50.0, -50.0]))]
    peer.answer = answer
    spin(lambda: plant.finished, what='8 steps')
    spin(lambda: len(peer.states) == 8)
    ref = reference(params, 8)
    assert_states_match(peer.states, ref, 1_000_000)
    assert np.all(np.isfinite(plant.q)) and np.all(np.isfinite(plant.qd))
    assert plant.q.tolist() == ref[8][0].tolist()
    assert plant.rejections.counts == {topics.EFFORT_COMMAND: len(bad_at) * (len(BAD_COMMANDS) + 1)}


def test_torque_limit_saturates_the_applied_effort(make_node, probe, spin):
    limit = [5.0, 2.0]
    params = dict(PLANT, dt=0.001, torque_limit=limit)
    plant = make_node(Plant, duration=0.006, **params)
    commands = [[20.0, -3.0], [1.0, 1.0], [-9.0, 0.5], [4.9, -1.9], [5.0, 2.5], [0.0, 0.0]]
    law = lambda q, qd, k: np.array(commands[k])  # noqa: E731
    peer = Peer(probe)
    peer.answer = peer.answering(law)
    spin(lambda: plant.finished)
    spin(lambda: len(peer.states) == 6)
    ref = reference(params, 6, law)
    assert_states_match(peer.states, ref, 1_000_000)
    applied = [list(m.effort) for m in peer.states[1:]]
    assert applied == [[5.0, -2.0], [1.0, 1.0], [-5.0, 0.5], [4.9, -1.9], [5.0, 2.0]]
    assert plant.applied.tolist() == [0.0, 0.0]      # the last command, applied over t_5..t_6
    assert plant.saturated_steps == 3 == sum(r[4] for r in ref)
    assert plant.rejections.counts == {}


def test_with_contact_waits_for_command_and_wrench_and_applies_jt_f(make_node, probe, spin,
                                                                    spin_idle):
    params = dict(PLANT, dt=0.001, use_contact=True)
    plant = make_node(Plant, duration=0.0, **params)
    peer = Peer(probe, contact=True)
    spin(lambda: len(peer.states) == 1 and len(peer.external) == 1)
    assert ns_of(peer.external[0]) == 0 and list(peer.external[0].effort) == [0.0, 0.0]
    assert list(peer.external[0].name) == ['joint1', 'joint2']
    forces = [np.array([3.0, -7.0]), np.array([-12.5, 4.0]), np.array([0.0, 30.0])]
    ref = reference(params, 3, forces=forces)

    # Step 0: the command first; the plant holds it until the wrench comes.
    peer.cmd.publish(command(0, policy(*ref[0][:2], 0)))
    spin(lambda: plant.command is not None)
    spin_idle(10)
    assert plant.k == 0 and len(peer.states) == 1
    peer.wrench.publish(wrench(0, forces[0]))
    spin(lambda: len(peer.states) == 2 and len(peer.external) == 2)

    # Step 1: the wrench first.
    peer.wrench.publish(wrench(1_000_000, forces[1]))
    spin(lambda: plant.force is not None)
    spin_idle(10)
    assert plant.k == 1 and len(peer.states) == 2
    peer.cmd.publish(command(1_000_000, policy(*ref[1][:2], 1)))
    spin(lambda: len(peer.states) == 3 and len(peer.external) == 3)

    # Step 2: bad wrenches, then the command twice (the second a duplicate), then the wrench.
    ns = 2_000_000
    for bad in (wrench(ns, (math.nan, 1.0)), wrench(ns, (1.0, math.inf)),
                wrench(ns, forces[2], frame='world'), wrench(ns - 1_000_000, forces[2]),
                wrench(ns + 1_000_000, forces[2])):
        peer.wrench.publish(bad)
    peer.cmd.publish(command(ns, policy(*ref[2][:2], 2)))
    peer.cmd.publish(command(ns, [77.0, -77.0]))
    spin(lambda: plant.rejections.total == 6)
    assert plant.k == 2 and plant.force is None
    peer.wrench.publish(wrench(ns, forces[2]))
    spin(lambda: len(peer.states) == 4 and len(peer.external) == 4)

    assert_states_match(peer.states, ref, 1_000_000)
    arm = ArmParameters(**ARM)
    for k in range(3):
        ext = peer.external[k + 1]
        assert ns_of(ext) == (k + 1) * 1_000_000
        assert list(ext.effort) == external_torque(ref[k][0], forces[k], arm).tolist()
        assert np.allclose(ext.effort, jacobian(ref[k][0], arm).T @ forces[k], rtol=0, atol=1e-12)
        assert list(ext.effort) == ref[k + 1][3].tolist()
    assert plant.rejections.counts == {topics.CONTACT_WRENCH: 5, topics.EFFORT_COMMAND: 1}


def test_messages_before_the_first_step_are_dropped(make_node, probe, matched, spin):
    params = dict(PLANT, dt=0.001, expect_nodes=['late_peer'])
    plant = make_node(Plant, duration=0.0, **params)
    stray = probe('stray')
    pub = stray.pub(topics.EFFORT_COMMAND, JointState)
    matched(pub)
    pub.publish(command(0, [3.0, 4.0]))           # answers no state: t_0 is not published
    spin(lambda: plant.rejections.total == 1)
    assert not plant.started and plant.k == 0
    peer = Peer(probe, name='late_peer')
    spin(lambda: len(peer.states) == 1)
    assert ns_of(peer.states[0]) == 0 and state_of(peer.states[0])[0].tolist() == Q0
    assert plant.rejections.counts == {topics.EFFORT_COMMAND: 1}


def test_does_not_start_before_the_expected_readers_are_matched(make_node, probe, spin, spin_idle):
    params = dict(PLANT, expect_nodes=['test_peer', 'second_peer'])
    plant = make_node(Plant, duration=0.0, **params)
    peer = Peer(probe)
    spin(lambda: 'test_peer' in plant.reports)
    spin_idle(20)
    assert not plant.started and peer.states == []     # second_peer has not reported
    second = probe('second_peer')
    states = second.listen(topics.JOINT_STATES, JointState)
    second.report_ready([topics.JOINT_STATES])
    spin(lambda: len(states) == 1 and len(peer.states) == 1)
    assert plant.pub_state.get_subscription_count() >= 2


def test_free_running_plant_holds_the_arm_until_the_first_command(make_node, probe, spin):
    params = dict(PLANT, dt=0.001, real_time_factor=0.5, watchdog_timeout=0.01,
                  watchdog_damping=3.0, expect_nodes=['observer'])
    plant = make_node(Plant, duration=0.0, **params)
    observer = probe('observer')
    states = observer.listen(topics.JOINT_STATES, JointState)
    observer.report_ready([topics.JOINT_STATES])
    spin(lambda: len(states) >= 12, what='12 free-running steps')
    assert plant.held_steps >= 11 and plant.watchdog_steps == 0 and not plant.watchdog_active
    arm, settings = ArmParameters(**ARM), settings_for(params)
    for k in range(11):
        q, qd, _ = state_of(states[k])
        safe = gravity_vector(q, arm) - 3.0 * qd
        q1, qd1, effort1 = state_of(states[k + 1])
        assert ns_of(states[k + 1]) - ns_of(states[k]) == 1_000_000
        assert effort1.tolist() == safe.tolist(), f'step {k}'
        ref_q, ref_qd, *_ = plant_step(q, qd, safe, None, settings)
        assert q1.tolist() == ref_q.tolist() and qd1.tolist() == ref_qd.tolist()
        assert np.all(np.isfinite(q1)) and np.all(np.isfinite(qd1))
    assert plant.failure is None


def test_free_running_applies_commands_and_trips_when_they_stop(make_node, probe, spin):
    params = dict(PLANT, dt=0.001, real_time_factor=0.5, watchdog_timeout=0.05,
                  watchdog_damping=2.0)
    plant = make_node(Plant, duration=0.0, **params)
    peer = Peer(probe)
    tau = [1.25, -0.75]
    peer.answer = lambda msg: [(peer.cmd, command(ns_of(msg), tau))]   # any stamp goes here
    spin(lambda: any(list(m.effort) == tau for m in peer.states) and not plant.watchdog_active,
         what='commands applied')
    peer.answer = None                                 # the controller goes silent
    spin(lambda: plant.watchdog_active, what='the watchdog trips')
    tripped = plant.k                  # every step from t_tripped on is taken in safe mode
    spin(lambda: len(peer.states) >= tripped + 4)
    assert [ns_of(m) for m in peer.states] == [k * 1_000_000 for k in range(len(peer.states))]
    arm = ArmParameters(**ARM)
    for k in range(tripped, tripped + 3):
        q, qd, _ = state_of(peer.states[k])
        assert list(peer.states[k + 1].effort) == (gravity_vector(q, arm) - 2.0 * qd).tolist()
    assert plant.watchdog_steps >= 3


def test_free_running_late_first_command_does_not_trip_the_watchdog(make_node, probe, spin):
    """The first command comes 20 watchdog timeouts after the start: the arm is held until
    then, silently (held steps, no watchdog step), and the commands are applied from then on."""
    params = dict(PLANT, dt=0.001, real_time_factor=0.5, watchdog_timeout=0.005, watchdog_damping=2.0)
    plant = make_node(Plant, duration=0.0, **params)
    peer = Peer(probe)
    tau = [1.25, -0.75]
    spin(lambda: plant.started and time.monotonic() - plant._started_wall > 0.1, what='0.1 s of steps')
    held = plant.held_steps
    assert held >= 20 and plant.watchdog_steps == 0 and not plant.watchdog_active
    peer.answer = lambda msg: [(peer.cmd, command(ns_of(msg), tau))]
    spin(lambda: any(list(m.effort) == tau for m in peer.states), what='commands applied')
    assert plant.held_steps >= held and not plant.watchdog_active
    arm = ArmParameters(**ARM)
    for k in range(3):
        q, qd, _ = state_of(peer.states[k])
        assert list(peer.states[k + 1].effort) == (gravity_vector(q, arm) - 2.0 * qd).tolist()


def test_stall_timeout_sets_failure_when_no_command_comes(make_node, probe, spin, spin_idle):
    plant = make_node(Plant, duration=0.0, stall_timeout=0.2, **PLANT)
    peer = Peer(probe)                                  # never answers
    spin(lambda: plant.failure is not None, what='the stall timeout')
    assert 'stalled' in plant.failure and 'effort_command' in plant.failure
    assert plant.finished and plant.k == 0
    # The last announcement may still be on its way when the failure is set: wait for it.
    spin(lambda: len(peer.states) >= plant.resends + 1, what='every announcement delivered')
    spin_idle()
    assert len(peer.states) == plant.resends + 1
    assert all(m == peer.states[0] for m in peer.states)  # t_0, announced again until answered
    assert plant.summary()['failure'] == plant.failure


def test_stall_timeout_names_the_missing_wrench(make_node, probe, spin):
    plant = make_node(Plant, duration=0.0, stall_timeout=0.2, use_contact=True, **PLANT)
    peer = Peer(probe, contact=True)
    spin(lambda: len(peer.states) == 1)
    peer.cmd.publish(command(0, [0.0, 0.0]))
    spin(lambda: plant.failure is not None, what='the stall timeout')
    assert 'contact wrench' in plant.failure and plant.k == 0


def test_start_timeout_names_the_missing_publisher(make_node, spin):
    """Nobody publishes /effort_command: after start_timeout the plant fails with one line
    naming the topic, having published nothing."""
    plant = make_node(Plant, start_timeout=0.2, **{k: v for k, v in PLANT.items() if k != 'expect_nodes'})
    spin(lambda: plant.failure is not None, what='the start timeout')
    assert plant.failure == 'start-up: still waiting for a publisher on /effort_command after 0.2 s'
    assert not plant.started and plant.finished


def test_a_start_up_failure_is_final(make_node, probe, spin, spin_idle):
    """Once the start has timed out, the plant neither starts when the graph turns ready
    later nor replaces its failure with what it would wait for next (it used to go on
    looking every 10 ms, log a new failure each time the wait changed, and start)."""
    plant = make_node(Plant, start_timeout=0.2, **PLANT)
    spin(lambda: plant.failure is not None, what='the start timeout')
    failure = plant.failure
    assert failure == 'start-up: still waiting for a publisher on /effort_command after 0.2 s'
    peer = Peer(probe)
    spin(lambda: 'test_peer' in plant.reports and plant.pub_state.get_subscription_count() == 1,
         what='the peer matched and reporting')
    spin_idle(50)
    assert plant.failure == failure and plant.summary()['failure'] == failure
    assert not plant.started and peer.states == [] and peer.clocks == []


def test_start_timeout_names_the_silent_node(make_node, probe, spin):
    plant = make_node(Plant, start_timeout=0.3, **dict(PLANT, expect_nodes=['nobody']))
    Peer(probe)
    spin(lambda: plant.failure is not None, what='the start timeout')
    assert 'readiness report from nobody' in plant.failure and not plant.started and plant.finished


def test_a_step_without_answer_is_announced_again_and_a_late_double_answer_is_ignored(
        make_node, probe, spin):
    """If no answer comes for RESEND_AFTER s (a sample lost at start-up), the plant publishes
    the same clock and state again; the answer then steps it once, and the second copy of
    that answer (to the repeat) is ignored without being counted as a bad message."""
    from robot_2r.nodes.plant import RESEND_AFTER
    plant = make_node(Plant, duration=0.0, **PLANT)
    peer = Peer(probe)                       # deaf at first: it does not answer t_0
    spin(lambda: len(peer.states) == 1)
    spin(lambda: len(peer.states) == 2, max_spins=int(40 * RESEND_AFTER / 0.01),
         what='the state announced again')
    assert plant.resends == 1 and plant.k == 0
    assert peer.states[1] == peer.states[0] and peer.clocks[1] == peer.clocks[0]
    tau = policy(*state_of(peer.states[0])[:2], 0)
    peer.cmd.publish(command(0, tau))
    peer.cmd.publish(command(0, tau))       # the answer to the repeat, arriving after the step
    spin(lambda: len(peer.states) == 3 and plant.k == 1)
    spin(lambda: plant.rejections.total == 0 and len(peer.states) == 3, max_spins=50)
    assert plant.k == 1 and plant.rejections.total == 0
    assert_states_match([peer.states[0], peer.states[2]], reference(PLANT, 1), 1_000_000)


def test_without_diagnostics_no_external_effort_writer_and_a_peer_reading_it_does_not_block(
        make_node, probe, spin):
    """publish_diagnostics false: /plant/external_effort has no writer; a peer subscribed to
    it (as a recorder of every topic would be) does not hold up the start, and the plant
    steps on command + wrench as before."""
    params = dict(PLANT, dt=0.001, use_contact=True)
    plant = make_node(Plant, duration=0.0, publish_diagnostics=False, **params)
    peer = Peer(probe, contact=True)
    spin(lambda: len(peer.states) == 1, what='the first state')
    assert plant.pub_ext is None and peer.node.count_publishers(topics.EXTERNAL_EFFORT) == 0
    ref = reference(params, 1, forces=[np.array([3.0, -7.0])])
    peer.cmd.publish(command(0, policy(*ref[0][:2], 0)))
    peer.wrench.publish(wrench(0, np.array([3.0, -7.0])))
    spin(lambda: len(peer.states) == 2, what='the second state')
    assert_states_match(peer.states, ref, 1_000_000)
    assert peer.external == [] and plant.rejections.counts == {}


# --- readiness: what the graph shows that can never match ------------------------------------
def _endpoint(kind, topic_type, *, node='trajectory_generator', namespace='/', qos=None):
    """A stand-in for rclpy's TopicEndpointInfo (the fields the plant reads)."""
    from types import SimpleNamespace

    from rclpy.topic_endpoint_info import TopicEndpointTypeEnum

    from robot_2r.topics import DATA_QOS
    endpoint = TopicEndpointTypeEnum.PUBLISHER if kind == 'writer' else TopicEndpointTypeEnum.SUBSCRIPTION
    return SimpleNamespace(endpoint_type=endpoint, topic_type=topic_type, node_name=node, node_namespace=namespace,
                           qos_profile=qos or DATA_QOS)


def test_can_match_refuses_another_type_and_an_incompatible_qos():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    from robot_2r.nodes.graph import can_match
    twist = 'geometry_msgs/msg/TwistStamped'
    transient = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    assert can_match(_endpoint('writer', twist), topics.TARGET_TWIST)
    assert can_match(_endpoint('writer', twist, qos=QoSProfile(depth=10)), topics.TARGET_TWIST)  # rclpy's default
    assert not can_match(_endpoint('writer', twist, qos=qos_profile_sensor_data), topics.TARGET_TWIST)
    assert not can_match(_endpoint('writer', 'std_msgs/msg/String'), topics.TARGET_TWIST)
    assert can_match(_endpoint('reader', twist, qos=qos_profile_sensor_data), topics.TARGET_TWIST)
    assert not can_match(_endpoint('reader', twist, qos=transient), topics.TARGET_TWIST)
    # a latched topic's writer is transient local: such a reader matches it
    markers = 'visualization_msgs/msg/MarkerArray'
    assert can_match(_endpoint('reader', markers, qos=transient), topics.CONTACT_MARKERS)
    assert not can_match(_endpoint('writer', markers, qos=QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)),
                         topics.CONTACT_MARKERS)


def test_writers_to_match_are_the_suite_nodes_when_the_graph_shows_it():
    """With the trajectory generator in the graph, a stranger's writer on its topic (of any
    name, or of a node not known yet) is no writer to wait for; without it, every writer
    that can match is (a user's own node in its place); one that cannot never is."""
    from rclpy.qos import qos_profile_sensor_data

    from robot_2r.nodes.graph import writers_to_match
    twist = 'geometry_msgs/msg/TwistStamped'
    ours = _endpoint('writer', twist)
    stranger = _endpoint('writer', twist, node='someone')
    unknown = _endpoint('writer', twist, node='_NODE_NAME_UNKNOWN_', namespace='_NODE_NAMESPACE_UNKNOWN_')
    deaf = _endpoint('writer', twist, node='someone', qos=qos_profile_sensor_data)
    assert writers_to_match([stranger, ours, unknown, deaf], topics.TARGET_TWIST) == [ours]
    assert writers_to_match([stranger, unknown, deaf], topics.TARGET_TWIST) == [stranger, unknown]
    assert writers_to_match([ours], topics.TARGET_TWIST, '/elsewhere') == [ours]  # not the namespace's node
    other_ns = _endpoint('writer', twist, namespace='/elsewhere')
    assert writers_to_match([ours, other_ns], topics.TARGET_TWIST, '/elsewhere') == [other_ns]
    assert writers_to_match([deaf], topics.TARGET_TWIST) == []
    assert writers_to_match([stranger], topics.READY_TOPIC) == [stranger]  # no suite node publishes it


@pytest.mark.parametrize('foreign', ['best-effort writer', 'writer of another type',
                                     'transient-local reader of /joint_states',
                                     'transient-local reader of /target_twist'])
def test_an_endpoint_that_can_never_match_does_not_hold_the_start(ros_context, make_node, probe, spin, foreign):
    """A stranger's endpoint on a run's topic that no endpoint of the suite can match (a
    best-effort or other-typed writer of /target_twist, a reader asking for transient-local
    samples of a volatile topic), on a participant of its own, is in the graph but never
    matched: the start does not wait for it (it used to wait out start_timeout: "still
    waiting for recorder: a match with the writers of /target_twist"). The recorder here is
    a probe whose readiness report is the suite's own (ReadyReporter: heard = its reader's
    matched writers)."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
    from std_msgs.msg import String

    from robot_2r.nodes.common import ReadyReporter
    from robot_2r.testing.stranger import Peer as OtherParticipant
    transient = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with OtherParticipant(ros_context.get_domain_id(), 'stranger') as stranger:
        if foreign == 'best-effort writer':
            stranger.node.create_publisher(TwistStamped, topics.TARGET_TWIST, qos_profile_sensor_data)
        elif foreign == 'writer of another type':
            stranger.node.create_publisher(String, topics.TARGET_TWIST, 10)
        else:
            stranger.node.create_subscription(TwistStamped if foreign.endswith('twist') else JointState,
                                              foreign.rsplit(' ', 1)[1], lambda _msg: None, transient)
        plant = make_node(Plant, duration=0.0, start_timeout=600.0,
                          **dict(PLANT, expect_nodes=['test_peer', 'trajectory_generator', 'recorder']))
        graph = (lambda: plant.count_publishers(topics.TARGET_TWIST) == 1) if 'writer' in foreign else \
            (lambda: plant.count_subscribers(foreign.rsplit(' ', 1)[1]) == 1)
        spin(graph, what='the stranger in the graph')
        generator = probe('trajectory_generator')
        twist = generator.pub(topics.TARGET_TWIST, TwistStamped)
        generator.report_ready([], publishers=[twist])
        recorder = probe('recorder')
        recorder.listen(topics.TARGET_TWIST, TwistStamped)
        ReadyReporter(recorder, [], [topics.TARGET_TWIST])
        peer = Peer(probe)
        spin(lambda: len(peer.states) == 1, max_spins=1500, what='the first step')
        assert plant.failure is None and ns_of(peer.states[0]) == 0
        assert recorder.subs[topics.TARGET_TWIST].get_publisher_count() == 1  # the generator's only
        assert (plant.count_publishers(topics.TARGET_TWIST), plant.count_subscribers(topics.TARGET_TWIST)) == \
            ((2, 1) if 'writer' in foreign else (1, 2) if foreign.endswith('twist') else (1, 1))


# A trajectory generator's writer of /target_twist and nothing else (test_reliability kills it).
GHOST = """
import sys, time, rclpy
from geometry_msgs.msg import TwistStamped
from robot_2r.topics import DATA_QOS
rclpy.init(domain_id=int(sys.argv[1]))
node = rclpy.create_node('trajectory_generator')
node.create_publisher(TwistStamped, '/target_twist', DATA_QOS)
print('up', flush=True)
time.sleep(60)
"""


def test_a_dead_writer_of_the_same_name_does_not_hold_the_start(ros_context, make_node, probe, spin):
    """A trajectory generator of another run (another process) writes /target_twist when
    the plant starts up, and is SIGKILLed: the plant's graph keeps its writer until the
    lease ends (20 s), under the very name of this run's trajectory generator. The recorder
    (a participant of its own, created after the death) never sees it. The start waits
    only for the writers this run's nodes report as theirs (ReadyReporter's GIDs), so it
    comes at once, not after the lease."""
    import os
    import subprocess
    import sys

    from geometry_msgs.msg import TwistStamped

    from robot_2r.nodes.common import ReadyReporter
    from robot_2r.testing.stranger import Peer as OtherParticipant
    plant = make_node(Plant, duration=0.0, start_timeout=600.0,
                      **dict(PLANT, expect_nodes=['test_peer', 'trajectory_generator', 'recorder']))
    ghost = subprocess.Popen([sys.executable, '-c', GHOST, str(ros_context.get_domain_id())], stdout=subprocess.PIPE,
                             text=True, env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    try:
        assert ghost.stdout.readline().strip() == 'up'
        spin(lambda: [i.node_name for i in plant.get_publishers_info_by_topic(topics.TARGET_TWIST)]
             == ['trajectory_generator'], what='the other run\'s writer in the graph, by its name')
    finally:
        ghost.kill()
        ghost.wait()
    generator = probe('trajectory_generator')
    twist = generator.pub(topics.TARGET_TWIST, TwistStamped)
    ReadyReporter(generator, [twist], [])
    other = OtherParticipant(ros_context.get_domain_id(), 'recorder')
    heard = other.node.create_subscription(TwistStamped, topics.TARGET_TWIST, lambda _msg: None, topics.DATA_QOS)
    ReadyReporter(other.node, [], [topics.TARGET_TWIST])
    with other:
        peer = Peer(probe)
        spin(lambda: 'recorder' in plant.reports, max_spins=3000, what='the recorder\'s report')
        spin(lambda: len(peer.states) == 1, max_spins=800, what='the first step')
        assert plant.failure is None and heard.get_publisher_count() == 1
        assert plant.count_publishers(topics.TARGET_TWIST) == 2  # the dead one still in the plant's graph
