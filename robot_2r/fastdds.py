"""The Fast DDS profile the suite's node processes run with (unless the user has one).

Fast DDS acknowledges reliable samples only when the writer's periodic heartbeat asks,
every 3 s by default, so a node that waits on its way out until its readers hold all it
published (nodes.common.flush_publishers) would wait out its whole 2 s limit at every
stop, and on a loaded machine pass robot_2r.sim.STOP_GRACE. Every 100 ms, the
acknowledgements come within ~0.1 s (docs/performance.md), at the cost of a heartbeat and
an ACKNACK per writer and reader pair ten times a second.

Participants announce themselves ten times in their first second and then every 0.5 s
(the defaults: five times, then every 3 s): two processes that missed each other's first
announcements on a loaded machine otherwise found each other only seconds later, after a
short run had ended without them.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import MutableMapping
from pathlib import Path

FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="robot_2r_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="robot_2r_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>100000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
"""
_PROFILE_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


def fastdds_profile(env: MutableMapping[str, str], workdir: Path) -> Path | None:
    """Point Fast DDS at FASTDDS_PROFILE (written into ``workdir``) in ``env`` (the
    environment of the node processes, or this process's ``os.environ`` before rclpy.init),
    unless it names another middleware or a profile file of the user's own. The file is
    written whole under another name and renamed, so that node processes starting at the
    same time never read half of it."""
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp' \
            or any(env.get(v) for v in _PROFILE_VARIABLES):
        return None
    path = workdir / 'fastdds_profile.xml'
    try:
        current = path.read_text()
    except OSError:
        current = None
    if current != FASTDDS_PROFILE:
        partial = workdir / f'.fastdds_profile.{os.getpid()}.xml'
        partial.write_text(FASTDDS_PROFILE)
        os.replace(partial, path)
    env['FASTDDS_DEFAULT_PROFILES_FILE'] = str(path)
    return path


def use_short_heartbeat() -> Path | None:
    """For a node started on its own (``ros2 run``, a console script): the same profile,
    kept in a folder of this user's in the temp directory, so that it too stops in well
    under a second instead of waiting out its 2 s for acknowledgements. Call before
    rclpy.init. None (and nothing changed) where the user has a profile or another RMW, or
    the folder cannot be written."""
    folder = Path(tempfile.gettempdir()) / f'robot_2r-{os.getuid()}'
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        return fastdds_profile(os.environ, folder)
    except OSError:
        return None
