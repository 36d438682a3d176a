"""A bag as one row per step: a pandas DataFrame, CSV, Parquet or MATLAB .mat (docs/design.md
section 8).

:func:`time_series` turns a bag (or a loaded :class:`~robot_2r.analysis.bag.Run`) into a
DataFrame with the columns of :data:`COLUMNS`, in that order, whatever the bag holds;
:func:`write` writes it as ``.csv``, ``.parquet`` or ``.mat``; ``robot-2r-analyze BAG
--export csv|parquet|mat`` does both.

Rows: one per step, the stamps of ``/joint_states`` (``bag.load_run``'s grid). Row k holds
every per-step message stamped t_k, so the row pairs what the topic contract pairs (the
command answering the state t_k, the contact force at t_k); the applied and external
torques are those applied over the step that *ended* at t_k (zeros at t_0). A value the
bag does not hold is NaN: a topic the run did not record (no contact emulator, or
``--no-diagnostics``) gives an all-NaN column, a step a topic lacks a NaN in that row;
a message stamped off the grid, or a second one with the same stamp, is dropped (counted
in ``Run.topics``). The column set never depends on the bag.

Every column is the bag's value as recorded (float64, bit for bit), except two derived
pairs: ``p_*`` = fk(q) of eq. 3.1 and ``v_*`` = J(q) qd of eq. 3.2, with the bag's arm.
(``robot-2r-analyze`` recomputes a lean run's penetration from q for its metrics; the
export does not: without ``/contact/state`` its columns are NaN.)

Files: CSV with a header row, each float as its shortest round-trip repr (``float(text)``
gives the bit pattern back), NaN as ``NaN``; Parquet through pyarrow (stamp_ns int64, the
rest float64); .mat (scipy.io.savemat, MATLAB 5) one n x 1 array per column, named as the
column (valid MATLAB identifiers), stamp_ns int64, the rest double.

    >>> [c.name for c in COLUMNS][:6]
    ['stamp_ns', 't_s', 'q1_rad', 'q2_rad', 'qd1_rad_s', 'qd2_rad_s']
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robot_2r import topics
from robot_2r.analysis import metrics
from robot_2r.analysis.bag import Run, load_run
from robot_2r.errors import Robot2RError


@dataclass(frozen=True)
class Column:
    """One column: its name (the unit last), where it comes from, and what it is."""

    name: str
    source: str        # the topic it is read from, or 'derived'
    meaning: str


def _c(name: str, source: str, meaning: str) -> Column:
    return Column(name, source, meaning)


_JS, _DER = topics.JOINT_STATES, 'derived'
COLUMNS: tuple[Column, ...] = (
    _c('stamp_ns', _JS, 't_k, integer ns (header stamp)'),
    _c('t_s', _JS, 't_k in s (sec + nanosec * 1e-9)'),
    _c('q1_rad', _JS, 'joint angle q1 (from the x axis)'),
    _c('q2_rad', _JS, 'joint angle q2 (relative to link 1)'),
    _c('qd1_rad_s', _JS, 'joint rate qd1'),
    _c('qd2_rad_s', _JS, 'joint rate qd2'),
    _c('tau_applied1_Nm', _JS, 'actuator torque j1 applied over the step ending at t_k'),
    _c('tau_applied2_Nm', _JS, 'actuator torque j2 applied over the step ending at t_k'),
    _c('p_x_m', _DER, 'end-effector C, x: fk(q) (eq. 3.1), frame base'),
    _c('p_y_m', _DER, 'end-effector C, y: fk(q) (eq. 3.1), frame base'),
    _c('v_x_m_s', _DER, 'velocity of C, x: J(q) qd (eq. 3.2)'),
    _c('v_y_m_s', _DER, 'velocity of C, y: J(q) qd (eq. 3.2)'),
    _c('p_target_x_m', topics.TARGET_POSE, 'target p~, x (eq. 3.12)'),
    _c('p_target_y_m', topics.TARGET_POSE, 'target p~, y (eq. 3.12)'),
    _c('v_target_x_m_s', topics.TARGET_TWIST, 'target velocity v~, x'),
    _c('v_target_y_m_s', topics.TARGET_TWIST, 'target velocity v~, y'),
    _c('tau_cmd1_Nm', topics.EFFORT_COMMAND, 'commanded torque j1 (eq. 3.9) answering the state t_k'),
    _c('tau_cmd2_Nm', topics.EFFORT_COMMAND, 'commanded torque j2 (eq. 3.9) answering the state t_k'),
    _c('F_x_N', topics.CONTROLLER_FORCE, 'impedance force F on C, x (eq. 3.11)'),
    _c('F_y_N', topics.CONTROLLER_FORCE, 'impedance force F on C, y (eq. 3.11)'),
    _c('tau_g1_Nm', topics.CONTROLLER_TERMS, 'gravity term j1'),
    _c('tau_g2_Nm', topics.CONTROLLER_TERMS, 'gravity term j2'),
    _c('tau_f1_Nm', topics.CONTROLLER_TERMS, 'friction term j1'),
    _c('tau_f2_Nm', topics.CONTROLLER_TERMS, 'friction term j2'),
    _c('tau_i1_Nm', topics.CONTROLLER_TERMS, 'impedance term j1 (J^T F)'),
    _c('tau_i2_Nm', topics.CONTROLLER_TERMS, 'impedance term j2 (J^T F)'),
    _c('F_contact_x_N', topics.CONTACT_WRENCH, 'force of the object on C, x'),
    _c('F_contact_y_N', topics.CONTACT_WRENCH, 'force of the object on C, y'),
    _c('penetration_m', topics.CONTACT_STATE, 'penetration of C into the object (>= 0)'),
    _c('distance_m', topics.CONTACT_STATE, 'signed distance of C to the object (> 0 outside)'),
    _c('in_contact', topics.CONTACT_STATE, '1 in contact, else 0'),
    _c('tau_ext1_Nm', topics.EXTERNAL_EFFORT, 'J^T F_contact j1 applied over the step ending at t_k'),
    _c('tau_ext2_Nm', topics.EXTERNAL_EFFORT, 'J^T F_contact j2 applied over the step ending at t_k'),
)

# Which Run array (and its columns) fills each run of COLUMNS read from a topic.
_FROM_RUN = (
    ('q', ('q1_rad', 'q2_rad')),
    ('qd', ('qd1_rad_s', 'qd2_rad_s')),
    ('effort_applied', ('tau_applied1_Nm', 'tau_applied2_Nm')),
    ('p_target', ('p_target_x_m', 'p_target_y_m')),
    ('v_target', ('v_target_x_m_s', 'v_target_y_m_s')),
    ('tau_command', ('tau_cmd1_Nm', 'tau_cmd2_Nm')),
    ('force', ('F_x_N', 'F_y_N')),
    ('terms', ('tau_g1_Nm', 'tau_g2_Nm', 'tau_f1_Nm', 'tau_f2_Nm', 'tau_i1_Nm', 'tau_i2_Nm')),
    ('contact_force', ('F_contact_x_N', 'F_contact_y_N')),
    ('contact_state', ('penetration_m', 'distance_m', 'in_contact')),
    ('external_effort', ('tau_ext1_Nm', 'tau_ext2_Nm')),
)

# Format name -> file suffix.
FORMATS = {'csv': '.csv', 'parquet': '.parquet', 'mat': '.mat'}

_MATLAB_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]{0,62}\Z')


def columns(run: Run) -> dict[str, np.ndarray]:
    """The (n,) arrays of :data:`COLUMNS`, by name, from a loaded run (see the module
    docstring; a topic the bag lacks gives NaN)."""
    n = run.n
    out: dict[str, np.ndarray] = {'stamp_ns': np.asarray(run.stamp_ns, dtype=np.int64),
                                  't_s': np.asarray(run.t, dtype=np.float64)}
    for attr, names in _FROM_RUN:
        values = getattr(run, attr)
        if attr in run.recomputed:
            values = None    # derived from q by load_run, not the bag's messages
        for j, name in enumerate(names):
            out[name] = np.full(n, np.nan) if values is None else np.array(values[:, j], dtype=np.float64)
    arm = run.arm
    p = metrics.end_effector(run.q, arm.l1, arm.l2)
    v = metrics.end_effector_velocity(run.q, run.qd, arm.l1, arm.l2)
    out.update(p_x_m=p[:, 0], p_y_m=p[:, 1], v_x_m_s=v[:, 0], v_y_m_s=v[:, 1])
    return {c.name: out[c.name] for c in COLUMNS}


def time_series(bag: str | os.PathLike | Run):
    """The bag's time series as a pandas DataFrame, one row per step, the columns of
    :data:`COLUMNS` in order (units in the names; see the module docstring).

    ``bag``: a bag folder, its .mcap file, or a :class:`Run` already loaded. ``.attrs``
    holds ``bag`` (its path), ``config_source`` and ``absent`` (the topics of COLUMNS the
    bag holds no message of). Raises Robot2RError for what ``load_run`` rejects.
    """
    import pandas as pd
    run = bag if isinstance(bag, Run) else load_run(bag)
    table = pd.DataFrame(columns(run))
    present = {t for t, info in run.topics.items() if info.count}
    table.attrs = {'bag': str(run.path), 'config_source': run.config_source,
                   'absent': sorted({c.source for c in COLUMNS if c.source != _DER} - present)}
    return table


def format_of(path: str | os.PathLike) -> str:
    """The format a file name's suffix names (.csv, .parquet, .mat); Robot2RError if none."""
    suffix = Path(path).suffix.lower()
    for fmt, ext in FORMATS.items():
        if suffix == ext:
            return fmt
    raise Robot2RError(f'{path}: unknown export format {suffix or "(no suffix)"!r}: '
                       f'expected {", ".join(FORMATS.values())}')


