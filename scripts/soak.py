#!/usr/bin/env python3
"""Soak test (issue 7; not part of CI): one long recorded run, its memory watched throughout.

    .venv/bin/python scripts/soak.py                      # 600 s simulated, in-process
    .venv/bin/python scripts/soak.py --duration 60        # a short one
    .venv/bin/python scripts/soak.py --mode processes     # every node's RSS, summed
    make soak SOAK_ARGS='--duration 60'

It starts ``robot-2r-sim --scenario free --duration D --mode in-process`` with a bag,
samples the resident set size (VmRSS from /proc) of the run's processes every
``--sample`` s of wall time (robot-2r-sim's own process in-process; robot-2r-sim and every
node, summed, in processes mode), and prints a memory-over-time table. Then it checks:

* flat memory: after a warm-up (the first ``--warmup`` fraction of the samples, 10 %), the
  mean RSS of the last quarter of the samples is within ``--tolerance`` (10 %) of the mean
  of the first quarter;
* the run: exit 0, steps = D / dt;
* the bag: every per-step topic holds exactly ``steps`` messages in metadata.yaml, and the
  mcap file really holds them (every message read back with the mcap library).

Exit 0 when everything holds, 1 otherwise. The bag is deleted unless ``--keep``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from robot_2r import topics  # noqa: E402
from robot_2r.testing import rss_kib as _rss_kib  # noqa: E402

PROGRESS = re.compile(r'^\s+t =\s+([0-9.]+) /')


rss_kib = _rss_kib  # one reader of /proc VmRSS for the benchmark and the soak


def read_pids(run_file: Path, sim_pid: int) -> list[int]:
    try:
        info = json.loads(run_file.read_text())
    except (OSError, ValueError):
        return [sim_pid]
    return sorted({sim_pid, *info.get('nodes', {}).values()})


def count_mcap(bag: Path) -> tuple[dict[str, int], dict[str, int]]:
    """(counts in metadata.yaml, messages really in the mcap file) per topic."""
    from mcap.reader import make_reader
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    meta = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
    real: dict[str, int] = defaultdict(int)
    for rel in info['relative_file_paths']:
        with open(bag / rel, 'rb') as f:
            for _schema, channel, _message in make_reader(f).iter_messages():
                real[channel.topic] += 1
    return meta, dict(real)


def table(samples: list[tuple[float, float, int]], rows: int) -> list[str]:
    out = [f'{"wall s":>8} {"sim t s":>9} {"RSS MiB":>9}']
    step = max(1, len(samples) // rows)
    picked = samples[::step]
    if picked[-1] is not samples[-1]:
        picked.append(samples[-1])
    for wall, sim_t, kib in picked:
        out.append(f'{wall:8.1f} {sim_t:9.1f} {kib / 1024:9.1f}')
    return out


def stranger_report(bag: Path, summary: dict, stranger, duration: float) -> list[str]:
    """With a stranger flooding: what it sent, what the run rejected and counted, and the
    run's own /joint_states against the pure-model closed loop of the same configuration
    (to 1e-9 rad at every step: nothing of the stranger's was applied)."""
    import numpy as np

    from robot_2r import config as cfg
    from robot_2r.analysis.bag import config_from_custom, custom_data
    from robot_2r.model.closed_loop import PlantSettings, simulate
    from robot_2r.model.simtime import step_ns
    from robot_2r.testing import read_bag_messages
    problems = []
    rejected = summary.get('rejected', {})
    print(f'stranger: sent {stranger.sent} messages ({stranger.impostors} impostors); '
          f'the run rejected {sum(rejected.values())} '
          f'({rejected}), strangers {summary.get("strangers")}')
    if not rejected or not summary.get('strangers'):
        problems.append('the stranger was neither rejected nor counted')
    duration_ns = round(duration * 1e9)
    states = read_bag_messages(bag, topics=[topics.JOINT_STATES])[topics.JOINT_STATES]
    config, _ = config_from_custom(custom_data(None, bag))
    p = {**config[cfg.SHARED], **config['plant']}
    settings = PlantSettings(arm=cfg.arm_parameters(p), dt_ns=step_ns(p['dt']), substeps=p['substeps'],
                             friction=np.array(p['friction']).reshape(2, 2), torque_limit=np.array(p['torque_limit']))
    if len(states) != duration_ns // settings.dt_ns or any(ns >= duration_ns for ns, _ in states):
        problems.append(f'{len(states)} joint states in the bag, not the run\'s {duration_ns // settings.dt_ns}')
    ref = simulate(settings=settings, ellipse=cfg.ellipse(config['trajectory_generator']),
                   gains=cfg.gains(config['impedance_controller']), steps=len(states),
                   q0=p['initial_position'], qd0=p['initial_velocity'])
    q = np.array([m.position for _, m in states])
    stamps_ok = [ns for ns, _ in states] == [k * settings.dt_ns for k in range(len(states))]
    worst = float(np.max(np.abs(q - ref['q']))) if len(states) else float('nan')
    print(f'the run\'s {len(states)} joint states vs the pure-model loop: max |q - q_ref| = {worst:.2e} rad')
    if not stamps_ok or not worst <= 1e-9:
        problems.append(f'joint states differ from the clean loop (max {worst:.2e} rad, stamps ok: {stamps_ok})')
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=600.0, help='simulated seconds (default 600)')
    parser.add_argument('--mode', choices=('in-process', 'processes'), default='in-process')
    parser.add_argument('--scenario', default='free')
    parser.add_argument('--sample', type=float, default=1.0, help='s of wall time between RSS samples')
    parser.add_argument('--warmup', type=float, default=0.10, help='fraction of the samples ignored at the start')
    parser.add_argument('--tolerance', type=float, default=0.10, help='allowed growth, last vs first quarter')
    parser.add_argument('--rows', type=int, default=20, help='rows of the memory table')
    parser.add_argument('--out', help='folder for the bag (default: a temporary folder)')
    parser.add_argument('--keep', action='store_true', help='keep the bag')
    parser.add_argument('--stranger', action='store_true',
                        help='a stranger floods every input topic of the run for its whole length '
                        '(robot_2r.testing.stranger): nothing of it may be applied')
    args = parser.parse_args(argv)

    work = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix='robot_2r-soak-'))
    work.mkdir(parents=True, exist_ok=True)
    bag = work / 'soak'
    run_file = work / 'soak.run.json'
    sim_exe = Path(sys.executable).parent / 'robot-2r-sim'
    cmd = [str(sim_exe) if sim_exe.exists() else 'robot-2r-sim', '--scenario', args.scenario,
           '--duration', f'{args.duration:g}', '--mode', args.mode, '--bag', str(bag), '--json',
           '--run-file', str(run_file)]
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    stranger = lock = None
    if args.stranger:  # on the run's domain, held here; the run waits for its reader of /clock
        from robot_2r.domain import DomainLock
        from robot_2r.testing.stranger import Stranger
        lock = DomainLock(use_env=False)
        env['ROS_DOMAIN_ID'] = str(lock.domain_id)
        params = work / 'stranger.yaml'
        params.write_text(Stranger.PARAMS)
        cmd += ['--params-file', str(params)]
        stranger = Stranger(lock.domain_id, duration_ns=round(args.duration * 1e9)).__enter__()
    print(f'soak: {" ".join(cmd)}', flush=True)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)

    sim_t = [0.0]
    err_lines: list[str] = []

    def read_stderr() -> None:
        for line in proc.stderr:
            err_lines.append(line.rstrip('\n'))
            m = PROGRESS.match(line)
            if m:
                sim_t[0] = float(m.group(1))
    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()

    # Samples while the run runs; once the recorder has closed the bag (metadata.yaml), what
    # follows is robot-2r-sim's summary (it reads the bag back): sampled apart.
    samples: list[tuple[float, float, int]] = []
    after: list[tuple[float, float, int]] = []
    wall0 = time.monotonic()
    deadline = wall0 + max(600.0, args.duration * 20)  # a stuck run still ends
    while proc.poll() is None and time.monotonic() < deadline:
        pids = read_pids(run_file, proc.pid) if args.mode == 'processes' else [proc.pid]
        values = [rss_kib(p) for p in pids]
        if values and all(v is not None for v in values):
            closed = (bag / 'metadata.yaml').is_file()
            (after if closed else samples).append((time.monotonic() - wall0, sim_t[0], sum(values)))
        time.sleep(args.sample)
    if proc.poll() is None:
        proc.kill()
    out = proc.stdout.read()
    code = proc.wait()
    reader.join(timeout=5)
    if stranger is not None:
        stranger.__exit__(None, None, None)
        lock.release()

    problems: list[str] = []
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    print()
    print('\n'.join(table(samples, args.rows)) if samples else 'no RSS samples')
    if after:
        print(f'after the bag was closed (robot-2r-sim reading it back for its summary): '
              f'{len(after)} samples, peak {max(s[2] for s in after) / 1024:.1f} MiB')
    print()
    if code != 0:
        problems.append(f'robot-2r-sim exited {code}: {err_lines[-1] if err_lines else ""}')

    # flat memory
    usable = samples[int(len(samples) * args.warmup):]
    if len(usable) >= 8:
        quarter = len(usable) // 4
        first = sum(s[2] for s in usable[:quarter]) / quarter
        last = sum(s[2] for s in usable[-quarter:]) / quarter
        growth = last / first - 1.0
        peak = max(s[2] for s in samples)
        span_min = (usable[-1][0] - usable[0][0]) / 60.0
        slope = (usable[-1][2] - usable[0][2]) / 1024 / span_min if span_min > 0 else 0.0
        print(f'RSS after warm-up: first quarter {first / 1024:.1f} MiB, last quarter {last / 1024:.1f} MiB '
              f'({growth * 100:+.1f} %), peak {peak / 1024:.1f} MiB, end-to-end {slope:+.2f} MiB per wall minute')
        if growth > args.tolerance:
            problems.append(f'memory grew {growth * 100:.1f} % (> {args.tolerance * 100:g} %)')
    else:
        problems.append(f'only {len(usable)} RSS samples after warm-up: run longer or sample faster')

    # the run and the bag
    steps = summary.get('steps')
    dt = 0.001
    expected = round(args.duration / dt)
    print(f'run: exit {code}, {steps} steps in {summary.get("wall_time", float("nan")):.1f} s wall '
          f'(real-time factor {summary.get("real_time_factor", float("nan")):.2f}), bag {bag}')
    if steps != expected:
        problems.append(f'{steps} steps, expected {expected}')
    if (bag / 'metadata.yaml').is_file():
        t0 = time.monotonic()
        meta, real = count_mcap(bag)
        step_topics = [t for t in meta if t not in topics.LATCHED_TOPICS + topics.EVENT_TOPICS]
        size = sum(p.stat().st_size for p in bag.iterdir()) / 2**20
        print(f'bag: {sum(real.values())} messages, {size:.0f} MiB, read back in {time.monotonic() - t0:.1f} s')
        for topic in sorted(meta):
            print(f'  {topic:38s} metadata {meta[topic]:8d}   in the mcap {real.get(topic, 0):8d}')
        if {t: n for t, n in meta.items() if n} != real:
            problems.append('metadata.yaml counts differ from the messages in the mcap')
        short = [t for t in step_topics if meta[t] != expected]  # none of a stranger's is in the bag
        if short:
            problems.append(f'topics without {expected} messages: {short}')
        if args.stranger:
            problems += stranger_report(bag, summary, stranger, args.duration)
    else:
        problems.append(f'{bag}: no metadata.yaml')
    if not args.keep:
        shutil.rmtree(work if not args.out else bag, ignore_errors=True)
    if problems:
        for p in problems:
            print(f'soak: FAIL: {p}')
        return 1
    print('soak: PASS: flat memory, every step recorded')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
