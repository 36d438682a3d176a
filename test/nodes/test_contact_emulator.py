"""contact_emulator: answers each /joint_states t_k with the penalty force of the object on
point C (zero out of contact) and /contact/state, stamped t_k; the object is latched."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import Vector3Stamped, WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from robot_2r import config as cfg  # noqa: E402
from robot_2r import topics  # noqa: E402
from robot_2r.model.arm import end_effector_mobility, forward_kinematics, jacobian  # noqa: E402
from robot_2r.model.contact import contact_force, signed_distance  # noqa: E402
from robot_2r.model.simtime import NS_PER_S  # noqa: E402
from robot_2r.nodes.contact_emulator import ContactEmulator  # noqa: E402
from robot_2r.topics import LATCHED_QOS  # noqa: E402

MS = 1_000_000
DT = 2 * MS   # the emulator's dt below: its step grid
CONTACT = dict(stiffness=5e3, damping=20.0, friction=0.4, slip_velocity=2e-3, damping_depth=2e-3,
               dt=0.002)
SHAPES = {
    'half_plane': dict(shape='half_plane', point=[-0.2, 0.0], normal=[1.0, 0.0]),
    'disk': dict(shape='disk', center=[0.0, 0.6], radius=0.12),
    'box': dict(shape='box', center=[0.55, 0.2], half_extents=[0.1, 0.08]),
}


def state_msg(ns, q, qd, names=('joint1', 'joint2')) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
    msg.name = list(names)
    msg.position = [float(v) for v in q]
    msg.velocity = [float(v) for v in qd]
    return msg


def ns_of(msg) -> int:
    return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec


def q_reaching(point, arm) -> tuple[float, float]:
    """Elbow-down inverse kinematics of point C."""
    x, y = point
    c2 = (x * x + y * y - arm.l1 ** 2 - arm.l2 ** 2) / (2 * arm.l1 * arm.l2)
    q2 = math.acos(max(-1.0, min(1.0, c2)))
    q1 = math.atan2(y, x) - math.atan2(arm.l2 * math.sin(q2), arm.l1 + arm.l2 * math.cos(q2))
    return q1, q2


def inside_point(kind: str) -> tuple[float, float]:
    """A point a few mm inside each object (within reach of the default arm)."""
    return {'half_plane': (-0.207, 0.35), 'disk': (0.0, 0.6 - 0.12 + 0.004),
            'box': (0.55 - 0.1 + 0.003, 0.2)}[kind]


@pytest.fixture(params=sorted(SHAPES))
def rig(request, make_node, probe, matched):
    params = SHAPES[request.param] | CONTACT
    emu = make_node(ContactEmulator, **params)
    test = probe('contact_peer')
    states = test.pub(topics.JOINT_STATES, JointState)
    wrenches = test.listen(topics.CONTACT_WRENCH, WrenchStamped)
    contact = test.listen(topics.CONTACT_STATE, Vector3Stamped)
    matched(states, *test.subs.values(), emu.pub_wrench, emu.pub_state)
    return request.param, params, emu, states, wrenches, contact


def expected(params, q, qd):
    """The model's contact force at the state, sampled for a force held over dt."""
    arm = cfg.arm_parameters(cfg.defaults()[cfg.SHARED])
    return contact_force(forward_kinematics(q, arm), jacobian(q, arm) @ np.asarray(qd),
                         cfg.contact_shape(params), cfg.contact_parameters(params),
                         mobility=end_effector_mobility(q, arm), dt=params['dt'])


def test_zero_wrench_out_of_contact_and_penalty_force_in_contact(rig, spin):
    kind, params, emu, states, wrenches, contact = rig
    arm = cfg.arm_parameters(cfg.defaults()[cfg.SHARED])
    q_in = q_reaching(inside_point(kind), arm)
    cases = [((0.0, 0.0), (0.0, 0.0)),                 # C at (0.8, 0): far from every object
             (q_in, (0.0, 0.0)),                       # inside, at rest: spring only
             (q_in, (0.6, -0.4)),                      # inside and moving: damping, friction
             (q_in, (0.02, -0.01)),                    # inside, creeping
             ((1.2, -0.3), (2.0, 1.0))]
    for i, (q, qd) in enumerate(cases):
        ns = i * DT   # 0, dt, 2 dt, ...: the step grid
        states.publish(state_msg(ns, q, qd))
        spin(lambda: len(wrenches) > i and len(contact) > i)
        result = expected(params, q, qd)
        w, c = wrenches[i], contact[i]
        assert ns_of(w) == ns_of(c) == ns
        assert w.header.frame_id == 'base' and c.header.frame_id == 'base'
        f, t = w.wrench.force, w.wrench.torque
        assert (f.x, f.y, f.z) == (result.force[0], result.force[1], 0.0)
        assert (t.x, t.y, t.z) == (0.0, 0.0, 0.0)
        assert (c.vector.x, c.vector.y, c.vector.z) == (
            result.penetration, result.distance, 1.0 if result.in_contact else 0.0)
    # The cases are what they claim to be.
    assert contact[0].vector.z == 0.0 and wrenches[0].wrench.force.x == 0.0 \
        and wrenches[0].wrench.force.y == 0.0 and contact[0].vector.y > 0.0
    assert contact[1].vector.z == 1.0 and contact[1].vector.x > 0.0
    distance, normal = signed_distance(forward_kinematics(q_in, arm), cfg.contact_shape(params))
    f_rest = np.array([wrenches[1].wrench.force.x, wrenches[1].wrench.force.y])
    assert np.allclose(f_rest, CONTACT['stiffness'] * -distance * normal, rtol=1e-9, atol=1e-12)
    assert emu.contact_steps == sum(1 for m in contact if m.vector.z == 1.0)
    assert emu.rejections.counts == {}
    # Off the step grid, or skipping ahead of the next step: refused, counted, unanswered.
    nxt = len(cases) * DT
    states.publish(state_msg(nxt + MS, (0.0, 0.0), (0.0, 0.0)))      # off the grid
    states.publish(state_msg(nxt + DT, (0.0, 0.0), (0.0, 0.0)))      # one step ahead
    states.publish(state_msg(nxt, (0.0, 0.0), (0.0, 0.0)))           # the next step
    spin(lambda: len(wrenches) > len(cases) and len(contact) > len(cases))
    assert [ns_of(m) for m in wrenches] == [ns_of(m) for m in contact] == \
        [i * DT for i in range(len(cases) + 1)]
    assert emu.rejections.counts == {topics.JOINT_STATES: 2}


