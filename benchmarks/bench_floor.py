"""The floor: a two-node lockstep round trip (A publishes a sensor_msgs/JointState stamped
k, B answers with a JointState stamped k, A publishes k+1 on receipt), the suite's executor
(``make_executor``) and QoS (``DATA_QOS``); in one process (one executor, as the suite
in-process) and across two processes (B in a subprocess, ``bench_floor.py --_echo
DOMAIN``); across two processes also the CPU time (utime + stime from /proc/<pid>/stat) of A
and of B per round trip. Timed at each publish of A. Run by benchmarks/bench_graph.py."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from sampling import _proc_cpu_s, step_stats

PING = '/bench_graph/ping'
PONG = '/bench_graph/pong'
WARMUP = 500           # floor round trips before the measured ones


def _floor_nodes():
    from rclpy.node import Node
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from robot_2r import conversions as conv
    from robot_2r.topics import DATA_QOS

    class Echo(Node):
        """B: answers each JointState stamped k with a JointState stamped k."""

        def __init__(self, context):
            super().__init__('bench_graph_pong', context=context)
            self.msg = conv.new_joint_state()
            self.pub = self.create_publisher(JointState, PONG, DATA_QOS)
            self.sub = self.create_subscription(JointState, PING, self.on_ping, DATA_QOS)

        def on_ping(self, msg) -> None:
            ns = conv.stamp_ns(msg.header.stamp)
            self.pub.publish(conv.effort(self.msg, ns, msg.position))

    class Pinger(Node):
        """A: publishes state k, waits for the answer stamped k, publishes k+1."""

        def __init__(self, context, n: int, warmup: int, dt_ns: int = 1_000_000):
            super().__init__('bench_graph_ping', context=context)
            self.msg = conv.new_joint_state()
            self.pub = self.create_publisher(JointState, PING, DATA_QOS)
            self.sub = self.create_subscription(JointState, PONG, self.on_pong, DATA_QOS)
            self.n, self.warmup, self.dt_ns = n, warmup, dt_ns
            self.total = n + warmup
            self.k = 0
            self.times: list[int] = []
            self.done = False
            self.finished = Future()
            self.rejected = 0
            self.resent = 0
            self.last_progress = time.monotonic()
            self.q = [0.1, -0.2]
            self.qd = [0.3, 0.4]
            self.effort = [1.0, 2.0]
            # Optional CPU reader, called at the first measured send and after the last
            # answer, so its marks span exactly the n timed round trips.
            self.cpu_probe = None
            self.cpu_marks: list[dict] = []

        def matched(self) -> bool:
            return self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1

        def mark_cpu(self) -> None:
            if self.cpu_probe is not None:
                self.cpu_marks.append(self.cpu_probe())

        def send(self) -> None:
            if self.k == self.warmup:
                self.mark_cpu()
            if self.k >= self.warmup:
                self.times.append(time.perf_counter_ns())
            self.pub.publish(conv.joint_state(self.msg, self.k * self.dt_ns, self.q, self.qd,
                                              self.effort))

        def resend(self) -> None:
            """Lost first message (the other side had not matched yet): say it again."""
            self.resent += 1
            self.last_progress = time.monotonic()
            self.pub.publish(self.msg)

        def on_pong(self, msg) -> None:
            if self.done or conv.stamp_ns(msg.header.stamp) != self.k * self.dt_ns:
                self.rejected += 1
                return
            self.k += 1
            self.last_progress = time.monotonic()
            if self.k >= self.total:
                self.times.append(time.perf_counter_ns())
                self.mark_cpu()
                self.done = True
                self.finished.set_result(True)
                return
            self.send()

    return Pinger, Echo


def _init_context(domain_id: int, *, handle_signals: bool = True):
    import rclpy
    context = rclpy.Context()
    if handle_signals:
        rclpy.init(context=context, domain_id=domain_id)
    else:
        rclpy.init(context=context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    return context


def _echo_main(argv: list[str]) -> int:
    """B of the two-process floor: spin until SIGINT (or 120 s)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from robot_2r.testing import make_executor
    domain_id = int(argv[0])
    context = _init_context(domain_id, handle_signals=False)
    signal.signal(signal.SIGINT, lambda *_: context.try_shutdown())
    signal.signal(signal.SIGTERM, lambda *_: context.try_shutdown())
    _, Echo = _floor_nodes()
    node = Echo(context)
    executor = make_executor(context)
    executor.add_node(node)
    from rclpy.task import Future
    never = Future()
    deadline = time.monotonic() + 120.0
    try:
        while context.ok() and time.monotonic() < deadline:
            executor.spin_until_future_complete(never, timeout_sec=0.5)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()  # the participant goes now, not when collected
    return 0


