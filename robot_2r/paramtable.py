"""The parameter table of docs/design.md, made from the schema (pure Python, no ROS)."""
from __future__ import annotations

import json

from robot_2r.config import INF, ParamSpec


def _cell(text: str) -> str:
    return text.replace('|', '\\|').replace('<', '&lt;')


def _number_text(value: float) -> str:
    return f'{value:g}'.replace('e+0', 'e').replace('e+', 'e')


def _range_text(spec: ParamSpec) -> str:
    """The values a parameter accepts, as the table shows them."""
    if spec.choices:
        return 'one of ' + ', '.join(spec.choices)
    if spec.length is not None:
        return f'{spec.length} numbers'
    if spec.low is None and spec.high is None:
        return 'any' if spec.type in ('double', 'integer') else ''
    low = '-inf' if spec.low is None else _number_text(spec.low)
    high = 'inf' if spec.high is None or spec.high == INF else _number_text(spec.high)
    opening = '(' if spec.positive or spec.low is None else '['
    closing = ')' if high == 'inf' else ']'
    return f'{opening}{low}, {high}{closing}'


def markdown_table(schema: dict[str, tuple[ParamSpec, ...]]) -> str:
    """Every parameter of ``schema`` (:data:`robot_2r.config.SCHEMA`) as the Markdown table of docs/design.md (section,
    name, type, default as JSON, accepted range, live or read-only, description); test/test_docs.py checks
    that the document holds exactly this table."""
    lines = ['| section | name | type | default | range | at run time | description |',
             '|---|---|---|---|---|---|---|']
    for section, specs in schema.items():
        for spec in specs:
            lines.append(f'| `{section}` | `{spec.name}` | {spec.type} | `{json.dumps(spec.default)}` '
                         f'| {_cell(_range_text(spec))} | {"live" if spec.live else "read-only"} '
                         f'| {_cell(spec.description)} |')
    return '\n'.join(lines) + '\n'
