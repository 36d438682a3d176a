"""Message types by name: the rclpy class of a ``'pkg/msg/Name'``, the rosbags typestore,
and the message type of each topic of a bag.

No ROS and no rosbags import at module level: :func:`message_class` imports the message
package it is asked for, :func:`typestore` imports ``rosbags.typesys`` when called, and
:func:`topic_types` reads the connection objects it is given.
"""
from __future__ import annotations

import functools
import importlib
from collections.abc import Iterable
from typing import Any

__all__ = ['message_class', 'topic_types', 'typestore']


def message_class(type_name: str) -> type:
    """The rclpy message class of ``type_name`` ('sensor_msgs/msg/JointState'), imported on
    demand. Raises ValueError for a name not of the form 'pkg/msg/Name', ImportError when the
    package is not installed and AttributeError when it has no such message."""
    pkg, _, name = type_name.split('/')
    module = importlib.import_module(f'{pkg}.msg')
    return getattr(module, name)


def typestore(types: Iterable[str] | None = None) -> Any:
    """The rosbags typestore of ROS 2 Kilted, or of Jazzy with a rosbags that has no Kilted
    store (the message definitions the suite uses are the same in both).

    ``types``: the message types the caller needs; when the suite's own definitions
    (robot_2r.typedefs, a copy of that store's) hold them all, a store of those alone
    (~0.01 s to make against ~0.2 s for the whole store, the same definitions, so the same
    bytes in a bag), made once a process and shared, with the (de)serialisers it compiles
    (a warm sweep point's recorder and its metrics take it anew each point; nothing here
    registers types in a store it returns), else the whole store, new."""
    from rosbags.typesys import Stores, get_typestore
    if types is not None:
        from robot_2r.typedefs import FIELDDEFS
        if all(t in FIELDDEFS for t in types):
            return _suite_store()
    try:
        return get_typestore(Stores.ROS2_KILTED)
    except (AttributeError, KeyError):
        return get_typestore(Stores.ROS2_JAZZY)


@functools.cache
def _suite_store() -> Any:
    """The store of robot_2r.typedefs' definitions alone, made once a process."""
    from rosbags.typesys import Stores, get_typestore

    from robot_2r.typedefs import FIELDDEFS
    store = get_typestore(Stores.EMPTY)
    store.register({name: _nodetypes(defs) for name, defs in FIELDDEFS.items()})
    return store


def _nodetypes(value: Any) -> Any:
    """A field definition of robot_2r.typedefs with its Nodetype numbers as Nodetype."""
    from rosbags.interfaces import Nodetype
    consts, fields = value
    return (list(consts), [(name, _ftype(ftype, Nodetype)) for name, ftype in fields])


def _ftype(ftype, nodetype):
    kind, rest = ftype
    if kind in (3, 4):   # ARRAY, SEQUENCE: (element type, length)
        return (nodetype(kind), (_ftype(rest[0], nodetype), rest[1]))
    return (nodetype(kind), rest)


def topic_types(connections: Iterable[Any]) -> dict[str, str]:
    """Topic -> message type of a bag's connections (objects with ``.topic`` and
    ``.msgtype``, in the bag's connection order). A topic recorded through several
    connections gets the type of its first one, for the analysis and the replay alike."""
    types: dict[str, str] = {}
    for conn in connections:
        types.setdefault(conn.topic, conn.msgtype)
    return types
