"""What the benchmarks sample besides their own timings (benchmarks/bench_graph.py runs
them all): the CPU time of processes (:class:`CpuSampler`, from /proc/<pid>/stat), the
resident memory (:class:`RssSampler`), step statistics of perf_counter_ns stamps
(:func:`step_stats`), the machine (:func:`machine`) and the rest of its load
(:class:`OtherLoad`)."""
from __future__ import annotations

import json
import os
import platform
import threading
import time
from pathlib import Path

from robot_2r.testing import rss_kib as _rss_kib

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
def step_stats(stamps_ns) -> dict:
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


# --- the machine -----------------------------------------------------------------------------------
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


