"""Fixtures of the replay tests: a short real run to replay, a free ROS domain for the
command line. The helper module ``replay_helpers`` lives next to this file; pytest runs with
``--import-mode=importlib``, which does not put test folders on sys.path, so add it here."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope='session')
def short_wall_bag(tmp_path_factory):
    """A real 1 s contact_wall run (all eleven topics, the latched markers among them)."""
    from robot_2r import sim
    bag = tmp_path_factory.mktemp('replay') / 'wall_1s'
    assert sim.main(['--scenario', 'contact_wall', '--duration', '1', '--bag', str(bag),
                     '--quiet']) == 0
    return bag


@pytest.fixture
def domain(monkeypatch):
    """A free ROS domain for a command-line replay, through ROS_DOMAIN_ID as a user sets it."""
    from robot_2r.domain import DomainLock
    lock = DomainLock(use_env=False)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lock.domain_id))
    yield lock.domain_id
    lock.release()
