"""The bag player in a real browser: a recorded run (with a live change) played without
ROS, scrubbed on its time slider, the scene the page holds read back."""
from __future__ import annotations

import re
import subprocess
import time

import numpy as np
import pytest
from browsing import BIN, SceneReader, free_port

from robot_2r.analysis.bag import load_run
from robot_2r.model.arm import elbow_position, forward_kinematics

STATUS = re.compile(r't = ([0-9.]+) s · step (\d+)')


@pytest.fixture(scope='module')
def changed_bag(tmp_path_factory):
    """A 2 s contact_wall run whose stiffness is set to 300 N/m from t = 1 s."""
    import robot_2r
    bag = tmp_path_factory.mktemp('player') / 'bag'
    result = robot_2r.simulate('contact_wall', duration=2.0, bag=bag,
                               parameter_schedule={1.0: {'impedance_controller': {'stiffness': [300.0, 0.0, 0.0, 300.0]}}})
    assert result.ok, result.failure
    return bag


def _status(page, predicate, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    while True:
        m = STATUS.search(page.inner_text('body'))
        if m and predicate(float(m.group(1)), int(m.group(2))):
            return float(m.group(1)), int(m.group(2))
        assert time.monotonic() < deadline, page.inner_text('body')[:600]
        time.sleep(0.05)


def test_player_scrubbed_to_t_shows_the_state_at_t(browser, changed_bag, tmp_path, artefacts):
    """robot-2r-view BAG: the page lists the live change; a click on the time slider at
    about 3/4 of its track scrubs there, and the page then holds the arm at FK(q) of the
    bag's state at the t it shows; Play moves on; Ctrl-C closes it, exit 0."""
    from browsing import SimProcess
    port = free_port()
    proc = SimProcess.__new__(SimProcess)
    proc.err = tmp_path / 'view.err'
    proc.proc = subprocess.Popen([str(BIN / 'robot-2r-view'), str(changed_bag), '--port', str(port)],
                                 stdout=subprocess.PIPE, stderr=proc.err.open('w'), text=True)
    try:
        proc.wait_for('view on', 60)
        page = browser.new_page(viewport={'width': 1280, 'height': 800})
        scene = SceneReader(page)
        page.goto(f'http://127.0.0.1:{port}/')
        _status(page, lambda t, k: k == 0)
        text = page.inner_text('body')
        assert 'impedance_controller.stiffness' in text and '300.0' in text, text[:800]
        track = page.locator('.mantine-Slider-root').first
        box = track.bounding_box(timeout=60_000)
        page.mouse.click(box['x'] + 0.75 * box['width'], box['y'] + box['height'] / 2)
        t, k = _status(page, lambda t, k: k > 0)
        time.sleep(0.5)
        nodes = {name: dict(props) for name, props in scene.nodes.items()}
        page.screenshot(path=str(artefacts / 'view-player.png'), timeout=120_000)
        run = load_run(changed_bag)
        assert 1.2 < t < 1.8, t   # about 3/4 of the way along 0..2 s
        row = int(np.searchsorted(run.stamp_ns, k * 1_000_000))
        assert run.stamp_ns[row] == k * 1_000_000 and run.t[row] == pytest.approx(t, abs=1e-9)
        np.testing.assert_allclose(nodes['/arm/effector']['position'][:2], forward_kinematics(run.q[row], run.arm),
                                   atol=1e-9)
        np.testing.assert_allclose(nodes['/arm/elbow']['position'][:2], elbow_position(run.q[row], run.arm), atol=1e-9)
        page.get_by_role('button', name='Play').click()
        _status(page, lambda t2, k2: k2 > k)
        page.close()
    finally:
        code, _ = SimProcess.stop(proc)
    assert code == 0, proc.stderr()


def test_view_of_something_not_a_bag_is_one_line_and_exit_2(tmp_path):
    (tmp_path / 'notabag').mkdir()
    done = subprocess.run([str(BIN / 'robot-2r-view'), str(tmp_path / 'notabag'), '--port', str(free_port())],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('robot-2r-view: error: '), done.stderr
