"""The page of a run in processes (``robot-2r-sim --view --mode processes``) in a real
browser: drawn from the domain, paused, stepped and paced over the view's channel to the
plant's process, its parameters steered over the nodes' services; its bag is the bag of
the same run without the view."""
from __future__ import annotations

import json
import subprocess
import time

import numpy as np
from browsing import BIN, assert_same_messages, choose_pace, enter, free_port, status, wait_for_word, wait_status

from robot_2r import topics
from robot_2r.analysis.bag import load_run

DT = 0.001


def test_processes_run_pauses_steps_and_paces_and_changes_no_message(open_page, sim, tmp_path, artefacts):
    """contact_wall in processes, started paused: the page shows the held step, Step
    advances it by one dt, at 0.1x it runs, paused it holds simulation time for 2 s of
    wall time, at max it finishes; the bag equals a processes run's without the view,
    message for message, byte for byte at the same bag time."""
    port = free_port()
    viewed = tmp_path / 'viewed'
    run = sim('--scenario', 'contact_wall', '--mode', 'processes', '--duration', '4', '--bag', str(viewed),
              '--view', '--view-port', str(port), '--view-paused')
    run.wait_for(f'view on http://127.0.0.1:{port}/', 60)
    page, _ = open_page(f'http://127.0.0.1:{port}/')
    # t_0 shows unless the view's best-effort reader matched the plant after it was sent
    # (the status then says no state was heard): a step shows the next
    page.get_by_text('paused').first.wait_for(timeout=90_000)
    page.get_by_role('button', name='Step').click()
    _, k0, _ = wait_status(page, lambda t, k, text: k >= 1, 60)
    page.get_by_role('button', name='Step').click()
    t1, k1, _ = wait_status(page, lambda t, k, text: k != k0, 60)
    assert k1 == k0 + 1 and abs(t1 - k1 * DT) < 1e-9
    choose_pace(page, '1x', '0.1x')
    page.get_by_role('button', name='Resume').click()
    wait_status(page, lambda t, k, text: t > 0.1 and 'running at 0.1x' in text, 60)
    page.get_by_role('button', name='Pause').click()
    wait_status(page, lambda t, k, text: 'paused' in text, 60)
    time.sleep(0.5)   # the state the pause holds has reached the page
    held = status(page)[:2]
    time.sleep(2.0)
    assert status(page)[:2] == held, 'simulation time moved while paused'
    page.screenshot(path=str(artefacts / 'view-processes.png'), timeout=120_000)
    page.get_by_role('button', name='Step').click()
    t2, k2, _ = wait_status(page, lambda t, k, text: k != held[1], 60)
    assert k2 == held[1] + 1
    choose_pace(page, '0.1x', 'max')
    page.get_by_role('button', name='Resume').click()
    wait_status(page, lambda t, k, text: 'finished' in text, 90)
    code, _ = run.stop()
    assert code == 0, run.stderr()
    reference = tmp_path / 'reference'
    done = subprocess.run([str(BIN / 'robot-2r-sim'), '--scenario', 'contact_wall', '--mode', 'processes',
                           '--duration', '4', '--quiet', '--bag', str(reference)],
                          capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    a = assert_same_messages(viewed, reference)
    assert len(a[topics.JOINT_STATES]) == 4000


def test_processes_run_takes_a_stiffness_set_from_the_page(open_page, sim, tmp_path):
    """In processes, a stiffness typed into the page while paused is accepted by the
    controller's process and recorded once on /robot_2r/parameter_changes; the free
    scenario has no contact emulator, and the page draws the ellipse and no object."""
    port = free_port()
    bag_path = tmp_path / 'bag'
    run = sim('--scenario', 'free', '--mode', 'processes', '--duration', '2', '--bag', str(bag_path), '--view',
              '--view-port', str(port), '--view-paused')
    run.wait_for('view on', 60)
    page, scene = open_page(f'http://127.0.0.1:{port}/')
    page.get_by_text('paused').first.wait_for(timeout=90_000)
    field = page.locator('input[value="[600.0, 0.0, 0.0, 600.0]"]').element_handle(timeout=60_000)
    enter(field, '[250.0, 0.0, 0.0, 250.0]')
    wait_for_word(page, 'accepted', time.monotonic() + 30)
    choose_pace(page, '1x', 'max')
    page.get_by_role('button', name='Resume').click()
    wait_status(page, lambda t, k, text: 'finished' in text, 90)
    deadline = time.monotonic() + 30
    while len(scene.nodes.get('/target/ellipse', {}).get('points', ())) < 120 * 2 * 3:   # 120 segments: not the placeholder
        assert time.monotonic() < deadline, 'no ellipse on the page'
        page.wait_for_timeout(50)   # Playwright delivers the page's frames only inside its own calls
    assert not np.any(np.asarray(scene.nodes['/object']['points'], dtype=float)), 'an object drawn with none in the run'
    assert run.stop()[0] == 0, run.stderr()
    changes = [c for c in load_run(bag_path).parameter_changes if c['name'] == 'stiffness']
    assert len(changes) == 1 and changes[0]['new'] == json.loads('[250.0, 0.0, 0.0, 250.0]'), changes
