"""Local delivery (robot_2r/nodes/local.py) and the design choices behind it, in one run:

1. the floor through the bus: the two-node lockstep round trip of bench_floor.py (A
   publishes a JointState stamped k as bytes, B answers stamped k, A publishes k+1 on
   receipt) between two SuiteNodes on a Context with a local bus, per round trip;
2. how the executor is woken to hand a message over, per message, on the suite's
   executor: an executor task per message (``create_task``), a timer reset per message,
   and one queue drained in a loop (what the bus does: one task per drain); a guard
   condition per node is no candidate on rclpy's events executor (it has none: "Guard
   conditions not supported");
3. serialised bytes or message objects: what a JointState costs its publisher and one
   subscriber either way (the wire's encode + raw read against building the message object
   and reading its fields), and the recorder's extra (serialize_message) for objects.

Run by benchmarks/bench_graph.py; on its own: ``.venv/bin/python benchmarks/bench_local.py``.
"""
from __future__ import annotations

import json
import sys
import time
from collections import deque

from sampling import step_stats

PING = '/bench_local/ping'
PONG = '/bench_local/pong'
WARMUP = 500


def _nodes():
    from sensor_msgs.msg import JointState

    from robot_2r import wire
    from robot_2r.nodes.base import SuiteNode
    from robot_2r.topics import DATA_QOS

    class Echo(SuiteNode):
        NODE_NAME = 'bench_local_pong'

        def __init__(self, *, context=None):
            super().__init__(context=context)
            self.pub = self.create_publisher(JointState, PONG, DATA_QOS)
            self.create_subscription(JointState, PING, self.on_ping, DATA_QOS, raw=True)

        def on_ping(self, data: bytes) -> None:
            ns, q, _qd = wire.read_joint_state_raw(data)
            self.pub.publish(wire.EFFORT.encode_effort(ns, q))

    class Pinger(SuiteNode):
        NODE_NAME = 'bench_local_ping'

        def __init__(self, *, context=None, total: int):
            super().__init__(context=context)
            self.pub = self.create_publisher(JointState, PING, DATA_QOS)
            self.create_subscription(JointState, PONG, self.on_pong, DATA_QOS, raw=True)
            self.k, self.total, self.times = 0, total, []
            self.q, self.qd, self.effort = (0.1, -0.2), (0.3, 0.4), (1.0, 2.0)

        def send(self) -> None:
            if self.k >= WARMUP:
                self.times.append(time.perf_counter_ns())
            self.pub.publish(wire.JOINT_STATE.encode(self.k * 1_000_000, self.q, self.qd, self.effort))

        def on_pong(self, data: bytes) -> None:
            ns, _tau = wire.read_effort_raw(data)
            assert ns == self.k * 1_000_000
            self.k += 1
            if self.k < self.total:
                self.send()
            else:
                self.times.append(time.perf_counter_ns())
                self.mark_finished()

    return Pinger, Echo


def run_local_floor(n: int) -> dict:
    """The floor's round trip through the local bus (no DDS between A and B)."""
    from rclpy.task import Future

    from robot_2r.nodes.local import bus_of, enable
    from robot_2r.testing import isolated_context, make_executor
    Pinger, Echo = _nodes()
    with isolated_context() as context:
        enable(context)
        pinger, echo = Pinger(context=context, total=n + WARMUP), Echo(context=context)
        executor = make_executor(context)
        for node in (pinger, echo):
            executor.add_node(node)
        done = Future()
        pinger.on_finished.append(lambda: done.set_result(True))
        try:
            pinger.send()
            while not done.done():
                executor.spin_until_future_complete(done, timeout_sec=1.0)
            bus = bus_of(context)
            out = step_stats(pinger.times)
            out.update(drains=bus.drains, written_to_dds=pinger.pub.written + echo.pub.written)
            return out
        finally:
            executor.shutdown(timeout_sec=1.0)
            for node in (pinger, echo):
                node.destroy_node()


