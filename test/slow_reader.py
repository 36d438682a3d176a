"""A reliable reader outside a run that is slower than the run, not stopped: plain Eclipse
Cyclone DDS (no ROS in its process), reading ``rt/joint_states`` and ``rt/effort_command``
reliable, volatile, keep-all, with room for only HELD samples a topic (DDS resource
limits), and taking one sample every ``--per-sample`` s. A full history takes nothing more
until a sample is taken, so the run's writers hold the rest for it, up to their own depth
(1000). test/test_outsiders.py runs it beside a run.

    python slow_reader.py DOMAIN_ID [--per-sample S]

It prints ``ready`` once its readers exist, reads until its standard input ends (the test
closes it once the run is over) and then until it has taken nothing for QUIET s (what its
history still holds), then prints a JSON report: the stamps (ns) it took on each topic. Set ``CYCLONEDDS_URI`` to keep discovery on this
host (the test does). (No ``from __future__ import annotations``: cyclonedds reads the
field types of a struct from its annotations.)
"""
import argparse
import json
import os
import select
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cyclone_controller import JointState  # noqa: E402  (the contract's type, as the controller has it)

HELD = 20  # samples a topic's history holds
QUIET = 1.0  # s without a sample, once the input has ended, before the report
TOPICS = ('rt/joint_states', 'rt/effort_command')


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('domain_id', type=int)
    parser.add_argument('--per-sample', type=float, default=0.002)
    args = parser.parse_args()
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile, Policy.History.KeepAll,
              Policy.ResourceLimits(max_samples=HELD, max_instances=1, max_samples_per_instance=HELD))
    participant = DomainParticipant(args.domain_id)
    readers = {name: DataReader(participant, Topic(participant, name, JointState), qos=qos) for name in TOPICS}
    print('ready', flush=True)
    taken: dict[str, list[int]] = {name: [] for name in TOPICS}
    quiet_since = None   # once the input has ended: the wall time since which nothing came
    while quiet_since is None or time.monotonic() - quiet_since < QUIET:
        if quiet_since is None and select.select([sys.stdin], [], [], 0)[0] and not os.read(sys.stdin.fileno(), 4096):
            quiet_since = time.monotonic()   # the run is over: take what the history still holds
        idle = True
        for name, reader in readers.items():
            for sample in reader.take(N=1):
                if isinstance(sample, JointState):
                    stamp = sample.header.stamp
                    taken[name].append(stamp.sec * 1_000_000_000 + stamp.nanosec)
                    idle = False
                    time.sleep(args.per_sample)
        if idle:
            time.sleep(0.001)
        elif quiet_since is not None:
            quiet_since = time.monotonic()
    print(json.dumps({name.removeprefix('rt'): stamps for name, stamps in taken.items()}), flush=True)


if __name__ == '__main__':
    main()
