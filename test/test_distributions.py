"""Jazzy and Kilted, one code base: the same run records the same bag on either, and nodes of
the two distributions work in one lockstep run.

Each test needs the other distribution's environment beside this one (``.venv`` holds Jazzy,
``.venv-kilted`` Kilted: ``ROS_DISTRO=kilted make venv`` makes it). Without it they are skipped,
unless ``ROBOT_2R_BOTH_DISTROS=1`` (CI sets it), which makes a missing environment a failure.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from robot_2r.domain import DomainLock
from robot_2r.environment import ros_distro
from robot_2r.testing.standalone import REPO, run_by_hand
from robot_2r.topics import ARM_MARKERS, TARGET_MARKERS

THIS = ros_distro()
OTHER = {'kilted': 'jazzy', 'jazzy': 'kilted'}.get(THIS or '')
VENVS = {'jazzy': REPO / '.venv', 'kilted': REPO / '.venv-kilted'}
DURATION = 1.0


@pytest.fixture(scope='module')
def other_bin() -> Path:
    """The bin folder of the other distribution's environment."""
    if OTHER is None:
        pytest.fail(f'this environment runs {THIS!r}, not a supported distribution')
    bin_dir = VENVS[OTHER] / 'bin'
    if not (bin_dir / 'robot-2r-sim').exists():
        reason = f'no {OTHER} environment at {VENVS[OTHER]} (ROS_DISTRO={OTHER} make venv makes it)'
        if os.environ.get('ROBOT_2R_BOTH_DISTROS') == '1':
            pytest.fail(reason)
        pytest.skip(reason)
    probe = subprocess.run([str(bin_dir / 'python'), '-c', 'from robot_2r.environment import ros_distro; '
                            'print(ros_distro())'], capture_output=True, text=True, timeout=60)
    assert probe.stdout.strip() == OTHER, probe.stderr
    return bin_dir


def _sim(bin_dir: Path, bag: Path, *args: str) -> None:
    """``robot-2r-sim`` of the environment in ``bin_dir`` (its own ROS wheels: the child
    inherits this environment's library path, which the command mends)."""
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    done = subprocess.run([str(bin_dir / 'robot-2r-sim'), '--bag', str(bag), '--quiet', *args],
                          capture_output=True, text=True, env=env, timeout=180, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr[-3000:]


def _raw(bag: Path, leave_out=()) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of a bag as recorded, {topic: [(bag timestamp ns, CDR bytes), ...]},
    but the topics of ``leave_out``. The bytes as they are: the suite's nodes write every
    message padded with zeros to a multiple of 4, as Fast DDS 2 (Jazzy) pads a sample
    between processes and Fast DDS 3 (Kilted) does not (robot_2r.wire_markers)."""
    from rosbags.highlevel import AnyReader
    out: dict[str, list] = {}
    with AnyReader([bag]) as reader:
        for conn, ns, raw in reader.messages():
            if conn.topic not in leave_out:
                out.setdefault(conn.topic, []).append((ns, bytes(raw)))
    return out


def _assert_same_payloads(a: Path, b: Path, leave_out=()) -> None:
    ra, rb = _raw(a, leave_out), _raw(b, leave_out)
    assert sorted(ra) == sorted(rb)
    assert len(ra['/joint_states']) == round(DURATION / 0.001)
    for topic in ra:
        assert len(ra[topic]) == len(rb[topic]), topic
        first = next((i for i, (x, y) in enumerate(zip(ra[topic], rb[topic])) if x != y), None)
        assert first is None, f'{topic}: message {first} differs'


@pytest.mark.parametrize('other_mode', ['in-process', 'processes'])
def test_a_run_records_the_same_bag_on_jazzy_and_kilted(tmp_path, other_bin, other_mode):
    """contact_wall with --display (every node, a contact phase, the markers) in this
    distribution in-process, and in the other in either mode: every message equal, byte for
    byte, at the same bag time."""
    here, there = tmp_path / THIS, tmp_path / OTHER
    args = ('--scenario', 'contact_wall', '--duration', str(DURATION), '--display')
    _sim(Path(sys.executable).parent, here, *args)
    _sim(other_bin, there, *args, '--mode', other_mode)
    _assert_same_payloads(here, there)
    assert len(_raw(here)['/robot_2r/arm_markers']) >= 25  # 30 Hz of simulation time


def test_nodes_of_both_distributions_run_in_one_lockstep_run(tmp_path, other_bin):
    """Started by hand on one domain: the recorder, trajectory generator and contact
    emulator of the other distribution, the controller and the plant of this one. Each ends
    by itself, and the bag equals an in-process run's of this distribution, byte for byte."""
    mixed = tmp_path / 'mixed'
    others = {'bag_recorder', 'trajectory_generator', 'contact_emulator'}
    with DomainLock(use_env=False) as lock:
        run = run_by_hand('contact_wall', DURATION, bag=mixed, workdir=tmp_path / 'cwd', domain_id=lock.domain_id,
                          bin_dirs={n: other_bin for n in others},
                          timeout=90.0)
    assert not run.timed_out, f'did not exit by itself: {run.timed_out}\n{run.log_tail()}'
    assert run.returncodes == {n: 0 for n in run.returncodes}, run.log_tail()
    reference = tmp_path / 'reference'
    _sim(Path(sys.executable).parent, reference, '--scenario', 'contact_wall', '--duration', str(DURATION))
    # a by-hand run has no display, and its recorder keeps the latched ellipse
    # (robot_2r.testing.standalone.bag_differences)
    _assert_same_payloads(mixed, reference, leave_out=(ARM_MARKERS, TARGET_MARKERS))
