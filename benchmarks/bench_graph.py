"""Benchmark of the node graph against its floor and its ceiling, in one run on one machine
(issue 6):

1. floor: a two-node lockstep round trip (A publishes a sensor_msgs/JointState stamped k,
   B answers with a JointState stamped k, A publishes k+1 on receipt), the suite's executor
   (``make_executor``) and QoS (``DATA_QOS``); in one process (one executor, as the suite
   in-process) and across two processes (B in a subprocess); across two processes also the
   CPU time (utime + stime from /proc/<pid>/stat) of A and of B per round trip;
2. the full graph (every node, scenario contact_wall, recording on) at 1 kHz for --duration
   simulated seconds, in-process and in processes: per-step wall time (median, p99) and the
   real-time factor; in processes also the CPU time per simulated step of each node process
   and their total as "cores busy" (total CPU per step / wall per step), see
   :class:`CpuSampler`;
2b. the same graph without recording (``robot_2r.simulate(record=False)``, as ``robot-2r-sim
   --no-bag``: no bag_recorder node), both modes, and from the two the cost of recording per
   step (median, p99 and mean with - without) and per recorded message (divided by the
   run's step topics, 10 for contact_wall: core + diagnostics + contact);
2c. the same graph with ``--no-diagnostics`` (recording on, only the six contract topics each
   step: no controller F and torque terms, no /contact/state, no /plant/external_effort),
   both modes: what a batch user gets by leaving the per-step extras out;
3. the monolithic closed loop (``robot_2r.model.closed_loop.simulate`` with contact), per
   step: the ceiling of a Python implementation;
4. the model functions per call (timeit), and the analysis (load + metrics) time and peak
   memory of a 60 s contact bag (the bag of benchmarks/bench_analysis.py);
5. the memory over the full-graph run: RSS of this process (in-process run) and of the
   bag_recorder process (processes run), sampled every 0.5 s;

then the ratios full-graph / floor and full-graph / monolithic, and the issue's targets.

    .venv/bin/python benchmarks/bench_graph.py                       # about 2-3 minutes
    .venv/bin/python benchmarks/bench_graph.py --duration 10 --json out.json
    .venv/bin/python benchmarks/bench_graph.py --skip-processes --skip-analysis
    .venv/bin/python benchmarks/bench_graph.py --repeat 1       # one run of each graph variant

The full-graph variants run --repeat times (3), interleaved, and the run of median real-time
factor is reported: this VM's timing varies by +-15 % from one run to the next.

How a step is timed: the plant runs as a subclass (:class:`TimedPlant`, defined here; the
plant module is not touched) that takes ``time.perf_counter_ns()`` at each
``publish_state`` (the start of step k) and at ``finish`` (the end of the last step); a
step is the difference of consecutive stamps, i.e. the wall time of one full lockstep
cycle of the graph. In-process ``robot_2r.simulate(node_classes=...)`` runs it; in processes
``robot_2r.simulate(executables=...)`` starts the plant as ``bench_graph.py --_timed-plant OUT`` (the same node
through the same ``robot_2r.nodes.base.run``), which writes its stamps to OUT. No extra subscriber is
added to the graph. The floor is timed the same way, at each publish of node A.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import timeit
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HERE = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from robot_2r.testing import rss_kib as _rss_kib  # noqa: E402

PING = '/bench_graph/ping'
PONG = '/bench_graph/pong'
SCENARIO = 'contact_wall'
WARMUP = 500           # floor round trips before the measured ones


# --- the timed plant (also run as a process by --_timed-plant) -----------------------------
def timed_plant_class(sink: list, out_path: str | None = None):
    """Plant that appends perf_counter_ns() to ``sink`` at the start of each step and at the
    end of the last; with ``out_path`` it also saves them there (int64 .npy) before the
    summary file appears."""
    from robot_2r.nodes.plant import Plant

    clock = time.perf_counter_ns

    class TimedPlant(Plant):
        def publish_state(self, *args, **kwargs) -> None:
            sink.append(clock())
            super().publish_state(*args, **kwargs)

        def finish(self) -> None:
            if not self.finished:
                sink.append(clock())
                if out_path:
                    import numpy as np
                    np.save(out_path, np.array(sink, dtype=np.int64))
            super().finish()

    return TimedPlant


def _timed_plant_main(argv: list[str]) -> int:
    out_path, rest = argv[0], argv[1:]
    from robot_2r.nodes.base import run
    return run(timed_plant_class([], out_path), [sys.argv[0]] + rest)


# --- floor: two-node lockstep round trip ---------------------------------------------------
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
        result = _stats(pinger.times)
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


# --- CPU time of processes --------------------------------------------------------------------
_CLK_TCK = os.sysconf('SC_CLK_TCK')


def _proc_cpu_s(pid: int) -> float | None:
    """utime + stime (s) of a process, all its threads (/proc/<pid>/stat fields 14 and 15);
    None once it is gone."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()  # the name, in (), may hold spaces
        return (int(fields[11]) + int(fields[12])) / _CLK_TCK
    except (OSError, ValueError, IndexError):
        return None


