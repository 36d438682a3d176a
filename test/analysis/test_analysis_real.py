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
