"""robot_2r.domain: domain locks and the run's environment."""
from __future__ import annotations

import tempfile

import pytest

from robot_2r import domain
from robot_2r.errors import Robot2RError


@pytest.fixture
def lock_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))
    return tmp_path


def test_a_lock_file_that_cannot_be_opened_counts_as_a_taken_domain(lock_folder):
    """Another user's lock file (here: a folder in its place, which open() refuses as a
    PermissionError would) moves the lock on to the next domain instead of a traceback."""
    (lock_folder / 'robot_2r-domain-100.lock').mkdir()
    with domain.DomainLock(use_env=False, domains=range(100, 97, -1)) as lock:
        assert lock.domain_id == 99


def test_a_held_domain_is_skipped_and_released_for_the_next(lock_folder):
    first = domain.DomainLock(use_env=False, domains=range(100, 97, -1))
    second = domain.DomainLock(use_env=False, domains=range(100, 97, -1))
    assert (first.domain_id, second.domain_id) == (100, 99)
    first.release()
    first.release()  # twice is fine
    with domain.DomainLock(use_env=False, domains=range(100, 97, -1)) as third:
        assert third.domain_id == 100
    second.release()


def test_no_free_domain_is_one_clear_error(lock_folder):
    (lock_folder / 'robot_2r-domain-100.lock').mkdir()
    with pytest.raises(Robot2RError, match='no free ROS domain'):
        domain.DomainLock(use_env=False, domains=range(100, 99, -1))


@pytest.mark.parametrize('value', ['abc', '-1', '233', '1.5'])
def test_a_bad_ros_domain_id_names_the_variable(monkeypatch, value):
    monkeypatch.setenv('ROS_DOMAIN_ID', value)
    with pytest.raises(Robot2RError, match='ROS_DOMAIN_ID: must be a whole number 0..232'):
        domain.DomainLock()


def test_ros_environment_keeps_the_users_choices():
    env = domain.ros_environment(7, {'RMW_IMPLEMENTATION': 'rmw_other', 'PATH': '/bin'})
    assert env == {'RMW_IMPLEMENTATION': 'rmw_other', 'PATH': '/bin', 'ROS_DOMAIN_ID': '7',
                   'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def test_running_runs_lists_the_held_run_locks_and_takes_none(lock_folder):
    """A held run lock shows with its domain and pid; looking takes no lock (a run can
    start on that domain right after), and a released one (its file left) is gone."""
    import os
    held = domain.RunLock(7)
    (lock_folder / 'robot_2r-run-8.lock').write_text('12345')   # a finished run's file
    try:
        assert domain.running_runs() == [(7, os.getpid())]
    finally:
        held.release()
    assert domain.running_runs() == []
    again = domain.RunLock(8)   # nothing was left holding it
    again.release()


@pytest.mark.parametrize('value, expected', [(None, 0), ('', 0), (' 42 ', 42), ('232', 232)])
def test_user_domain_id_is_ros_domain_id_or_0(value, expected):
    env = {} if value is None else {'ROS_DOMAIN_ID': value}
    assert domain.user_domain_id(env) == expected


@pytest.mark.parametrize('value', ['abc', '-1', '233', '1.5'])
def test_a_bad_ros_domain_id_is_one_line(value):
    with pytest.raises(Robot2RError, match=f"ROS_DOMAIN_ID: must be a whole number 0..232, got '{value}'"):
        domain.user_domain_id({'ROS_DOMAIN_ID': value})
