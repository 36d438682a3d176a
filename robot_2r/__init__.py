"""robot_2r: a planar 2R collaborative arm simulated as a ROS 2 node suite."""
from robot_2r.errors import Robot2RError

__all__ = ['Robot2RError']
__version__ = '0.1.0'
