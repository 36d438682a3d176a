"""``robot-2r-ros node list|info``, printed as ``ros2 node`` prints them.

    $ robot-2r-ros node info /impedance_controller
    /impedance_controller
      Subscribers:
        /clock: rosgraph_msgs/msg/Clock
        /joint_states: sensor_msgs/msg/JointState
        ...
      Publishers:
        /effort_command: sensor_msgs/msg/JointState
        ...
      Service Servers:
        /impedance_controller/describe_parameters: rcl_interfaces/srv/DescribeParameters
        ...
      Service Clients:

      Action Servers:

      Action Clients:

(ros2 prints an empty line for a section with nothing in it, and so does this.) Hidden
names (a part starting with ``_``) only with ``--include-hidden``.
"""
from __future__ import annotations

import sys

from robot_2r.rosctl.session import LIST_WAIT, NotFound, Session

__all__ = ['node_info', 'node_list']

NONUNIQUE = ('WARNING: Be aware that there are nodes in the graph that share an exact name, '
             'which can have unintended side effects.')


def node_list(session: Session, *, spin_time: float, all_: bool = False, count: bool = False) -> int:
    """``node list``: the nodes' full names, one a line, sorted (``-c``: their number)."""
    session.discover(spin_time)
    names = session.node_names(include_hidden=all_)
    if count:
        print(len(names))
    elif names:
        if len(set(names)) < len(names):
            print(NONUNIQUE, file=sys.stderr)
        print(*names, sep='\n')
    return 0


def _hidden(name: str) -> bool:
    return any(part.startswith('_') for part in name.split('/'))


def node_info(session: Session, node: str, *, timeout: float, include_hidden: bool = False) -> int:
    """``node info NODE``: its name, then its subscribed and published topics, service
    servers and clients, action servers and clients, each ``name: type, ...`` four spaces
    in (the graph's order, as ros2's), after LIST_WAIT s of discovery."""
    from rclpy.action import graph
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    full = session.wait_for_node(node, timeout)
    session.discover(LIST_WAIT)   # all of its endpoints, not only those seen with its name
    namespace, _, name = full.rpartition('/')
    namespace = namespace or '/'
    count = session.node_names(include_hidden=True).count(full)
    if count > 1:
        print(f'There are {count} nodes in the graph with the exact name "{full}". '
              'You are seeing information about only one of them.', file=sys.stderr)
    own = session.node
    sections = (('Subscribers', own.get_subscriber_names_and_types_by_node),
                ('Publishers', own.get_publisher_names_and_types_by_node),
                ('Service Servers', own.get_service_names_and_types_by_node),
                ('Service Clients', own.get_client_names_and_types_by_node),
                ('Action Servers', lambda n, ns: graph.get_action_server_names_and_types_by_node(own, n, ns)),
                ('Action Clients', lambda n, ns: graph.get_action_client_names_and_types_by_node(own, n, ns)))
    lines = [full]
    for title, lookup in sections:
        try:
            names_and_types = lookup(name, namespace)
        except _rclpy.NodeNameNonExistentError:   # it left the graph while we looked
            raise NotFound(f'node {full} left ROS_DOMAIN_ID={session.domain_id} while being looked at') from None
        found = [(t, types) for t, types in names_and_types if include_hidden or not _hidden(t)]
        lines.append(f'  {title}:')
        lines += [f'    {t}: {", ".join(types)}' for t, types in found] or ['']
    print('\n'.join(lines))
    return 0
