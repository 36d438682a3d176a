"""Replay of a recorded robot_2r bag, with ROS (the analysis, :mod:`robot_2r.analysis`, runs
without it).

* :mod:`robot_2r.replay.bag` -- :func:`open_bag`: a :class:`RecordedBag` (topics, message
  types, counts, configuration, raw messages); no ROS.
* :mod:`robot_2r.replay.player` -- :class:`BagReplayer`, the node that republishes a bag's
  raw CDR bytes on its topics paced by the wall clock (:meth:`BagReplayer.play` spins the
  executor it is given), :func:`replay_into` (a replay into an executor and context of the
  caller's), :class:`ReplaySummary` and :func:`spin_for` (a spin bounded by wall time).
* :mod:`robot_2r.replay.check` -- :func:`check_controller`: a fresh impedance_controller fed
  the recorded states and targets in lockstep, its answers compared bit for bit with the
  recorded ones (a :class:`ControllerCheck`; :func:`compare_messages`).
* :mod:`robot_2r.replay.cli` -- ``main()`` of the ``robot-2r-replay`` command.

Importing this package imports rclpy (the player and the check are nodes).
"""
from __future__ import annotations

from robot_2r.replay.bag import RecordedBag, open_bag
from robot_2r.replay.check import ControllerCheck, Mismatch, check_controller, compare_messages
from robot_2r.replay.player import BagReplayer, ReplaySummary, replay_into, spin_for

__all__ = ['BagReplayer', 'ControllerCheck', 'Mismatch', 'RecordedBag', 'ReplaySummary',
           'check_controller', 'compare_messages', 'open_bag', 'replay_into', 'spin_for']
