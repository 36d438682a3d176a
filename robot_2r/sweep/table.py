"""A sweep's results: one row a point, written as each run ends, read back to resume.

A row (:func:`row`): ``point``, one column per swept parameter, then ``steps``,
``wall_time_s``, ``real_time_factor``, ``status`` (``ok`` or ``failed``), ``failure`` (one
line, or None), ``worker`` (the Dask worker's address), ``task_time_s`` (the point's wall
time on its worker: the run with its start-up, and the metrics), then every scalar and list of the
run's ``robot-2r-analyze`` metrics.json entry flattened with dots (:func:`flatten`:
``tracking.rms_m``, ``contact.peak_force_N``, ``torques.peak_command_Nm`` a list of two,
``topics./clock.count``, ...), the values exactly those of metrics.json. ``bag`` is the
kept bag (``DIR/bags/<point>``, with ``--bags``) or None.

Files in the sweep's folder (:class:`ResultsTable`): ``rows.jsonl``, every row appended as
one JSON line the moment its run ends, so a kill at any moment loses no finished row
(``--resume`` reads it); ``results.parquet`` (pyarrow; lists as Arrow lists) and
``results.csv`` (lists as JSON), every row so far in point order, rewritten atomically
after a row when the last rewrite is long enough ago that rewriting takes at most
WRITE_SHARE of the sweep's time (a 1000-row table takes ~0.3 s to write: rewritten after
every row, a long sweep's client spent more time writing than its workers stepping), and
always at the end; ``spec.yaml`` (the spec as given) and ``sweep.json`` (robot_2r's
version, the point count, the swept keys).
"""
from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from robot_2r.errors import Robot2RError
from robot_2r.sweep.spec import SweepSpec

__all__ = ['FIRST_COLUMNS', 'ResultsTable', 'flatten', 'row']

FIRST_COLUMNS = ('steps', 'wall_time_s', 'real_time_factor', 'status', 'failure', 'worker', 'task_time_s')
WRITE_SHARE = 0.05   # of the sweep's wall time, at most, spent rewriting results.parquet and .csv


