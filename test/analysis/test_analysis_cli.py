"""robot-2r-analyze: exit codes, the table, metrics.json and the files it writes."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import synthetic
from pngcheck import assert_report_pictures

from robot_2r.analysis.cli import main


@pytest.fixture(scope='module')
def known_bags(tmp_path_factory):
    """A free run 3 mm off the target, and a contact run with a known force profile."""
    root = tmp_path_factory.mktemp('known')
    free = synthetic.tracking_recording(2.5, lambda t: np.stack((0.003 + 0 * t, 0 * t), axis=1))
    force = np.zeros((free.n, 2))
    force[300:700, 0] = 25.0
    contact = synthetic.tracking_recording(
        2.5, lambda t: np.stack((0.003 + 0 * t, 0 * t), axis=1), contact=(force, force[:, 0] / 1e4),
        config=synthetic.resolved_config('contact_wall'))
    return {'free': synthetic.write_bag(root / 'free', free),
            'wall': synthetic.write_bag(root / 'wall', contact)}


def test_table_only(known_bags, capsys, tmp_path):
    assert main([str(known_bags['free']), str(known_bags['wall'])]) == 0
    out = capsys.readouterr().out
    assert 'tracking error RMS' in out and '3.000 mm' in out
    assert 'contact force peak' in out and '25.00 N' in out
    assert 'power balance' in out
    assert not list(tmp_path.iterdir())


def test_out_folder_with_figures_and_json(known_bags, tmp_path, capsys):
    out = tmp_path / 'report'
    assert main([str(known_bags['wall']), str(known_bags['free']), '--out', str(out), '--gif',
                 '--gif-seconds', '0.5']) == 0
    report = json.loads((out / 'metrics.json').read_text())
    runs = {r['kind']: r for r in report['runs']}
    assert set(runs) == {'free', 'contact'}
    assert runs['free']['tracking']['rms_m'] == pytest.approx(0.003, abs=1e-12)
    assert runs['contact']['contact']['peak_force_N'] == 25.0
    assert runs['contact']['contact']['time_in_contact_s'] == pytest.approx(0.4)
    assert runs['contact']['object'] == {'shape': 'half_plane', 'point': [-0.2, 0.0],
                                         'normal': [1.0, 0.0]}
    assert runs['free']['power_balance']['relative_difference'] < 1e-12
    assert report['settings'] == {'settle_s': 1.0, 'threshold_m': 0.005,
                                  'converge_tolerance_m': 0.001}
    # Pairing: the bag without contact topics is the free run.
    (pair,) = report['fig3_3c']
    assert pair['free'].endswith('free') and pair['contact'].endswith('wall')
    assert_report_pictures(out, 'free', 'wall', gif_frames=13)
    assert set(runs['contact']['figures']) == {'tracking_error', 'torques', 'contact', 'animation'}
    assert 'wrote' in capsys.readouterr().out


def test_several_contact_runs_get_one_figure_each(sim_bags, tmp_path):
    out = tmp_path / 'report'
    bags = [str(sim_bags[n]) for n in ('contact_box', 'free', 'contact_disk')]
    assert main([*bags, '--out', str(out)]) == 0
    report = json.loads((out / 'metrics.json').read_text())
    assert [p['figure'].rsplit('/', 1)[1] for p in report['fig3_3c']] == \
        ['fig3_3c_contact_box.png', 'fig3_3c_contact_disk.png']
    assert all(p['free'].endswith('free') for p in report['fig3_3c'])


def test_json_output(known_bags, capsys):
    assert main([str(known_bags['free']), '--json']) == 0
    (result,) = json.loads(capsys.readouterr().out)
    assert result['kind'] == 'free' and result['steps'] == 2501


@pytest.mark.parametrize('args, message', [
    (['{missing}'], 'no such file'),
    (['{empty}'], 'not a rosbag2 bag'),
    (['{text}'], 'not a rosbag2 bag'),
    (['{free}', '--gif'], '--gif: needs --out'),
    (['{free}', '--settle', '-1'], '--settle'),
    (['{free}', '{missing}'], 'no such file'),
])
def test_bad_input_is_one_line_and_exit_2(known_bags, tmp_path, capsys, args, message):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'notes.txt').write_text('not a bag')
    subst = {'missing': tmp_path / 'missing', 'empty': tmp_path / 'empty',
             'text': tmp_path / 'notes.txt', 'free': known_bags['free']}
    argv = [a.format(**subst) if a.startswith('{') else a for a in args]
    out_dir = tmp_path / 'out'
    assert main([*argv, '--out', str(out_dir)] if '--gif' not in argv else argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('robot-2r-analyze: error: ') and message in err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert not (out_dir / 'metrics.json').exists()


@pytest.mark.parametrize('argv, line', [
    ([], 'the following arguments are required: BAG (robot-2r-analyze --help)'),
    (['--no-such-option', 'x'], 'unrecognized arguments: --no-such-option (robot-2r-analyze --help)'),
    (['x', '--export'], '--export: give a format (csv, parquet, mat) or a file name ending .csv, .parquet, '
                        '.mat (robot-2r-analyze --help)'),
    (['x', '--settle', 'abc'], "--settle: invalid float value: 'abc' (robot-2r-analyze --help)"),
])
def test_usage_errors_are_one_line_and_exit_2(capsys, argv, line):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [f'robot-2r-analyze: error: {line}'] and captured.out == ''


def test_help_exits_0(capsys):
    assert main(['--help']) == 0
    assert 'usage: robot-2r-analyze' in capsys.readouterr().out


def test_console_script_and_no_rclpy(known_bags, tmp_path):
    code = ('import sys, runpy; '
            'import robot_2r.analysis.cli, robot_2r.analysis.figures, robot_2r.analysis.metrics; '
            'assert "rclpy" not in sys.modules, "analysis imported rclpy"; '
            'sys.argv = ["robot-2r-analyze", sys.argv[1]]; '
            'sys.exit(robot_2r.analysis.cli.main())')
    ok = subprocess.run([sys.executable, '-c', code, str(known_bags['free'])],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert 'tracking error RMS' in ok.stdout
    bad = subprocess.run([sys.executable, '-c', code, str(tmp_path / 'nope')],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip().count('\n') == 0 and 'no such file' in bad.stderr


def test_entry_point_is_declared():
    from importlib.metadata import entry_points
    (ep,) = [e for e in entry_points(group='console_scripts') if e.name == 'robot-2r-analyze']
    assert ep.value == 'robot_2r.analysis.cli:main'


def test_damaged_bags_are_one_line_errors(known_bags, tmp_path, capsys):
    import shutil
    truncated = shutil.copytree(known_bags['free'], tmp_path / 'truncated')
    (mcap,) = truncated.glob('*.mcap')
    mcap.write_bytes(mcap.read_bytes()[:len(mcap.read_bytes()) // 2])
    bad_yaml = shutil.copytree(known_bags['free'], tmp_path / 'bad_yaml')
    (bad_yaml / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n')
    no_data = shutil.copytree(known_bags['free'], tmp_path / 'no_data')
    for f in no_data.glob('*.mcap'):
        f.unlink()
    for bag in (truncated, bad_yaml, no_data):
        assert main([str(bag)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f'robot-2r-analyze: error: {bag}: cannot read bag')
        assert err.count('\n') == 1, err
        # robot-2r-recover is named only where it helps: a cut-short mcap, not a damaged
        # metadata.yaml or a missing .mcap (where robot-2r-recover refuses)
        hint = f'(its mcap was cut short: robot-2r-recover {bag} rebuilds it from its complete chunks)'
        assert err.rstrip().endswith(hint) == (bag is truncated), err
        assert ('robot-2r-recover' in err) == (bag is truncated), err
