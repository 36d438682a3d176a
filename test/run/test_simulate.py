"""robot_2r.simulate: one call does what robot-2r-sim does."""
from __future__ import annotations

import json

import pytest

pytest.importorskip('rclpy')

import robot_2r  # noqa: E402
from robot_2r import config as cfg  # noqa: E402
from robot_2r import sim  # noqa: E402
from robot_2r.nodes.plant import Plant  # noqa: E402
from robot_2r.testing import message_fields, read_bag_messages  # noqa: E402


def _payloads(bag):
    return {topic: [(ns, message_fields(msg)) for ns, msg in messages]
            for topic, messages in read_bag_messages(bag).items()}


def test_simulate_records_what_the_cli_records(tmp_path, capfd):
    """The same scenario through robot_2r.simulate and through robot-2r-sim: the same
    summary figures and the same bag, message by message."""
    result = robot_2r.simulate('contact_wall', duration=0.3, bag=tmp_path / 'api')
    assert result.ok and result.steps == 300 and result.failure is None
    assert result.bag == tmp_path / 'api' and (result.bag / 'metadata.yaml').is_file()
    assert result.real_time_factor > 0 and 0 < result.rms_tracking_error < 0.5
    capfd.readouterr()
    assert sim.main(['--scenario', 'contact_wall', '--duration', '0.3', '--bag', str(tmp_path / 'cli'),
                     '--quiet', '--json']) == 0
    summary = json.loads(capfd.readouterr().out)
    assert summary['steps'] == result.steps
    assert summary['rms_tracking_error'] == result.rms_tracking_error
    assert summary['q'] == result.plant['q']
    assert _payloads(tmp_path / 'api') == _payloads(tmp_path / 'cli')


def test_a_loaded_configuration_runs_too(tmp_path):
    config = robot_2r.load(scenario='free', overrides={'plant': {'duration': 0.05}})
    result = robot_2r.simulate(config, record=False)
    assert result.ok and result.steps == 50 and result.bag is None and result.rms_tracking_error is None


def test_a_bad_configuration_raises_before_any_node_starts(tmp_path):
    config = cfg.load(scenario='free')
    config['plant']['m1'] = -1.0  # belongs under /**: caught by the schema
    with pytest.raises(robot_2r.Robot2RError, match=r'plant\.m1: unknown parameter'):
        robot_2r.simulate(config, bag=tmp_path / 'bag')
    with pytest.raises(robot_2r.Robot2RError, match=r'--duration: must be a number of seconds >= 0'):
        robot_2r.simulate('free', duration=-1.0, bag=tmp_path / 'bag')
    with pytest.raises(robot_2r.Robot2RError, match='--mode'):
        robot_2r.simulate('free', mode='threads', bag=tmp_path / 'bag')
    assert not (tmp_path / 'bag').exists()


def test_a_node_class_comes_in_as_an_argument(tmp_path):
    """A variant of the graph without patching anything: a Plant subclass that counts its
    steps takes the plant's place."""
    steps = []

    class CountingPlant(Plant):
        def advance(self, tau, force):
            steps.append(self.k)
            super().advance(tau, force)

    result = robot_2r.simulate('free', duration=0.05, record=False, node_classes={'plant': CountingPlant})
    assert result.ok and steps == list(range(50))


def test_extra_nodes_must_be_built_on_the_runs_context(tmp_path):
    import rclpy
    from rclpy.node import Node
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('mine', context=context)
    try:
        result = robot_2r.simulate('free', duration=0.05, record=False, extra_nodes=[node])
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert not result.ok and 'extra_nodes: pass a callable' in result.failure
    with pytest.raises(robot_2r.Robot2RError, match="needs mode='in-process'"):
        robot_2r.simulate('free', mode='processes', extra_nodes=[Node], record=False)


def test_a_bag_that_cannot_be_written_ends_the_run_at_once(tmp_path):
    """In one process, a write the disk refuses (a real file size limit, RLIMIT_FSIZE, of
    1.5 MiB: the bag's second chunk does not fit) fails the run with the writer's error in
    one line, there and then: the plant does not step on unrecorded for its stall timeout."""
    import resource
    import subprocess
    import sys
    import time

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (3 << 19, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
    started = time.monotonic()
    done = subprocess.run([sys.executable, '-m', 'robot_2r.sim', '--scenario', 'contact_wall', '--duration', '20',
                           '--bag', str(tmp_path / 'bag'), '--quiet'],
                          capture_output=True, text=True, timeout=120, preexec_fn=limit)
    took = time.monotonic() - started
    assert done.returncode == 1, done.stderr
    assert 'robot-2r-sim: run failed: writing the bag failed: [Errno 27] File too large' in done.stderr, done.stderr
    assert 'Traceback' not in done.stderr and 'stalled' not in done.stderr
    assert took < 15, f'{took:.1f} s: the run went on after the recorder failed'


@pytest.mark.parametrize('mode', ['in-process', 'processes'])
def test_the_run_file_holds_the_keys_the_readme_names(tmp_path, mode):
    """README: `{"pid", "mode", "domain_id", "bag", "nodes": {node: pid}, "state":
    "running"}`, in processes also "workdir" and "params_file", and at the end "state":
    "done" and "exit_code": the run file robot-2r-sim wrote has those keys and no others."""
    import re
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[2] / 'README.md').read_text()
    text = ' '.join(readme[readme.index('`--run-file PATH` writes'):].split('`--without NODE`')[0].split())
    first, extra, last = re.search(r'`(\{.*?\})` \(in `--mode processes` also (.*?)\), rewritten at the end with '
                                   r'(.*?);', text).groups()
    running = set(re.findall(r'"(\w+)"', first)) - {'running', 'node'}
    keys = running | {'exit_code'} | (set(re.findall(r'"(\w+)"', extra)) if mode == 'processes' else set())
    assert {'done'} <= set(re.findall(r'"(\w+)"', last)) and 'exit_code' in last
    run_file = tmp_path / 'run.json'
    assert sim.main(['--scenario', 'free', '--duration', '0.02', '--bag', str(tmp_path / 'bag'), '--quiet',
                     '--mode', mode, '--run-file', str(run_file)]) == 0
    info = json.loads(run_file.read_text())
    assert set(info) == keys
    assert info['state'] == 'done' and info['exit_code'] == 0 and info['mode'] == mode
