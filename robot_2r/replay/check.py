"""The controller-in-the-loop check (``robot-2r-replay --check-controller``):
:func:`check_controller` feeds a fresh ``impedance_controller`` node, with the parameters
stored in the bag (``custom_data`` key ``topics.BAG_CONFIG_KEY``, layered on the defaults as
:mod:`robot_2r.analysis.bag` reads them), on a ROS domain of its own
(:func:`robot_2r.testing.isolated_context`), the recorded ``/joint_states``,
``/target_pose`` and ``/target_twist`` in lockstep (no ``/clock``: the controller's clock
follows the stamp of the state it handles): the three messages of step k, then a bounded
spin until the controller has answered stamp k on ``/effort_command`` (and its
diagnostics), then step k+1. A live change of the controller recorded on
``/robot_2r/parameter_changes`` is set (``set_parameters``) just before the inputs of the
step it applied from, so it takes effect at that same step.

Every answer is compared with the recorded message of the same stamp, field by field,
floats bit for bit (:func:`compare_messages`; identical CDR bytes count as equal without
decoding). Exact equality is the expectation: same inputs, same parameters, same code, same
machine. The outcome is a :class:`ControllerCheck`, its first difference a
:class:`Mismatch`.
"""
from __future__ import annotations

import array
import json
import math
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S
from robot_2r.msgtypes import message_class
from robot_2r.replay.bag import RecordedBag, as_bag
from robot_2r.replay.player import spin_for
from robot_2r.testing import isolated_context, make_executor
from robot_2r.topics import DATA_QOS
from robot_2r.wire import stamp_from_cdr

__all__ = ['ControllerCheck', 'Mismatch', 'check_controller', 'compare_messages']

_INPUTS = (topics.JOINT_STATES, topics.TARGET_POSE, topics.TARGET_TWIST)
_OUTPUTS = (topics.EFFORT_COMMAND,) + topics.STEP_TOPICS_DIAGNOSTICS


@dataclass(frozen=True)
class Mismatch:
    """The first field in which a replayed answer differs from the recorded one."""

    topic: str
    step: int                 # index on the /joint_states grid
    stamp_ns: int
    field: str                # e.g. 'effort[0]', 'header.stamp.sec', '(missing)'
    recorded: Any
    replayed: Any
    fields_differing: int = 1

    def describe(self) -> str:
        t = f't = {self.stamp_ns / NS_PER_S:.6f} s'
        if self.field in ('(missing)', '(extra)'):
            what = ('no answer from the controller' if self.field == '(missing)'
                    else 'an answer the bag does not hold')
            return f'{self.topic} step {self.step} ({t}): {what}'
        more = f' (+{self.fields_differing - 1} more fields)' if self.fields_differing > 1 else ''
        return (f'{self.topic} step {self.step} ({t}) {self.field}: recorded {_show(self.recorded)}, '
                f'replayed {_show(self.replayed)}{more}')


def _show(value: Any) -> str:
    if isinstance(value, float):
        return f'{value!r} ({struct.pack(">d", value).hex()})'
    return repr(value)


@dataclass
class ControllerCheck:
    """The outcome of :func:`check_controller`."""

    bag: Path
    steps: int                                   # steps fed to the controller
    compared: dict[str, int]                     # topic -> recorded messages compared
    differ: dict[str, int]                       # topic -> answers differing from the record
    missing: dict[str, int]                      # topic -> recorded messages never answered
    extra: dict[str, int]                        # topic -> answers the bag does not hold
    first_mismatch: Mismatch | None
    config_source: str                           # 'bag' or 'defaults'
    rejected: dict[str, int] = field(default_factory=dict)   # the controller's drops
    wall_time: float = 0.0
    failure: str | None = None                   # why the check could not finish

    @property
    def mismatches(self) -> int:
        """Recorded messages not reproduced exactly: differing, missing or extra."""
        return sum(self.differ.values()) + sum(self.missing.values()) + sum(self.extra.values())

    @property
    def identical(self) -> bool:
        return (self.failure is None and self.mismatches == 0
                and self.compared.get(topics.EFFORT_COMMAND, 0) > 0)

    def lines(self) -> list[str]:
        width = max(len(t) for t in self.compared) if self.compared else 10
        out = [f'steps replayed      {self.steps} (configuration from the '
               f'{"bag" if self.config_source == "bag" else "defaults: the bag holds none"})']
        for t, n in self.compared.items():
            extra = f', {self.extra[t]} extra' if self.extra.get(t) else ''
            out.append(f'  {t:<{width}}  {n:6d} compared, {self.differ.get(t, 0)} differ, '
                       f'{self.missing.get(t, 0)} missing{extra}')
        if self.rejected:
            out.append(f'controller dropped  {json.dumps(self.rejected)}')
        out.append(f'wall time           {self.wall_time:.2f} s')
        if self.failure:
            out.append(f'check failed        {self.failure}')
        if self.identical:
            out.append('result              IDENTICAL: every answer equals the recording bit for bit')
        elif self.mismatches == 0:
            out.append('result              NOT VERIFIED: ' + (self.failure or 'nothing compared'))
        else:
            out.append(f'result              DIFFERENT: {self.mismatches} mismatches')
            if self.first_mismatch is not None:
                out.append(f'first mismatch      {self.first_mismatch.describe()}')
        return out

    def as_dict(self) -> dict[str, Any]:
        fm = self.first_mismatch
        return {'bag': str(self.bag), 'steps': self.steps, 'compared': self.compared,
                'differ': self.differ, 'missing': self.missing, 'extra': self.extra,
                'mismatches': self.mismatches, 'identical': self.identical,
                'first_mismatch': None if fm is None else {
                    'topic': fm.topic, 'step': fm.step, 'stamp_ns': fm.stamp_ns, 'field': fm.field,
                    'recorded': _json_value(fm.recorded), 'replayed': _json_value(fm.replayed),
                    'fields_differing': fm.fields_differing, 'text': fm.describe()},
                'config_source': self.config_source, 'rejected': self.rejected,
                'wall_time': self.wall_time, 'failure': self.failure}


