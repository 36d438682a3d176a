"""The suite split over two test hosts: network namespaces A (plant, recorder) and B
(trajectory generator, controller) joined by a veth pair on TEST-NET-1, DDS over UDPv4
only; the bag equals an in-process run's. Needs root (CI runs as root); skips otherwise."""
from __future__ import annotations

import pytest

import robot_2r
from robot_2r.domain import DomainLock
from robot_2r.testing.standalone import TwoHosts, bag_differences, run_two_hosts, two_hosts_skip_reason

DURATION = 0.5


def test_two_hosts_record_the_in_process_bag(hosts, tmp_path):
    bag = tmp_path / 'two_hosts'
    with DomainLock(use_env=False) as lock:
        run = run_two_hosts('free', DURATION, bag=bag, workdir=tmp_path / 'cwd',
                            domain_id=lock.domain_id, hosts=hosts, timeout=60.0)
    assert not run.timed_out, f'did not exit by itself within 60 s: {run.timed_out}\n{run.log_tail()}'
    assert run.returncodes == {n: 0 for n in run.returncodes}, run.log_tail()
    assert not run.shm_mapped, f'shared memory used despite UDPv4 only: {run.shm_mapped}'

    reference = tmp_path / 'in_process'
    robot_2r.simulate('free', duration=DURATION, bag=reference)
    differences, topics = bag_differences(bag, reference)
    assert '/joint_states' in topics and '/effort_command' in topics
    assert not differences, '\n'.join(differences)


def test_namespaces_are_deleted(tmp_path):
    reason = two_hosts_skip_reason()
    if reason:
        pytest.skip(reason)
    import subprocess
    try:
        with TwoHosts(tag=f'r2rd{__import__("os").getpid()}') as made:
            names = made.names
    except OSError as e:
        pytest.skip(f'cannot make network namespaces: {e}')
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    assert not any(n in listed.split() for n in names)
