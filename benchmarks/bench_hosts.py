"""Benchmark of the suite split over two test hosts (network namespaces joined by a veth
pair, DDS over UDPv4 only): plant and recorder on host A, trajectory generator and
controller on host B, each started by hand as in docs/standalone.md (the launch and
namespace code is test/test_hosts.py's: robot_2r.testing.standalone).

    sudo .venv/bin/python benchmarks/bench_hosts.py                 # 2 s simulated
    sudo .venv/bin/python benchmarks/bench_hosts.py --duration 5 --json out.json

Needs root (network namespaces). The real-time factor is simulated s / wall s from the
plant's first step to its last (the plant's ``done:`` log line); ``real_time_factor_process``
also counts the plant process's start-up (rclpy import, discovery across the veth, the 1 s
ready hold of a plant started alone) and its flush on the way out.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from robot_2r.domain import DomainLock
from robot_2r.testing.standalone import TwoHosts, two_hosts_skip_reason
from robot_2r.testing.standalone import run_two_hosts as launch_two_hosts


def run_two_hosts(duration: float) -> dict:
    """One two-host run (scenario free) of ``duration`` simulated s; the figures as a dict
    (``{'skipped': reason}`` where network namespaces cannot be made)."""
    reason = two_hosts_skip_reason()
    if reason:
        return {'skipped': reason}
    with tempfile.TemporaryDirectory(prefix='bench_hosts-') as tmp, TwoHosts() as hosts, \
            DomainLock(use_env=False) as lock:
        tmp = Path(tmp)
        run = launch_two_hosts('free', duration, bag=tmp / 'bag', workdir=tmp / 'cwd',
                            domain_id=lock.domain_id, hosts=hosts, timeout=60.0 + 20.0 * duration)
        wall = run.wall.get('plant')
        ok = not run.timed_out and all(rc == 0 for rc in run.returncodes.values())
        stepping = _stepping_wall(tmp / 'cwd' / 'plant.log')
        return {
            'scenario': 'free', 'duration': duration, 'ok': ok,
            'returncodes': run.returncodes, 'timed_out': run.timed_out,
            'plant_wall_s': wall,
            'real_time_factor': (duration / stepping) if ok and stepping else None,
            'real_time_factor_measured': "the plant's first step to its last (its 'done:' log line)",
            'stepping_wall_s': stepping,
            'real_time_factor_process': (duration / wall) if ok and wall else None,
            'wall_s': run.wall,
            'shared_memory_used_by': run.shm_mapped,
        }


def _stepping_wall(log: Path) -> float | None:
    """Wall seconds from the plant's first step to its last, from its 'done:' log line."""
    import re
    try:
        found = re.search(r'done: \d+ steps \([0-9.]+ s simulated\) in ([0-9.]+) s of wall time', log.read_text())
    except OSError:
        return None
    return float(found.group(1)) if found else None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=2.0, help='simulated s (2)')
    parser.add_argument('--json', help='also write the figures to this file')
    args = parser.parse_args(argv)
    figures = run_two_hosts(args.duration)
    if 'skipped' in figures:
        print(f'bench_hosts: skipped: {figures["skipped"]}')
        return 0
    if figures['ok']:
        print(f'two hosts (veth, UDPv4), free, {args.duration:g} s simulated: real-time factor '
              f'{figures["real_time_factor"]:.3f} ({figures["real_time_factor_measured"]}; '
              f'plant {figures["plant_wall_s"]:.2f} s wall)')
    else:
        print(f'two hosts: run failed: exit codes {figures["returncodes"]}, '
              f'did not exit: {figures["timed_out"]}')
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0 if figures['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
