"""The per-step export (robot_2r.analysis.export, robot-2r-analyze --export) against the
bags' own messages: real runs of the node suite, read back here message by message with
rosbags' typestore deserialiser (not the suite's vectorised reader), and every column of the
DataFrame, the CSV (parsed with the csv module), the Parquet file (read with pyarrow) and
the .mat file (scipy.io.loadmat) compared with them bit for bit."""
from __future__ import annotations

import csv
import re

import numpy as np
import pytest

from robot_2r.analysis import export, time_series
from robot_2r.analysis.bag import custom_data, load_run
from robot_2r.analysis.cli import main as analyze
from robot_2r.model.arm import forward_kinematics, jacobian

pytest.importorskip('rclpy')

NAN = float('nan')
JOINTS = ('joint1', 'joint2')
TERMS = ('gravity/joint1', 'gravity/joint2', 'friction/joint1', 'friction/joint2',
         'impedance/joint1', 'impedance/joint2')


def _by_name(values, names, wanted):
    return [float(values[list(names).index(n)]) for n in wanted]


# topic -> (the export's columns it fills, how a deserialised message gives their values)
FROM_MESSAGES = {
    '/joint_states': (('q1_rad', 'q2_rad', 'qd1_rad_s', 'qd2_rad_s', 'tau_applied1_Nm', 'tau_applied2_Nm'),
                      lambda m: (_by_name(m.position, m.name, JOINTS) + _by_name(m.velocity, m.name, JOINTS)
                                 + _by_name(m.effort, m.name, JOINTS))),
    '/target_pose': (('p_target_x_m', 'p_target_y_m'), lambda m: (m.pose.position.x, m.pose.position.y)),
    '/target_twist': (('v_target_x_m_s', 'v_target_y_m_s'), lambda m: (m.twist.linear.x, m.twist.linear.y)),
    '/effort_command': (('tau_cmd1_Nm', 'tau_cmd2_Nm'), lambda m: _by_name(m.effort, m.name, JOINTS)),
    '/impedance_controller/force': (('F_x_N', 'F_y_N'), lambda m: (m.wrench.force.x, m.wrench.force.y)),
    '/impedance_controller/torque_terms': (
        ('tau_g1_Nm', 'tau_g2_Nm', 'tau_f1_Nm', 'tau_f2_Nm', 'tau_i1_Nm', 'tau_i2_Nm'),
        lambda m: _by_name(m.effort, m.name, TERMS)),
    '/contact/wrench': (('F_contact_x_N', 'F_contact_y_N'), lambda m: (m.wrench.force.x, m.wrench.force.y)),
    '/contact/state': (('penetration_m', 'distance_m', 'in_contact'), lambda m: (m.vector.x, m.vector.y, m.vector.z)),
    '/plant/external_effort': (('tau_ext1_Nm', 'tau_ext2_Nm'), lambda m: _by_name(m.effort, m.name, JOINTS)),
}
DERIVED = ('p_x_m', 'p_y_m', 'v_x_m_s', 'v_y_m_s')


def bag_messages(bag) -> dict[str, dict[int, object]]:
    """{topic: {header stamp (ns): message}}, one message at a time, the first of a stamp."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out: dict[str, dict[int, object]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _ts, raw in reader.messages():
            if conn.topic not in FROM_MESSAGES:
                continue
            msg = reader.deserialize(raw, conn.msgtype)
            ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            out.setdefault(conn.topic, {}).setdefault(ns, msg)
    return out


def expected_columns(bag) -> dict[str, np.ndarray]:
    """Every topic column of the export as the bag's messages give it (NaN where none)."""
    msgs = bag_messages(bag)
    grid = sorted(msgs['/joint_states'])
    out = {'stamp_ns': np.array(grid, dtype=np.int64),
           't_s': np.array([msgs['/joint_states'][ns].header.stamp.sec
                            + msgs['/joint_states'][ns].header.stamp.nanosec * 1e-9 for ns in grid])}
    for topic, (names, values) in FROM_MESSAGES.items():
        got = msgs.get(topic, {})
        rows = [values(got[ns]) if ns in got else [NAN] * len(names) for ns in grid]
        for j, name in enumerate(names):
            out[name] = np.array([float(r[j]) for r in rows])
    return out


def assert_bits(actual, expected, name):
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape, name
    assert actual.dtype == expected.dtype, (name, actual.dtype)
    assert (actual.view(np.uint64 if actual.dtype.kind == 'f' else actual.dtype)
            == expected.view(np.uint64 if expected.dtype.kind == 'f' else expected.dtype)).all(), name


def assert_columns_equal_messages(table: dict[str, np.ndarray], bag, where: str) -> None:
    """``table`` (name -> (n,) array) holds the export's columns, in order, each equal bit for
    bit to the bag's messages; the derived ones equal the model's kinematics of the row."""
    expected = expected_columns(bag)
    assert list(table) == [c.name for c in export.COLUMNS], where
    for name, values in expected.items():
        assert_bits(table[name], values, f'{where}: {name}')
    arm = load_run(bag).arm
    for k in range(0, len(expected['t_s']), 97):
        q = (expected['q1_rad'][k], expected['q2_rad'][k])
        qd = np.array((expected['qd1_rad_s'][k], expected['qd2_rad_s'][k]))
        p, v = forward_kinematics(q, arm), np.asarray(jacobian(q, arm)) @ qd
        got = [table[n][k] for n in DERIVED]
        assert np.allclose(got, [p[0], p[1], v[0], v[1]], rtol=0, atol=1e-12), (where, k, got)


