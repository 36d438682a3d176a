"""``robot-2r-ros param list|get|set|dump``: a node's parameters through its standard
services (``rcl_interfaces`` ListParameters, GetParameters, SetParameters,
DescribeParameters), printed as ``ros2 param`` prints them.

    $ robot-2r-ros param get /impedance_controller stiffness
    Double values are: [600.0, 0.0, 0.0, 600.0]
    $ robot-2r-ros param set /impedance_controller stiffness "[0.0, 0.0, 0.0, 0.0]"
    Set parameter successful
    $ robot-2r-ros param set /plant m1 5.0
    Setting parameter failed: plant.m1: read-only while the node runs ...

A value is parsed as ``ros2 param set`` parses it (YAML: ``5`` an integer, ``5.0`` a
double, ``[0.0, 1.0]`` a double array, anything else a string). ``dump`` prints the node's
parameters in the layout of a ROS 2 parameter file (``/node: ros__parameters: ...``), which
``--params-file`` reads back. Unlike ``ros2 param set``, a refused set exits 1.
"""
from __future__ import annotations

import re
import sys

from robot_2r.errors import Robot2RError
from robot_2r.rosctl.session import NotFound, Session

__all__ = ['TYPE_NAMES', 'dump', 'get', 'list_', 'set_', 'value_line']

SERVICE_WAIT = 5.0   # s for a node's parameter services to show, and for each answer

# ParameterType -> (ros2 param list --param-type name, ros2 param get label)
TYPE_NAMES = {
    1: ('boolean', 'Boolean value is:'), 2: ('integer', 'Integer value is:'),
    3: ('double', 'Double value is:'), 4: ('string', 'String value is:'),
    5: ('byte array', 'Byte values are:'), 6: ('boolean array', 'Boolean values are:'),
    7: ('integer array', 'Integer values are:'), 8: ('double array', 'Double values are:'),
    9: ('string array', 'String values are:'), 0: ('not set', 'Parameter not set.'),
}


def _client(session: Session, node: str):
    """An AsyncParameterClient of ``node`` once its services are there."""
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(session.node, node)
    if not session.wait(client.services_are_ready, SERVICE_WAIT):
        raise Robot2RError(f'node {node}: its parameter services did not show within {SERVICE_WAIT:g} s')
    return client


def _names(session: Session, client, node: str, prefixes=None) -> list[str]:
    response = session.call(client.list_parameters(prefixes=prefixes), SERVICE_WAIT,
                            f'{node}/list_parameters')
    return sorted(response.result.names)


def _values(session: Session, client, node: str, names: list[str]) -> list:
    """The ParameterValue of each of ``names``; NotFound when the node has not one of them
    (GetParameters then answers with no values at all)."""
    response = session.call(client.get_parameters(names), SERVICE_WAIT, f'{node}/get_parameters')
    if len(response.values) != len(names):
        missing = names[0] if len(names) == 1 else 'one of ' + ', '.join(names)
        raise NotFound(f'node {node} has no parameter {missing}')
    return list(response.values)


def list_(session: Session, node: str | None, *, timeout: float, spin_time: float,
          param_type: bool = False, regex: str | None = None, prefixes=()) -> int:
    """``param list [NODE]``: the parameter names of NODE (every node's, each under a
    ``/node:`` line, without one), two spaces in, sorted; ``(type: ...)`` with
    ``param_type``."""
    if node is not None:
        nodes = [session.wait_for_node(node, timeout)]
    else:
        session.discover(spin_time)
        nodes = session.node_names()
    pattern = re.compile(regex) if regex else None
    for full in nodes:
        client = _client(session, full)
        names = _names(session, client, full, list(prefixes))
        if pattern is not None:
            names = [n for n in names if pattern.match(n)]
        if node is None and names:
            print(f'{full}:')
        types = {}
        if param_type and names:
            response = session.call(client.describe_parameters(names), SERVICE_WAIT,
                                    f'{full}/describe_parameters')
            types = {d.name: TYPE_NAMES.get(d.type, (str(d.type),))[0] for d in response.descriptors}
        for name in names:
            print(f'  {name} (type: {types[name]})' if param_type else f'  {name}')
    return 0


def value_line(value, *, hide_type: bool = False) -> str:
    """A ParameterValue as ``ros2 param get`` prints it: ``Double value is: 0.5``,
    ``Double values are: [600.0, 0.0]``, ``Parameter not set.``; the bare value with
    ``hide_type``."""
    from rclpy.parameter import parameter_value_to_python
    python = parameter_value_to_python(value)
    label = TYPE_NAMES.get(value.type, (None, f'Parameter type {value.type}:'))[1]
    if hide_type:
        return str(python)
    return label if python is None else f'{label} {python}'


def get(session: Session, node: str, name: str, *, timeout: float, hide_type: bool = False) -> int:
    """``param get NODE NAME``: one line, as ros2 prints it."""
    full = session.wait_for_node(node, timeout)
    [value] = _values(session, _client(session, full), full, [name])
    print(value_line(value, hide_type=hide_type))
    return 0


def set_(session: Session, node: str, name: str, text: str, *, timeout: float) -> int:
    """``param set NODE NAME VALUE``: ``Set parameter successful`` (0), or ``Setting
    parameter failed: <the node's reason>`` on stderr (1)."""
    from rcl_interfaces.msg import Parameter
    from rclpy.parameter import get_parameter_value
    full = session.wait_for_node(node, timeout)
    client = _client(session, full)
    parameter = Parameter(name=name, value=get_parameter_value(string_value=text))
    response = session.call(client.set_parameters([parameter]), SERVICE_WAIT, f'{full}/set_parameters')
    [result] = response.results
    if result.successful:
        print('Set parameter successful' + (f': {result.reason}' if result.reason else ''))
        return 0
    print('Setting parameter failed' + (f': {result.reason}' if result.reason else ''), file=sys.stderr)
    return 1


def dump(session: Session, node: str, *, timeout: float) -> int:
    """``param dump NODE``: every parameter of NODE as a ROS 2 parameter file (YAML,
    ``/node: ros__parameters: {name: value}``, dotted names nested, keys sorted)."""
    import yaml
    from rclpy.parameter import PARAMETER_SEPARATOR_STRING, parameter_value_to_python
    full = session.wait_for_node(node, timeout)
    client = _client(session, full)
    names = _names(session, client, full)
    values = _values(session, client, full, names) if names else []
    tree: dict = {}
    for name, value in zip(names, values):
        *parents, leaf = name.split(PARAMETER_SEPARATOR_STRING)
        branch = tree
        for part in parents:
            branch = branch.setdefault(part, {})
        branch[leaf] = parameter_value_to_python(value)
    print(yaml.dump({full: {'ros__parameters': tree}}, default_flow_style=False))
    return 0
