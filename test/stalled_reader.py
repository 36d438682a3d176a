"""A reader outside a run that stops acknowledging: a paused ``ros2 topic echo TOPIC
--qos-reliability reliable`` of any of the run's topics. test/test_outsiders.py runs it
beside a run.

    python stalled_reader.py TOPIC [TOPIC ...]

On the ROS domain of its environment (``ROS_DOMAIN_ID``), with rmw's default Fast DDS
settings (not the suite's profile: an outsider's) but for two of its discovery times:

* a lease of LEASE s (Fast DDS's default, 20 s, would have the writers drop it 20 s after
  it stopped: a long run would outlast the stall);
* announcing itself every ANNOUNCE s for its first ANNOUNCING s. With Fast DDS's default (5
  announcements in its first 0.5 s, then one every 3 s) a run started just after it
  learns of it only at its next announcement: its first sample came 2-3.6 s after it
  started (measured), while a 15 s lockstep run in one process steps for about 2 s.

It reads each TOPIC (type from robot_2r.topics.TYPES; ``/robot_2r/recorded`` is a
rosgraph_msgs/Clock) reliable, keep-all and volatile, and prints ``subscribed`` once every
reader exists. Once each reader has matched a writer and the first TOPIC has delivered a
sample, it reads on for ACKING s, prints ``stopping at T`` (T: the stamp, in s, of the
last sample of the first TOPIC it read) and stops its own process (SIGSTOP): from then on
nothing of it runs, its middleware's threads included, so it acknowledges nothing more,
until the test kills it.
"""
import os
import signal
import sys
import tempfile
import time

from robot_2r import topics
from robot_2r.fastdds import fastdds_major
from robot_2r.model.simtime import NS_PER_S
from robot_2r.msgtypes import message_class
from robot_2r.wire import stamp_from_cdr

LEASE = 600  # s
ANNOUNCE, ANNOUNCING = 0.05, 15.0  # s
ACKING = 0.5  # s it reads (and acknowledges) after its first sample, before it stops
PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com"><profiles>
  <participant profile_name="stalled_reader" is_default_profile="true"><rtps><builtin><discovery_config>
    <leaseDuration><sec>{LEASE}</sec></leaseDuration>
    <initialAnnouncements>
      <count>{round(ANNOUNCING / ANNOUNCE)}</count>
      <period><sec>0</sec><nanosec>{round(ANNOUNCE * 1e9)}</nanosec></period>
    </initialAnnouncements>
  </discovery_config></builtin></rtps></participant>
</profiles></dds>
"""

TYPES = {**topics.TYPES, topics.RECORDED_TOPIC: 'rosgraph_msgs/msg/Clock'}


def main(names: list[str]) -> None:
    with tempfile.NamedTemporaryFile('w', suffix='.xml', delete=False) as f:
        f.write(PROFILE)
    for variable in ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE'):
        os.environ.pop(variable, None)
    os.environ['FASTDDS_DEFAULT_PROFILES_FILE' if fastdds_major() == 3 else 'FASTRTPS_DEFAULT_PROFILES_FILE'] = f.name
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    rclpy.init()
    node = rclpy.create_node('stalled_reader')
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    heard = []
    subs = [node.create_subscription(message_class(TYPES[name]), name,
                                     heard.append if i == 0 else (lambda _: None), qos, raw=True)
            for i, name in enumerate(names)]
    print('subscribed', flush=True)
    while not (heard and all(sub.get_publisher_count() > 0 for sub in subs)):
        rclpy.spin_once(node, timeout_sec=0.05)
    # Acknowledging for a while first, as a reader that was paused does: a reader stopped
    # before its first acknowledgement (the writers ask every 0.1 s) was never waited for.
    deadline = time.monotonic() + ACKING
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f'stopping at {stamp_from_cdr(heard[-1]) / NS_PER_S}', flush=True)
    os.unlink(f.name)
    os.kill(os.getpid(), signal.SIGSTOP)


if __name__ == '__main__':
    main(sys.argv[1:])
