"""A joint PD controller with gravity compensation on plain Eclipse Cyclone DDS (the
``cyclonedds`` package): no ROS and no robot_2r in its process, only the DDS-level contract
of docs/design.md section 10. test/test_cyclone.py runs it in the impedance controller's
place.

    tau = N(q) + kp (q_ref - q) - kd qd,
    N2 = m2 g (l2 / 2) cos(q1 + q2),  N1 = (m1 / 2 + m2) g l1 cos(q1) + N2   (Table 3.1)

It answers each sample of ``rt/joint_states`` with one of ``rt/effort_command`` carrying
the same stamp. Both are ``sensor_msgs::msg::dds_::JointState_``, reliable, volatile and
keep-all. Its DDS domain id is the run's ROS domain id. Set ``CYCLONEDDS_URI`` to keep
discovery on this host (the test does).

    python cyclone_controller.py DOMAIN_ID [--timeout S]

It prints ``ready`` once its reader and writer exist. It stops when its standard input
ends (the test closes it once the run is over), once the writer of the states it matched
has gone, or after ``--timeout`` s, and then prints a JSON report: the stamps it answered (ns), and how many writers its reader and readers its
writer matched over its life. (No ``from __future__ import annotations`` here: cyclonedds
resolves the field types of a struct from its annotations.)
"""
import argparse
import json
import math
import os
import select
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


# The ROS 2 message types as DDS sees them: <package>::msg::dds_::<Type>_, fields in the
# order of the .msg file (final extensibility, plain CDR).
@dataclass
class Time(IdlStruct, typename='builtin_interfaces::msg::dds_::Time_'):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename='std_msgs::msg::dds_::Header_'):
    stamp: Time
    frame_id: str


@dataclass
class JointState(IdlStruct, typename='sensor_msgs::msg::dds_::JointState_'):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


QOS = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile, Policy.History.KeepAll)
M1 = M2 = 2.0        # kg
L1 = L2 = 0.4        # m
G = 9.80665          # m/s^2


def pd_law(q, qd, q_ref, kp, kd):
    """The torques (N m) for the state q (rad), qd (rad/s)."""
    n2 = 0.5 * M2 * G * L2 * math.cos(q[0] + q[1])
    n = ((0.5 * M1 + M2) * G * L1 * math.cos(q[0]) + n2, n2)
    return [n[i] + kp * (q_ref[i] - q[i]) - kd * qd[i] for i in (0, 1)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('domain_id', type=int)
    parser.add_argument('--q-ref', type=float, nargs=2, default=(0.3, 1.2))
    parser.add_argument('--kp', type=float, default=80.0)
    parser.add_argument('--kd', type=float, default=8.0)
    parser.add_argument('--timeout', type=float, default=120.0)
    args = parser.parse_args()

    participant = DomainParticipant(args.domain_id)
    reader = DataReader(participant, Topic(participant, 'rt/joint_states', JointState), qos=QOS)
    writer = DataWriter(participant, Topic(participant, 'rt/effort_command', JointState), qos=QOS)
    waitset = WaitSet(participant)
    waitset.attach(ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any))
    print('ready', flush=True)

    answered: list[int] = []
    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline:
        waitset.wait(duration(milliseconds=100))
        for state in reader.take(N=100):
            if not isinstance(state, JointState):  # an instance's end (its writer gone): no data
                continue
            stamp = state.header.stamp
            writer.write(JointState(header=Header(stamp=Time(sec=stamp.sec, nanosec=stamp.nanosec), frame_id=''),
                                    name=['joint1', 'joint2'], position=[], velocity=[],
                                    effort=pd_law(state.position, state.velocity, args.q_ref, args.kp, args.kd)))
            answered.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
        heard = reader.get_subscription_matched_status()
        if heard.total_count > 0 and heard.current_count == 0:
            break  # the run's writer of the states has gone
        if select.select([sys.stdin], [], [], 0)[0] and not os.read(sys.stdin.fileno(), 4096):
            break  # told that the run is over
    print(json.dumps({'answered': answered,
                      'writers_heard': reader.get_subscription_matched_status().total_count,
                      'readers_reached': writer.get_publication_matched_status().total_count}), flush=True)


if __name__ == '__main__':
    main()
