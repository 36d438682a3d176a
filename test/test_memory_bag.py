"""robot_2r.memory_bag: a recording in memory gives its messages as a bag reader gives a
topic's, in bag-timestamp order (stable), a message at a time or a connection at a time."""
from __future__ import annotations

from robot_2r.memory_bag import MemoryBag


def test_batches_and_messages_give_each_connection_in_stable_timestamp_order():
    bag = MemoryBag('/nowhere/bag')
    a = bag.add_connection('/a', 'std_msgs/msg/String')
    b = bag.add_connection('/b', 'std_msgs/msg/String')
    for ts, data in ((0, b'a0'), (2, b'a2'), (1, b'a1'), (2, b'a2bis'), (3, b'a3')):
        bag.write(a, ts, data)
    for ts, data in ((5, b'b5'), (6, b'b6')):
        bag.write(b, ts, bytearray(data))   # held as bytes
    conns = bag.connections
    assert [(c.topic, c.msgcount) for c in conns] == [('/a', 5), ('/b', 2)]
    batches = list(bag.batches())
    assert [(c.topic, stamps, data) for c, stamps, data in batches] == [
        ('/a', [0, 1, 2, 2, 3], [b'a0', b'a1', b'a2', b'a2bis', b'a3']),
        ('/b', [5, 6], [b'b5', b'b6'])]
    assert all(type(d) is bytes for _c, _s, data in batches for d in data)
    flat = [(c.topic, ts, d) for c, stamps, data in batches for ts, d in zip(stamps, data)]
    assert [(c.topic, ts, d) for c, ts, d in bag.messages()] == flat
    assert [(c.topic, ts) for c, ts, _d in bag.messages([conns[1]])] == [('/b', 5), ('/b', 6)]
    assert bag.counts() == {'/a': 5, '/b': 2}
