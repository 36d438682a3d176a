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
   step: the ceiling of a Python implementation (best of three at the start, and once more
   just before each in-process run with the bag, for ratios of two figures of the same
   spell of the VM);
4. the model functions per call (timeit), and the analysis (load + metrics) time and peak
   memory of a 60 s contact bag (the bag of benchmarks/bench_analysis.py);
5. the memory over the full-graph run: RSS of this process (in-process run) and of the
   bag_recorder process (processes run), sampled every 0.5 s;

6. local delivery (robot_2r/nodes/local.py): the floor through the bus, and the design
   candidates (how the executor is woken, bytes or message objects);

then the ratios full-graph / floor and full-graph / monolithic (also per repeat against the
monolithic loop timed just before it, the median of those), and the issues' targets.

One measurement a file, this one runs them all (``make bench``) and writes the JSON:
bench_floor.py (1), bench_full_graph.py (2, 2b, 2c, 5), bench_model.py (3, 4: model
functions), bench_analysis.py (4: the bag's analysis), bench_local.py (6), bench_hosts.py
(two hosts); sampling.py holds the CPU and memory samplers and the machine's description,
report.py the printout and the targets.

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
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HERE = Path(__file__).resolve().parent
for _p in (str(ROOT), str(HERE)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from bench_analysis import run_analysis  # noqa: E402
from bench_floor import run_floor  # noqa: E402
from bench_full_graph import SCENARIO, recording_cost, run_graph_variants  # noqa: E402
from bench_local import run_local  # noqa: E402
from bench_model import run_model_functions, run_monolithic  # noqa: E402
from report import _ratio, report, targets  # noqa: E402
from sampling import OtherLoad, machine  # noqa: E402

__all__ = ['SCENARIO', 'main']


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
    stage('local delivery: the floor through the bus, wake-ups, payloads')
    res['local'] = run_local(n)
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
        # the monolithic loop again just before each in-process run with the bag: the two
        # figures of each ratio from the same spell of the VM (docs/performance.md, Noise)
        res['graph'] = run_graph_variants(
            variants, duration=args.duration, repeat=args.repeat, workdir=Path(tmp), stage=stage,
            paired={'in_process': lambda: run_monolithic(args.duration, repeats=1)['mean_us_best']})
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
        'full graph in-process, CPU per step / monolithic (mean)': _ratio(gi.get('cpu_per_step_us_in_process'), mono),
        'full graph / monolithic timed just before, in-process (median/mean, median of repeats)':
            _paired_ratio(gi, 'median_us'),
        'full graph / monolithic timed just before, in-process (mean/mean, median of repeats)':
            _paired_ratio(gi, 'mean_us'),
        'floor through the local bus / floor, in-process (median)': _ratio(
            res['local']['floor_local'].get('median_us'), fi.get('median_us')),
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


def _paired_ratio(graph: dict, figure: str) -> float | None:
    """The median over a variant's repeats of its ``figure`` over the monolithic loop's mean
    timed just before that repeat."""
    reps = graph.get('repeats', {})
    pairs = [a / b for a, b in zip(reps.get(figure, []), reps.get('paired_us', [])) if a and b]
    return statistics.median(pairs) if pairs else None


if __name__ == '__main__':
    sys.exit(main())
