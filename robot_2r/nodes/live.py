"""Live parameters, shared by every node of the suite: a set (the standard
``/<node>/set_parameters`` service, or ``node.set_parameters`` in-process) is checked at
once by rclpy's ``add_on_set_parameters_callback`` against the schema, as at start
(:func:`robot_2r.config.check_change`), and refused with the schema's reason when bad or
aimed at a read-only parameter; an accepted change waits, and takes effect at the node's
next step boundary (:meth:`LiveParameters.take`), where it is published on
``/robot_2r/parameter_changes`` stamped with the t_k from which it applies.

The hot path pays one attribute test a step: ``if live.armed:``.
"""
from __future__ import annotations

import array
import json
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from std_msgs.msg import String

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import seconds_from_ns, step_ns
from robot_2r.topics import DATA_WRITER_QOS
from robot_2r.wire_markers import encode_string

__all__ = ['LiveParameters', 'change_record', 'plain']


def plain(value: Any) -> Any:
    """A parameter value as plain Python (arrays as lists of floats, for JSON and the schema)."""
    if isinstance(value, (array.array, tuple)) or type(value).__name__ == 'ndarray':
        return [float(v) for v in value]
    return value


def change_record(node: str, name: str, old: Any, new: Any, ns: int, dt_ns: int | None) -> str:
    """The JSON of one change taking effect at t_k = ``ns`` (step k = ns / dt_ns)."""
    return json.dumps({'node': node, 'name': name, 'old': old, 'new': new,
                       'step': None if not dt_ns else ns // dt_ns, 'stamp_ns': ns,
                       't': seconds_from_ns(ns)}, sort_keys=True)


class LiveParameters:
    """The live parameters of one node.

    Args:
        node: the rclpy node (its parameters declared already).
        node_name: its schema section (``'impedance_controller'``...).
        values: its flat validated parameters, as :func:`declare_parameters` returned them.
        build: flat parameters -> what the node runs on (gains, an ellipse...); raises
            Robot2RError for values the schema alone does not catch (a bad shape, say).

    Attributes:
        values: the parameters in effect (updated when a change takes effect).
        armed: True while a change or a scheduled set waits for a step.
    """

    def __init__(self, node, node_name: str, values: dict[str, Any],
                 build: Callable[[dict[str, Any]], Any]):
        self._node = node
        self._name = node_name
        self._build = build
        self.values = dict(values)
        self._accepted = dict(values)        # in effect, plus the changes waiting
        self._pending: dict[str, Any] = {}
        self._built: Any = None
        self._schedule: dict[int, dict[str, Any]] = {}
        self._dt_ns = step_ns(values['dt']) if 'dt' in values else None
        self.armed = False
        self.applied: list[dict[str, Any]] = []   # the records published, in order
        self._pub = node.create_publisher(String, topics.PARAMETER_CHANGES, DATA_WRITER_QOS)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        """Rclpy's validation callback: accept (to apply at the next step) or refuse."""
        changes = {p.name: plain(p.value) for p in parameters}
        try:
            candidate = cfg.check_change(self._name, self._accepted, changes)
            built = self._build(candidate)
        except Robot2RError as err:
            self._node.get_logger().warning(f'parameter set refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        self._accepted = candidate
        self._pending.update({k: candidate[k] for k in changes})
        self._built = built
        self.armed = True
        return SetParametersResult(successful=True)

    def schedule(self, at_ns: dict[int, dict[str, Any]]) -> None:
        """Sets to make at given steps: {t_k ns: {name: value}}, each made (through the same
        callback) when the node reaches that step, so it applies from exactly that step."""
        self._schedule.update({int(ns): dict(v) for ns, v in at_ns.items()})
        self.armed = self.armed or bool(self._schedule)

    def take(self, ns: int) -> Any:
        """At the boundary of the step stamped ``ns``: make a set scheduled for it, then
        apply what waits. Returns what ``build`` made of the new parameters, or None when
        nothing changes; each change is published on /robot_2r/parameter_changes."""
        scheduled = self._schedule.pop(ns, None)
        if scheduled is not None:
            for result in self._node.set_parameters([Parameter(k, value=v) for k, v in scheduled.items()]):
                if not result.successful:
                    self._node.failure = f'parameter_schedule at {ns} ns: {result.reason}'
        self.armed = bool(self._schedule)
        if not self._pending:
            return None
        for name, new in self._pending.items():
            record = change_record(self._name, name, self.values.get(name), new, ns, self._dt_ns)
            self.applied.append(json.loads(record))
            self._pub.publish(encode_string(record))  # zero padding, the same bytes everywhere
        self.values.update(self._pending)
        self._pending = {}
        built, self._built = self._built, None
        return built
