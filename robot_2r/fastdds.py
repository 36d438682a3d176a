"""The Fast DDS profile the suite's participants run with (unless the user has one).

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

Any DDS on the wire: Fast DDS 3 (Kilted) puts each endpoint's XTypes type information in
its discovery data, and Eclipse Cyclone DDS rejects what it gets for the ROS message types
("invalid type object") and ignores the endpoint, so a participant of another DDS
implementation, ROS or not, never hears the suite. ``fastdds.type_propagation`` set to
``registration_only`` keeps the types registered in the participant but leaves their type
information out of discovery: endpoints then match by topic and type name, as they do
between ROS 2 participants anyway (ROS 2's type hashes travel in each endpoint's USER_DATA,
untouched). docs/design.md section 10 has the rest of that contract.

One file, in the form of the Fast DDS that rmw_fastrtps loads here (:func:`fastdds_major`),
named by the variable that version reads. Fast DDS 3 reads ``FASTDDS_DEFAULT_PROFILES_FILE``
and refuses a profile with the 2.x name of the heartbeat element (``heartbeatPeriod``);
Kilted's rmw_fastrtps also loads ``FASTRTPS_DEFAULT_PROFILES_FILE`` itself (with a
deprecation warning), so that one is never set for it. Fast DDS 2 (Jazzy's 2.14) reads only
``FASTRTPS_DEFAULT_PROFILES_FILE``, knows only ``heartbeatPeriod``, and has no type
propagation to turn off: it sends no type information that Cyclone DDS rejects, and a
Cyclone participant matches a Jazzy one as it is. An unknown property is ignored there
without a word, but its profile leaves it out.
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from collections.abc import Mapping, MutableMapping
from pathlib import Path

__all__ = ['FASTDDS_PROFILE', 'FASTRTPS_PROFILE', 'TYPE_PROPAGATION', 'fastdds_major', 'fastdds_profile',
           'use_short_heartbeat', 'use_suite_profile']

TYPE_PROPAGATION = 'registration_only'  # fastdds.type_propagation (Fast DDS 3)

_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="robot_2r_participant" is_default_profile="true">
      <rtps>{properties}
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
        <{heartbeat}><sec>0</sec><nanosec>100000000</nanosec></{heartbeat}>
      </times>
    </data_writer>
  </profiles>
</dds>
"""
_TYPE_PROPAGATION = f"""
        <propertiesPolicy>
          <properties>
            <property>
              <name>fastdds.type_propagation</name>
              <value>{TYPE_PROPAGATION}</value>
            </property>
          </properties>
        </propertiesPolicy>"""

# Fast DDS 3 (Kilted and later) and Fast DDS 2 (Jazzy): see the module's docstring.
FASTDDS_PROFILE = _PROFILE.format(properties=_TYPE_PROPAGATION, heartbeat='heartbeat_period')
FASTRTPS_PROFILE = _PROFILE.format(properties='', heartbeat='heartbeatPeriod')
# major version: (the variable it reads, file name, profile). The name holds a digest of
# the text: another version of the suite (another environment of the same user, say)
# writes its own file beside it instead of rewriting this one under a starting node.
_PROFILES = {major: (variable, f'{stem}-{hashlib.sha256(text.encode()).hexdigest()[:12]}.xml', text)
             for major, variable, stem, text in (
                 (3, 'FASTDDS_DEFAULT_PROFILES_FILE', 'fastdds_profile', FASTDDS_PROFILE),
                 (2, 'FASTRTPS_DEFAULT_PROFILES_FILE', 'fastrtps_profile', FASTRTPS_PROFILE))}
_USERS = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')  # either: the user's own


def _parts(value: str | None) -> list[str]:
    return [p for p in (value or '').split(os.pathsep) if p]


_OURS = '_ROBOT_2R_PROFILE'  # the profile file the suite set in this environment, not the user's


def fastdds_major(env: Mapping[str, str] | None = None) -> int:
    """The major version of the Fast DDS that rmw_fastrtps loads in ``env`` (default
    ``os.environ``): the first folder of ``LD_LIBRARY_PATH``, this environment's ``lib`` and
    ``AMENT_PREFIX_PATH``'s ``lib`` folders holding ``libfastdds`` (3: Kilted and later) or
    ``libfastrtps`` (2: Jazzy, Humble) decides; 3 where none does."""
    env = os.environ if env is None else env
    folders = _parts(env.get('LD_LIBRARY_PATH')) + [str(Path(sys.prefix) / 'lib')]
    folders += [str(Path(p) / 'lib') for p in _parts(env.get('AMENT_PREFIX_PATH'))]
    for folder in map(Path, folders):
        try:
            if any(folder.glob('libfastdds*.so*')):
                return 3
            if any(folder.glob('libfastrtps*.so*')):
                return 2
        except OSError:
            continue
    return 3


def _write(path: Path, text: str) -> None:
    """``text`` into ``path``, written whole under another name and renamed, so that node
    processes starting at the same time never read half of it (unchanged: not written)."""
    try:
        if path.read_text() == text:
            return
    except OSError:
        pass
    partial = path.with_name(f'.{path.stem}.{os.getpid()}.xml')
    partial.write_text(text)
    os.replace(partial, path)


def fastdds_profile(env: MutableMapping[str, str], workdir: Path) -> Path | None:
    """Point Fast DDS at the suite's profile in ``env`` (the environment of the node
    processes, or this process's ``os.environ`` before rclpy creates its first
    participant): FASTDDS_PROFILE, or FASTRTPS_PROFILE where :func:`fastdds_major` is 2,
    written into ``workdir`` and named by the variable that version reads. Returns its path;
    None, and ``env`` left alone, when ``env`` names another middleware or a profile file of
    the user's own. A profile the suite set (``_ROBOT_2R_PROFILE`` names it: a process of
    the other distribution's Fast DDS, say, started this one) is replaced by this one's."""
    ours = env.get(_OURS)  # the suite's own, set by a process of another Fast DDS version, say
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp' \
            or any(env.get(v) and env.get(v) != ours for v in _USERS):
        return None
    for v in _USERS:
        if ours and env.get(v) == ours:
            del env[v]
    variable, name, text = _PROFILES[fastdds_major(env)]
    path = workdir / name
    _write(path, text)
    env[variable] = env[_OURS] = str(path)
    return path


def use_suite_profile() -> Path | None:
    """The suite's profile for every participant this process creates from now on,
    through ``os.environ``, kept in a folder of this user's in the temp directory: for a
    node started on its own (``ros2 run``, a console script), an in-process run
    (``robot_2r.simulate``) and the test helpers of ``robot_2r.testing``. Fast DDS reads its
    profile file once, when the process's first participant is created (rclpy creates
    one with a Context's first node): call this before the first ``rclpy.init``, later it
    changes nothing for this process. None (and nothing changed) where the user has a
    profile or another RMW, or the folder cannot be written."""
    folder = Path(tempfile.gettempdir()) / f'robot_2r-{os.getuid()}'
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        return fastdds_profile(os.environ, folder)
    except OSError:
        return None


use_short_heartbeat = use_suite_profile  # its name before the profile did more than that
