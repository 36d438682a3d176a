"""The four-shell recipe (docs/standalone.md) as a test: each node started on its own, with
only the shipped parameter file, runs in lockstep, ends by itself, and records the same bag
as an in-process run of the same configuration."""
from __future__ import annotations

import pytest

import robot_2r
from robot_2r.domain import DomainLock
from robot_2r.testing.standalone import bag_differences, run_by_hand

DURATION = 0.5


@pytest.mark.parametrize('scenario', ['free', 'contact_wall'])
def test_started_by_hand_ends_by_itself_and_records_the_in_process_bag(scenario, tmp_path):
    bag = tmp_path / 'by_hand'
    with DomainLock(use_env=False) as lock:
        run = run_by_hand(scenario, DURATION, bag=bag, workdir=tmp_path / 'cwd',
                          domain_id=lock.domain_id, timeout=60.0)
    assert not run.timed_out, f'did not exit by itself within 60 s: {run.timed_out}\n{run.log_tail()}'
    assert run.returncodes == {n: 0 for n in run.returncodes}, run.log_tail()

    reference = tmp_path / 'in_process'
    result = robot_2r.simulate(scenario, duration=DURATION, bag=reference)
    assert result.failure is None, result.failure
    differences, topics = bag_differences(bag, reference)
    assert '/joint_states' in topics and '/effort_command' in topics
    assert not differences, '\n'.join(differences)
