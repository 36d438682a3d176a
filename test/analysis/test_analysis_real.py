"""The analysis of real bags: the node suite (robot-2r-sim) records a free and a wall run,
and every picture, the power balance and the consistency checks come from those bags."""
from __future__ import annotations

import json

import pytest
from pngcheck import assert_report_pictures

from robot_2r.analysis import metrics
from robot_2r.analysis.bag import load_run
from robot_2r.analysis.cli import main as analyze

pytest.importorskip('rclpy')


@pytest.fixture(scope='module')
def real_bags(tmp_path_factory):
    from robot_2r import sim
    root = tmp_path_factory.mktemp('real')
    bags = {}
    for scenario in ('free', 'contact_wall'):
        bag = root / scenario
        assert sim.main(['--scenario', scenario, '--duration', '3', '--bag', str(bag), '--quiet']) == 0
        bags[scenario] = bag
    return bags


def test_power_balance_on_real_bags(real_bags):
    for name, bag in real_bags.items():
        run = load_run(bag)
        assert run.config_source == 'bag'
        assert all(info.missing == 0 for topic, info in run.topics.items() if info.decoded)
        m = metrics.compute(run)
        assert m['power_balance']['peak_power_W'] > 1.0
        assert m['power_balance']['relative_difference'] <= 1e-9, name
        for key, value in m['consistency'].items():
            assert value <= 1e-9, (name, key, value)
        assert m['kind'] == ('free' if name == 'free' else 'contact')


def test_every_picture_from_real_bags(real_bags, tmp_path):
    out = tmp_path / 'report'
    assert analyze([str(real_bags['free']), str(real_bags['contact_wall']), '--out', str(out),
                    '--gif', '--gif-seconds', '1']) == 0
    report = json.loads((out / 'metrics.json').read_text())
    assert [r['kind'] for r in report['runs']] == ['free', 'contact']
    assert_report_pictures(out, 'free', 'contact_wall', gif_frames=26)
    wall = report['runs'][1]['contact']
    assert wall['peak_force_N'] > 10.0 and wall['max_penetration_m'] > 1e-4
    assert wall['first_contact_s'] < 1.0


def test_a_replaced_contact_node_is_not_reported_as_the_configured_object(tmp_path):
    """contact_wall run with examples/spring_floor.py in the contact_emulator's place: the
    bag says the emulator was not the suite's, so neither the table, metrics.json nor Fig.
    3.3c tell of the configured wall (x = -0.2 m, which the arm goes through), and what
    /contact/wrench recorded (the floor's force) is still reported."""
    import importlib.util
    from pathlib import Path

    import robot_2r
    from robot_2r.analysis import figures
    path = Path(__file__).resolve().parents[2] / 'examples' / 'spring_floor.py'
    spec = importlib.util.spec_from_file_location('examples_spring_floor', path)
    floor = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(floor)
    bag = tmp_path / 'floor'
    result = robot_2r.simulate('contact_wall', duration=2.0, bag=bag, without=('contact_emulator',),
                               extra_nodes=[lambda context: floor.SpringFloor(context=context)])
    assert result.ok, result.failure
    run = load_run(bag)
    assert run.nodes is not None and 'contact_emulator' not in run.nodes
    assert run.object_replaced and run.shape is None and figures._shape_or_none(run) is None
    m = metrics.compute(run)
    assert m['object']['replaced'] and m['object']['shape'] is None
    assert m['contact']['max_penetration_m'] is None and 'contact_state' not in m['recomputed']
    assert m['contact']['peak_force_N'] > 1.0 and m['contact']['time_in_contact_s'] > 0.0   # the floor's
    out = tmp_path / 'report'
    assert analyze([str(bag), '--out', str(out)]) == 0
    report = json.loads((out / 'metrics.json').read_text())
    assert report['runs'][0]['object']['replaced']
    assert (out / 'fig3_3c.png').is_file()


def test_the_suites_contact_object_is_reported(real_bags, capsys):
    run = load_run(real_bags['contact_wall'])
    assert 'contact_emulator' in run.nodes and not run.object_replaced
    assert analyze([str(real_bags['contact_wall'])]) == 0
    assert 'contact (half_plane)' in capsys.readouterr().out
