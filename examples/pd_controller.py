"""pd_controller: a joint-space PD controller with gravity compensation for the 2R arm.

Answers each /joint_states stamped t_k with /effort_command stamped t_k (the same stamp):

    tau = N(q) + kp (q_ref - q) - kd qd

N(q) is the gravity torque of the arm with point masses m1, m2 at mid-link:
    N2 = m2 g (l2 / 2) cos(q1 + q2),  N1 = (m1 / 2 + m2) g l1 cos(q1) + N2.
It ignores /target_pose: the arm is driven to the fixed joint position q_ref.

Topics: subscribes /joint_states (sensor_msgs/JointState), publishes /effort_command
(sensor_msgs/JointState, names joint1, joint2, effort in N m). QoS: reliable, volatile, keep-all (see QOS).
Parameters: q_ref (rad, [0.5, 1.0]), kp (N m/rad, 100.0), kd (N m s/rad, 10.0), and the
arm's m1, m2 (kg, 2.0), l1, l2 (m, 0.4), g (m/s^2, 9.80665).

Run it against the suite, in another shell on the same ROS_DOMAIN_ID:
    robot-2r-sim --without impedance_controller --mode processes
    python examples/pd_controller.py --ros-args -p q_ref:="[0.3, 1.2]" -p kp:=80.0
It ends with the run, once the plant's /joint_states writer has come and gone (or with Ctrl-C).
"""
import math

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState

# Reliable, volatile, keep-all, as examples/README.md measured: in lockstep rclpy's default
# (keep last 10) loses nothing, the plant staying within 8 steps of the recorder; free-running,
# a keep-last-10 writer lost a quarter of its messages before the recorder had them.
QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class PdController(Node):

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__('pd_controller', context=context, parameter_overrides=parameter_overrides)
        self.run_over = Future()   # done once the plant's /joint_states writer has come and gone
        self._seen_run = False
        self.create_timer(0.5, self.check_run)
        p = {name: self.declare_parameter(name, default).value for name, default in (
            ('q_ref', [0.5, 1.0]), ('kp', 100.0), ('kd', 10.0),
            ('m1', 2.0), ('m2', 2.0), ('l1', 0.4), ('l2', 0.4), ('g', 9.80665))}
        self.q_ref = [float(v) for v in p['q_ref']]
        self.kp, self.kd = float(p['kp']), float(p['kd'])
        self.m1, self.m2, self.l1, self.l2, self.g = (float(p[n]) for n in ('m1', 'm2', 'l1', 'l2', 'g'))
        self.pub = self.create_publisher(JointState, '/effort_command', QOS)
        self.create_subscription(JointState, '/joint_states', self.on_state, QOS)

    def gravity(self, q1, q2):
        n2 = 0.5 * self.m2 * self.g * self.l2 * math.cos(q1 + q2)
        return (0.5 * self.m1 + self.m2) * self.g * self.l1 * math.cos(q1) + n2, n2

    def on_state(self, state):
        self._seen_run = True  # a message of the run: its writer was here, however short it was
        q, qd = state.position, state.velocity
        n = self.gravity(q[0], q[1])
        cmd = JointState()
        cmd.header.stamp = state.header.stamp  # the answer carries the stamp of the state
        cmd.name = ['joint1', 'joint2']
        cmd.effort = [n[i] + self.kp * (self.q_ref[i] - q[i]) - self.kd * qd[i] for i in (0, 1)]
        self.pub.publish(cmd)

    def check_run(self):
        writers = self.count_publishers('/joint_states')
        self._seen_run = self._seen_run or writers > 0
        if self._seen_run and not writers and not self.run_over.done():
            self.run_over.set_result(True)


def main(args=None):
    rclpy.init(args=args)
    node = PdController()
    try:
        rclpy.spin_until_future_complete(node, node.run_over)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
