"""The printout of benchmarks/bench_graph.py: the per-step table, CPU per step, ratios,
memory, model functions, analysis, two hosts, and the targets."""
from __future__ import annotations

SCENARIO = 'contact_wall'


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
    for key, label in (('in_process', 'CPU per step, in-process (all nodes)'),
                       ('in_process_no_bag', '  same, no bag'), ('in_process_display', '  same, --display')):
        r = res['graph'].get(key) or {}
        if r.get('cpu_per_step_us_in_process') is not None:
            rows.append((label, None, None, r['cpu_per_step_us_in_process'], None,
                         'process CPU time (every thread) / steps: what load on the machine does not inflate'))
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
    report_local(res)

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

    print('\ntargets (issue 6); the last two: issue 18')
    for label, (value, ok) in res['targets'].items():
        print(f"  {label:56s} {value:>16s}  {'ok' if ok else ('MISS' if ok is False else 'n/a')}")
    print(f"\ntotal benchmark time {res['total_s']:.0f} s")


def report_local(res: dict) -> None:
    """Local delivery: the floor through the bus and the design candidates (bench_local.py)."""
    loc = res.get('local')
    if not loc:
        return
    fl, w, p = loc['floor_local'], loc['wakeups'], loc['payloads']
    print('\nlocal delivery (robot_2r/nodes/local.py)')
    print(f"  floor through the bus, 1 process: median {_f(fl.get('median_us'))} us, p99 {_f(fl.get('p99_us'))} us, "
          f"mean {_f(fl.get('mean_us'))} us (n={fl.get('n')}, {fl.get('drains')} drains, "
          f"{fl.get('written_to_dds')} DDS writes)")
    print(f"  waking the executor, per message: a task {_f(w['task_per_message_us'])} us, a timer reset "
          f"{_f(w['timer_per_message_us'])} us, one queue drained in a loop {_f(w['one_queue_us'])} us "
          f"({w['one_queue_drains']} drains); guard condition: {w['guard_condition']}")
    print(f"  a JointState, publisher to subscriber: bytes (wire) {_f(p['bytes_us'])} us, message object "
          f"{_f(p['object_us'])} us (+ {_f(p['serialize_object_us'])} us to serialise it for the recorder)")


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
    r = res['ratios'].get('full graph / monolithic, in-process (median/mean)')
    t['full graph in-process / monolithic <= 4 (median/mean)'] = (_f(r, '{:.2f}'), None if r is None else r <= 4)
    r = res['ratios'].get('full graph / floor, in-process (median)')
    t['full graph in-process / floor <= 2 (median)'] = (_f(r, '{:.2f}'), None if r is None else r <= 2)
    return t


