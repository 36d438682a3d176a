"""The outside watcher (``ROS_DOMAIN_ID=N robot-2r-view``) in a real browser: it draws the
run's own configuration, read from the live nodes' parameter services, and follows a live
change of it; the run and the watcher are processes of their own on one domain."""
from __future__ import annotations

import os
import subprocess
import time

import numpy as np
from browsing import BIN, free_port, wait_status

from robot_2r import config as cfg
from robot_2r.domain import DomainLock
from robot_2r.model.arm import ArmParameters
from robot_2r.view import scene

PARAMS = '''\
/**:
  ros__parameters:
    l1: 0.45
    l2: 0.35
trajectory_generator:
  ros__parameters:
    ax: 0.25
    ay: 0.15
    bx: 0.05
    by: 0.45
contact_emulator:
  ros__parameters:
    point: [-0.25, 0.1]
    normal: [0.8, 0.6]
'''


def _segments(nodes: dict, name: str) -> np.ndarray:
    return np.asarray(nodes[name]['points'], dtype=float).reshape(-1, 2, 3)


def _wait_for(page, predicate, timeout: float, what: str) -> None:
    """Wait for ``predicate()``, letting Playwright take the page's WebSocket frames
    meanwhile (its sync API delivers events only inside its own calls, not in a sleep)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, what
        page.wait_for_timeout(50)


def _ellipse_shown(nodes: dict, ellipse) -> bool:
    want = scene.ellipse_points(ellipse)
    if '/target/ellipse' not in nodes or 'points' not in nodes['/target/ellipse']:
        return False
    got = _segments(nodes, '/target/ellipse')
    return got.shape[0] == len(want) - 1 and np.allclose(got[:, 0], want[:-1], atol=1e-6)


def test_watcher_draws_the_runs_own_ellipse_object_and_links(open_page, sim, tmp_path, artefacts):
    """A free-running contact_wall run with a non-default ellipse, wall and link lengths;
    robot-2r-view on its domain: the page's ellipse and object equal the run's (read from
    /trajectory_generator and /contact_emulator), its links are as long as /plant's l1, l2;
    a live change of the ellipse's ax (robot-2r-ros param set) is drawn once it takes
    effect; the run was never held (it stops on its Ctrl-C, exit 130); the watcher's
    Ctrl-C is exit 0."""
    params = tmp_path / 'params.yaml'
    params.write_text(PARAMS)
    config = cfg.load(scenario='contact_wall', params_files=[str(params)])
    ellipse, wall = cfg.ellipse(config['trajectory_generator']), cfg.contact_shape(config['contact_emulator'])
    lock = DomainLock(use_env=False)
    try:
        env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
        run = sim('--scenario', 'contact_wall', '--params-file', str(params), '--real-time', '1', '--duration', '0',
                  '--no-bag', env=env)
        run.wait_for('ROS_DOMAIN_ID=', 60)
        port = free_port()
        view = sim('--port', str(port), env=env, program='robot-2r-view')
        view.wait_for('view on', 60)
        page, reader = open_page(f'http://127.0.0.1:{port}/')
        wait_status(page, lambda t, k, text: t > 0.2 and k > 0, 90)
        _wait_for(page, lambda: _ellipse_shown(reader.nodes, ellipse), 30, 'the run\'s ellipse on the page')
        _wait_for(page, lambda: 'points' in reader.nodes.get('/object', {}), 30, 'the object on the page')
        want = scene.outline_segments(scene.object_outline(wall), wall)
        np.testing.assert_allclose(_segments(reader.nodes, '/object'), want, atol=1e-6)
        assert reader.nodes['/object'].get('visible', True)
        links = _segments(reader.nodes, '/arm/links')
        arm = ArmParameters(l1=0.45, l2=0.35)
        lengths = np.linalg.norm(links[:, 1] - links[:, 0], axis=1)
        np.testing.assert_allclose(lengths, (arm.l1, arm.l2), atol=1e-6)
        done = subprocess.run([str(BIN / 'robot-2r-ros'), 'param', 'set', '/trajectory_generator', 'ax', '0.2'],
                              capture_output=True, text=True, timeout=60, env=env)
        assert done.returncode == 0, done.stdout + done.stderr
        changed = cfg.ellipse({**config['trajectory_generator'], 'ax': 0.2})
        _wait_for(page, lambda: _ellipse_shown(reader.nodes, changed), 30, 'the changed ellipse on the page')
        assert run.proc.poll() is None, run.stderr()
        code, _ = run.stop()
        assert code == 130, run.stderr()
        # the run stopped, its last state stays drawn: a still scene to keep (a moving one,
        # drawn 30 times a second in software WebGL, came out pale and smeared)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(artefacts / 'view-watcher.png'), timeout=120_000)
        code, _ = view.stop()
        assert code == 0, view.stderr()
    finally:
        lock.release()
