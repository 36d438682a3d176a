"""impedance_controller: answers a state, pose and twist with the same stamp with the
command of eqs. 3.9-3.11 and its diagnostics; rejects what it must not answer."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from robot_2r import config as cfg  # noqa: E402
from robot_2r import topics  # noqa: E402
from robot_2r.model.control import impedance_control  # noqa: E402
from robot_2r.model.simtime import NS_PER_S  # noqa: E402
from robot_2r.nodes.impedance_controller import ImpedanceController  # noqa: E402

MS = 1_000_000
# Not the defaults, so that the test sees the parameters reach the control law.
PARAMS = dict(m1=1.7, m2=1.1, l1=0.45, l2=0.35, g=9.5, I1=0.01, I2=0.004,
              stiffness=[500.0, 20.0, 20.0, 400.0], damping=[80.0, 5.0, 5.0, 60.0],
              friction_estimate=[0.3, 0.05, 0.02, 0.2])


def stamp(msg, ns: int):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
    return msg


def ns_of(msg) -> int:
    return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec


def state_msg(ns, q, qd, names=('joint1', 'joint2'), effort=(0.0, 0.0)) -> JointState:
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in q]
    msg.velocity = [float(v) for v in qd]
    msg.effort = [float(v) for v in effort]
    return stamp(msg, ns)


def pose_msg(ns, p) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = 'base'
    msg.pose.position.x, msg.pose.position.y = float(p[0]), float(p[1])
    msg.pose.orientation.w = 1.0
    return stamp(msg, ns)


def twist_msg(ns, v) -> TwistStamped:
    msg = TwistStamped()
    msg.header.frame_id = 'base'
    msg.twist.linear.x, msg.twist.linear.y = float(v[0]), float(v[1])
    return stamp(msg, ns)


def expected(q, qd, p, v):
    return impedance_control(q, qd, p, v, cfg.arm_parameters(PARAMS), cfg.gains(PARAMS))


class Rig:
    def __init__(self, ctl, test):
        self.ctl = ctl
        self.state = test.pub(topics.JOINT_STATES, JointState)
        self.pose = test.pub(topics.TARGET_POSE, PoseStamped)
        self.twist = test.pub(topics.TARGET_TWIST, TwistStamped)
        self.commands = test.listen(topics.EFFORT_COMMAND, JointState)
        self.forces = test.listen(topics.CONTROLLER_FORCE, WrenchStamped)
        self.terms = test.listen(topics.CONTROLLER_TERMS, JointState)
        self.subs = list(test.subs.values())

    def send(self, ns, q, qd, p, v, order=('state', 'pose', 'twist')):
        msgs = {'state': (self.state, state_msg(ns, q, qd)), 'pose': (self.pose, pose_msg(ns, p)),
                'twist': (self.twist, twist_msg(ns, v))}
        for key in order:
            pub, msg = msgs[key]
            pub.publish(msg)


@pytest.fixture
def rig(make_node, probe, matched):
    ctl = make_node(ImpedanceController, **PARAMS)
    test = probe('controller_peer')
    r = Rig(ctl, test)
    matched(r.state, r.pose, r.twist, *r.subs, ctl.pub_cmd, ctl.pub_force, ctl.pub_terms)
    return r


CASES = [  # (q, qd, p_target, v_target), each a different order of arrival below
    ((0.0, 0.0), (0.0, 0.0), (0.3, 0.5), (0.0, 0.314)),
    ((0.4, -0.9), (1.2, -0.7), (0.25, 0.42), (-0.5, 0.1)),
    ((-1.1, 2.3), (-0.3, 2.0), (-0.1, 0.55), (0.2, -0.3)),
    ((2.8, -0.2), (0.05, 0.01), (0.0, 0.6), (0.0, 0.0)),
]
ORDERS = [('state', 'pose', 'twist'), ('pose', 'twist', 'state'), ('twist', 'state', 'pose'),
          ('pose', 'state', 'twist')]


def test_command_and_diagnostics_equal_the_control_law(rig, spin):
    for i, ((q, qd, p, v), order) in enumerate(zip(CASES, ORDERS)):
        ns = i * MS   # 0, dt, 2 dt, ...: the step grid (the default dt, 1 ms)
        rig.send(ns, q, qd, p, v, order)
        spin(lambda: len(rig.commands) > i and len(rig.forces) > i and len(rig.terms) > i,
             what=f'answer at {ns}')
        terms = expected(q, qd, p, v)
        cmd, force, diag = rig.commands[i], rig.forces[i], rig.terms[i]
        assert ns_of(cmd) == ns_of(force) == ns_of(diag) == ns
        assert list(cmd.name) == ['joint1', 'joint2']
        assert list(cmd.effort) == terms.tau.tolist()
        assert list(cmd.position) == [] and list(cmd.velocity) == []
        assert force.header.frame_id == 'base'
        f, t = force.wrench.force, force.wrench.torque
        assert (f.x, f.y, f.z) == (terms.force[0], terms.force[1], 0.0)
        assert (t.x, t.y, t.z) == (0.0, 0.0, 0.0)
        assert list(diag.name) == list(topics.TERM_NAMES)
        assert list(diag.effort) == (terms.tau_g.tolist() + terms.tau_f.tolist()
                                     + terms.tau_i.tolist())
    assert rig.ctl.commands == len(CASES)
    assert rig.ctl.rejections.counts == {}
    # Off the step grid, or skipping ahead of the next step: each of the three refused and
    # counted, nothing answered; the next step is.
    nxt = len(CASES) * MS
    q, qd, p, v = CASES[0]
    rig.send(nxt + 7, q, qd, p, v)               # off the grid
    rig.send(nxt + MS, q, qd, p, v)              # on the grid, one step ahead
    rig.send(nxt, q, qd, p, v)                   # the next step: the sync point
    spin(lambda: len(rig.commands) > len(CASES), what='the next step')
    assert [ns_of(m) for m in rig.commands] == [i * MS for i in range(len(CASES) + 1)]
    assert list(rig.commands[-1].effort) == expected(q, qd, p, v).tau.tolist()
    assert rig.ctl.commands == len(CASES) + 1
    assert rig.ctl.rejections.counts == {topics.JOINT_STATES: 2, topics.TARGET_POSE: 2,
                                         topics.TARGET_TWIST: 2}
    # The terms add up, and friction compensation saw the non-zero estimate.
    last = expected(*CASES[-1])
    assert np.allclose(last.tau_g + last.tau_f + last.tau_i, last.tau, rtol=0, atol=1e-12)
    assert np.any(last.tau_f != 0.0)


def test_answers_only_once_all_three_carry_the_same_stamp(rig, spin, spin_idle):
    ctl = rig.ctl
    q, qd, p, v = CASES[1]
    q0, qd0, p0, v0 = CASES[0]
    # State and pose move on to step 1 ms before any twist came (each input has its own
    # step gate), so the twist of step 0 is one of a different stamp.
    rig.state.publish(state_msg(0, q0, qd0))
    rig.state.publish(state_msg(1 * MS, q, qd))
    rig.pose.publish(pose_msg(0, p0))
    rig.pose.publish(pose_msg(1 * MS, p))
    spin(lambda: ctl.state is not None and ctl.state[0] == 1 * MS
         and ctl.pose is not None and ctl.pose[0] == 1 * MS)
    rig.twist.publish(twist_msg(0, v0))              # a different stamp: no answer yet
    spin(lambda: ctl.twist is not None and ctl.twist[0] == 0)
    assert ctl.commands == 0
    spin_idle()
    assert rig.commands == [] and rig.forces == [] and rig.terms == []
    rig.twist.publish(twist_msg(1 * MS, v))          # now all three are stamped 1 ms
    spin(lambda: len(rig.commands) == 1 and len(rig.terms) == 1)
    assert ns_of(rig.commands[0]) == 1 * MS
    assert list(rig.commands[0].effort) == expected(q, qd, p, v).tau.tolist()
    assert ctl.commands == 1
    assert ctl.rejections.counts == {}


BAD_STATES = {
    'nan position': dict(q=(math.nan, 0.1)),
    'inf velocity': dict(qd=(0.0, math.inf)),
    'three positions': dict(q=(0.1, 0.2, 0.3)),
    'one velocity': dict(qd=(0.5,)),
    'swapped names': dict(names=('joint2', 'joint1')),
    'wrong name': dict(names=('joint1', 'elbow')),
    'one name': dict(names=('joint1',)),
    'no names': dict(names=()),
}


def test_bad_states_are_rejected_counted_and_never_answered(rig, spin, spin_idle):
    ctl = rig.ctl
    good_q, good_qd, p, v = CASES[2]
    for i, (what, bad) in enumerate(BAD_STATES.items()):
        ns = i * MS   # the step grid; a malformed state does not move the gate
        rig.pose.publish(pose_msg(ns, p))
        rig.twist.publish(twist_msg(ns, v))
        args = dict(q=good_q, qd=good_qd) | bad
        rig.state.publish(state_msg(ns, **args))
        spin(lambda: ctl.rejections.counts.get(topics.JOINT_STATES, 0) == i + 1
             and ctl.pose is not None and ctl.twist is not None, what=what)
        assert ctl.commands == i, what
        spin_idle(5)
        assert len(rig.commands) == i, what
        # A valid state at the same stamp is answered with its own values only.
        rig.state.publish(state_msg(ns, good_q, good_qd))
        spin(lambda: len(rig.commands) == i + 1, what=f'answer after {what}')
        assert ns_of(rig.commands[i]) == ns
        assert list(rig.commands[i].effort) == expected(good_q, good_qd, p, v).tau.tolist()
    assert ctl.rejections.counts == {topics.JOINT_STATES: len(BAD_STATES)}
    spin(lambda: len(rig.forces) == len(rig.terms) == len(BAD_STATES))
    assert [ns_of(m) for m in rig.terms] == [ns_of(m) for m in rig.commands]


def test_bad_targets_are_rejected_and_counted(rig, spin):
    ctl = rig.ctl
    q, qd, p, v = CASES[1]
    rig.state.publish(state_msg(0, q, qd))
    rig.pose.publish(pose_msg(0, (math.nan, 0.4)))
    rig.twist.publish(twist_msg(0, (0.0, -math.inf)))
    other_frame_pose, other_frame_twist = pose_msg(0, p), twist_msg(0, v)
    other_frame_pose.header.frame_id = other_frame_twist.header.frame_id = 'world'
    rig.pose.publish(other_frame_pose)
    rig.twist.publish(other_frame_twist)
    spin(lambda: ctl.rejections.total == 4 and ctl.state is not None)
    assert ctl.pose is None and ctl.twist is None and ctl.commands == 0
    rig.pose.publish(pose_msg(0, p))
    rig.twist.publish(twist_msg(0, v))
    spin(lambda: len(rig.commands) == 1)
    assert list(rig.commands[0].effort) == expected(q, qd, p, v).tau.tolist()
    assert ctl.rejections.counts == {topics.TARGET_POSE: 2, topics.TARGET_TWIST: 2}


def test_already_answered_stamps_are_rejected(rig, spin, spin_idle):
    ctl = rig.ctl
    q, qd, p, v = CASES[1]
    q0, qd0, p0, v0 = CASES[0]
    rig.send(0, q0, qd0, p0, v0)                 # step 0, so that there is an older stamp
    spin(lambda: len(rig.commands) == 1)
    rig.commands.clear()
    rig.send(1 * MS, q, qd, p, v)
    spin(lambda: len(rig.commands) == 1)
    # The same stamp again (other values): the plant re-announcing a step, so the first
    # answer is sent again, unchanged, and nothing is recomputed or counted. An older stamp:
    # its three messages refused and counted.
    q2, qd2, p2, v2 = CASES[3]
    rig.send(1 * MS, q2, qd2, p2, v2)
    spin(lambda: len(rig.commands) == 2)
    assert rig.commands[1] == rig.commands[0]
    rig.send(0, q2, qd2, p2, v2)
    spin(lambda: ctl.rejections.total == 3)
    assert ctl.rejections.counts == {topics.JOINT_STATES: 1, topics.TARGET_POSE: 1,
                                     topics.TARGET_TWIST: 1}
    assert ctl.state is None and ctl.pose is None and ctl.twist is None
    spin_idle(5)
    assert len(rig.commands) == 2 and ctl.commands == 2   # step 0 and step 1 ms, once each
    rig.commands.pop()
    # The next stamp is answered normally.
    rig.send(2 * MS, q2, qd2, p2, v2)
    spin(lambda: len(rig.commands) == 2)
    assert ns_of(rig.commands[1]) == 2 * MS
    assert list(rig.commands[1].effort) == expected(q2, qd2, p2, v2).tau.tolist()


def test_without_diagnostics_only_the_command_is_published(make_node, probe, matched, spin):
    ctl = make_node(ImpedanceController, publish_diagnostics=False)
    assert ctl.pub_force is None and ctl.pub_terms is None
    test = probe('peer')
    r = Rig(ctl, test)
    matched(r.state, r.pose, r.twist, test.subs[topics.EFFORT_COMMAND], ctl.pub_cmd)
    assert ctl.get_publishers_info_by_topic(topics.CONTROLLER_FORCE) == []
    q, qd, p, v = CASES[1]
    r.send(0, q, qd, p, v)
    spin(lambda: len(r.commands) == 1)
    default = impedance_control(q, qd, p, v, cfg.arm_parameters(cfg.defaults()[cfg.SHARED]),
                                cfg.gains(cfg.defaults()['impedance_controller']))
    assert list(r.commands[0].effort) == default.tau.tolist()
