"""robot_2r.replay.bag: a bag opened for replay, and the message type of a topic recorded
through several connections, the same for the replay and the analysis."""
from __future__ import annotations

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from robot_2r import topics
from robot_2r.analysis.bag import load_run
from robot_2r.msgtypes import typestore
from robot_2r.replay.bag import open_bag


def test_a_topic_of_two_connections_has_its_first_connections_type_everywhere(short_wall_bag,
                                                                              tmp_path):
    """A copy of a run with a second connection on /contact/state of another type (and one
    message on it): the replay and the analysis both take the first connection's type, and
    the analysis still reads the topic's own messages."""
    pytest.importorskip('rclpy')   # the short_wall_bag fixture is a real run
    bag = tmp_path / 'two_connections'
    store = typestore()
    string = store.types['std_msgs/msg/String']
    with AnyReader([short_wall_bag], default_typestore=store) as reader, \
            Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in open_bag(short_wall_bag).custom.items():
            writer.set_custom_data(key, value)
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store)
                 for c in reader.connections}
        other = writer.add_connection(topics.CONTACT_STATE, 'std_msgs/msg/String', typestore=store)
        for conn, ns, raw in reader.messages():
            writer.write(conns[conn.id], ns, raw)
        writer.write(other, ns, store.serialize_cdr(string(data='not a Vector3Stamped'),
                                                    'std_msgs/msg/String'))
    opened, run = open_bag(bag), load_run(bag)
    expected = topics.TYPES[topics.CONTACT_STATE]
    assert opened.msgtypes[topics.CONTACT_STATE] == run.topics[topics.CONTACT_STATE].msgtype \
        == expected
    assert opened.counts[topics.CONTACT_STATE] == 1001
    np.testing.assert_array_equal(run.contact_state, load_run(short_wall_bag).contact_state)
