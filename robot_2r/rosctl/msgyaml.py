"""A ROS message as ``ros2 topic echo`` prints it: YAML, fields in the order of the
``.msg`` file, block style, nested messages as mappings, arrays as lists; and the way
back, a message filled from ``ros2 topic pub``'s YAML values (:func:`fill_message`).

The ROS wheels have no ``rosidl_runtime_py`` (whose ``message_to_yaml`` ``ros2 topic
echo`` calls); this is the same conversion: strings and sequences longer than
``truncate_length`` are cut with ``'...'``, ``no_arr`` and ``no_str`` put a summary
(``<sequence type: double, length: 2>``, ``<string length: <6>>``) in place of arrays and
strings, and ``flow_style`` prints collections inline.

>>> from geometry_msgs.msg import Vector3
>>> print(message_to_yaml(Vector3(x=1.0, y=-0.5)), end='')
x: 1.0
y: -0.5
z: 0.0
"""
from __future__ import annotations

import array
import sys
from typing import Any

__all__ = ['fill_message', 'message_to_dict', 'message_to_yaml']


def _type_name(value_type) -> str:
    from rosidl_parser import definition as d
    if isinstance(value_type, d.BasicType):
        return value_type.typename
    if isinstance(value_type, d.AbstractWString):
        return 'wstring'
    if isinstance(value_type, d.AbstractString):
        return 'string'
    if isinstance(value_type, d.NamespacedType):
        return '/'.join(value_type.namespaced_name())
    return getattr(value_type, 'name', 'unknown')


def _array_summary(value, field_type) -> str:
    """``<sequence type: double, length: 2>`` for ``--no-arr``."""
    from rosidl_parser import definition as d
    name = _type_name(field_type.value_type)
    if isinstance(field_type, d.Array):
        return f'<array type: {name}[{field_type.size}]>'
    if isinstance(field_type, d.BoundedSequence):
        return f'<sequence type: {name}[{field_type.maximum_size}], length: {len(value)}>'
    return f'<sequence type: {name}, length: {len(value)}>'


def message_to_dict(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False) -> dict[str, Any]:
    """The fields of ``msg`` as a dict (insertion order = the message's field order), with
    nested messages as dicts and arrays as lists of plain Python values."""
    options = {'truncate_length': truncate_length, 'no_arr': no_arr, 'no_str': no_str}
    return {name: _plain(getattr(msg, name), field_type, **options)
            for name, field_type in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES)}


def _plain(value, field_type=None, *, truncate_length, no_arr, no_str):
    options = {'truncate_length': truncate_length, 'no_arr': no_arr, 'no_str': no_str}
    cut = truncate_length is not None
    if isinstance(value, bytes):
        text = ''.join(map(chr, value[:truncate_length] if cut else value))
        return text + '...' if cut and len(value) > truncate_length else text
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        return value[:truncate_length] + '...' if cut and len(value) > truncate_length else value
    if isinstance(value, (list, tuple, array.array)) or type(value).__name__ == 'ndarray':
        if no_arr and field_type is not None:
            return _array_summary(value, field_type)
        items = [_plain(v, **options) for v in (value[:truncate_length] if cut else value)]
        if cut and len(value) > truncate_length:
            items.append('...')
        return items
    if hasattr(value, 'item') and not isinstance(value, (bool, int, float)):
        return value.item()  # a numpy scalar
    if isinstance(value, (bool, int, float)):
        return value
    return message_to_dict(value, **options)


def message_to_yaml(msg: Any, *, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """``msg`` as the YAML ``ros2 topic echo`` prints (without its ``---`` line)."""
    import yaml
    return yaml.dump(message_to_dict(msg, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str),
                     sort_keys=False, allow_unicode=True, width=sys.maxsize,
                     default_flow_style=flow_style)


def fill_message(msg: Any, values: dict, *, path: str = '') -> list:
    """Set the fields of ``msg`` named in ``values`` (a mapping, as ``ros2 topic pub``
    takes: nested messages as mappings, arrays as lists), in place, as rosidl_runtime_py's
    ``set_message_fields`` does with ``expand_header_auto`` and ``expand_time_now``: a
    ``std_msgs/Header`` given as ``auto`` and a ``builtin_interfaces/Time`` given as
    ``now`` are stamped at each publish. Returns the stamp setters (each takes a
    builtin_interfaces Time); ValueError naming the field for an unknown field or a value
    of the wrong type.

    >>> from geometry_msgs.msg import PoseStamped
    >>> msg = PoseStamped()
    >>> len(fill_message(msg, {'header': 'auto', 'pose': {'position': {'x': 1.0}}}))
    1
    >>> msg.pose.position.x
    1.0
    """
    from rosidl_parser import definition as d
    setters: list = []
    fields = dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))
    for name, value in values.items():
        where = f'{path}{name}'
        if name not in fields:
            raise ValueError(f"{type(msg).__name__} has no field '{where}' "
                             f"(its fields: {', '.join(fields) or 'none'})")
        field_type, current = fields[name], getattr(msg, name)
        kind = '/'.join(field_type.namespaced_name()) if isinstance(field_type, d.NamespacedType) else ''
        if kind == 'std_msgs/msg/Header' and value == 'auto':
            setters.append(lambda stamp, header=current: setattr(header, 'stamp', stamp))
        elif kind == 'builtin_interfaces/msg/Time' and value == 'now':
            setters.append(lambda stamp, m=msg, n=name: setattr(m, n, stamp))
        elif kind:
            if not isinstance(value, dict):
                raise ValueError(f"field '{where}' is a {kind} message: give it a mapping, got {value!r}")
            setters += fill_message(current, value, path=where + '.')
        elif isinstance(field_type, d.AbstractNestedType) and isinstance(field_type.value_type, d.NamespacedType):
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise ValueError(f"field '{where}' is a list of messages: give a list of mappings, got {value!r}")
            items = []
            for i, item in enumerate(value):
                element = type(current[0])() if len(current) else _element_class(field_type.value_type)()
                setters += fill_message(element, item, path=f'{where}[{i}].')
                items.append(element)
            _set(msg, name, items, where)
        else:
            _set(msg, name, value, where)
    return setters


def _element_class(value_type):
    import importlib
    *package, name = value_type.namespaced_name()
    return getattr(importlib.import_module('.'.join(package)), name)


def _set(msg: Any, name: str, value: Any, where: str) -> None:
    """``msg.name = value`` (a float field takes an integer, as YAML's ``1`` for ``1.0``);
    ValueError naming the field when the message's own check refuses it."""
    current = getattr(msg, name)
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    elif isinstance(value, list) and (isinstance(current, array.array) and current.typecode in 'fd'
                                      or getattr(getattr(current, 'dtype', None), 'kind', '') == 'f'):
        value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    for kind, words in ((bool, 'a boolean'), (str, 'a string'), (int, 'an integer'), (float, 'a number')):
        if isinstance(current, kind):   # not every generated setter checks (Header's frame_id)
            if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
                raise ValueError(f"field '{where}' takes {words}, got {value!r}")
            break
    try:
        setattr(msg, name, value)
    except (AssertionError, TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"field '{where}': {value!r} does not fit it ({err or 'wrong type'})") from None
