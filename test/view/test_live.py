"""The live page of a run, in a real browser (headless Chromium driven by Playwright):
robot-2r-sim --view as a process, the page's scene read back from what its WebSocket
carried, its status and notices from the page's text, the bag read back afterwards."""
from __future__ import annotations

import socket
import subprocess
import time

import numpy as np
import pytest
from browsing import BIN, assert_same_messages, choose_pace, enter, free_port, status, wait_for_word, wait_status

from robot_2r import topics
from robot_2r.analysis.bag import load_run
from robot_2r.model.arm import ArmParameters, elbow_position, forward_kinematics

DT = 0.001


def _assert_arm_is_fk(nodes: dict, q, arm: ArmParameters) -> None:
    """The page's arm (``nodes``: SceneReader.nodes) is FK(q): elbow B, effector C, links."""
    c = np.array(nodes['/arm/effector']['position'][:2])
    b = np.array(nodes['/arm/elbow']['position'][:2])
    np.testing.assert_allclose(c, forward_kinematics(q, arm), atol=1e-9)
    np.testing.assert_allclose(b, elbow_position(q, arm), atol=1e-9)
    links = np.asarray(nodes['/arm/links']['points'], dtype=float).reshape(-1, 3)
    np.testing.assert_allclose(links[-1, :2], forward_kinematics(q, arm), atol=1e-6)  # float32 on the wire