def run_wakeups(n: int) -> dict:
    """Per message (us): a chain of ``n`` hand-overs, each the next message's, through the
    executor: a task per message, a timer reset per message, or one queue drained in a
    loop (one task per drain, as the bus)."""
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.task import Future

    from robot_2r.testing import isolated_context, make_executor
    out = {}
    with isolated_context() as context:
        node = Node('bench_local_wakeups', context=context)
        executor = make_executor(context)
        executor.add_node(node)
        try:
            # a task per message
            count, done = [0], Future()

            def task() -> None:
                count[0] += 1
                if count[0] < n:
                    executor.create_task(task)
                else:
                    done.set_result(True)
            t0 = time.perf_counter_ns()
            executor.create_task(task)
            executor.spin_until_future_complete(done, timeout_sec=120)
            out['task_per_message_us'] = (time.perf_counter_ns() - t0) / n / 1e3
            # a timer reset per message
            count, done = [0], Future()

            def fire() -> None:
                timer.cancel()
                count[0] += 1
                if count[0] < n:
                    timer.reset()
                else:
                    done.set_result(True)
            timer = node.create_timer(1e-9, fire, clock=Clock(clock_type=ClockType.STEADY_TIME))
            t0 = time.perf_counter_ns()
            executor.spin_until_future_complete(done, timeout_sec=120)
            out['timer_per_message_us'] = (time.perf_counter_ns() - t0) / n / 1e3
            node.destroy_timer(timer)
            # one queue, drained in a loop that gives the executor back every 5 ms
            queue, count, done, drains = deque(), [0], Future(), [0]

            def deliver(_data) -> None:
                count[0] += 1
                if count[0] < n:
                    queue.append(b'')
                else:
                    done.set_result(True)

            def drain() -> None:
                drains[0] += 1
                deadline = time.perf_counter() + 0.005
                while queue:
                    deliver(queue.popleft())
                    if time.perf_counter() > deadline:
                        break
                if queue:
                    executor.create_task(drain)
            queue.append(b'')
            t0 = time.perf_counter_ns()
            executor.create_task(drain)
            executor.spin_until_future_complete(done, timeout_sec=120)
            out['one_queue_us'] = (time.perf_counter_ns() - t0) / n / 1e3
            out['one_queue_drains'] = drains[0]
            try:
                node.create_guard_condition(lambda: None)
                executor.spin_once(timeout_sec=0.01)
                out['guard_condition'] = 'supported'
            except RuntimeError as err:
                out['guard_condition'] = str(err)
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
    out['n'] = n
    return out


def run_payloads(n: int) -> dict:
    """Per message (us): a JointState from its values to the subscriber's values, as bytes
    (the wire: encode, then the raw read) or as a message object (built and filled, its
    fields read), and serialize_message of the object (what the recorder would pay)."""
    import timeit

    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from robot_2r import conversions as conv
    from robot_2r import wire
    q, qd, effort = (0.1, -0.2), (0.3, 0.4), (1.0, 2.0)

    def as_bytes() -> None:
        wire.read_joint_state_raw(wire.JOINT_STATE.encode(1_000_000, q, qd, effort))

    def as_object() -> None:
        msg = conv.joint_state(JointState(), 1_000_000, q, qd, effort)
        conv.stamp_ns(msg.header.stamp), list(msg.position), list(msg.velocity)

    msg = conv.joint_state(JointState(), 1_000_000, q, qd, effort)
    out = {}
    for label, func in (('bytes_us', as_bytes), ('object_us', as_object),
                        ('serialize_object_us', lambda: serialize_message(msg))):
        out[label] = min(timeit.repeat(func, number=n, repeat=5)) / n * 1e6
    return out


def run_local(n: int) -> dict:
    return {'floor_local': run_local_floor(n), 'wakeups': run_wakeups(n), 'payloads': run_payloads(n)}


if __name__ == '__main__':
    print(json.dumps(run_local(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000), indent=2))
