"""Message types by name: the rclpy class of a ``'pkg/msg/Name'``, the rosbags typestore,
and the message type of each topic of a bag.

No ROS and no rosbags import at module level: :func:`message_class` imports the message
package it is asked for, :func:`typestore` imports ``rosbags.typesys`` when called, and
:func:`topic_types` reads the connection objects it is given.
"""
from __future__ import annotations

import importlib
from typing import Any, Iterable

__all__ = ['message_class', 'topic_types', 'typestore']


def message_class(type_name: str) -> type:
    """The rclpy message class of ``type_name`` ('sensor_msgs/msg/JointState'), imported on
    demand. Raises ValueError for a name not of the form 'pkg/msg/Name', ImportError when the
    package is not installed and AttributeError when it has no such message."""
    pkg, _, name = type_name.split('/')
    module = importlib.import_module(f'{pkg}.msg')
    return getattr(module, name)


def typestore() -> Any:
    """The rosbags typestore of ROS 2 Kilted, or of Jazzy with a rosbags that has no Kilted
    store (the message definitions the suite uses are the same in both)."""
    from rosbags.typesys import Stores, get_typestore
    try:
        return get_typestore(Stores.ROS2_KILTED)
    except (AttributeError, KeyError):
        return get_typestore(Stores.ROS2_JAZZY)


def topic_types(connections: Iterable[Any]) -> dict[str, str]:
    """topic -> message type of a bag's connections (objects with ``.topic`` and
    ``.msgtype``, in the bag's connection order). A topic recorded through several
    connections gets the type of its first one, for the analysis and the replay alike."""
    types: dict[str, str] = {}
    for conn in connections:
        types.setdefault(conn.topic, conn.msgtype)
    return types
