"""figure_eight: a trajectory generator drawing a figure eight (a 1:2 Lissajous curve).

Answers each /clock t_k with the target at t = sec + nanosec * 1e-9, stamped t_k, frame base:

    x = bx + ax sin(w t),         vx = ax w cos(w t)
    y = by + ay sin(2 w t),       vy = 2 ay w cos(2 w t)

Topics: subscribes /clock (rosgraph_msgs/Clock); publishes /target_pose
(geometry_msgs/PoseStamped, z 0, identity orientation) and /target_twist
(geometry_msgs/TwistStamped, linear x, y; angular zero). QoS: reliable, volatile, keep-all (see QOS).
Parameters: bx, by (m, 0.0, 0.5), ax, ay (m, 0.15, 0.08), w (rad/s, pi / 2). The defaults
stay within 0.42..0.6 m of the base, well inside the arm's reach (0..0.8 m).

Run it against the suite, in another shell on the same ROS_DOMAIN_ID:
    robot-2r-sim --without trajectory_generator --mode processes
    python examples/figure_eight.py --ros-args -p ax:=0.2
It ends with the run, once the plant's /clock writer has come and gone (or with Ctrl-C).
"""
import math

import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

# Reliable, volatile, keep-all, as examples/README.md measured: in lockstep rclpy's default
# (keep last 10) loses nothing, the plant staying within 8 steps of the recorder; free-running,
# a keep-last-10 writer lost a quarter of its messages before the recorder had them.
QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class FigureEight(Node):

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__('figure_eight', context=context, parameter_overrides=parameter_overrides)
        self.run_over = Future()   # done once the plant's /clock writer has come and gone
        self._seen_run = False
        self.create_timer(0.5, self.check_run)
        for name, default in (('bx', 0.0), ('by', 0.5), ('ax', 0.15), ('ay', 0.08), ('w', math.pi / 2)):
            setattr(self, name, float(self.declare_parameter(name, default).value))
        self.pub_pose = self.create_publisher(PoseStamped, '/target_pose', QOS)
        self.pub_twist = self.create_publisher(TwistStamped, '/target_twist', QOS)
        self.create_subscription(Clock, '/clock', self.on_clock, QOS)

    def on_clock(self, msg):
        self._seen_run = True  # a message of the run: its writer was here, however short it was
        stamp = msg.clock
        t = stamp.sec + stamp.nanosec * 1e-9  # exactly as the suite reads a stamp
        wt = self.w * t
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = stamp, 'base'
        pose.pose.position.x = self.bx + self.ax * math.sin(wt)
        pose.pose.position.y = self.by + self.ay * math.sin(2.0 * wt)
        pose.pose.orientation.w = 1.0
        twist = TwistStamped()
        twist.header.stamp, twist.header.frame_id = stamp, 'base'
        twist.twist.linear.x = self.ax * self.w * math.cos(wt)
        twist.twist.linear.y = 2.0 * self.ay * self.w * math.cos(2.0 * wt)
        self.pub_pose.publish(pose)
        self.pub_twist.publish(twist)

    def check_run(self):
        writers = self.count_publishers('/clock')
        self._seen_run = self._seen_run or writers > 0
        if self._seen_run and not writers and not self.run_over.done():
            self.run_over.set_result(True)


def main(args=None):
    rclpy.init(args=args)
    node = FigureEight()
    try:
        rclpy.spin_until_future_complete(node, node.run_over)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
