"""Scripted parameter changes (``robot_2r.simulate(..., parameter_schedule=...)``):
``{t_seconds: {node: {name: value}}}`` checked before any node starts and turned into
``{node: {t_k ns: {name: value}}}`` for each node's :class:`robot_2r.nodes.live.LiveParameters`,
which makes each set when it reaches the step whose t_k == t, so it applies from that step."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import step_ns

__all__ = ['check_schedule']

Schedule = dict[str, dict[int, dict[str, Any]]]


def _step_of(t: Any, dt_ns: int, steps: int) -> int:
    """t_k (ns) of the step whose time is ``t`` s; Robot2RError if off the grid or the run."""
    field = f'parameter_schedule[{t!r}]'
    if isinstance(t, bool) or not isinstance(t, (int, float)):
        raise Robot2RError(f'{field}: the time must be a number of seconds')
    ns = round(t * 1e9)
    if abs(t * 1e9 - ns) > 1e-3 * max(1.0, abs(t)) or ns % dt_ns:
        raise Robot2RError(f'{field}: {t!r} s is not on the step grid (dt = {dt_ns} ns)')
    if not 0 <= ns < steps * dt_ns:
        raise Robot2RError(f'{field}: {t!r} s is outside the run (0 .. {(steps - 1) * dt_ns / 1e9:g} s)')
    return ns


def check_schedule(config: cfg.Config, nodes: list[str],
                   schedule: Mapping[float, Mapping[str, Mapping[str, Any]]]) -> Schedule:
    """The schedule checked against the run (times on its step grid and within it, nodes
    that run, live parameters only, each value valid as at start given the earlier
    changes) and keyed by node, then t_k ns."""
    from robot_2r.run.plan import step_count
    dt_ns = step_ns(config[cfg.SHARED]['dt'])
    steps = step_count(config)
    current = {n: cfg.node_parameters(config, n) for n in nodes if n in cfg.SCHEMA}
    out: Schedule = {}
    for t in sorted(schedule):
        ns = _step_of(t, dt_ns, steps)
        for node, changes in schedule[t].items():
            if node not in current:
                raise Robot2RError(f'parameter_schedule[{t!r}]: {node!r} is not a node of this run '
                                   f'({", ".join(current)})')
            try:
                current[node] = cfg.check_change(node, current[node], dict(changes))
                if node == 'contact_emulator':
                    cfg.contact_shape(current[node])
            except Robot2RError as err:
                raise Robot2RError(f'parameter_schedule[{t!r}]: {err}') from err
            out.setdefault(node, {}).setdefault(ns, {}).update(changes)
    return out