def _json_value(value: Any) -> Any:
    """A field value JSON can carry (NaN and infinities as text)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value if isinstance(value, (int, float, str, bool, type(None))) else repr(value)


def _flatten(value: Any, prefix: str, out: list[tuple[str, Any]]) -> None:
    if hasattr(value, 'get_fields_and_field_types'):
        for name in value.get_fields_and_field_types():
            _flatten(getattr(value, name), f'{prefix}.{name}' if prefix else name, out)
    elif isinstance(value, (list, tuple, array.array)) or type(value).__name__ == 'ndarray':
        out.append((f'{prefix}.size', len(value)))
        for i, item in enumerate(value):
            _flatten(item, f'{prefix}[{i}]', out)
    else:
        out.append((prefix, value.item() if hasattr(value, 'item') else value))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            return struct.pack('<d', a) == struct.pack('<d', b)   # bit for bit, NaN and -0.0 too
        except struct.error:
            return False
    return type(a) is type(b) and a == b


def compare_messages(recorded: bytes, replayed: bytes, msg_class) -> list[tuple[str, Any, Any]]:
    """The fields (path, recorded, replayed) in which two serialised messages differ; floats
    compared bit for bit. Identical bytes are equal without decoding."""
    if recorded == replayed:
        return []
    a: list[tuple[str, Any]] = []
    b: list[tuple[str, Any]] = []
    _flatten(deserialize_message(recorded, msg_class), '', a)
    _flatten(deserialize_message(replayed, msg_class), '', b)
    diffs = [(pa, va, vb) for (pa, va), (pb, vb) in zip(a, b) if pa != pb or not _same(va, vb)]
    if len(a) != len(b):
        longer = a if len(a) > len(b) else b
        for path, v in longer[min(len(a), len(b)):]:
            diffs.append((path, v if longer is a else None, v if longer is b else None))
    return diffs


@dataclass
class _Steps:
    stamps: list[int]                              # /joint_states stamps, sorted
    inputs: dict[int, dict[str, bytes]]            # stamp -> topic -> raw
    recorded: dict[str, dict[int, bytes]]          # output topic -> stamp -> raw (first one)
    duplicates: dict[str, int]
    changes: dict[int, dict[str, Any]] = field(default_factory=dict)  # stamp -> the controller's live changes


def _read_steps(bag: RecordedBag) -> _Steps:
    wanted = _INPUTS + _OUTPUTS
    inputs: dict[int, dict[str, bytes]] = {}
    recorded: dict[str, dict[int, bytes]] = {t: {} for t in _OUTPUTS if t in bag.msgtypes}
    duplicates: dict[str, int] = {}
    for topic, _ts, raw in bag.messages([t for t in wanted if t in bag.msgtypes]):
        try:
            ns = stamp_from_cdr(raw)
        except struct.error as err:
            raise Robot2RError(f'{bag.path}: {topic}: message too short for a stamp') from err
        slot = recorded[topic] if topic in recorded else inputs.setdefault(ns, {})
        key = ns if topic in recorded else topic
        if key in slot:
            duplicates[topic] = duplicates.get(topic, 0) + 1
            continue
        slot[key] = raw
    stamps = sorted(ns for ns, msgs in inputs.items() if topics.JOINT_STATES in msgs)
    return _Steps(stamps, inputs, recorded, duplicates, _controller_changes(bag))


def _controller_changes(bag: RecordedBag) -> dict[int, dict[str, Any]]:
    """The recorded live changes of the controller: {t_k ns: {name: new value}}."""
    changes: dict[int, dict[str, Any]] = {}
    if topics.PARAMETER_CHANGES not in bag.msgtypes:
        return changes
    cls = message_class(topics.TYPES[topics.PARAMETER_CHANGES])
    for _topic, _ts, raw in bag.messages([topics.PARAMETER_CHANGES]):
        record = json.loads(deserialize_message(raw, cls).data)
        if record.get('node') == 'impedance_controller':
            changes.setdefault(int(record['stamp_ns']), {})[record['name']] = record['new']
    return changes


class _Checker(Node):
    """Feeds the controller and records its answers, raw."""

    def __init__(self, context, outputs: Sequence[str]):
        super().__init__('controller_replay_check', context=context)
        self.pubs = {t: self.create_publisher(message_class(topics.TYPES[t]), t, DATA_QOS)
                     for t in _INPUTS}
        self.answers: dict[str, dict[int, bytes]] = {t: {} for t in outputs}
        self.extra_answers: dict[str, int] = {t: 0 for t in outputs}
        self.subs = [self.create_subscription(message_class(topics.TYPES[t]), t,
                                              self._on_answer(t), DATA_QOS, raw=True)
                     for t in outputs]

    def _on_answer(self, topic: str):
        store = self.answers[topic]

        def on_message(raw: bytes) -> None:
            ns = stamp_from_cdr(raw)
            if ns in store:
                self.extra_answers[topic] += 1
            else:
                store[ns] = raw
        return on_message


def check_controller(bag: RecordedBag | str | Path, *, context=None, executor=None,
                     step_timeout: float = 5.0, stop: Callable[[], bool] | None = None,
                     progress: Callable[[int, int], None] | None = None) -> ControllerCheck:
    """Replay the bag's states and targets into a fresh ImpedanceController in lockstep and
    compare its answers with the recorded /effort_command and diagnostics (see the module
    docstring). ``context``: an initialised rclpy Context (default: one of its own on a free
    ROS domain, via robot_2r.testing.isolated_context). Raises Robot2RError (one line) when
    the bag cannot be checked at all; a check that could not finish says so in ``failure``.
    """
    from robot_2r.nodes.impedance_controller import ImpedanceController
    bag = as_bag(bag)
    if not bag.counts.get(topics.JOINT_STATES):
        raise Robot2RError(f'{bag.path}: no {topics.JOINT_STATES} messages: not a robot_2r run')
    if not bag.counts.get(topics.EFFORT_COMMAND):
        raise Robot2RError(f'{bag.path}: no {topics.EFFORT_COMMAND} messages: nothing to compare')
    for t in _INPUTS + _OUTPUTS:
        if t in bag.msgtypes and bag.msgtypes[t] != topics.TYPES[t]:
            raise Robot2RError(f'{bag.path}: {t} holds {bag.msgtypes[t]}, expected {topics.TYPES[t]}')
    config, source = bag.config()
    steps = _read_steps(bag)
    params = cfg.node_parameters(config, ImpedanceController.NODE_NAME)
    overrides = [Parameter(k, value=v) for k, v in params.items() if v != []]
    diagnostics = bool(params.get('publish_diagnostics', True))
    outputs = [t for t in _OUTPUTS if t in steps.recorded
               and (t == topics.EFFORT_COMMAND or diagnostics)]

    if context is None:
        # A domain of its own. rclpy installs no signal handlers for a Context that is not
        # its default one, so a Ctrl-C reaches the caller's handler and ends the check cleanly.
        with isolated_context() as own:
            return _run_check(bag, steps, source, overrides, outputs, own, None,
                              step_timeout, stop, progress)
    return _run_check(bag, steps, source, overrides, outputs, context, executor,
                      step_timeout, stop, progress)


def _run_check(bag, steps: _Steps, source, overrides, outputs, context, executor, step_timeout,
               stop, progress) -> ControllerCheck:
    from robot_2r.nodes.impedance_controller import ImpedanceController
    own_executor = executor is None
    executor = make_executor(context) if own_executor else executor
    wall0 = time.monotonic()
    failure = None
    controller = ImpedanceController(context=context, parameter_overrides=overrides)
    checker = _Checker(context, outputs)
    fed = 0
    try:
        executor.add_node(controller)
        executor.add_node(checker)
        endpoints = [*checker.pubs.values(), *checker.subs]
        if not spin_for(executor, lambda: all(
                (e.get_subscription_count() if hasattr(e, 'get_subscription_count')
                 else e.get_publisher_count()) >= 1 for e in endpoints), 10.0):
            raise Robot2RError('the controller never matched the replay topics')
        fed, failure = _feed(executor, checker, steps, outputs, step_timeout, stop, progress,
                             apply=lambda ns: _apply_changes(controller, steps.changes.get(ns)))
        # Answers to nothing recorded arrive only after their step: give them a moment.
        spin_for(executor, lambda: False, 0.03)
    except Robot2RError as err:
        failure = str(err)
    finally:
        rejected = dict(controller.rejections.counts)
        executor.remove_node(checker)
        executor.remove_node(controller)
        checker.destroy_node()
        controller.destroy_node()
        if own_executor:
            executor.shutdown(timeout_sec=1.0)
    return _compare(bag, steps, fed, source, outputs, checker, rejected,
                    time.monotonic() - wall0, failure)


def _apply_changes(controller, changes: dict[str, Any] | None) -> None:
    """Set the controller's recorded live changes before the step they apply from."""
    if not changes:
        return
    results = controller.set_parameters([Parameter(k, value=v) for k, v in changes.items()])
    refused = [r.reason for r in results if not r.successful]
    if refused:
        raise Robot2RError(f'a recorded parameter change was refused: {refused[0]}')