class CpuSampler(threading.Thread):
    """Samples the CPU time of every node process of a run every ``period`` s, the pids taken
    from the run file robot-2r-sim writes once all nodes are started. Samples are
    (perf_counter_ns, {node: CPU s}), kept only when every node was readable."""

    def __init__(self, run_file: Path, period: float = 0.25):
        super().__init__(daemon=True)
        self.run_file, self.period = run_file, period
        self.pids: dict[str, int] | None = None
        self.samples: list[tuple[int, dict[str, float]]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            if self.pids is None:
                try:
                    self.pids = json.loads(self.run_file.read_text())['nodes']
                except (OSError, ValueError, KeyError):
                    pass  # not written yet
            if self.pids is not None:
                cpu = {name: _proc_cpu_s(pid) for name, pid in self.pids.items()}
                if None not in cpu.values():
                    self.samples.append((time.perf_counter_ns(), cpu))
            self._halt.wait(self.period if self.pids is not None else 0.05)

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2.0)

    def per_step(self, stamps_ns: list[int]) -> dict:
        """CPU per step between the first sample taken after the plant's first step and the
        last one taken before its last, over the steps the plant started between the two,
        counted from its step stamps: perf_counter_ns is CLOCK_MONOTONIC on Linux, one clock
        for every process, so the stamps and the samples line up. Start-up (imports,
        discovery) and shutdown fall outside the window."""
        import numpy as np
        t = np.asarray(stamps_ns, dtype=np.int64)
        inside = [(ts, c) for ts, c in self.samples if len(t) > 1 and t[0] <= ts <= t[-1]]
        if len(inside) < 2:
            return {'samples': len(inside)}
        (ta, ca), (tb, cb) = inside[0], inside[-1]
        steps = int(np.searchsorted(t, tb, 'right') - np.searchsorted(t, ta, 'right'))
        if steps <= 0:
            return {'samples': len(inside)}
        per_node = {name: (cb[name] - ca[name]) / steps * 1e6 for name in ca}
        total = sum(per_node.values())
        wall_us = (tb - ta) / 1e3 / steps
        return {'samples': len(inside), 'steps': steps, 'window_s': (tb - ta) / 1e9,
                'wall_per_step_us': wall_us, 'cores_busy': total / wall_us,
                'resolution_us': 1e6 / _CLK_TCK / steps,  # one clock tick over the window
                'cpu_per_step_us': {**per_node, 'total': total}}


# --- statistics ------------------------------------------------------------------------------
def _stats(stamps_ns) -> dict:
    """Median, p99, mean, max (us) of the differences of consecutive perf_counter_ns stamps."""
    import numpy as np
    t = np.asarray(stamps_ns, dtype=np.int64)
    d = np.diff(t) / 1e3
    if len(d) == 0:
        return {'n': 0}
    return {'n': int(len(d)), 'median_us': float(np.median(d)), 'p99_us': float(np.percentile(d, 99)),
            'mean_us': float(d.mean()), 'min_us': float(d.min()), 'max_us': float(d.max()),
            'total_s': float((t[-1] - t[0]) / 1e9)}


# --- memory sampling ---------------------------------------------------------------------------
_vmrss_kb = _rss_kib  # one reader of /proc VmRSS for the benchmark and the soak


def _child_pid(word: str) -> int | None:
    """A child of this process whose command line contains ``word``."""
    me = os.getpid()
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as f:
                stat = f.read()
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            if ppid != me:
                continue
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                if word.encode() in f.read():
                    return int(entry)
        except (OSError, ValueError, IndexError):
            continue
    return None


