"""The contact_wall scenario end to end (issue 4): the real suite with the contact emulator,
read back from its bag and compared with the free run, Fig. 3.3c in numbers."""
from __future__ import annotations

import numpy as np
import pytest

from robot_2r import config as cfg
from robot_2r import sim, topics
from robot_2r.model.arm import ArmParameters, forward_kinematics, jacobian, kinetic_energy
from robot_2r.model.closed_loop import PlantSettings, simulate
from robot_2r.testing import read_bag_messages

ARM = ArmParameters()
K_WALL = 1e4
FACE_X = -0.2


def arm_path(messages):
    states = [m for _, m in messages[topics.JOINT_STATES]]
    q = np.array([m.position for m in states])
    qd = np.array([m.velocity for m in states])
    p = np.array([forward_kinematics(x, ARM) for x in q])
    v = np.array([jacobian(a, ARM) @ b for a, b in zip(q, qd)])
    return q, qd, p, v


@pytest.fixture(scope='module')
def wall(wall_bag):
    messages = read_bag_messages(wall_bag)
    q, qd, p, v = arm_path(messages)
    state = np.array([(m.vector.x, m.vector.y, m.vector.z) for _, m in messages[topics.CONTACT_STATE]])
    wrench = np.array([(m.wrench.force.x, m.wrench.force.y) for _, m in messages[topics.CONTACT_WRENCH]])
    push = np.array([(m.wrench.force.x, m.wrench.force.y) for _, m in messages[topics.CONTROLLER_FORCE]])
    ext = np.array([m.effort for _, m in messages[topics.EXTERNAL_EFFORT]])
    in_contact = state[:, 2] == 1.0
    edges = np.flatnonzero(np.diff(in_contact.astype(int))) + 1
    return dict(messages=messages, q=q, qd=qd, p=p, v=v, pen=state[:, 0], in_contact=in_contact,
                wrench=wrench, push=push, ext=ext, touches=edges[0::2], releases=edges[1::2])


@pytest.fixture(scope='module')
def free_p(free_bag):
    return arm_path(read_bag_messages(free_bag))[2]


def test_contact_happens_each_period_and_ends(wall):
    # the target ellipse reaches x = -0.2 m at t = acos(-2/3)/pi = 0.732 s, and every 2 s
    touches = wall['touches'] * 1e-3
    releases = wall['releases'] * 1e-3
    assert len(touches) == 5 and len(releases) == 5
    np.testing.assert_allclose(np.diff(touches), 2.0, atol=0.01)
    assert 0.73 < touches[0] < 0.76
    assert np.all(releases - touches > 0.3)


def test_wrench_is_nonzero_exactly_while_the_tip_is_at_or_past_the_face(wall):
    x = wall['p'][:, 0]
    loaded = np.linalg.norm(wall['wrench'], axis=1) > 0.0
    assert loaded.sum() > 1000
    assert np.all(x[loaded] <= FACE_X)
    assert np.all(loaded[x < FACE_X - 1e-9])
    np.testing.assert_allclose(wall['pen'], np.maximum(0.0, FACE_X - x), atol=1e-15)
    assert np.all(wall['wrench'][:, 0] >= 0.0)  # the wall only pushes, along +x


def test_penetration_stays_near_the_static_estimate(wall):
    """While sliding (from 0.1 s after touch to 20 ms before release) the penetration equals,
    within 0.5 mm, the static estimate -F_x/k of the controller's push F into the wall; over
    the whole contact, including the impact, it stays below 11 mm (max Fn / k = 10.75 mm)."""
    pen, push = wall['pen'], wall['push']
    for a, b in zip(wall['touches'], wall['releases']):
        s = slice(a + 100, b - 20)
        assert np.max(np.abs(pen[s] - (-push[s, 0] / K_WALL))) < 5e-4
    assert pen.max() < 0.011
    assert pen.max() <= wall['wrench'][:, 0].max() / K_WALL + 5e-4


def test_tip_slides_along_the_face_and_leaves_it(wall):
    p = wall['p']
    for a, b in zip(wall['touches'], wall['releases']):
        x, y = p[a:b, 0], p[a:b, 1]
        assert np.all(np.abs(x - FACE_X) < 0.011)       # on the face, within the penetration
        assert y.max() - y.min() > 0.08                   # travelling along it
        assert p[b + 200, 0] > FACE_X + 0.05              # and gone again when the target swings back


def test_path_equals_the_free_run_before_touch_and_rejoins_it_after(wall, free_p):
    d = np.linalg.norm(wall['p'] - free_p, axis=1)
    first = wall['touches'][0]
    assert d[:first].max() == 0.0
    assert d[first + 50] > 1e-3                            # the wall really deflects the path
    for release, next_touch in zip(wall['releases'][:-1], wall['touches'][1:]):
        assert d[release + 1000] < 5e-4                  # within 0.5 mm one second after leaving
        assert d[next_touch - 1] < 5e-5                  # and within 0.05 mm by the next touch
    assert d[-1] < 2e-3                                  # the last release, 0.84 s before the end


def test_plant_applies_jt_f_of_the_contact_node_force(wall):
    jt_f = np.array([jacobian(q, ARM).T @ f for q, f in zip(wall['q'], wall['wrench'])])
    np.testing.assert_array_equal(wall['ext'][0], [0.0, 0.0])
    np.testing.assert_allclose(wall['ext'][1:], jt_f[:-1], rtol=0, atol=1e-12)
    assert np.abs(jt_f).max() > 10.0


