"""Markers for tests whose contract depends on the ROS 2 distribution (robot_2r.nodes.binding):
Kilted's rclpy names each message's publisher, Jazzy's does not."""
from __future__ import annotations

import pytest

from robot_2r.nodes.binding import message_info_names_publisher

NAMES_PUBLISHER = message_info_names_publisher()
# A stranger's messages dropped one by one while the run goes on: needs the GID in each message.
per_message = pytest.mark.skipif(not NAMES_PUBLISHER, reason='binds by the publisher GID in each message: '
                                 "Kilted's rclpy gives it, Jazzy's does not (see the test_on_jazzy_* tests)")
# Jazzy's contract: a stranger on an input stops a lockstep run in one line.
only_jazzy = pytest.mark.skipif(NAMES_PUBLISHER, reason="Jazzy's contract: its messages name no publisher")