class RssSampler(threading.Thread):
    """Samples VmRSS (kB) every ``period`` s: of this process, or of the child process whose
    command line contains ``child``. Samples are (perf_counter_ns, kB)."""

    def __init__(self, period: float = 1.0, child: str | None = None):
        super().__init__(daemon=True)
        self.period, self.child = period, child
        self.samples: list[tuple[int, int]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        pid = 'self' if self.child is None else None
        while not self._halt.is_set():
            if pid is None:
                pid = _child_pid(self.child)
            if pid is not None:
                kb = _vmrss_kb(pid)
                if kb is None and self.child is not None:
                    pid = None   # exited (or not yet the right one)
                elif kb is not None:
                    self.samples.append((time.perf_counter_ns(), kb))
            self._halt.wait(self.period if pid is not None else 0.05)

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2.0)

    def over_run(self, t0_ns: int, t1_ns: int) -> dict:
        """RSS (MB) at the start, middle and end of [t0, t1] (the stepping)."""
        inside = [(t, kb) for t, kb in self.samples if t0_ns <= t <= t1_ns]
        if len(inside) < 2:
            return {'samples': len(inside)}
        mb = [kb / 1024 for _, kb in inside]
        return {'samples': len(inside), 'start_mb': mb[0], 'middle_mb': mb[len(mb) // 2],
                'end_mb': mb[-1], 'max_mb': max(mb), 'growth_mb': mb[-1] - mb[0],
                'second_half_growth_mb': mb[-1] - mb[len(mb) // 2],
                'series_mb': [round(v, 1) for v in mb]}


# --- full graph ------------------------------------------------------------------------------
def _graph_variant(processes: bool, sink: list[int], workdir: Path) -> tuple[dict, Path | None]:
    """The arguments of robot_2r.simulate that swap the plant for the TimedPlant: its class
    in-process, its command (``--_timed-plant OUT``) in processes, whose stamps are read
    back from OUT into ``sink`` after the run."""
    if not processes:
        return {'node_classes': {'plant': timed_plant_class(sink)}}, None
    stamps_file = workdir / 'plant_steps.npy'
    stamps_file.unlink(missing_ok=True)
    return {'executables': {'plant': [sys.executable, __file__, '--_timed-plant', str(stamps_file)]}}, stamps_file


def _step_topics(config: dict, record: bool) -> int:
    """The topics the recorder takes once per step (the latched markers excluded)."""
    from robot_2r import topics
    if not record:
        return 0
    return len([t for t in config['bag_recorder']['topics'] if t not in topics.LATCHED_TOPICS + topics.EVENT_TOPICS])


def _bag_messages(bag: Path) -> int | None:
    """Messages in the closed bag, from its metadata.yaml (a cross-check of the step topics)."""
    import yaml
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        return int(info['message_count'])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return None


def run_graph_variants(variants, *, duration: float, repeat: int, workdir: Path, stage) -> dict:
    """Each (key, label, run_graph options) ``repeat`` times, the variants interleaved so that
    a slow spell of this noisy VM hits them alike; per variant, the run of median real-time
    factor, with every run's real-time factor and median step under 'repeats'."""
    runs: dict[str, list[dict]] = {key: [] for key, _, _ in variants}
    for i in range(max(repeat, 1)):
        for key, label, options in variants:
            stage(f'{label} ({i + 1}/{max(repeat, 1)})')
            folder = workdir / f'{key}-{i}'
            folder.mkdir()
            runs[key].append(run_graph(duration, workdir=folder, **options))
    out = {}
    for key, results in runs.items():
        ranked = sorted((r for r in results if not r.get('failure')),
                        key=lambda r: r.get('real_time_factor') or 0.0) or results
        chosen = dict(ranked[len(ranked) // 2])
        chosen['repeats'] = {'real_time_factor': [r.get('real_time_factor') for r in results],
                             'median_us': [r.get('median_us') for r in results],
                             'failures': [r.get('failure') for r in results if r.get('failure')]}
        out[key] = chosen
    return out


def run_graph(duration: float, *, processes: bool, workdir: Path, record: bool = True,
              diagnostics: bool = True, display: bool = False) -> dict:
    """The full graph; ``record=False`` runs it as ``robot-2r-sim --no-bag`` (no recorder),
    ``diagnostics=False`` as ``--no-diagnostics`` (only the contract topics each step)."""
    import robot_2r
    from robot_2r.run.plan import plan, resolve, step_count

    mode = (('processes' if processes else 'in-process') + ('' if record else ', no bag')
            + ('' if diagnostics else ', lean') + (', display' if display else ''))
    slug = mode.replace(', ', '-').replace(' ', '-')
    bag = workdir / f'graph-{slug}'
    config = resolve(SCENARIO, duration=duration, diagnostics=diagnostics)
    expected = step_count(config)
    nodes, config = plan(config, bag=None, record=record, scenario=SCENARIO, display=display)  # what simulate() runs
    sink: list[int] = []
    # RSS: of this process in-process; of the recorder in processes (none without one: the
    # sampler would scan /proc for it all run long).
    rss = RssSampler(0.5, child='bag_recorder' if processes else None) if (record or not processes) else None
    run_file = workdir / f'run-{slug}.json'  # robot-2r-sim writes the node pids here
    # At least ~30 samples over the stepping window even for a short run: with one sample
    # every 0.25 s, a 0.3 s smoke run could end with fewer than two inside it.
    cpu = CpuSampler(run_file, period=min(0.25, max(0.01, duration / 30))) if processes else None
    samplers = [x for x in (rss, cpu) if x is not None]
    variant, stamps_file = _graph_variant(processes, sink, workdir)
    wall0 = time.perf_counter()
    for x in samplers:
        x.start()
    try:
        result = robot_2r.simulate(SCENARIO, mode='processes' if processes else 'in-process',
                                   duration=duration, bag=bag, record=record, diagnostics=diagnostics,
                                   display=display,
                                   run_file=str(run_file), **variant)
    finally:
        for x in samplers:
            x.stop()
    if stamps_file is not None and stamps_file.is_file():
        import numpy as np
        sink.extend(np.load(stamps_file).tolist())
    total_wall = time.perf_counter() - wall0
    out = _stats(sink)
    complete = (bag / 'metadata.yaml').is_file()
    failure = result.failure
    if failure is None and result.steps != expected:
        failure = f'ran {result.steps} steps, expected {expected}'
    if failure is None and record and not complete:
        failure = 'bag not closed'
    out.update(mode=mode, nodes=nodes, steps=result.steps, sim_time_s=result.sim_time,
               wall_time_s=result.wall_time, real_time_factor=result.real_time_factor,
               total_wall_s=total_wall, failure=failure, record=record, diagnostics=diagnostics,
               recorded_step_topics=_step_topics(config, record),
               bag_messages=_bag_messages(bag) if record else None,
               bag_mb=sum(f.stat().st_size for f in bag.iterdir()) / 1e6 if bag.is_dir() else None,
               rss=(rss.over_run(sink[0], sink[-1]) if rss is not None and len(sink) > 1 else {}),
               rss_of=('this process (all nodes)' if not processes else
                       'the bag_recorder process' if record else None))
    if processes:
        out['mean_step_us_from_summary'] = result.wall_time / max(result.steps, 1) * 1e6
        window = cpu.per_step(sink)
        out['cpu_per_step_us'] = window.pop('cpu_per_step_us', {})
        out['cpu_sampling'] = window
    shutil.rmtree(bag, ignore_errors=True)
    return out


def recording_cost(graph: dict) -> dict:
    """Per step: with recording - without (median, p99, mean), per mode; and the median and
    mean divided by the recorded step topics (one message each per step)."""
    out = {}
    for key in ('in_process', 'processes'):
        on, off = graph.get(key) or {}, graph.get(f'{key}_no_bag') or {}
        if 'median_us' not in on or 'median_us' not in off:
            continue
        cost = {s: on[s] - off[s] for s in ('median_us', 'p99_us', 'mean_us')}
        topics_per_step = on.get('recorded_step_topics') or None
        cost.update(step_topics=topics_per_step,
                    median_us_per_message=_ratio(cost['median_us'], topics_per_step),
                    mean_us_per_message=_ratio(cost['mean_us'], topics_per_step))
        cpu_on = (on.get('cpu_per_step_us') or {}).get('total')
        cpu_off = (off.get('cpu_per_step_us') or {}).get('total')
        if cpu_on is not None and cpu_off is not None:
            cost['cpu_total_us'] = cpu_on - cpu_off
        out[key] = cost
    return out


# --- monolithic closed loop and model functions -------------------------------------------------
def _model_setup():
    import numpy as np

    from robot_2r import config as cfg
    from robot_2r.model.closed_loop import PlantSettings
    from robot_2r.model.simtime import step_ns

    config = cfg.load(scenario=SCENARIO)
    p = cfg.node_parameters(config, 'plant')
    settings = PlantSettings(arm=cfg.arm_parameters(p), dt_ns=step_ns(p['dt']), substeps=p['substeps'],
                             friction=np.array(p['friction'], dtype=float).reshape(2, 2),
                             torque_limit=np.array(p['torque_limit'], dtype=float))
    return config, p, settings


def run_monolithic(duration: float, repeats: int = 3) -> dict:
    from robot_2r import config as cfg
    from robot_2r.model.closed_loop import simulate

    config, p, settings = _model_setup()
    ellipse = cfg.ellipse(cfg.node_parameters(config, 'trajectory_generator'))
    gains = cfg.gains(cfg.node_parameters(config, 'impedance_controller'))
    ce = cfg.node_parameters(config, 'contact_emulator')
    contact = (cfg.contact_shape(ce), cfg.contact_parameters(ce))
    steps = round(duration * 1e9) // settings.dt_ns
    times = []
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter_ns()
        out = simulate(settings=settings, ellipse=ellipse, gains=gains, steps=steps,
                       q0=p['initial_position'], qd0=p['initial_velocity'], contact=contact)
        times.append(time.perf_counter_ns() - t0)
    in_contact = int((abs(out['wrench']).sum(axis=1) > 0).sum())
    best = min(times) / steps / 1e3
    return {'steps': steps, 'repeats': repeats, 'mean_us_best': best,
            'mean_us_runs': [t / steps / 1e3 for t in times],
            'real_time_factor': settings.dt / (best * 1e-6), 'steps_in_contact': in_contact}


def run_model_functions(target_s: float = 0.04, repeats: int = 5) -> dict:
    import numpy as np

    from robot_2r import config as cfg
    from robot_2r.model import arm as A
    from robot_2r.model.closed_loop import plant_step
    from robot_2r.model.contact import contact_force
    from robot_2r.model.control import impedance_control
    from robot_2r.model.integrate import rk4_step
    from robot_2r.model.trajectory import target

    config, p, settings = _model_setup()
    arm = settings.arm
    gains = cfg.gains(cfg.node_parameters(config, 'impedance_controller'))
    ellipse = cfg.ellipse(cfg.node_parameters(config, 'trajectory_generator'))
    ce = cfg.node_parameters(config, 'contact_emulator')
    shape, cparams = cfg.contact_shape(ce), cfg.contact_parameters(ce)
    q, qd = np.array([0.4, -1.2]), np.array([0.5, -0.3])
    tau, qdd, ext = np.array([12.0, 3.0]), np.array([1.0, -2.0]), np.array([0.5, -0.2])
    b = settings.friction if settings.has_friction else None
    p_t, v_t = target(1.234, ellipse)
    mob = A.end_effector_mobility(q, arm)
    # in contact: 2 mm inside the wall (face x = -0.2 m), pressing in and sliding
    p_in, v_in = np.array([-0.202, 0.4]), np.array([-0.1, 0.5])
    p_out = np.array([-0.1, 0.4])
    force = np.array([5.0, -1.0])
    # (label, the call as shown in the report, the call, in the issue's list)
    cases = [
        ('forward_kinematics', 'A.forward_kinematics(q, arm)',
         lambda: A.forward_kinematics(q, arm), True),
        ('jacobian', 'A.jacobian(q, arm)', lambda: A.jacobian(q, arm), True),
        ('mass_matrix', 'A.mass_matrix(q, arm)', lambda: A.mass_matrix(q, arm), True),
        ('coriolis_vector', 'A.coriolis_vector(q, qd, arm)',
         lambda: A.coriolis_vector(q, qd, arm), True),
        ('gravity_vector', 'A.gravity_vector(q, arm)', lambda: A.gravity_vector(q, arm), True),
        ('forward_dynamics', 'A.forward_dynamics(q, qd, tau, arm)',
         lambda: A.forward_dynamics(q, qd, tau, arm), True),
        ('inverse_dynamics', 'A.inverse_dynamics(q, qd, qdd, arm)',
         lambda: A.inverse_dynamics(q, qd, qdd, arm), True),
        ('rk4_step', 'rk4_step(q, qd, tau, dt, arm, tau_ext=ext, b=b, substeps=substeps)',
         lambda: rk4_step(q, qd, tau, dt, arm, tau_ext=ext, b=b, substeps=substeps), True),
        ('impedance_control', 'impedance_control(q, qd, p_t, v_t, arm, gains)',
         lambda: impedance_control(q, qd, p_t, v_t, arm, gains), True),
        ('contact_force', 'contact_force(p_in, v_in, shape, cparams, mobility=mob, dt=dt)',
         lambda: contact_force(p_in, v_in, shape, cparams, mobility=mob, dt=dt), True),
        # extras, not in the issue's list
        ('contact_force (out of contact)',
         'contact_force(p_out, v_in, shape, cparams, mobility=mob, dt=dt)',
         lambda: contact_force(p_out, v_in, shape, cparams, mobility=mob, dt=dt), False),
        ('end_effector_mobility', 'A.end_effector_mobility(q, arm)',
         lambda: A.end_effector_mobility(q, arm), False),
        ('external_torque', 'A.external_torque(q, force, arm)',
         lambda: A.external_torque(q, force, arm), False),
        ('target', 'target(1.234, ellipse)', lambda: target(1.234, ellipse), False),
        ('plant_step', 'plant_step(q, qd, tau, force, settings)',
         lambda: plant_step(q, qd, tau, force, settings), False),
    ]
    dt, substeps = settings.dt, settings.substeps
    out = {}
    for label, call, func, listed in cases:
        # A callable, not a statement string: one Python call (~0.05 us) more per timing.
        timer = timeit.Timer(func)
        number = 1
        while (spent := timer.timeit(number)) < target_s / 10:
            number *= 2
        number = max(1, round(number * target_s / spent))
        best = min(timer.repeat(repeats, number)) / number
        out[label] = {'us': best * 1e6, 'listed': listed, 'call': call}
    return out


# --- analysis of a 60 s bag (benchmarks/bench_analysis.py) --------------------------------------
def run_analysis(duration: float, keep: str | None) -> dict:
    """Write the bag in one subprocess (not timed), load + analyse it in a fresh one, so the
    peak RSS is that of the analysis alone."""
    tmp = None
    if keep:
        folder = Path(keep)
        folder.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix='bench_graph_analysis_')
        folder = Path(tmp.name)
    try:
        t0 = time.perf_counter()
        script = [sys.executable, str(HERE / 'bench_analysis.py')]
        subprocess.run([*script, '--write-contact-bag', str(folder), '--duration', repr(duration)],
                       check=True, stdout=subprocess.DEVNULL)
        write_s = time.perf_counter() - t0
        path = folder / f'contact_wall-{duration:g}s'
        done = subprocess.run([*script, '--measure', str(path)],
                              check=True, capture_output=True, text=True)
        out = json.loads(done.stdout.strip().splitlines()[-1])
        out.update(duration_s=duration, write_bag_s=write_s)
        return out
    finally:
        if tmp is not None:
            tmp.cleanup()


# --- machine -----------------------------------------------------------------------------------
def machine() -> dict:
    import importlib.metadata as md

    import numpy as np
    model = 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        rclpy_version = md.version('rclpy')
    except md.PackageNotFoundError:
        rclpy_version = 'unknown'
    try:
        from rclpy.experimental import EventsExecutor
        executor = f'{EventsExecutor.__module__}.EventsExecutor'
    except ImportError:
        executor = 'rclpy.executors.SingleThreadedExecutor'
    try:
        mem_gb = os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2**30
    except (ValueError, OSError):
        mem_gb = None
    return {'nproc': os.cpu_count(), 'affinity': len(os.sched_getaffinity(0)), 'cpu_model': model,
            'memory_gb': mem_gb, 'kernel': platform.release(), 'python': platform.python_version(),
            'numpy': np.__version__, 'rclpy': rclpy_version,
            'rmw': os.environ.get('RMW_IMPLEMENTATION'), 'executor': executor,
            'loadavg_at_start': list(os.getloadavg())}


def _cpu_busy_s() -> float | None:
    """CPU seconds all CPUs have spent busy since boot (/proc/stat)."""
    try:
        with open('/proc/stat') as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    return (sum(fields[:8]) - idle) / os.sysconf('SC_CLK_TCK')


def _own_cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class OtherLoad:
    """CPU time the rest of the machine used while the benchmark ran: the machine's busy
    time less this process's and its (reaped) children's. Non-zero means noisy figures."""

    def __init__(self):
        self.busy0, self.own0, self.wall0 = _cpu_busy_s(), _own_cpu_s(), time.perf_counter()

    def idle_check(self, seconds: float = 0.5) -> float | None:
        """Busy share (%) of the machine over ``seconds`` while this process sleeps."""
        b0 = _cpu_busy_s()
        time.sleep(seconds)
        b1 = _cpu_busy_s()
        if b0 is None or b1 is None:
            return None
        return 100.0 * (b1 - b0) / (seconds * (os.cpu_count() or 1))

    def result(self) -> dict:
        busy = _cpu_busy_s()
        wall = time.perf_counter() - self.wall0
        if busy is None or self.busy0 is None:
            return {}
        other = max(0.0, (busy - self.busy0) - (_own_cpu_s() - self.own0))
        return {'other_cpu_s': other, 'wall_s': wall,
                'other_share_pct': 100.0 * other / (wall * (os.cpu_count() or 1))}


# --- report ------------------------------------------------------------------------------------
def _f(value, fmt='{:.1f}') -> str:
    return 'n/a' if value is None else fmt.format(value)


def _ratio(a, b):
    return a / b if (a is not None and b) else None


def report(res: dict) -> None:
    m = res['machine']
    print('\n=== bench_graph ===')
    print(f"machine   {m['cpu_model']}, nproc {m['nproc']} (affinity {m['affinity']}), "
          f"{_f(m['memory_gb'])} GB, kernel {m['kernel']}")
    print(f"software  Python {m['python']}, numpy {m['numpy']}, rclpy {m['rclpy']}, "
          f"RMW {m['rmw']}, executor {m['executor']}")
    print(f"load avg at start {', '.join(f'{v:.2f}' for v in m['loadavg_at_start'])}; "
          f"machine busy {_f(m.get('busy_before_pct'), '{:.0f}')} % in the 0.5 s before starting")
    o = res.get('other_load') or {}
    if o:
        print(f"other processes used {o['other_cpu_s']:.1f} CPU s during the run "
              f"({o['other_share_pct']:.0f} % of the machine)"
              + ('  <- NOT IDLE: figures are noisy, rerun on a quiet machine'
                 if o['other_share_pct'] > 5 else ''))

    rows = []
    fl = res['floor']
    for key, label in (('in_process', 'floor: 2-node round trip, 1 process'),
                       ('in_process_spin_once', '  same, Python spin_once loop (extra)'),
                       ('processes', 'floor: 2-node round trip, 2 processes')):
        r = fl.get(key)
        if r:
            rows.append((label, r.get('median_us'), r.get('p99_us'), r.get('mean_us'),
                         1e3 / r['mean_us'] if r.get('mean_us') else None, f"n={r['n']}"))
    for key, label in (('in_process', 'full graph, in-process'),
                       ('in_process_lean', '  same, --no-diagnostics (6 topics)'),
                       ('in_process_no_bag', 'full graph, in-process, no bag'),
                       ('in_process_display', '  same with the bag, --display (arm markers)'),
                       ('processes', 'full graph, processes'),
                       ('processes_lean', '  same, --no-diagnostics (6 topics)'),
                       ('processes_no_bag', 'full graph, processes, no bag')):
        r = res['graph'].get(key)
        if r:
            note = f"{r['steps']} steps" + (f", FAILED: {r['failure']}" if r['failure'] else '')
            rtfs = [x for x in r.get('repeats', {}).get('real_time_factor', []) if x]
            if len(rtfs) > 1:
                note += ', RTF of the runs ' + ' '.join(f'{x:.2f}' for x in rtfs)
            failed = r.get('repeats', {}).get('failures')
            if failed and not r['failure']:
                note += f', {len(failed)} run(s) FAILED: {failed[0]}'
            rows.append((label, r.get('median_us'), r.get('p99_us'), r.get('mean_us'),
                         r.get('real_time_factor'), note))
    for key, mode in (('in_process', 'in-process'), ('processes', 'processes')):
        c = res.get('recording_cost', {}).get(key)
        if c:
            rows.append((f'cost of recording per step, {mode}', c['median_us'], c['p99_us'],
                         c['mean_us'], None, f"with - without bag; per recorded message "
                         f"{_f(c['median_us_per_message'], '{:.1f}')} us median, "
                         f"{_f(c['mean_us_per_message'], '{:.1f}')} mean ({c['step_topics']} step topics)"))
    mono = res['monolithic']
    rows.append(('monolithic closed loop (no ROS)', None, None, mono['mean_us_best'],
                 mono['real_time_factor'], f"best of {mono['repeats']}, mean only"))
    print(f"\nper step (us; RTF at dt = 1 ms; full graph: {SCENARIO}, contact, recording on unless "
          f"'no bag', {res['args']['duration']:g} s simulated)")
    print(f"  {'':40s} {'median':>9s} {'p99':>9s} {'mean':>9s} {'RTF':>7s}")
    for label, med, p99, mean, rtf, note in rows:
        print(f"  {label:40s} {_f(med):>9s} {_f(p99):>9s} {_f(mean):>9s} {_f(rtf, '{:.2f}'):>7s}  {note}")

    report_cpu(res)

    print('\nratios')
    for label, value in res['ratios'].items():
        print(f"  {label:52s} {_f(value, '{:.2f}')}")

    print('\nmemory over the full-graph run (VmRSS, MB, sampled every 0.5 s while stepping)')
    for key in ('in_process', 'processes'):
        r = res['graph'].get(key)
        if r and r.get('rss', {}).get('samples', 0) >= 2:
            s = r['rss']
            print(f"  {key:11s} {r['rss_of']:28s} start {s['start_mb']:.1f}  middle {s['middle_mb']:.1f}  "
                  f"end {s['end_mb']:.1f}  max {s['max_mb']:.1f}  ({s['samples']} samples)")
    print('  (flat: the second half, middle -> end, grows by less than 5 MB)')

    print('\nmodel functions (us per call, best of 5, timeit)')
    for label, r in res['model'].items():
        print(f"  {label:32s} {r['us']:7.2f}" + ('' if r['listed'] else '   (extra)'))

    a = res.get('analysis')
    if a:
        print(f"\nanalysis of a {a['duration_s']:g} s contact bag ({a['steps']} steps, {a['topics']} topics, "
              f"{a['messages']} messages, {a['bag_mb']:.0f} MB)")
        print(f"  load {a['load_s']:.2f} s + metrics {a['metrics_s']:.3f} s = {a['total_s']:.2f} s; "
              f"peak RSS {a['max_rss_mb']:.0f} MB ({a['rss_before_mb']:.0f} MB after imports)")

    hosts = res.get('two_hosts')
    if hosts:
        if 'skipped' in hosts:
            print(f"\ntwo hosts (network namespaces, UDPv4): skipped: {hosts['skipped']}")
        elif hosts.get('real_time_factor'):
            print(f"\ntwo hosts (network namespaces, UDPv4), started by hand, free, {hosts['duration']:g} s: "
                  f"real-time factor {hosts['real_time_factor']:.2f} (first step to last; "
                  f"{hosts['real_time_factor_process']:.2f} counting the plant's start-up)")
        else:
            print(f"\ntwo hosts: run failed: exit codes {hosts.get('returncodes')}")

    print('\ntargets (issue 6)')
    for label, (value, ok) in res['targets'].items():
        print(f"  {label:56s} {value:>16s}  {'ok' if ok else ('MISS' if ok is False else 'n/a')}")
    print(f"\ntotal benchmark time {res['total_s']:.0f} s")


def report_cpu(res: dict) -> None:
    """CPU time (utime + stime) per simulated step of each node process, and per floor round
    trip of A and B."""
    runs = [(k, res['graph'][k]) for k in ('processes', 'processes_no_bag')
            if (res['graph'].get(k) or {}).get('cpu_per_step_us')]
    if runs:
        print('\nCPU per simulated step, processes (us; utime + stime from /proc/<pid>/stat, '
              'between samples inside the stepping)')
        names = list(dict.fromkeys(n for _, r in runs for n in r['cpu_per_step_us']))
        print(f"  {'':28s}" + ''.join(f'{k:>18s}' for k, _ in runs))
        for name in names:
            print(f'  {name:28s}' + ''.join(f"{_f(r['cpu_per_step_us'].get(name)):>18s}" for _, r in runs))
        print(f"  {'wall per step':28s}" + ''.join(f"{_f(r['cpu_sampling']['wall_per_step_us']):>18s}"
                                                for _, r in runs))
        print(f"  {'cores busy (total / wall)':28s}" + ''.join(
            f"{_f(r['cpu_sampling']['cores_busy'], '{:.2f}'):>18s}" for _, r in runs))
        print('  (' + '; '.join(f"{k}: {r['cpu_sampling']['steps']} steps over "
                                 f"{r['cpu_sampling']['window_s']:.1f} s, +-{r['cpu_sampling']['resolution_us']:.1f} "
                                 f"us per node" for k, r in runs) + ')')
    c = (res['floor'].get('processes') or {}).get('cpu_per_round_trip_us')
    if c:
        print(f"\nCPU per floor round trip, 2 processes (us): A (ping, this process) {c['A']:.1f}, "
              f"B (echo) {c['B']:.1f}, total {c['total']:.1f}")


def targets(res: dict) -> dict:
    t = {}
    gi = res['graph'].get('in_process') or {}
    gp = res['graph'].get('processes') or {}
    rtf = gi.get('real_time_factor')
    t['in-process RTF >= 2 (aim 4)'] = (_f(rtf, '{:.2f}x'), None if rtf is None else rtf >= 2)
    med = gi.get('median_us')
    t['in-process median step <= 500 us'] = (_f(med, '{:.0f} us'), None if med is None else med <= 500)
    rtf = gp.get('real_time_factor')
    t['processes RTF >= 1'] = (_f(rtf, '{:.2f}x'), None if rtf is None else rtf >= 1)
    r = res['ratios'].get('full graph / floor, in-process (median)')
    t['full graph / floor <= 2.5 (in-process, median)'] = (_f(r, '{:.2f}'), None if r is None else r <= 2.5)
    r = res['ratios'].get('full graph / floor, processes (median)')
    t['full graph / floor <= 2.5 (processes, median)'] = (_f(r, '{:.2f}'), None if r is None else r <= 2.5)
    listed = [v['us'] for v in res['model'].values() if v['listed']]
    worst = max(listed) if listed else None
    t['model functions < 10 us (slowest listed)'] = (_f(worst, '{:.2f} us'), None if worst is None else worst < 10)
    for label, r in (('in-process RSS', gi), ('recorder process RSS', gp)):
        s = r.get('rss', {})
        if s.get('samples', 0) >= 2:
            t[f'{label} flat (middle -> end; start -> end)'] = (
                f"{s['second_half_growth_mb']:+.1f}; {s['growth_mb']:+.1f} MB",
                abs(s['second_half_growth_mb']) < 5)
    return t


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration', type=float, default=10.0,
                        help='simulated seconds of the full graph at 1 kHz (default 10); also '
                             'the number of floor round trips and monolithic steps (duration/dt)')
    parser.add_argument('--json', default=str(HERE / 'results' / 'bench_graph.json'),
                        help='where to write the results (default benchmarks/results/bench_graph.json)')
    parser.add_argument('--skip-processes', action='store_true',
                        help='skip the two-process floor and the full graph in processes')
    parser.add_argument('--skip-analysis', action='store_true', help='skip the 60 s bag analysis')
    parser.add_argument('--repeat', type=int, default=3,
                        help='runs of each full-graph variant, interleaved; the run of median '
                        'real-time factor is reported (default 3)')
    parser.add_argument('--analysis-duration', type=float, default=60.0,
                        help='simulated seconds of the analysed bag (default 60)')
    parser.add_argument('--keep', metavar='DIR',
                        help='write the analysis bag here and reuse it next time (saves ~15 s)')
    args = parser.parse_args(argv)
    # As robot-2r-sim: discovery on this machine, Fast DDS unless the user chose.
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

    t_start = time.perf_counter()
    load = OtherLoad()
    res: dict = {'args': vars(args), 'machine': machine(), 'floor': {}, 'graph': {},
                 'time': time.strftime('%Y-%m-%dT%H:%M:%S%z')}
    res['machine']['busy_before_pct'] = load.idle_check()
    n = round(args.duration * 1000)

    def stage(label):
        print(f'[{time.perf_counter() - t_start:6.1f} s] {label}', file=sys.stderr, flush=True)

    stage('model functions')
    res['model'] = run_model_functions()
    stage('monolithic closed loop')
    res['monolithic'] = run_monolithic(args.duration)
    stage('floor, one process')
    res['floor']['in_process'] = run_floor(n, processes=False)
    stage('floor, one process, spin_once loop')
    res['floor']['in_process_spin_once'] = run_floor(n, processes=False, driver='spin_once')
    if not args.skip_processes:
        stage('floor, two processes')
        res['floor']['processes'] = run_floor(n, processes=True)
    variants = [('in_process', 'full graph, in-process', dict(processes=False)),
                ('in_process_lean', 'full graph, in-process, --no-diagnostics',
                 dict(processes=False, diagnostics=False)),
                ('in_process_no_bag', 'full graph, in-process, no bag', dict(processes=False, record=False)),
                ('in_process_display', 'full graph, in-process, --display', dict(processes=False, display=True))]
    if not args.skip_processes:
        variants += [('processes', 'full graph, processes', dict(processes=True)),
                     ('processes_lean', 'full graph, processes, --no-diagnostics',
                      dict(processes=True, diagnostics=False)),
                     ('processes_no_bag', 'full graph, processes, no bag', dict(processes=True, record=False))]
    with tempfile.TemporaryDirectory(prefix='bench_graph_') as tmp:
        res['graph'] = run_graph_variants(variants, duration=args.duration, repeat=args.repeat,
                                          workdir=Path(tmp), stage=stage)
    res['recording_cost'] = recording_cost(res['graph'])
    if not args.skip_processes:
        stage('two hosts (network namespaces)')
        from bench_hosts import run_two_hosts
        res['two_hosts'] = run_two_hosts(args.duration)
    if not args.skip_analysis:
        stage(f'analysis of a {args.analysis_duration:g} s bag (writing it first, not timed)')
        res['analysis'] = run_analysis(args.analysis_duration, args.keep)

    gi, gp = res['graph'].get('in_process', {}), res['graph'].get('processes', {})
    fi, fp = res['floor'].get('in_process', {}), res['floor'].get('processes', {})
    mono = res['monolithic']['mean_us_best']
    res['ratios'] = {
        'full graph / floor, in-process (median)': _ratio(gi.get('median_us'), fi.get('median_us')),
        'full graph / floor, in-process (p99)': _ratio(gi.get('p99_us'), fi.get('p99_us')),
        'full graph / floor, processes (median)': _ratio(gp.get('median_us'), fp.get('median_us')),
        'full graph / floor, processes (p99)': _ratio(gp.get('p99_us'), fp.get('p99_us')),
        'full graph / monolithic, in-process (mean/mean)': _ratio(gi.get('mean_us'), mono),
        'full graph / monolithic, in-process (median/mean)': _ratio(gi.get('median_us'), mono),
        'full graph / monolithic, processes (mean/mean)': _ratio(gp.get('mean_us'), mono),
    }
    res['total_s'] = time.perf_counter() - t_start
    res['other_load'] = load.result()
    res['targets'] = {k: {'value': v, 'ok': ok} for k, (v, ok) in targets(res).items()}
    report({**res, 'targets': targets(res)})
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2) + '\n')
    print(f'results written to {out}')
    failed = [r['failure'] for r in res['graph'].values() if r.get('failure')]
    return 1 if failed else 0


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--_timed-plant':
        sys.exit(_timed_plant_main(sys.argv[2:]))
    if len(sys.argv) > 1 and sys.argv[1] == '--_echo':
        sys.exit(_echo_main(sys.argv[2:]))
    sys.exit(main())