def write(table: Any, path: str | os.PathLike, fmt: str | None = None) -> Path:
    """Write a :func:`time_series` table to ``path`` as ``fmt`` (default: from the suffix)
    and return the path. The file appears whole or not at all (written next to it, then
    renamed); Robot2RError (one line) when it cannot be written."""
    path = Path(path)
    fmt = format_of(path) if fmt is None else fmt
    if fmt not in FORMATS:
        raise Robot2RError(f'unknown export format {fmt!r}: expected {", ".join(FORMATS)}')
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        if fmt == 'csv':
            table.to_csv(tmp, index=False, na_rep='NaN')
        elif fmt == 'parquet':
            table.to_parquet(tmp, engine='pyarrow', index=False)
        else:
            _write_mat(table, tmp)
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise Robot2RError(f'{path}: cannot write: {err.strerror or err}') from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _write_mat(table: Any, path: Path) -> None:
    from scipy.io import savemat
    bad = [name for name in table.columns if not _MATLAB_NAME.match(str(name))]
    if bad:
        raise Robot2RError(f'not valid MATLAB names: {", ".join(map(str, bad))}')
    arrays = {str(name): table[name].to_numpy()[:, None] for name in table.columns}
    with open(path, 'wb') as f:
        savemat(f, arrays, format='5', oned_as='column')


__all__ = ['COLUMNS', 'FORMATS', 'Column', 'columns', 'format_of', 'time_series', 'write']
