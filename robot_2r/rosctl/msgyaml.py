"""A ROS message as ``ros2 topic echo`` prints it: YAML, fields in the order of the
``.msg`` file, block style, nested messages as mappings, arrays as lists.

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

__all__ = ['message_to_dict', 'message_to_yaml']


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