def flatten(entry: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested mappings flattened to dotted keys; scalars, None and lists kept as they are.

    >>> flatten({'tracking': {'rms_m': 0.01}, 'torques': {'peak_command_Nm': [1.0, 2.0]}, 'contact': None})
    {'tracking.rms_m': 0.01, 'torques.peak_command_Nm': [1.0, 2.0], 'contact': None}
    """
    out: dict[str, Any] = {}
    for key, value in entry.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, f'{name}.'))
        elif isinstance(value, Mapping):
            out[name] = None
        else:
            out[name] = value
    return out


def row(point_id: str, values: Mapping[str, Any], outcome: Mapping[str, Any]) -> dict[str, Any]:
    """The table row of a point: its id, its swept values, then the run's outcome (as the
    worker returned it: steps, wall_time_s, ..., and ``metrics``, the metrics.json entry)."""
    out = {'point': point_id, **values}
    out.update({k: outcome.get(k) for k in FIRST_COLUMNS})
    metrics = outcome.get('metrics')
    if metrics:
        out.update({k: v for k, v in flatten(metrics).items() if k not in out or k == 'bag'})
    out['bag'] = outcome.get('bag')
    return out


def _columns(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    seen: dict[str, None] = {}
    for r in rows:
        seen.update(dict.fromkeys(r))
    return list(seen)


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(f'.{path.name}.tmp{os.getpid()}')
    write(tmp)
    os.replace(tmp, path)


def _plain(value: Any) -> Any:
    """A numpy scalar or array in a row as the Python value JSON takes."""
    if hasattr(value, 'tolist'):
        return value.tolist()
    raise TypeError(f'{type(value).__name__} in a row: not JSON')


def _csv_cell(value: Any) -> Any:
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return value


class ResultsTable:
    """The rows of a sweep in folder ``out``: :meth:`add` journals each as it comes and
    rewrites the tables when due (module doc); :meth:`flush` rewrites them if a row is not
    in them yet."""

    PARQUET = 'results.parquet'
    CSV = 'results.csv'
    JOURNAL = 'rows.jsonl'

    def __init__(self, out: str | Path, spec: SweepSpec, *, resume: bool = False):
        self.out = Path(out)
        self.spec = spec
        self.rows: list[dict[str, Any]] = []
        self._order = {p.id: i for i, p in enumerate(spec.points)}
        self._csv_columns: list[str] = []
        self._csv_lines: dict[str, str] = {}   # point -> its CSV line for _csv_columns
        self._due = 0.0          # time.monotonic() from which the tables may be rewritten
        self._unwritten = False  # a row is journalled but not in the tables yet
        if self.out.exists() and not self.out.is_dir():
            raise Robot2RError(f'--out: {self.out} exists and is not a folder')
        spec_file = self.out / 'spec.yaml'
        if resume:
            if not spec_file.is_file():
                raise Robot2RError(f'--resume: {self.out} holds no sweep (no spec.yaml)')
            kept = yaml.safe_load(spec_file.read_text())
            if kept != spec.source:
                raise Robot2RError(f'--resume: the spec differs from the one in {spec_file}; '
                                   'resume with that spec, or sweep into another --out')
            self.rows = self._read()
        elif any((self.out / n).exists() for n in (self.PARQUET, self.JOURNAL)) or spec_file.exists():
            raise Robot2RError(f'--out: {self.out} holds a sweep already; --resume it or choose another folder')

    def begin(self) -> None:
        """Create the folder and write spec.yaml and sweep.json (robot_2r's version)."""
        spec = self.spec
        spec_file = self.out / 'spec.yaml'
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise Robot2RError(f'--out: cannot create {str(self.out)!r}: {err.strerror}') from err
        from robot_2r import __version__
        spec_file.write_text(yaml.safe_dump(spec.source, sort_keys=False))
        (self.out / 'sweep.json').write_text(json.dumps(
            {'robot_2r_version': __version__, 'points': len(spec.points),
             'parameters': list(spec.parameters)}, indent=2) + '\n')

    def _read(self) -> list[dict[str, Any]]:
        """The rows kept in ``out``: results.parquet's, then the journal's that it lacks (a
        sweep killed between two rewrites; a last line cut short by the kill is no row)."""
        rows: dict[str, dict[str, Any]] = {}
        path = self.out / self.PARQUET
        if path.is_file():
            import pyarrow.parquet as pq
            rows = {r.get('point'): r for r in pq.read_table(path).to_pylist()}
        journal = self.out / self.JOURNAL
        if journal.is_file():
            for line in journal.read_text().splitlines():
                try:
                    r = json.loads(line)
                except ValueError:
                    continue
                if isinstance(r, dict):
                    rows.setdefault(r.get('point'), r)
        return [r for point, r in rows.items() if point in self._order]

    @property
    def done(self) -> set[str]:
        """The ids of the points with a row."""
        return {r['point'] for r in self.rows}

    def add(self, new_row: dict[str, Any]) -> None:
        """Append a row to the journal (one write of one line), and rewrite the tables if
        due (module doc)."""
        self.rows.append(new_row)
        line = (json.dumps(new_row, default=_plain) + '\n').encode()
        fd = os.open(self.out / self.JOURNAL, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)   # one write: a kill leaves the line whole or not there
        finally:
            os.close(fd)
        self._unwritten = True
        if time.monotonic() >= self._due:
            self.write()

    def flush(self) -> None:
        """Rewrite the tables if a row is not in them yet (the sweep's end, or when due)."""
        if self._unwritten:
            self.write()

    def flush_due(self) -> None:
        """:meth:`flush` once the last rewrite is long enough ago (module doc)."""
        if self._unwritten and time.monotonic() >= self._due:
            self.write()

    def ordered(self) -> list[dict[str, Any]]:
        """The rows in point order."""
        order = self._order
        return sorted(self.rows, key=lambda r: order.get(r['point'], math.inf))

    def write(self) -> None:
        """Both files from every row so far, in point order."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        start = time.monotonic()
        rows = self.ordered()
        columns = _columns(rows)
        table = pa.table({c: pa.array([r.get(c) for r in rows]) for c in columns})
        _atomic_write(self.out / self.PARQUET, lambda p: pq.write_table(table, p))
        self._write_csv(rows, columns)
        self._unwritten = False
        end = time.monotonic()
        self._due = end + (end - start) * (1.0 - WRITE_SHARE) / WRITE_SHARE

    def _write_csv(self, rows, columns) -> None:
        import csv
        import io
        if columns != self._csv_columns:   # the lines rendered for other columns are no use
            self._csv_lines.clear()
            self._csv_columns = columns
        lines = self._csv_lines
        for r in rows:
            if r['point'] not in lines:
                buf = io.StringIO()
                csv.writer(buf).writerow(['' if r.get(c) is None else _csv_cell(r.get(c)) for c in columns])
                lines[r['point']] = buf.getvalue()

        def write(path: Path) -> None:
            with open(path, 'w', newline='') as f:
                csv.writer(f).writerow(columns)
                f.write(''.join(lines[r['point']] for r in rows))
        _atomic_write(self.out / self.CSV, write)

    def frame(self):
        """The rows as a pandas DataFrame, in point order (lists stay Python lists)."""
        import pandas as pd
        rows = self.ordered()
        columns = _columns(rows)
        return pd.DataFrame({c: pd.Series([r.get(c) for r in rows], dtype=object) for c in columns}
                            if rows else {}).infer_objects()