def _feed(executor, checker: _Checker, steps: _Steps, outputs, step_timeout: float, stop,
          progress, apply: Callable[[int], None] = lambda ns: None) -> tuple[int, str | None]:
    """Publish the inputs of each step and spin until the controller answered its stamp
    (at most ``step_timeout`` s per step). Returns (steps fed, why it stopped early or None):
    stopped by ``stop()``, or no answer for three steps in a row."""
    failure = None
    fed = 0
    answers = checker.answers
    misses_in_a_row = 0
    for k, ns in enumerate(steps.stamps):
        if stop is not None and stop():
            failure = f'stopped at step {k} of {len(steps.stamps)}'
            break
        msgs = steps.inputs[ns]
        apply(ns)   # a recorded live change applies from this step on
        for topic in _INPUTS:
            if topic in msgs:
                checker.pubs[topic].publish(msgs[topic])
        fed += 1
        if not all(t in msgs for t in _INPUTS):
            continue   # the controller cannot answer; neither could it when recording
        expect = [t for t in outputs if ns in steps.recorded[t]] or outputs
        if spin_for(executor, lambda ns=ns, expect=expect: all(ns in answers[t] for t in expect), step_timeout):
            misses_in_a_row = 0
        else:
            misses_in_a_row += 1
            if misses_in_a_row >= 3:
                failure = (f'the controller stopped answering at step {k} '
                           f'(t = {ns / NS_PER_S:.6f} s)')
                break
        if progress is not None:
            progress(k + 1, len(steps.stamps))
    return fed, failure