def test_page_pauses_steps_and_draws_the_bag_state_and_changes_no_message(open_page, sim, tmp_path, artefacts):
    """Page loads and connects; the pace picked on the page paces the run; paused,
    simulation time holds for 2 s of wall time; one step advances it by one dt; the arm the
    page holds (elbow, effector, links) is FK(q) of the bag's state at the step it shows (a
    screenshot kept); and the run's bag, browser attached, paced, paused, stepped, equals a
    run's without the view message for message, byte for byte at the same bag time."""
    port = free_port()
    viewed = tmp_path / 'viewed'
    run = sim('--scenario', 'contact_wall', '--duration', '6', '--bag', str(viewed), '--view', '--view-port', str(port),
              '--view-paused')
    run.wait_for(f'view on http://127.0.0.1:{port}/', 60)
    page, scene = open_page(f'http://127.0.0.1:{port}/')
    wait_status(page, lambda t, k, text: 'paused' in text, 60)
    # at 0.1x the 6 s run lasts a minute: a Pause that a slow browser delivers late still
    # lands before the end
    choose_pace(page, '1x', '0.1x')
    page.get_by_role('button', name='Resume').click()
    wait_status(page, lambda t, k, text: t > 0.2 and 'running at 0.1x' in text, 30)
    page.get_by_role('button', name='Pause').click()
    wait_status(page, lambda t, k, text: 'paused' in text, 60)
    time.sleep(0.3)   # the last frame before the pause has reached the page
    t0, k0, _ = status(page)
    time.sleep(2.0)
    t1, k1, _ = status(page)
    assert (t1, k1) == (t0, k0), 'simulation time moved while paused'
    shown = {name: dict(props) for name, props in scene.nodes.items()}
    page.screenshot(path=str(artefacts / 'view-live.png'), timeout=120_000)
    page.get_by_role('button', name='Step').click()
    t2, k2, _ = wait_status(page, lambda t, k, text: k != k0, 60)
    assert k2 == k0 + 1 and t2 == pytest.approx(t0 + DT, abs=1e-9)
    time.sleep(0.3)
    stepped = {name: dict(props) for name, props in scene.nodes.items()}
    choose_pace(page, '0.1x', 'max')
    page.get_by_role('button', name='Resume').click()
    wait_status(page, lambda t, k, text: 'finished' in text, 60)
    code, out = run.stop()
    assert code == 0, run.stderr()
    bag = load_run(viewed)
    arm = bag.arm
    for k, nodes in ((k0, shown), (k2, stepped)):
        row = int(np.searchsorted(bag.stamp_ns, round(k * DT * 1e9)))
        assert bag.stamp_ns[row] == round(k * DT * 1e9)
        _assert_arm_is_fk(nodes, bag.q[row], arm)
    assert (artefacts / 'view-live.png').stat().st_size > 10_000
    reference = tmp_path / 'reference'
    done = subprocess.run([str(BIN / 'robot-2r-sim'), '--scenario', 'contact_wall', '--duration', '6', '--quiet',
                           '--bag', str(reference)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    a = assert_same_messages(viewed, reference)
    assert len(a[topics.JOINT_STATES]) == 6000


def test_stiffness_set_from_the_page_applies_from_a_recorded_step(open_page, sim, tmp_path):
    """The controller's stiffness typed into the page: a bad one is refused and the page
    says why; a good one is accepted, recorded on /robot_2r/parameter_changes, and the
    controller's force F = K (p~ - p) + D (v~ - v) uses it from exactly that step."""
    port = free_port()
    bag_path = tmp_path / 'bag'
    run = sim('--scenario', 'free', '--duration', '3', '--bag', str(bag_path), '--view', '--view-port', str(port),
              '--view-paused')
    run.wait_for('view on', 60)
    page, _ = open_page(f'http://127.0.0.1:{port}/')
    wait_status(page, lambda t, k, text: 'paused' in text, 60)
    page.get_by_role('button', name='Step').click()
    wait_status(page, lambda t, k, text: k == 1, 30)
    field = page.locator('input[value="[600.0, 0.0, 0.0, 600.0]"]').element_handle(timeout=60_000)
    enter(field, '[-100.0, 0.0, 0.0, 600.0]')
    deadline = time.monotonic() + 15
    wait_for_word(page, 'refused', deadline)
    text = page.inner_text('body')
    assert 'impedance_controller.stiffness' in text and 'positive definite' in text, text[:800]
    enter(field, '[250.0, 0.0, 0.0, 250.0]')
    wait_for_word(page, 'accepted', deadline)
    page.get_by_role('button', name='Resume').click()
    wait_status(page, lambda t, k, text: 'finished' in text, 60)
    assert run.stop()[0] == 0, run.stderr()
    bag = load_run(bag_path)
    changes = [c for c in bag.parameter_changes if c['name'] == 'stiffness']
    assert len(changes) == 1 and changes[0]['new'] == [250.0, 0.0, 0.0, 250.0], bag.parameter_changes
    s = int(np.searchsorted(bag.stamp_ns, changes[0]['stamp_ns']))
    assert 0 < s < bag.n - 1
    arm = bag.arm
    from robot_2r.model.arm import jacobian

    def force(k, stiffness):
        p = forward_kinematics(bag.q[k], arm)
        v = jacobian(bag.q[k], arm) @ bag.qd[k]
        return stiffness * (bag.p_target[k] - p) + 100.0 * (bag.v_target[k] - v)
    np.testing.assert_allclose(bag.force[s - 1], force(s - 1, 600.0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(bag.force[s], force(s, 250.0), rtol=1e-9, atol=1e-9)


def test_port_in_use_is_one_line_and_exit_2_before_any_node(tmp_path):
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        done = subprocess.run([str(BIN / 'robot-2r-sim'), '--duration', '1', '--bag', str(tmp_path / 'b'),
                               '--view', '--view-port', str(port)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('robot-2r-sim: error: --view-port:') and str(port) in lines[0], done.stderr
    assert not (tmp_path / 'b').exists()


def _pace_achieved(page, seconds: float) -> float:
    """Simulation time over wall time the page's status shows across ``seconds`` s of wall
    time (the first and last status read, each timed where it was read)."""
    t0, _, _ = status(page)
    w0 = time.monotonic()
    while time.monotonic() - w0 < seconds:
        time.sleep(0.1)
    t1, _, _ = status(page)
    return (t1 - t0) / (time.monotonic() - w0)


def test_free_running_pace_is_set_from_the_page(open_page, sim, tmp_path):
    """robot-2r-sim --real-time 1 --view: the page's Pace sets a free-running run's pace:
    simulated time advances at about 0.1x and 0.5x real time when they are picked (never
    faster; a loaded machine may fall somewhat behind), and faster again at 'max'."""
    port = free_port()
    run = sim('--scenario', 'free', '--real-time', '1', '--duration', '0', '--no-bag', '--view', '--view-port',
              str(port))
    run.wait_for('view on', 60)
    page, _ = open_page(f'http://127.0.0.1:{port}/')
    wait_status(page, lambda t, k, text: t > 0.5 and 'running at 1x' in text, 90)
    achieved = {}
    for current, pace in (('1x', '0.1x'), ('0.1x', '0.5x'), ('0.5x', 'max')):
        choose_pace(page, current, pace)
        wait_status(page, lambda t, k, text: f'running at {pace}' in text if pace != 'max'
                    else '· running' in text and 'running at' not in text, 30)
        _pace_achieved(page, 0.5)   # the new pace settled
        achieved[pace] = _pace_achieved(page, 4.0)
    assert 0.06 < achieved['0.1x'] < 0.12, achieved
    assert 0.3 < achieved['0.5x'] < 0.6, achieved
    assert achieved['max'] > 1.5 * achieved['0.5x'], achieved
    code, out = run.stop()
    assert code == 130, run.stderr()
    assert 'of 1x asked, then as fast as it goes' in out, out   # the summary says what the page chose
