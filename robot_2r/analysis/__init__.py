"""Bag analysis of robot_2r runs, with no ROS running (docs/design.md section 8).

``bag.load_run`` reads a bag into arrays, ``metrics.compute`` reports tracking error,
contact and the power balance, ``figures`` draws Fig. 3.3c and friends, ``cli`` is
``robot-2r-analyze``. Nothing here imports rclpy (the replay, which publishes, is
:mod:`robot_2r.replay`).
"""
from robot_2r.analysis.bag import Run, TopicInfo, load_run

__all__ = ['Run', 'TopicInfo', 'load_run']
