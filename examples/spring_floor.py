"""spring_floor: an environment node, a frictionless floor y = y0 acting as a linear spring.

Answers each /joint_states stamped t_k with /contact/wrench stamped t_k (frame base): the
force of the floor on the arm's tip C = (l1 cos q1 + l2 cos(q1 + q2), l1 sin q1 + l2 sin(q1 + q2)),

    F = (0, k (y0 - Cy))  when Cy < y0,   else exactly zero.

Topics: subscribes /joint_states (sensor_msgs/JointState); publishes /contact/wrench
(geometry_msgs/WrenchStamped, force x, y in N, torque zero). QoS: reliable, volatile, keep-all (see QOS).
Parameters: y0 (m, 0.45), k (N/m, 2000.0), l1, l2 (m, 0.4).

Run it against the suite (contact on), in another shell on the same ROS_DOMAIN_ID:
    robot-2r-sim --scenario contact_wall --without contact_emulator --mode processes
    python examples/spring_floor.py --ros-args -p y0:=0.45 -p k:=2000.0
It ends with the run, once the plant's /joint_states writer has come and gone (or with Ctrl-C).
"""
import math

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState

# Reliable, volatile, keep-all, as examples/README.md measured: in lockstep rclpy's default
# (keep last 10) loses nothing, the plant staying within 8 steps of the recorder; free-running,
# a keep-last-10 writer lost a quarter of its messages before the recorder had them.
QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class SpringFloor(Node):

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__('spring_floor', context=context, parameter_overrides=parameter_overrides)
        self.run_over = Future()   # done once the plant's /joint_states writer has come and gone
        self._seen_run = False
        self.create_timer(0.5, self.check_run)
        for name, default in (('y0', 0.45), ('k', 2000.0), ('l1', 0.4), ('l2', 0.4)):
            setattr(self, name, float(self.declare_parameter(name, default).value))
        self.pub = self.create_publisher(WrenchStamped, '/contact/wrench', QOS)
        self.create_subscription(JointState, '/joint_states', self.on_state, QOS)

    def on_state(self, state):
        self._seen_run = True  # a message of the run: its writer was here, however short it was
        q1, q2 = state.position[0], state.position[1]
        y = self.l1 * math.sin(q1) + self.l2 * math.sin(q1 + q2)
        wrench = WrenchStamped()
        wrench.header.stamp, wrench.header.frame_id = state.header.stamp, 'base'
        if y < self.y0:
            wrench.wrench.force.y = self.k * (self.y0 - y)
        self.pub.publish(wrench)

    def check_run(self):
        writers = self.count_publishers('/joint_states')
        self._seen_run = self._seen_run or writers > 0
        if self._seen_run and not writers and not self.run_over.done():
            self.run_over.set_result(True)


def main(args=None):
    rclpy.init(args=args)
    node = SpringFloor()
    try:
        rclpy.spin_until_future_complete(node, node.run_over)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