def read_csv(path) -> dict[str, np.ndarray]:
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: np.array([int(r[j]) for r in body], dtype=np.int64) if name == 'stamp_ns'
            else np.array([float(r[j]) for r in body]) for j, name in enumerate(header)}


def read_parquet(path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq
    table = pq.read_table(path)
    return {name: table.column(name).to_numpy() for name in table.column_names}


def read_mat(path) -> dict[str, np.ndarray]:
    from scipy.io import loadmat
    data = loadmat(path)
    names = [k for k in data if not k.startswith('__')]
    for name in names:
        assert data[name].shape == (data['t_s'].shape[0], 1), name   # one n x 1 array per column
    return {name: data[name][:, 0] for name in names}


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Real runs, each a bag folder named ``wall`` or ``free``: a contact_wall run with every
    topic, a lean one (--no-diagnostics: no F, torque terms, /contact/state or external
    effort) and a free run (no contact topics)."""
    from robot_2r import sim
    root = tmp_path_factory.mktemp('export')
    runs = {'full': ('contact_wall', '1.0'), 'lean': ('contact_wall', '0.5', '--no-diagnostics'),
            'free': ('free', '0.5')}
    out = {}
    for key, (scenario, duration, *extra) in runs.items():
        bag = root / key / ('free' if scenario == 'free' else 'wall')
        assert sim.main(['--scenario', scenario, '--duration', duration, '--bag', str(bag),
                         '--quiet', *extra]) == 0
        out[key] = bag
    return out


def test_every_format_equals_the_bags_messages(bags, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)   # --export FORMAT without --out: the current folder
    bag = bags['full']
    assert analyze([str(bag), '--export', 'csv', '--export', 'parquet', '--export', 'mat']) == 0
    assert 'exported the time series: wall_timeseries.csv' in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'wall_timeseries.csv', 'wall_timeseries.mat', 'wall_timeseries.parquet']
    frame = time_series(bag)
    assert len(frame) == 1000 and frame.attrs['absent'] == []
    assert_columns_equal_messages({n: frame[n].to_numpy() for n in frame.columns}, bag, 'DataFrame')
    assert_columns_equal_messages(read_csv(tmp_path / 'wall_timeseries.csv'), bag, 'csv')
    assert_columns_equal_messages(read_parquet(tmp_path / 'wall_timeseries.parquet'), bag, 'parquet')
    assert_columns_equal_messages(read_mat(tmp_path / 'wall_timeseries.mat'), bag, 'mat')
    # the run touched the wall: the contact columns are not trivially zero
    assert frame['in_contact'].max() == 1.0 and frame['penetration_m'].max() > 1e-4


@pytest.mark.parametrize('key', ['lean', 'free'])
def test_topics_a_run_did_not_record_are_nan_columns(bags, tmp_path, key):
    bag = bags[key]
    frame = time_series(bag)
    assert list(frame.columns) == [c.name for c in export.COLUMNS]   # the same columns always
    absent = {'lean': ['/contact/state', '/impedance_controller/force',
                       '/impedance_controller/torque_terms', '/plant/external_effort'],
              'free': ['/contact/state', '/contact/wrench', '/plant/external_effort']}[key]
    assert frame.attrs['absent'] == absent
    for column in export.COLUMNS:
        assert frame[column.name].isna().all() == (column.source in absent), column.name
    if key == 'lean':   # the metrics recompute penetration from q; the export does not
        assert 'contact_state' in load_run(bag).recomputed
    path = export.write(frame, tmp_path / f'{key}.parquet')
    assert_columns_equal_messages(read_parquet(path), bag, f'{key} parquet')
    assert_columns_equal_messages(read_mat(export.write(frame, tmp_path / f'{key}.mat')), bag, f'{key} mat')


def _copy_without(bag, dest, drop: dict[str, set[int]]):
    """The bag rewritten message by message (the same bytes and metadata), without the
    messages of ``drop`` (topic -> header stamps in ns)."""
    import json

    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=store) as reader, \
            Writer(dest, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        custom = custom_data(reader, bag)
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        conns = {}
        for conn in reader.connections:
            conns[conn.id] = writer.add_connection(conn.topic, conn.msgtype, typestore=store)
        for conn, ts, raw in reader.messages():
            if ts in drop.get(conn.topic, ()):
                continue
            writer.write(conns[conn.id], ts, raw)
    assert json.loads(custom['robot_2r.config'])


def test_a_step_a_topic_lacks_is_nan_in_its_row(bags, tmp_path):
    gap = tmp_path / 'gap'
    _copy_without(bags['full'], gap, {'/effort_command': {5_000_000, 6_000_000},
                                      '/contact/wrench': {400_000_000}})
    frame = time_series(gap)
    assert len(frame) == 1000
    rows = frame.set_index('stamp_ns')
    assert rows.loc[[5_000_000, 6_000_000], ['tau_cmd1_Nm', 'tau_cmd2_Nm']].isna().all().all()
    assert rows.loc[400_000_000, ['F_contact_x_N', 'F_contact_y_N']].isna().all()
    assert frame.isna().sum().sum() == 2 * 2 + 2
    path = export.write(frame, tmp_path / 'gap.csv')
    assert_columns_equal_messages(read_csv(path), gap, 'csv with gaps')


def test_csv_text(bags, tmp_path):
    """Header = the column names; each float its shortest repr; NaN spelled NaN."""
    frame = time_series(bags['free'])
    path = export.write(frame, tmp_path / 'free.csv')
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    assert rows[0] == list(frame.columns)
    assert len(rows) == len(frame) + 1
    j = rows[0].index('q1_rad')
    assert [r[j] for r in rows[1:50]] == [repr(x) for x in frame['q1_rad'][:49]]
    assert rows[10][rows[0].index('penetration_m')] == 'NaN'
    import pandas as pd
    back = pd.read_csv(path)
    for name in frame.columns:
        assert_bits(back[name].to_numpy(), frame[name].to_numpy(), f'read_csv {name}')


def test_column_names_are_matlab_names_with_units():
    names = [c.name for c in export.COLUMNS]
    assert len(set(names)) == len(names)
    assert len({n.lower() for n in names}) == len(names)
    assert all(re.fullmatch(r'[A-Za-z][A-Za-z0-9_]{0,62}', n) for n in names)
    units = ('_ns', '_s', '_rad', '_rad_s', '_Nm', '_m', '_m_s', '_N')
    assert all(n.endswith(units) or n == 'in_contact' for n in names)
    assert {c.source for c in export.COLUMNS} == set(FROM_MESSAGES) | {'derived'}


def test_export_to_named_files_and_unique_names(bags, tmp_path, capsys):
    # two bags both called "wall": wall_timeseries.csv and wall_2_timeseries.csv, in --out
    out = tmp_path / 'report'
    assert analyze([str(bags['full']), str(bags['lean']), '--export', 'csv', '--out', str(out)]) == 0
    assert_columns_equal_messages(read_csv(out / 'wall_timeseries.csv'), bags['full'], 'first')
    assert_columns_equal_messages(read_csv(out / 'wall_2_timeseries.csv'), bags['lean'], 'second')
    assert (out / 'metrics.json').is_file()          # --out: the report as well
    capsys.readouterr()
    named = tmp_path / 'mine.MAT'
    assert analyze([str(bags['free']), '--export', str(named), '--json']) == 0
    assert capsys.readouterr().out.lstrip().startswith('[')   # --json: stdout stays JSON
    assert_columns_equal_messages(read_mat(named), bags['free'], 'named')
    assert not [p for p in tmp_path.iterdir() if p.name.endswith('.tmp')]


@pytest.mark.parametrize('args, message', [
    (['--export', 'xlsx'], "--export: unknown format 'xlsx'"),
    (['--export', 'table.txt'], "--export: unknown format 'table.txt'"),
    (['{bag}', '--export', '{tmp}/a.csv'], '--export {tmp}/a.csv: a file name takes one bag, got 2'),
    (['--export', '{tmp}/no/such/a.csv'], '--export: {tmp}/no/such/a.csv: no such folder {tmp}/no/such'),
    (['--export', '{tmp}/file/a.csv'], '--export: {tmp}/file/a.csv: {tmp}/file is not a folder'),
    (['--export', 'csv', '--out', '{tmp}/file/sub'], '--out: {tmp}/file/sub: {tmp}/file is not a folder'),
    (['--export', '/proc/a.csv'], '--export: cannot write /proc/a.csv'),
    (['--export', 'mat', '--out', '/proc/robot_2r_export'], '--out: cannot write in /proc/robot_2r_export'),
])
def test_bad_exports_one_line_exit_2_nothing_written(bags, tmp_path, capsys, args, message):
    (tmp_path / 'file').write_text('')
    args = [a.format(tmp=tmp_path, bag=bags['free']) for a in args]
    before = sorted(tmp_path.rglob('*'))
    assert analyze([str(bags['full']), *args]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert err.startswith('robot-2r-analyze: error: ' + message.format(tmp=tmp_path)), err
    assert sorted(tmp_path.rglob('*')) == before


def test_not_a_bag_exports_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'empty').mkdir()
    assert analyze(['empty', '--export', 'csv']) == 2
    assert 'not a rosbag2 bag' in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ['empty']


def test_help_documents_export(capsys):
    assert analyze(['--help']) == 0
    text = ' '.join(capsys.readouterr().out.split())
    assert '--export FORMAT|FILE' in text and '<name>_timeseries.<ext>' in text


def test_module_doctests():
    import doctest
    result = doctest.testmod(export)
    assert result.attempted >= 1 and result.failed == 0