def _compare(bag, steps: _Steps, fed: int, source, outputs, checker: _Checker, rejected,
             wall: float, failure) -> ControllerCheck:
    index = {ns: k for k, ns in enumerate(steps.stamps)}
    fed_stamps = set(steps.stamps[:fed])
    compared: dict[str, int] = {}
    differ: dict[str, int] = {}
    missing: dict[str, int] = {}
    extra: dict[str, int] = {}
    found: list[Mismatch] = []
    for topic in outputs:
        cls = message_class(topics.TYPES[topic])
        recorded = steps.recorded[topic]
        got = checker.answers[topic]
        compared[topic] = differ[topic] = missing[topic] = 0
        extra[topic] = checker.extra_answers[topic] + steps.duplicates.get(topic, 0)
        for ns, raw in recorded.items():
            if ns not in fed_stamps:
                continue   # not reached (the check stopped early) or not on the grid
            compared[topic] += 1
            if ns not in got:
                missing[topic] += 1
                found.append(Mismatch(topic, index[ns], ns, '(missing)', None, None))
                continue
            diffs = compare_messages(raw, got[ns], cls)
            if diffs:
                differ[topic] += 1
                path, a, b = diffs[0]
                found.append(Mismatch(topic, index[ns], ns, path, a, b, len(diffs)))
        for ns in got:
            if ns not in recorded:
                extra[topic] += 1
                found.append(Mismatch(topic, index.get(ns, -1), ns, '(extra)', None, None))
    first = min(found, key=lambda m: (m.stamp_ns, outputs.index(m.topic))) if found else None
    return ControllerCheck(bag=bag.path, steps=fed, compared=compared, differ=differ,
                           missing=missing, extra=extra, first_mismatch=first,
                           config_source=source, rejected=rejected, wall_time=wall,
                           failure=failure)

