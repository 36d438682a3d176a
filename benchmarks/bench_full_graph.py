"""The full graph (every node, scenario contact_wall, recording on) at 1 kHz for --duration
simulated seconds, in-process and in processes, and its variants (no bag, --no-diagnostics,
--display): per-step wall time (median, p99) and the real-time factor; in processes also the
CPU time per simulated step of each node process (:class:`~sampling.CpuSampler`); the cost
of recording per step and per message (with - without the bag).

How a step is timed: the plant runs as a subclass (:func:`timed_plant_class`; the plant
module is not touched) that takes ``time.perf_counter_ns()`` at each ``publish_state`` (the
start of step k) and at ``finish`` (the end of the last step); a step is the difference of
consecutive stamps, one full lockstep cycle of the graph. In-process
``robot_2r.simulate(node_classes=...)`` runs it; in processes ``robot_2r.simulate(executables=...)``
starts the plant as ``bench_full_graph.py --_timed-plant OUT`` (the same node through the
same ``robot_2r.nodes.base.run``), which writes its stamps to OUT. No extra subscriber is
added to the graph. Run by benchmarks/bench_graph.py."""
from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from sampling import CpuSampler, RssSampler, step_stats

SCENARIO = 'contact_wall'


# --- the timed plant (also run as a process by --_timed-plant) -----------------------------
def timed_plant_class(sink: list, out_path: str | None = None, cpu: list | None = None):
    """Plant that appends perf_counter_ns() to ``sink`` at the start of each step and at the
    end of the last; with ``out_path`` it also saves them there (int64 .npy) before the
    summary file appears; with ``cpu``, it appends this process's CPU time (s, every
    thread: ``time.process_time()``) there at the first step and at the end of the last."""
    from robot_2r.nodes.plant import Plant

    clock = time.perf_counter_ns

    class TimedPlant(Plant):
        def publish_state(self, *args, **kwargs) -> None:
            if cpu is not None and not sink:
                cpu.append(time.process_time())
            sink.append(clock())
            super().publish_state(*args, **kwargs)

        def finish(self) -> None:
            if not self.finished:
                sink.append(clock())
                if cpu is not None:
                    cpu.append(time.process_time())
                if out_path:
                    import numpy as np
                    np.save(out_path, np.array(sink, dtype=np.int64))
            super().finish()

    return TimedPlant


def _timed_plant_main(argv: list[str]) -> int:
    out_path, rest = argv[0], argv[1:]
    from robot_2r.nodes.base import run
    return run(timed_plant_class([], out_path), [sys.argv[0]] + rest)


# --- full graph ------------------------------------------------------------------------------
def _graph_variant(processes: bool, sink: list[int], workdir: Path, cpu: list) -> tuple[dict, Path | None]:
    """The arguments of robot_2r.simulate that swap the plant for the TimedPlant: its class
    in-process, its command (``--_timed-plant OUT``) in processes, whose stamps are read
    back from OUT into ``sink`` after the run."""
    if not processes:
        return {'node_classes': {'plant': timed_plant_class(sink, cpu=cpu)}}, None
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


def run_graph_variants(variants, *, duration: float, repeat: int, workdir: Path, stage,
                       paired=None) -> dict:
    """Each (key, label, run_graph options) ``repeat`` times, the variants interleaved so that
    a slow spell of this noisy VM hits them alike; per variant, the run of median real-time
    factor, with every run's real-time factor and median step under 'repeats'. ``paired``:
    {key: callable}, timed just before each run of that variant (the monolithic loop: a
    ratio of two figures from the same spell), its figure under 'repeats' 'paired_us'."""
    runs: dict[str, list[dict]] = {key: [] for key, _, _ in variants}
    paired = paired or {}
    for i in range(max(repeat, 1)):
        for key, label, options in variants:
            stage(f'{label} ({i + 1}/{max(repeat, 1)})')
            folder = workdir / f'{key}-{i}'
            folder.mkdir()
            before = paired[key]() if key in paired else None
            runs[key].append(run_graph(duration, workdir=folder, **options))
            runs[key][-1]['paired_us'] = before
    out = {}
    for key, results in runs.items():
        ranked = sorted((r for r in results if not r.get('failure')),
                        key=lambda r: r.get('real_time_factor') or 0.0) or results
        chosen = dict(ranked[len(ranked) // 2])
        chosen['repeats'] = {'real_time_factor': [r.get('real_time_factor') for r in results],
                             'median_us': [r.get('median_us') for r in results],
                             'mean_us': [r.get('mean_us') for r in results],
                             'paired_us': [r.get('paired_us') for r in results],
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
    cpu_marks: list[float] = []  # in-process: the process's CPU time at the first and the last step
    variant, stamps_file = _graph_variant(processes, sink, workdir, cpu_marks)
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
    out = step_stats(sink)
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
    if len(cpu_marks) == 2 and len(sink) > 1:  # every node and the executor, all threads
        out['cpu_per_step_us_in_process'] = (cpu_marks[1] - cpu_marks[0]) / (len(sink) - 1) * 1e6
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




def _ratio(a, b):
    return a / b if (a is not None and b) else None


if __name__ == '__main__':
    if len(sys.argv) > 1 and sys.argv[1] == '--_timed-plant':
        sys.exit(_timed_plant_main(sys.argv[2:]))
    sys.exit('bench_full_graph.py: run by benchmarks/bench_graph.py (make bench)')
