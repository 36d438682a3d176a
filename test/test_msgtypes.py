"""robot_2r.msgtypes: the suite's own copy of its message definitions (robot_2r.typedefs)
is rosbags' store's, whole (every type the suite's topics use), and a store made of it
writes the same definitions into a bag as the whole store does."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from robot_2r import msgtypes, topics
from robot_2r.typedefs import FIELDDEFS

ROOT = Path(__file__).resolve().parent.parent


def _generator():
    spec = importlib.util.spec_from_file_location('gen_typedefs', ROOT / 'tools' / 'gen_typedefs.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('store', ['ROS2_KILTED', 'ROS2_JAZZY'])
def test_the_copy_is_the_stores_definitions_of_every_type_the_topics_use(store):
    full = get_typestore(getattr(Stores, store))
    gen = _generator()
    assert gen.plain(gen.closure(full.fielddefs, set(topics.TYPES.values()))) == FIELDDEFS


def test_a_store_of_the_suites_types_writes_the_whole_stores_definitions():
    small = msgtypes.typestore(topics.TYPES.values())
    full = msgtypes.typestore()
    assert set(small.fielddefs) == set(FIELDDEFS) and len(full.fielddefs) > 100
    for name in FIELDDEFS:
        assert small.fielddefs[name] == full.fielddefs[name], name
        assert small.generate_msgdef(name) == full.generate_msgdef(name), name


def test_a_type_beyond_the_suites_gets_the_whole_store():
    store = msgtypes.typestore(['sensor_msgs/msg/JointState', 'std_msgs/msg/Float64MultiArray'])
    assert 'std_msgs/msg/Float64MultiArray' in store.fielddefs and len(store.fielddefs) > 100
