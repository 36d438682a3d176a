"""The documents in docs/ hold to the code: the topic table of docs/design.md is
robot_2r.topics, its parameter table is robot_2r.config.SCHEMA, its column table the
export's (robot_2r.analysis.export.COLUMNS), its DDS type table the message definitions
and the suite's codecs, model.md's evaluation order of the control law
robot_2r.model.control.impedance_floats bit for bit, and no tracked file points outside
the repository. Pure Python, no ROS."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from robot_2r import config, topics

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / 'docs' / 'design.md'
OUTSIDE = ('../' + 'shared', 'DESIGN' + '.md')  # split, so this file does not match


def markdown_tables(text: str) -> list[list[list[str]]]:
    """Every table of a Markdown text: a list of rows (header first, the |---| line left
    out), each a list of stripped cells (``\\|`` inside a cell is a literal bar)."""
    tables, current = [], None
    for line in text.splitlines():
        if line.startswith('|'):
            cells = [c.strip().replace('\\|', '|')
                     for c in re.split(r'(?<!\\)\|', line.strip())[1:-1]]
            if all(re.fullmatch(r':?-+:?', c) for c in cells):
                continue
            if current is None:
                current = []
                tables.append(current)
            current.append(cells)
        else:
            current = None
    return tables


def table_with_header(text: str, first: str) -> list[dict[str, str]]:
    """The one table whose first header cell is ``first``, as dicts keyed by header."""
    found = [t for t in markdown_tables(text) if t[0][0] == first]
    assert len(found) == 1, f'expected one table headed {first!r} in docs/design.md, got {len(found)}'
    header, *rows = found[0]
    for row in rows:
        assert len(row) == len(header), f'row {row} has {len(row)} cells, header {len(header)}'
    return [dict(zip(header, row)) for row in rows]


def code(cell: str) -> str:
    """The text of a cell written as one `code span`."""
    match = re.fullmatch(r'`([^`]*)`', cell)
    assert match, f'expected a `code` cell, got {cell!r}'
    return match.group(1)


@pytest.fixture(scope='module')
def design() -> str:
    return DESIGN.read_text()


def test_markdown_tables_parse_cells_and_escaped_bars():
    text = 'x\n| a | b |\n|---|:-:|\n| `1` | c \\| d |\n\n| z |\n|---|\n'
    assert markdown_tables(text) == [[['a', 'b'], ['`1`', 'c | d']], [['z']]]


def test_topic_table_is_the_contract(design):
    rows = table_with_header(design, 'topic')
    documented = [code(row['topic']) for row in rows]
    assert len(documented) == len(set(documented)), 'a topic is listed twice'
    assert set(documented) == set(topics.TYPES), (
        f'missing: {sorted(set(topics.TYPES) - set(documented))}, '
        f'not in topics.TYPES: {sorted(set(documented) - set(topics.TYPES))}')
    publisher_of = {t: node for node, published in topics.PUBLISHES.items() for t in published}
    publisher_of[topics.PARAMETER_CHANGES] = 'any node of the suite'   # each node its own changes
    for row in rows:
        topic = code(row['topic'])
        assert code(row['type']) == topics.TYPES[topic], topic
        assert row['publisher'] == publisher_of[topic], topic
        assert row['units, frame, meaning'], topic


def test_export_column_table_is_the_export(design):
    from robot_2r.analysis import export
    rows = table_with_header(design, 'column')
    assert [code(r['column']) for r in rows] == [c.name for c in export.COLUMNS]
    for row, column in zip(rows, export.COLUMNS):
        source = 'derived' if row['from'] == 'derived' else code(row['from'])
        assert (source, row['meaning']) == (column.source, column.meaning), column.name


def test_parameter_table_is_the_generated_one(design):
    assert config.parameter_table() in design, (
        'docs/design.md: the parameter table is not robot_2r.config.parameter_table(); '
        'paste its output into section 9')


def test_parameter_table_is_the_schema(design):
    rows = table_with_header(design, 'section')
    documented = {(code(r['section']), code(r['name'])): r for r in rows}
    assert len(documented) == len(rows), 'a parameter is listed twice'
    schema = {(section, spec.name): spec for section, specs in config.SCHEMA.items() for spec in specs}
    assert set(documented) == set(schema), (
        f'missing: {sorted(set(schema) - set(documented))}, '
        f'not in the schema: {sorted(set(documented) - set(schema))}')
    for key, spec in schema.items():
        row = documented[key]
        assert row['type'] == spec.type, key
        default = json.loads(code(row['default']))
        assert default == spec.default and type(default) is type(spec.default), key
        assert row['description'].replace('&lt;', '<') == spec.description, key
        assert row['at run time'] == ('live' if spec.live else 'read-only'), key


def test_parameter_table_renders_ranges():
    table = config.parameter_table()
    assert '| `/**` | `dt` | double | `0.001` | (0, 1] |' in table
    assert '| `/**` | `g` | double | `9.80665` | [0, inf) |' in table
    assert '| `plant` | `substeps` | integer | `1` | [1, 1000] |' in table
    assert '| one of half_plane, box, disk |' in table
    assert '| `plant` | `initial_position` | double_array | `[0.0, 0.0]` | 2 numbers |' in table


def tracked_files() -> list[Path]:
    if shutil.which('git') is None:
        pytest.skip('git not installed')
    try:
        out = subprocess.run(['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True,
                             check=True).stdout
    except subprocess.CalledProcessError:
        pytest.skip('not a git checkout')
    return [ROOT / name for name in out.decode().split('\0') if name]


def test_no_tracked_file_points_outside_the_repository():
    offenders = []
    for path in tracked_files():
        if not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue  # a binary file (a picture, say)
        for number, line in enumerate(text.splitlines(), 1):
            if any(needle in line for needle in OUTSIDE):
                offenders.append(f'{path.relative_to(ROOT)}:{number}: {line.strip()}')
    assert not offenders, 'references outside the repository:\n' + '\n'.join(offenders)


def test_readme_links_the_docs():
    readme = (ROOT / 'README.md').read_text()
    for name in ('docs/design.md', 'docs/model.md', 'docs/performance.md'):
        assert f']({name}' in readme, name
        assert (ROOT / name).is_file(), name


# --- section 10: the DDS types, field by field ---

_PRIMITIVES = {'float64': 'double', 'float32': 'float', 'bool': 'boolean', 'string': 'string',
               'int32': 'int32', 'uint32': 'uint32', 'uint8': 'uint8'}
_CDR = {'int32': ('<i', 4), 'uint32': ('<I', 4), 'double': ('<d', 8), 'float': ('<f', 4),
        'boolean': ('<?', 1), 'uint8': ('<B', 1)}


def dds_name(ros_type: str) -> str:
    pkg, _, name = ros_type.split('/')
    return f'{pkg}::msg::dds_::{name}_'


@pytest.fixture(scope='module')
def dds_types(design) -> dict[str, list[tuple[str, str]]]:
    """The table of section 10: DDS type -> [(member type, member name), ...]."""
    section = design[design.index('## 10. Any DDS on the wire'):design.index('## 11.')]
    types = {}
    for row in table_with_header(section, 'DDS type'):
        members = [code(c.strip()).rsplit(' ', 1) for c in re.findall(r'`[^`]*`', row['fields, in order'])]
        types[code(row['DDS type'])] = [(t, n) for t, n in members]
    return types


def _member_type(node) -> str:
    from rosbags.typesys.base import Nodetype
    kind, details = node
    if kind == Nodetype.BASE:
        return _PRIMITIVES[details[0]]
    if kind == Nodetype.NAME:
        return dds_name(details)
    assert kind == Nodetype.SEQUENCE and details[1] == 0, node  # unbounded
    return f'sequence<{_member_type(details[0])}>'


def test_dds_type_table_is_the_message_definitions(dds_types):
    """Every type of the topic contract and every type nested in one is in the table,
    with the members of its .msg definition (the rosbags typestore's), in order."""
    from robot_2r.msgtypes import typestore
    store = typestore()
    wanted, todo = {}, sorted(set(topics.TYPES.values()))
    while todo:
        ros_type = todo.pop()
        members = [(_member_type(node), name) for name, node in store.fielddefs[ros_type][1]]
        wanted[dds_name(ros_type)] = members
        todo += [t for _, node in store.fielddefs[ros_type][1] for t in _nested(node)
                 if dds_name(t) not in wanted and t not in todo]
    assert sorted(dds_types) == sorted(wanted)
    for name, members in wanted.items():
        assert dds_types[name] == members, name


def _nested(node) -> list[str]:
    from rosbags.typesys.base import Nodetype
    kind, details = node
    if kind == Nodetype.NAME:
        return [details]
    return _nested(details[0]) if kind == Nodetype.SEQUENCE else []


def _read(types, kind: str, data: bytes, off: int):
    """One member of type ``kind`` read from CDR ``data`` at ``off`` (relative to the byte
    after the encapsulation) by the rules of section 10's data representation alone."""
    import struct

    def align(n):
        return off + (-off) % n
    if kind == 'string':
        off = align(4)
        (n,) = struct.unpack_from('<I', data, 4 + off)
        assert data[4 + off + 4 + n - 1] == 0
        return data[4 + off + 4:4 + off + 4 + n - 1].decode(), off + 4 + n
    if kind.startswith('sequence<'):
        off = align(4)
        (count,) = struct.unpack_from('<I', data, 4 + off)
        off += 4
        items = []
        for _ in range(count):
            item, off = _read(types, kind[len('sequence<'):-1], data, off)
            items.append(item)
        return items, off
    if kind in _CDR:
        fmt, size = _CDR[kind]
        off = align(size)
        return struct.unpack_from(fmt, data, 4 + off)[0], off + size
    value = {}
    for member, name in types[kind]:
        value[name], off = _read(types, member, data, off)
    return value, off


def _decode(types, ros_type: str, data: bytes) -> dict:
    assert data[:4] == b'\x00\x01\x00\x00'
    value, end = _read(types, dds_name(ros_type), data, 0)
    assert len(data) - 4 - end in range(4) and not any(data[4 + end:])  # zeros to a multiple of 4
    assert len(data) % 4 == 0
    return value


def test_the_suites_codecs_write_what_the_dds_type_table_says(dds_types):
    """The bytes of the suite's own codecs, read back with nothing but the table and the
    data representation of section 10."""
    from robot_2r import wire, wire_markers
    ns = 1_234_567_891
    stamp = {'sec': 1, 'nanosec': 234_567_891}
    assert _decode(dds_types, 'rosgraph_msgs/msg/Clock', wire.encode_clock(ns)) == {'clock': stamp}
    assert _decode(dds_types, 'sensor_msgs/msg/JointState', wire.encode_state(ns, 0.1, 0.2, 0.3, 0.4, 5.0, 6.0)) == {
        'header': {'stamp': stamp, 'frame_id': ''}, 'name': ['joint1', 'joint2'],
        'position': [0.1, 0.2], 'velocity': [0.3, 0.4], 'effort': [5.0, 6.0]}
    assert _decode(dds_types, 'sensor_msgs/msg/JointState', wire.EFFORT.encode_floats(ns, 7.0, 8.0))['effort'] == [7.0, 8.0]
    header = {'stamp': stamp, 'frame_id': 'base'}
    zero = {'x': 0.0, 'y': 0.0, 'z': 0.0}
    assert _decode(dds_types, 'geometry_msgs/msg/PoseStamped', wire.encode_pose(ns, (0.3, 0.5))) == {
        'header': header, 'pose': {'position': {'x': 0.3, 'y': 0.5, 'z': 0.0},
                                   'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 1.0}}}
    assert _decode(dds_types, 'geometry_msgs/msg/TwistStamped', wire.encode_twist(ns, (0.1, -0.2))) == {
        'header': header, 'twist': {'linear': {'x': 0.1, 'y': -0.2, 'z': 0.0}, 'angular': zero}}
    assert _decode(dds_types, 'geometry_msgs/msg/WrenchStamped', wire.encode_wrench(ns, (23.0, -6.9))) == {
        'header': header, 'wrench': {'force': {'x': 23.0, 'y': -6.9, 'z': 0.0}, 'torque': zero}}
    assert _decode(dds_types, 'geometry_msgs/msg/Vector3Stamped', wire.encode_contact_state(ns, 0.002, -0.002, True)) == {
        'header': header, 'vector': {'x': 0.002, 'y': -0.002, 'z': 1.0}}
    for text in ('', 'ab', '{"node": "plant"}'):
        assert _decode(dds_types, 'std_msgs/msg/String', wire_markers.encode_string(text)) == {'data': text}


def test_the_control_laws_evaluation_order_is_the_reference_bit_for_bit():
    """docs/model.md's evaluation-order block, run as written, gives impedance_floats's
    very bits, at random states, targets and non-diagonal gains with friction."""
    import math

    import numpy as np

    from robot_2r.model.arm import ArmParameters
    from robot_2r.model.control import ImpedanceGains, impedance_floats
    text = (ROOT / 'docs' / 'model.md').read_text()
    block = re.search(r'<!-- control law: evaluation order -->\n```python\n(.*?)```', text, re.S).group(1)
    program = compile(block, 'docs/model.md', 'exec')
    rng = np.random.default_rng(28)
    for _ in range(500):
        arm = ArmParameters(m1=float(rng.uniform(0.5, 5)), m2=float(rng.uniform(0.5, 5)),
                            l1=float(rng.uniform(0.2, 1)), l2=float(rng.uniform(0.2, 1)))
        a, b, c = (rng.normal(size=(2, 2)) for _ in range(3))
        gains = ImpedanceGains(K=a @ a.T * 300 + np.eye(2), D=b @ b.T * 50 + np.eye(2), b_hat=c @ c.T)
        q1, q2, w1, w2, ptx, pty, vtx, vty = (float(v) for v in rng.normal(size=8))
        names = {'sin': math.sin, 'cos': math.cos, 'q1': q1, 'q2': q2, 'w1': w1, 'w2': w2, 'ptx': ptx,
                 'pty': pty, 'vtx': vtx, 'vty': vty, 'l1': arm.l1, 'l2': arm.l2, 'm1': arm.m1, 'm2': arm.m2,
                 'g': arm.g}
        for letter, rows in (('k', gains.K_rows), ('d', gains.D_rows), ('b', gains.b_rows)):
            for i in range(2):
                for j in range(2):
                    names[f'{letter}{i + 1}{j + 1}'] = rows[i][j]
        exec(program, names)
        ref = impedance_floats(q1, q2, w1, w2, ptx, pty, vtx, vty, arm, gains)
        g1, g2, f1, f2, i1, i2, fx, fy, px, py, vx, vy = ref
        assert [names[k] for k in ('g1', 'g2', 'f1', 'f2', 'i1', 'i2', 'fx', 'fy', 'px', 'py', 'vx', 'vy')] == list(ref)
        assert (names['tau1'], names['tau2']) == (g1 + f1 + i1, g2 + f2 + i2)
