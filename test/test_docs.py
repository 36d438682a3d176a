"""The documents in docs/ hold to the code: the topic table of docs/design.md is
robot_2r.topics, its parameter table is robot_2r.config.SCHEMA, its column table the
export's (robot_2r.analysis.export.COLUMNS), and no tracked file points
outside the repository. Pure Python, no ROS."""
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