def test_bad_or_old_states_are_rejected_without_an_answer(rig, spin):
    kind, params, emu, states, wrenches, contact = rig
    states.publish(state_msg(0, (0.3, 0.1), (0.0, 0.0)))
    states.publish(state_msg(DT, (0.1, 0.2), (0.0, 0.0)))
    spin(lambda: len(wrenches) == 2 and len(contact) == 2)
    # A repeat of the answered stamp (the plant re-announcing it) gets the same answer again,
    # not a new one from its other values, and is not counted.
    states.publish(state_msg(DT, (0.3, 0.9), (1.0, 0.0)))
    spin(lambda: len(wrenches) == 3 and len(contact) == 3)
    assert contact[2] == contact[1]
    assert wrenches[2] == wrenches[1]
    wrenches.pop()
    contact.pop()
    for bad in (state_msg(0, (0.1, 0.2), (0.0, 0.0)),               # from the past
                state_msg(2 * DT, (math.nan, 0.2), (0.0, 0.0)),
                state_msg(2 * DT, (0.1, 0.2), (0.0, 0.0, 1.0)),
                state_msg(2 * DT, (0.1, 0.2), (0.0, 0.0), names=('a', 'b'))):
        states.publish(bad)
    states.publish(state_msg(2 * DT, (0.3, 0.2), (0.1, 0.0)))
    spin(lambda: len(wrenches) == 3 and len(contact) == 3)
    assert [ns_of(m) for m in wrenches] == [0, DT, 2 * DT]
    assert emu.rejections.counts == {topics.JOINT_STATES: 4}


def test_object_marker_is_latched_for_a_late_subscriber(rig, probe, spin):
    kind, params, emu, states, wrenches, contact = rig
    late = probe('late_viewer')        # created after the emulator published the marker
    markers = late.listen(topics.CONTACT_MARKERS, MarkerArray, LATCHED_QOS)
    spin(lambda: len(markers) == 1, what='the latched marker array')
    [marker] = markers[0].markers
    assert marker.header.frame_id == 'base'
    assert marker.action == Marker.ADD
    assert marker.type == (Marker.CYLINDER if kind == 'disk' else Marker.CUBE)
    assert marker.color.a > 0.0 and marker.scale.z > 0.0
    if kind == 'disk':
        assert (marker.pose.position.x, marker.pose.position.y) == (0.0, 0.6)
        assert marker.scale.x == marker.scale.y == pytest.approx(0.24)
    if kind == 'box':
        assert (marker.pose.position.x, marker.pose.position.y) == (0.55, 0.2)
        assert (marker.scale.x, marker.scale.y) == pytest.approx((0.2, 0.16))


def test_without_diagnostics_only_the_wrench_answers(make_node, probe, matched, spin):
    """publish_diagnostics false: no /contact/state writer at all, the same wrench."""
    params = SHAPES['half_plane'] | CONTACT
    emu = make_node(ContactEmulator, publish_diagnostics=False, **params)
    test = probe('contact_peer')
    states = test.pub(topics.JOINT_STATES, JointState)
    wrenches = test.listen(topics.CONTACT_WRENCH, WrenchStamped)
    matched(states, test.subs[topics.CONTACT_WRENCH], emu.pub_wrench)
    assert emu.pub_state is None
    assert test.count_publishers(topics.CONTACT_STATE) == 0
    arm = cfg.arm_parameters(cfg.defaults()[cfg.SHARED])
    q_in = q_reaching(inside_point('half_plane'), arm)
    states.publish(state_msg(0, q_in, (0.6, -0.4)))
    spin(lambda: len(wrenches) == 1)
    f = wrenches[0].wrench.force
    result = expected(params, q_in, (0.6, -0.4))
    assert result.in_contact and (f.x, f.y) == (result.force[0], result.force[1])
