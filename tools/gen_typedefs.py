"""Write robot_2r/typedefs.py: the rosbags field definitions of the suite's message types
and every type they use, copied from rosbags' ROS 2 Kilted store (what
robot_2r.msgtypes.typestore() loads in full: 160-odd types, a fifth of a second at every
start). test/test_msgtypes.py checks the copy against the store.

    .venv/bin/python tools/gen_typedefs.py
"""
from __future__ import annotations

import enum
import pprint
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

HEAD = '''"""The rosbags field definitions of the suite's message types (robot_2r.topics.TYPES) and of
every type they use: a copy of rosbags' ROS 2 Kilted store's, made by tools/gen_typedefs.py
(do not edit; test/test_msgtypes.py checks it against the store), so that a recorder or a
warm run's metrics need not load the whole store (robot_2r.msgtypes.typestore).

Nodetype numbers: 1 BASE, 2 NAME, 3 ARRAY, 4 SEQUENCE (rosbags.interfaces.Nodetype).
"""
from __future__ import annotations

__all__ = ['FIELDDEFS']

'''


def closure(fielddefs: dict, names) -> dict:
    """The definitions of ``names`` and of every type their fields use."""
    todo, out = list(names), {}

    def used(ftype):
        kind, rest = ftype
        if kind == 2:
            yield rest
        elif kind in (3, 4):
            yield from used(rest[0])
    while todo:
        name = todo.pop()
        if name not in out:
            out[name] = fielddefs[name]
            todo.extend(n for _, ft in out[name][1] for n in used(ft))
    return dict(sorted(out.items()))


def plain(value):
    """Nodetype members as their numbers, tuples and lists kept."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    if isinstance(value, enum.Enum):
        return value.value
    return value


def main() -> int:
    from rosbags.typesys import Stores, get_typestore

    from robot_2r import topics
    defs = closure(get_typestore(Stores.ROS2_KILTED).fielddefs, set(topics.TYPES.values()))
    text = HEAD + 'FIELDDEFS = ' + pprint.pformat(plain(defs), width=100, sort_dicts=False) + '\n'
    (ROOT / 'robot_2r' / 'typedefs.py').write_text(text)
    print(f'robot_2r/typedefs.py: {len(defs)} types')
    return 0


if __name__ == '__main__':
    sys.exit(main())
