"""Bag analysis of robot_2r runs, with no ROS running (docs/design.md section 8).

``bag.load_run`` reads a bag into arrays, ``metrics.compute`` reports tracking error,
contact and the power balance, ``figures`` draws Fig. 3.3c and friends, ``export``
(``time_series``) gives a bag as one row per step (a pandas DataFrame, CSV, Parquet,
.mat), ``cli`` is ``robot-2r-analyze``. Nothing here imports rclpy (the replay, which
publishes, is :mod:`robot_2r.replay`).
"""
from robot_2r.analysis.bag import Run, TopicInfo, load_run
from robot_2r.analysis.export import time_series

__all__ = ['Run', 'TopicInfo', 'load_run', 'time_series']
