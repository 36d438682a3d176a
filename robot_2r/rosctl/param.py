"""``robot-2r-ros param list|get|describe|set|dump``: a node's parameters through its
standard services (``rcl_interfaces`` ListParameters, GetParameters, SetParameters,
DescribeParameters), printed as ``ros2 param`` of Jazzy and of Kilted prints them (their
ros2cli, 0.32 and 0.37, print alike: an array as a Python list, ``Double values are:
[600.0, 0.0]``; Humble's printed ``array('d', [600.0, 0.0])``).

    $ robot-2r-ros param get /impedance_controller stiffness
    Double values are: [600.0, 0.0, 0.0, 600.0]
    $ robot-2r-ros param describe /plant m1
    Parameter name: m1
      Type: double
      Description: kg, point mass at the middle of link 1
      Constraints:
        Read only: true
    $ robot-2r-ros param set /impedance_controller stiffness "[0.0, 0.0, 0.0, 0.0]"
    Set parameter successful
    $ robot-2r-ros param set /impedance_controller stiffness "[1, 0, 0, 1]"
    Setting parameter failed: /impedance_controller stiffness takes a double array, and [1, 0, 0, 1] is an integer array (write [1.0, 0.0, 0.0, 1.0])

rclpy's own refusals (``Wrong parameter type, expected 'Type.DOUBLE' got 'Type.INTEGER'``,
Kilted's ``expected '3' got '2'``; ``Invalid access to undeclared parameter(s): []``;
``Trying to set a read-only parameter: m1.``) are put in words naming the node, the
parameter and the types; a suite node's own reasons are printed as it gives them.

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

__all__ = ['TYPE_NAMES', 'describe', 'dump', 'get', 'list_', 'plain_reason', 'set_', 'value_line']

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


def describe(session: Session, node: str, names: list[str], *, timeout: float) -> int:
    """``param describe NODE NAME...``: each parameter's name, type, description and
    constraints, as ros2 prints them; NotFound for a name the node does not have (ros2
    prints nothing for it)."""
    full = session.wait_for_node(node, timeout)
    response = session.call(_client(session, full).describe_parameters(names), SERVICE_WAIT,
                            f'{full}/describe_parameters')
    if len(response.descriptors) != len(names):   # rclpy answers none at all then
        have = set(_names(session, _client(session, full), full))
        missing = [n for n in names if n not in have] or names
        raise NotFound(f'node {full} has no parameter {", ".join(missing)}')
    for d in response.descriptors:
        lines = [f'Parameter name: {d.name}', f'  Type: {TYPE_NAMES.get(d.type, (str(d.type),))[0]}']
        if d.description:
            lines.append(f'  Description: {d.description}')
        lines.append('  Constraints:')
        if d.read_only:
            lines.append('    Read only: true')
        ranges = list(d.floating_point_range) + list(d.integer_range)
        if ranges:
            lines += [f'    Min value: {ranges[0].from_value}', f'    Max value: {ranges[0].to_value}']
            if ranges[0].step:
                lines.append(f'    Step: {ranges[0].step}')
        if d.additional_constraints:
            lines.append(f'    Additional constraints: {d.additional_constraints}')
        print('\n'.join(lines))
    return 0


_WRONG_TYPE = re.compile(r"Wrong parameter type, expected '(?:Type\.)?(\w+)' got '(?:Type\.)?(\w+)'")
_TYPE_IDS = {'NOT_SET': 0, 'BOOL': 1, 'INTEGER': 2, 'DOUBLE': 3, 'STRING': 4, 'BYTE_ARRAY': 5,
             'BOOL_ARRAY': 6, 'INTEGER_ARRAY': 7, 'DOUBLE_ARRAY': 8, 'STRING_ARRAY': 9}


def _type_words(token: str) -> str:
    """``3``, ``DOUBLE`` -> ``double``; ``INTEGER_ARRAY`` -> ``integer array``."""
    number = int(token) if token.isdigit() else _TYPE_IDS.get(token)
    return TYPE_NAMES.get(number, (token.lower().replace('_', ' '),))[0]


def _article(words: str) -> str:
    return ('an ' if words[0] in 'aeiou' else 'a ') + words


def _as_doubles(text: str) -> str | None:
    """``5`` -> ``5.0``, ``[1, 0]`` -> ``[1.0, 0.0]``: the double (array) a user who typed
    an integer (array) meant; None when ``text`` is not one."""
    import yaml
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    if isinstance(value, int) and not isinstance(value, bool):
        return repr(float(value))
    if isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        return repr([float(v) for v in value])
    return None


def plain_reason(reason: str, node: str, name: str, text: str) -> str:
    """A refused set's reason in words: rclpy's type, undeclared and read-only refusals
    name the node, the parameter and the types; any other reason (a suite node's own:
    ``impedance_controller.damping: must be positive definite ...``) is kept as it is."""
    wrong = _WRONG_TYPE.search(reason)
    if wrong:
        expected, got = _type_words(wrong.group(1)), _type_words(wrong.group(2))
        hint = _as_doubles(text) if expected.startswith('double') and got.startswith('integer') else None
        return (f'{node} {name} takes {_article(expected)}, and {text} is {_article(got)}'
                + (f' (write {hint})' if hint else ''))
    if reason.startswith('Invalid access to undeclared parameter'):
        return f'node {node} has no parameter {name}'
    if reason.startswith('Trying to set a read-only parameter'):
        return f'{node} {name} is read-only (it is set before the node starts: --params-file)'
    return reason


def set_(session: Session, node: str, name: str, text: str, *, timeout: float) -> int:
    """``param set NODE NAME VALUE``: ``Set parameter successful`` (0), or ``Setting
    parameter failed: <the reason, in words>`` on stderr (1)."""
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
    reason = plain_reason(result.reason, full, name, text) if result.reason else ''
    print('Setting parameter failed' + (f': {reason}' if reason else ''), file=sys.stderr)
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