def test_suite_equals_the_monolithic_loop_with_contact(wall):
    from robot_2r.model.contact import ContactParameters, HalfPlane
    config = cfg.load(scenario='contact_wall')
    ref = simulate(settings=PlantSettings(arm=ARM), ellipse=cfg.ellipse(config['trajectory_generator']),
                   gains=cfg.gains(config['impedance_controller']), steps=10_000,
                   contact=(HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0)), ContactParameters()))
    p_ref = np.array([forward_kinematics(q, ARM) for q in ref['q']])
    assert np.max(np.linalg.norm(wall['p'] - p_ref, axis=1)) <= 1e-9
    np.testing.assert_allclose(wall['wrench'], ref['wrench'], rtol=0, atol=1e-9)


def ik(x: float, y: float) -> list[float]:
    c2 = (x * x + y * y - ARM.l1 ** 2 - ARM.l2 ** 2) / (2 * ARM.l1 * ARM.l2)
    q2 = float(np.arccos(c2))
    q1 = float(np.arctan2(y, x) - np.arctan2(ARM.l2 * np.sin(q2), ARM.l1 + ARM.l2 * np.cos(q2)))
    return [q1, q2]


def test_pressed_into_the_wall_the_energy_never_grows(tmp_path):
    """Target fixed 5 cm inside the wall; the arm starts at rest with the tip 1 cm in. The
    storage V = kinetic energy + controller spring 0.5 e^T K e + contact spring 0.5 k delta^2
    (gravity is compensated, so its potential cancels against tau_g's work) must not grow.
    Holding the 1e4 N/m spring force for 1 ms can create up to 0.5 k (delta step)^2 per step
    (about 3e-6 J on the first, fastest step): the bound is 1e-5 J per step and overall, and
    the contact alone must give back no more energy than it stored (the same bound)."""
    target = (-0.25, 0.5)
    params = tmp_path / 'pressed.yaml'
    params.write_text(
        f'plant:\n  ros__parameters:\n    initial_position: {ik(-0.21, 0.5)}\n'
        + 'trajectory_generator:\n  ros__parameters:\n    ax: 0.0\n    ay: 0.0\n    f: 0.0\n'
        + f'    bx: {target[0]}\n    by: {target[1]}\n')
    bag = tmp_path / 'pressed'
    assert sim.main(['--scenario', 'contact_wall', '--params-file', str(params), '--duration', '3',
                     '--bag', str(bag), '--quiet']) == 0
    messages = read_bag_messages(bag)
    q, qd, p, _ = arm_path(messages)
    pen = np.array([m.vector.x for _, m in messages[topics.CONTACT_STATE]])
    ext = np.array([m.effort for _, m in messages[topics.EXTERNAL_EFFORT]])
    assert pen[0] == pytest.approx(0.01, abs=1e-9) and pen[-1] > 1e-3   # pressed throughout
    e = np.array(target) - p
    storage = np.array([kinetic_energy(a, b, ARM) for a, b in zip(q, qd)]) \
        + 0.5 * 600.0 * np.sum(e * e, axis=1) + 0.5 * K_WALL * pen ** 2
    assert np.diff(storage).max() < 1e-5
    assert storage.max() <= storage[0] + 1e-5
    assert storage[-1] < 0.8 * storage[0]                 # and it really dissipates
    work_on_arm = np.cumsum(np.sum(ext[1:] * np.diff(q, axis=0), axis=1))
    contact_energy = 0.5 * K_WALL * pen[1:] ** 2 + work_on_arm - 0.5 * K_WALL * pen[0] ** 2
    assert contact_energy.max() < 1e-5


@pytest.mark.parametrize('scenario', ['contact_box', 'contact_disk'])
def test_box_and_disk_scenarios_touch_push_out_and_match_the_monolithic_loop(tmp_path, scenario):
    """The other two shapes end to end (2 s): the tip meets the object, the wrench is non-zero
    exactly while the tip is on or inside it, pushes outward along the surface normal, and
    the path equals the pure-model loop with the same shape."""
    from robot_2r.model.contact import signed_distance
    bag = tmp_path / scenario
    assert sim.main(['--scenario', scenario, '--duration', '2', '--bag', str(bag), '--quiet']) == 0
    messages = read_bag_messages(bag)
    q, _qd, p, _v = arm_path(messages)
    wrench = np.array([(m.wrench.force.x, m.wrench.force.y) for _, m in messages[topics.CONTACT_WRENCH]])
    config = cfg.load(scenario=scenario)
    shape = cfg.contact_shape(config['contact_emulator'])
    dist, normals = zip(*(signed_distance(x, shape) for x in p))
    dist = np.array(dist)
    loaded = np.linalg.norm(wrench, axis=1) > 0.0
    assert loaded.sum() > 50
    assert np.all(dist[loaded] <= 0.0) and np.all(loaded[dist < -1e-9])
    along_normal = np.einsum('ij,ij->i', wrench, np.array(normals))
    assert np.all(along_normal[loaded] > 0.0)
    assert -dist.min() < 0.015
    ref = simulate(settings=PlantSettings(arm=ARM), ellipse=cfg.ellipse(config['trajectory_generator']),
                   gains=cfg.gains(config['impedance_controller']), steps=2000,
                   contact=(shape, cfg.contact_parameters(config['contact_emulator'])))
    p_ref = np.array([forward_kinematics(x, ARM) for x in ref['q']])
    assert np.max(np.linalg.norm(p - p_ref, axis=1)) <= 1e-9
