"""robot-2r-ros: ``node list|info``, ``topic list|info|echo|hz|pub`` and ``param
list|get|describe|set|dump`` as ``ros2`` spells and prints them, with rclpy only (the ROS
wheels have no ros2cli).

:mod:`robot_2r.rosctl.cli` is the command line (``main``); :mod:`~robot_2r.rosctl.session`
the hidden node on ``ROS_DOMAIN_ID`` each command uses; :mod:`~robot_2r.rosctl.node`,
:mod:`~robot_2r.rosctl.param`, :mod:`~robot_2r.rosctl.topic` and :mod:`~robot_2r.rosctl.pub`
the verbs; :mod:`~robot_2r.rosctl.msgyaml` a message as
``ros2 topic echo`` prints it.
"""
__all__: list[str] = []
