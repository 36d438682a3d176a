"""The run file: a JSON file with a run's pids, mode and ROS domain, for the user's tools.

Written atomically once every node is started:
``{"pid", "mode", "domain_id", "bag", "nodes": {node: pid}, "state": "running"}`` (in
``--mode processes`` also ``"workdir"`` and ``"params_file"``), and
rewritten with ``"state": "done"`` and ``"exit_code"`` at the end. In-process, every node's
pid is the runner's own.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

__all__ = ['RUN_FILE_ENV', 'finish_run_file', 'read_json', 'write_run_file']

RUN_FILE_ENV = 'ROBOT_2R_RUN_FILE'


def read_json(path: Path) -> dict:
    """A JSON file's object, or {} when it is missing or not JSON."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}


def write_run_file(path: str | os.PathLike | None, **info) -> None:
    """Write the run file atomically; nothing without a path."""
    if not path:
        return
    info = {'pid': os.getpid(), 'state': 'running', **info}
    info = {k: (str(v) if isinstance(v, Path) else v) for k, v in info.items()}
    tmp = f'{path}.tmp{os.getpid()}'
    with open(tmp, 'w') as f:
        json.dump(info, f)
    os.replace(tmp, path)


def finish_run_file(path: str | os.PathLike | None, code: int) -> None:
    """Mark the run file done with the run's exit code."""
    if not path or not os.path.isfile(path):
        return
    info = read_json(Path(path))
    info.update(state='done', exit_code=code)
    write_run_file(path, **{k: v for k, v in info.items() if k != 'pid'})
