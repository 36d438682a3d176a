"""wait_for_readers (robot_2r.nodes.acks; ``robot-2r-sim --wait-for-readers``): a reliable
reader outside the run that is slower than the run, not stopped, loses samples of a run
without it and none with it; a stopped one fails the paced run after ``stall_timeout``,
in one line.

The slow reader is test/slow_reader.py: plain Cyclone DDS, keep-all with room for 20
samples a topic, one sample taken every 2 ms (one step every 4 ms, /joint_states and
/effort_command), so it falls a writer's depth (1000 samples) behind a run that steps
faster than 250 steps a second. The stopped one is test/stalled_reader.py (a Fast DDS
reader that stops its own process)."""
from __future__ import annotations

import json
import os
import select
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

import robot_2r  # noqa: E402
from robot_2r import topics  # noqa: E402
from robot_2r.domain import DomainLock, ros_environment  # noqa: E402
from test.test_cyclone import CYCLONE_LOCALHOST, stop  # noqa: E402
from test.test_reliability import SimRun, wait_until  # noqa: E402

SLOW_READER = Path(__file__).resolve().with_name('slow_reader.py')
STALLED_READER = Path(__file__).resolve().with_name('stalled_reader.py')
DT_NS = 1_000_000
STEPS = 1500  # 1.5 s at dt 1 ms: the slow reader needs 6 s for them


# The reader announces itself every 50 ms (Cyclone's default: a burst, then every 30 s), so
# that the run's participants know it before the run's first step: matched late, a reader
# is waited for only from then on (the premise of a paced run that loses nothing).
ANNOUNCING = CYCLONE_LOCALHOST.replace('<Discovery>', '<Discovery><SPDPInterval>50ms</SPDPInterval>')


def start_slow_reader(domain_id: int) -> subprocess.Popen:
    env = dict(os.environ, CYCLONEDDS_URI=ANNOUNCING)
    proc = subprocess.Popen([sys.executable, str(SLOW_READER), str(domain_id)], env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    line = proc.stdout.readline() if select.select([proc.stdout], [], [], 60)[0] else ''
    if line.strip() != 'ready':
        stop(proc)
        pytest.fail(f'the slow reader did not start: {line!r} {proc.stderr.read()[-2000:]}')
    return proc


def taken_beside_a_run(tmp_path, name: str, **options) -> tuple[robot_2r.RunResult, dict[str, list[int]]]:
    """A free run of STEPS steps in one process beside the slow reader: the run, and the
    stamps the reader took on each topic once it had taken all it will."""
    lock = DomainLock(use_env=False)
    try:
        proc = start_slow_reader(lock.domain_id)
        try:
            result = robot_2r.simulate('free', duration=STEPS * DT_NS / 1e9, bag=tmp_path / name,
                                       domain_id=lock.domain_id, **options)
            # The run's writers are gone: what the reader holds is what it will ever take (20
            # samples a topic, 2 ms each); it takes them, then reports after 1 s of quiet.
            out, err = proc.communicate(input='', timeout=60)
        finally:
            stop(proc)
    finally:
        lock.release()
    assert result.ok and result.steps == STEPS, result.failure
    return result, json.loads(out.splitlines()[-1])


def test_a_slow_reader_outside_the_run_loses_nothing_with_wait_for_readers(tmp_path):
    _, without = taken_beside_a_run(tmp_path, 'without')
    wanted = [k * DT_NS for k in range(STEPS)]
    # The premise: left behind, it lost samples (the run went faster than 250 steps a second).
    missing = {t: STEPS - len(set(s)) for t, s in without.items()}
    assert missing[topics.JOINT_STATES] > 0 and missing[topics.EFFORT_COMMAND] > 0, missing
    _, paced = taken_beside_a_run(tmp_path, 'paced', wait_for_readers=True)
    for topic in (topics.JOINT_STATES, topics.EFFORT_COMMAND):
        assert sorted(set(paced[topic])) == wanted, (topic, STEPS - len(set(paced[topic])))


def test_a_stopped_reader_fails_a_paced_run_in_one_line_after_stall_timeout(tmp_path):
    params = tmp_path / 'stall.yaml'
    params.write_text('plant:\n  ros__parameters:\n    stall_timeout: 1.0\n')
    lock = DomainLock(use_env=False)
    out = tmp_path / 'reader.out'
    try:
        env = ros_environment(lock.domain_id)
        with open(out, 'w') as f:
            reader = subprocess.Popen([sys.executable, str(STALLED_READER), topics.JOINT_STATES], env=env,
                                      stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            wait_until(lambda: 'subscribed' in out.read_text() or reader.poll() is not None, 30, 'the reader')
            run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '600', '--wait-for-readers',
                         '--params-file', str(params), env=env)
            code = run.finish(timeout=120)
        finally:
            reader.kill()
            reader.wait()
    finally:
        lock.release()
    assert 'stopping at' in out.read_text()  # it read, then stopped
    assert code == 1, run.stderr[-10:]
    failure = run.summary['failure']
    assert failure.startswith('stalled at t = ') and failure.endswith(
        f'waiting for the readers of {topics.JOINT_STATES} to acknowledge its samples for 1 s'), failure
    lines = [line for line in run.stderr if line.startswith('robot-2r-sim:')]
    assert lines == [f'robot-2r-sim: run failed: {failure}'], run.stderr[-10:]
    assert not any('Traceback' in line for line in run.stderr)


def test_wait_for_readers_is_refused_free_running(capsys):
    from robot_2r.sim import main
    assert main(['--scenario', 'free', '--real-time', '1', '--wait-for-readers', '--no-bag']) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ['robot-2r-sim: error: --wait-for-readers: paces a lockstep run; free-running (--real-time) '
                   'follows the wall clock'], err
