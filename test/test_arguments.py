"""Path arguments are tried before any work (robot_2r.arguments), and every path argument of
every command and node is refused in one line, exit 2, never a traceback: each case runs the
real console script as a process."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from robot_2r.arguments import plain_help, writable_file, writable_folder
from robot_2r.errors import Robot2RError

BIN = Path(sys.executable).parent


def test_writable_folder_creates_nothing_and_refuses_what_it_cannot_make(tmp_path):
    target = tmp_path / 'a' / 'b' / 'c'
    assert writable_folder('--out', target) == target
    assert list(tmp_path.iterdir()) == []            # tried, and removed again
    (tmp_path / 'afile').write_text('x')
    with pytest.raises(Robot2RError, match=r'^--out: .*/afile/sub: .*/afile is not a folder$'):
        writable_folder('--out', tmp_path / 'afile' / 'sub')
    with pytest.raises(Robot2RError, match=r'^--out: cannot write in /proc/x: '):
        writable_folder('--out', '/proc/x')
    with pytest.raises(Robot2RError, match=r'^--bag: .*/afile exists already$'):
        writable_folder('--bag', tmp_path / 'afile', new=True)
    existing = tmp_path / 'existing'
    existing.mkdir()
    assert writable_folder('--out', existing) == existing
    assert list(existing.iterdir()) == []


def test_writable_file_leaves_an_existing_file_as_it_was(tmp_path):
    new = tmp_path / 'run.json'
    assert writable_file('--run-file', new) == new
    assert not new.exists() and list(tmp_path.iterdir()) == []
    new.write_text('kept')
    writable_file('--run-file', new)
    assert new.read_text() == 'kept' and list(tmp_path.iterdir()) == [new]
    with pytest.raises(Robot2RError, match=r'^--run-file: .*nodir/run.json: no such folder .*nodir$'):
        writable_file('--run-file', tmp_path / 'nodir' / 'run.json')
    with pytest.raises(Robot2RError, match=r'is a folder, not a file$'):
        writable_file('--run-file', tmp_path)
    with pytest.raises(Robot2RError, match=r'^--run-file: cannot write /sys/run.json: '):
        writable_file('--run-file', '/sys/run.json')


def test_plain_help_drops_rst_markup():
    assert plain_help('``a`` and :mod:`robot_2r.recover` and :func:`~x.y`') == 'a and robot_2r.recover and x.y'


# Every path argument of every command and node: (argv, the one line on stderr). {t} is the
# test's folder, which holds a file `afile`, a folder `adir` and a complete bag `bag`.
CASES = {
    'sim --run-file nodir/': (['robot-2r-sim', '--run-file', '{t}/nodir/run.json'],
                              'robot-2r-sim: error: --run-file: {t}/nodir/run.json: no such folder {t}/nodir'),
    'sim --run-file afile/': (['robot-2r-sim', '--run-file', '{t}/afile/run.json'],
                              'robot-2r-sim: error: --run-file: {t}/afile/run.json: {t}/afile is not a folder'),
    'sim --run-file adir': (['robot-2r-sim', '--run-file', '{t}/adir'],
                            'robot-2r-sim: error: --run-file: {t}/adir is a folder, not a file'),
    'sim --run-file /proc': (['robot-2r-sim', '--run-file', '/proc/run.json'],
                             'robot-2r-sim: error: --run-file: cannot write /proc/run.json: No such file or directory'),
    'sim --bag afile/': (['robot-2r-sim', '--bag', '{t}/afile/sub'],
                         'robot-2r-sim: error: --bag: {t}/afile/sub: {t}/afile is not a folder'),
    'sim --bag /proc': (['robot-2r-sim', '--bag', '/proc/x'],
                        'robot-2r-sim: error: --bag: cannot write in /proc/x: No such file or directory'),
    'sim --bag existing': (['robot-2r-sim', '--bag', '{t}/adir'], 'robot-2r-sim: error: --bag: {t}/adir exists already'),
    'sim --params-file adir': (['robot-2r-sim', '--params-file', '{t}/adir'],
                               "robot-2r-sim: error: --params-file: not a file, a folder: '{t}/adir'"),
    'sim --params-file missing': (['robot-2r-sim', '--params-file', '{t}/nodir/x.yaml'],
                                  "robot-2r-sim: error: --params-file: no such file '{t}/nodir/x.yaml'"),
    'sim --scenario adir': (['robot-2r-sim', '--scenario', '{t}/adir/'],
                            "robot-2r-sim: error: --scenario: not a file, a folder: '{t}/adir/'"),
    'analyze --out afile/': (['robot-2r-analyze', '{t}/bag', '--out', '{t}/afile/sub'],
                             'robot-2r-analyze: error: --out: {t}/afile/sub: {t}/afile is not a folder'),
    'analyze --out /proc': (['robot-2r-analyze', '{t}/bag', '--out', '/proc/x'],
                            'robot-2r-analyze: error: --out: cannot write in /proc/x: No such file or directory'),
    'analyze BAG afile': (['robot-2r-analyze', '{t}/afile'],
                          'robot-2r-analyze: error: {t}/afile: not a rosbag2 bag (expected a bag folder or .mcap file)'),
    'analyze BAG missing': (['robot-2r-analyze', '{t}/nodir/bag'],
                            'robot-2r-analyze: error: {t}/nodir/bag: no such file or directory'),
    'replay BAG adir': (['robot-2r-replay', '{t}/adir'],
                        'robot-2r-replay: error: {t}/adir: not a rosbag2 bag (no metadata.yaml)'),
    'replay BAG /proc': (['robot-2r-replay', '/proc/x'], 'robot-2r-replay: error: /proc/x: no such file or directory'),
    'recover BAG afile': (['robot-2r-recover', '{t}/afile'], 'robot-2r-recover: error: {t}/afile: not a bag folder'),
    'recover BAG missing': (['robot-2r-recover', '{t}/nodir'], 'robot-2r-recover: error: {t}/nodir: no such bag folder'),
    'recover BAG complete': (['robot-2r-recover', '{t}/bag'],
                             'robot-2r-recover: error: {t}/bag: bag.mcap is complete and has its metadata.yaml; '
                             'nothing to recover'),
    'recover module': ([sys.executable, '-m', 'robot_2r.recover', '{t}/adir'],
                       'robot-2r-recover: error: {t}/adir: expected one .mcap file, found 0'),
    'bag_recorder bag_path': (['bag_recorder', '--ros-args', '-p', 'bag_recorder:bag_path:={t}/afile/sub'],
                              'bag_recorder: error: bag_recorder.bag_path: {t}/afile/sub: {t}/afile is not a folder'),
    'bag_recorder bag_path /proc': (['bag_recorder', '--ros-args', '-p', 'bag_recorder:bag_path:=/proc/x'],
                                    'bag_recorder: error: bag_recorder.bag_path: cannot write in /proc/x: '
                                    'No such file or directory'),
    'plant --params-file missing': (['plant', '--ros-args', '--params-file', '{t}/nodir/x.yaml'],
                                    "plant: error: --params-file: no such file '{t}/nodir/x.yaml'"),
    'bag_recorder --params-file adir': (['bag_recorder', '--ros-args', '--params-file', '{t}/adir'],
                                        "bag_recorder: error: --params-file: not a file, a folder: '{t}/adir'"),
    'plant summary_path': (['plant', '--ros-args', '-p', 'plant:summary_path:={t}/nodir/s.json'],
                           'plant: error: plant.summary_path: {t}/nodir/s.json: no such folder {t}/nodir'),
}


@pytest.fixture(scope='module')
def places(tmp_path_factory) -> Path:
    t = tmp_path_factory.mktemp('paths')
    (t / 'afile').write_text('not a folder')
    (t / 'adir').mkdir()
    done = subprocess.run([str(BIN / 'robot-2r-sim'), '--duration', '0.05', '--quiet', '--bag', str(t / 'bag')],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return t


@pytest.mark.parametrize('case', sorted(CASES))
def test_a_bad_path_is_one_line_and_exit_2_before_any_work(places, case):
    argv, line = CASES[case]
    argv = [a.format(t=places) for a in argv]
    before = sorted(p.name for p in places.iterdir())
    exe = argv[0] if os.path.isabs(argv[0]) else str(BIN / argv[0])
    env = {**os.environ, 'ROS_DOMAIN_ID': '231'}  # a node that started would be on its own domain
    done = subprocess.run([exe, *argv[1:]], capture_output=True, text=True, timeout=120, env=env)
    assert (done.returncode, done.stderr.splitlines()) == (2, [line.format(t=places)])
    assert done.stdout == ''                              # no header, no summary: nothing ran
    assert sorted(p.name for p in places.iterdir()) == before   # nothing written


def test_the_module_example_holds():
    import doctest

    import robot_2r.arguments
    result = doctest.testmod(robot_2r.arguments)
    assert result.attempted >= 1 and result.failed == 0