def _check_progress(pinger, deadline: float) -> None:
    now = time.monotonic()
    if now - pinger.last_progress > 0.5:
        pinger.resend()
    if now > deadline:
        raise RuntimeError(f'floor: stuck at round trip {pinger.k}')


def run_floor(n: int, *, processes: bool, driver: str = 'future') -> dict:
    """``driver`` 'future': spin_until_future_complete (the suite's in-process host);
    'spin_once': a Python loop around spin_once."""
    import rclpy

    from robot_2r.domain import DomainLock, ros_environment
    from robot_2r.testing import make_executor

    lock = DomainLock()
    child = None
    context = _init_context(lock.domain_id)
    executor = None
    nodes = []
    try:
        Pinger, Echo = _floor_nodes()
        pinger = Pinger(context, n, WARMUP)
        nodes.append(pinger)
        executor = make_executor(context)
        executor.add_node(pinger)
        if processes:
            child = subprocess.Popen([sys.executable, __file__, '--_echo', str(lock.domain_id)],
                                     env=ros_environment(lock.domain_id), stdin=subprocess.DEVNULL,
                                     start_new_session=True)
            pids = {'A': os.getpid(), 'B': child.pid}
            pinger.cpu_probe = lambda: {name: _proc_cpu_s(pid) for name, pid in pids.items()}
        else:
            echo = Echo(context)
            nodes.append(echo)
            executor.add_node(echo)
        deadline = time.monotonic() + 30.0
        while not pinger.matched():
            executor.spin_once(timeout_sec=0.02)
            if time.monotonic() > deadline:
                raise RuntimeError('floor: A and B did not match in 30 s')
        pinger.last_progress = time.monotonic()
        deadline = time.monotonic() + 60.0 + n * 1e-3
        pinger.send()
        if driver == 'future':
            # As sim.run_in_process: the executor spins in C++ until a future completes.
            while not pinger.done:
                executor.spin_until_future_complete(pinger.finished, timeout_sec=0.5)
                if not pinger.done:
                    _check_progress(pinger, deadline)
        else:
            # A Python loop around spin_once (one callback per call).
            while not pinger.done:
                executor.spin_once(timeout_sec=0.05)
                _check_progress(pinger, deadline)
        result = step_stats(pinger.times)
        result.update(executor=f'{type(executor).__module__}.{type(executor).__name__}',
                      driver=driver, warmup=WARMUP, resent=pinger.resent, rejected=pinger.rejected)
        if processes:
            result['cpu_per_round_trip_us'] = _cpu_per_round_trip(pinger.cpu_marks, n)
        return result
    finally:
        if child is not None:
            child.send_signal(signal.SIGINT)
            try:
                child.wait(timeout=5)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()  # the participant goes now, not when collected
        lock.release()


def _cpu_per_round_trip(marks: list[dict], n: int) -> dict:
    """CPU us of A (this process, all its threads) and of B (the echo process) per timed
    round trip, from the marks at the first and after the last; {} if either was unreadable.
    Resolution: one clock tick (10 ms) over the n round trips."""
    if len(marks) != 2 or None in marks[0].values() or None in marks[1].values():
        return {}
    out = {name: (marks[1][name] - marks[0][name]) / n * 1e6 for name in marks[0]}
    out['total'] = sum(out.values())
    return out




if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--_echo':
        sys.exit(_echo_main(sys.argv[2:]))
    sys.exit('bench_floor.py: run by benchmarks/bench_graph.py (make bench)')
