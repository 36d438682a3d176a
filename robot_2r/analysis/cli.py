"""robot-2r-analyze: metrics and pictures of recorded runs, with no ROS running.

    robot-2r-analyze bags/free bags/wall                  # the table only
    robot-2r-analyze bags/free bags/wall --out report     # + metrics.json and PNGs
    robot-2r-analyze bags/wall --out report --gif         # + an animated GIF per bag
    robot-2r-analyze bags/wall --export csv --export mat  # + wall_timeseries.csv, .mat here
    robot-2r-analyze bags/wall --export wall.parquet      # + the table, to the file named

For each bag: the end-effector path recomputed from the recorded joint states, the tracking
error (whole run and after the transient), the time to converge, contact force and
penetration, peak joint torques and the power balance of eq. 3.10 (definitions in
robot_2r.analysis.metrics). Fig. 3.3c pairs bags automatically: a bag without contact
topics is a free run, a bag with them a contact run; each contact run is drawn with the
free run that suits it best (same target, gains and arm; then the same plant settings,
folder and duration).

Files written to --out: metrics.json; per bag <name>_tracking_error.png,
<name>_torques.png, <name>_contact.png (contact runs), <name>_arm.gif (--gif); and
fig3_3c.png (one pair) or fig3_3c_<contact name>.png (several).

--export FORMAT (csv, parquet, mat; repeatable) writes each bag's time series, one row
per step (robot_2r.analysis.export, columns with their units in the name), as
<name>_timeseries.<ext> in --out DIR, or in the current folder without --out (then no
report files); --export FILE (a name ending .csv, .parquet or .mat, one bag only) writes
it to that file. An existing file is replaced. Columns, rows and NaN: docs/design.md
section 8.

Exit codes: 0 done; 2 bad arguments (an unknown export format, a folder that cannot be
written) or a path that is not a readable robot_2r bag (one line on stderr, nothing
written); 2 also when a write fails (one line; the files written before it are kept).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robot_2r.analysis import export, metrics
from robot_2r.analysis.bag import Run, load_run
from robot_2r.arguments import plain_help, writable_file, writable_folder
from robot_2r.errors import Robot2RError

PROG = 'robot-2r-analyze'


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line (a Robot2RError), worded for this command."""

    def error(self, message: str):
        if message.startswith('argument --export') and 'expected one argument' in message:
            message = (f'--export: give a format ({", ".join(export.FORMATS)}) or a file name '
                       f'ending {", ".join(export.FORMATS.values())}')
        elif message.startswith('argument '):
            message = message.removeprefix('argument ')
        raise Robot2RError(f'{message} (robot-2r-analyze --help)')


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description=plain_help(__doc__.split('\n\n')[0]),
                                     epilog='Definitions: see robot_2r/analysis/metrics.py.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 bag folder (or its .mcap)')
    parser.add_argument('--out', metavar='DIR', help='write metrics.json and the figures here')
    parser.add_argument('--gif', action='store_true', help='also write an animated GIF per bag (needs --out)')
    parser.add_argument('--gif-seconds', type=float, default=10.0, metavar='S',
                        help='simulated seconds the GIF covers from the start (default 10; 0: all)')
    parser.add_argument('--settle', type=float, default=metrics.SETTLE, metavar='S',
                        help=f'transient window in s (default {metrics.SETTLE:g})')
    parser.add_argument('--threshold', type=float, default=metrics.THRESHOLD, metavar='M',
                        help=f'tracking-error band in m (default {metrics.THRESHOLD:g})')
    parser.add_argument('--converge-tol', type=float, default=metrics.CONVERGE_TOL, metavar='M',
                        help=f'distance to the periodic steady state in m (default {metrics.CONVERGE_TOL:g})')
    parser.add_argument('--export', action='append', default=[], metavar='FORMAT|FILE',
                        help='also write each bag\'s per-step time series: csv, parquet or mat as '
                             '<name>_timeseries.<ext> in --out DIR (default: the current folder), '
                             'or to FILE (.csv, .parquet, .mat; one bag); repeatable')
    parser.add_argument('--json', action='store_true', help='print metrics as JSON instead of the table')
    return parser


# -- the table ------------------------------------------------------------------------------

def _mm(x: float | None) -> str:
    return '-' if x is None else f'{x * 1e3:.3f} mm'


def _s(x: float | None, never: str = 'never') -> str:
    return never if x is None else f'{x:.3f} s'


def _num(x: float | None, unit: str, fmt: str = '.2f') -> str:
    return '-' if x is None else f'{x:{fmt}} {unit}'


def _pair(values: list[float | None] | None, unit: str) -> str:
    if values is None or any(v is None for v in values):
        return '-'
    return ' / '.join(f'{v:.2f}' for v in values) + f' {unit}'


def _converged(tr: dict[str, Any], duration: float) -> str:
    period = tr.get('period_s')
    if tr['time_to_converge_s'] is None and period is not None:
        if duration < period:
            return f'- (run shorter than T = {period:.3g} s)'
        return f'not by {duration - period:.3f} s'   # only t <= end - T can be checked
    return _s(tr['time_to_converge_s'])


def _rows(m: dict[str, Any]) -> list[tuple[str, str]]:
    tr, ct, tq, pb, cons = m['tracking'], m['contact'], m['torques'], m['power_balance'], m['consistency']
    settle = f'{tr["settle_s"]:g} s'
    obj = m['object']
    kind = m['kind'] if obj is None else \
        'contact (your node; object unknown)' if obj.get('replaced') else f'contact ({obj["shape"]})'
    rows = [
        ('kind', kind),
        ('steps, duration', f'{m["steps"]}, {m["duration_s"]:.3f} s'),
        ('configuration', 'from the bag' if m['config_source'] == 'bag' else 'defaults (none in bag)'),
        ('tracking error RMS', _mm(tr['rms_m'])),
        ('tracking error max', _mm(tr['max_m'])),
        (f'RMS after {settle}', _mm(tr['rms_after_settle_m'])),
        (f'max after {settle}', _mm(tr['max_after_settle_m'])),
        (f'converged (periodic, {tr["converge_tolerance_m"] * 1e3:g} mm)', _converged(tr, m['duration_s'])),
        (f'error <= {tr["threshold_m"] * 1e3:g} mm from', _s(tr['time_within_threshold_s'])),
    ]
    if ct is not None:
        rows += [
            ('contact force peak', _num(ct['peak_force_N'], 'N')),
            (f'contact force peak after {settle}', _num(ct['peak_force_after_settle_N'], 'N')),
            ('contact force mean (in contact)', _num(ct['mean_force_in_contact_N'], 'N')),
            ('max penetration' + (' (from q)' if 'contact_state' in m.get('recomputed', ()) else ''),
             _mm(ct['max_penetration_m'])),
            ('time in contact', f'{ct["time_in_contact_s"]:.3f} s in {ct["episodes"]} episodes'),
            ('first contact', _s(ct['first_contact_s'])),
        ]
    else:
        rows += [(name, '-') for name in ('contact force peak', f'contact force peak after {settle}',
                                          'contact force mean (in contact)',
                                          'max penetration', 'time in contact', 'first contact')]
    rows += [
        ('peak |tau| command j1 / j2', _pair(tq['peak_command_Nm'], 'N m')),
        (f'peak |tau| command after {settle}', _pair(tq['peak_command_after_settle_Nm'], 'N m')),
        ('peak |tau_g| j1 / j2', _pair(tq['peak_gravity_Nm'], 'N m')),
        ('peak |tau_f| j1 / j2', _pair(tq['peak_friction_Nm'], 'N m')),
        ('peak |tau_i| j1 / j2', _pair(tq['peak_impedance_Nm'], 'N m')),
    ]
    if pb is not None:
        rel = pb['relative_difference']
        rows.append(('power balance |tau_i.qd - F.v|',
                     f'{pb["max_abs_difference_W"]:.2e} W' + ('' if rel is None else f' (rel {rel:.1e})')))
    else:
        rows.append(('power balance |tau_i.qd - F.v|', '- (no controller diagnostics)'))
    worst = [v for v in cons.values() if v is not None]
    rows.append(('consistency (largest diff)', f'{max(worst):.1e}' if worst else '-'))
    topics = m['topics']
    decoded = [t for t in topics.values() if t['decoded']]
    fast = sum(t['decoded'] == 'vectorised' for t in decoded)
    missing = sum(t['missing'] for t in decoded)
    dropped = sum(t['off_grid'] + t['duplicates'] for t in decoded)
    rows.append(('topics (vectorised / decoded)', f'{len(topics)} ({fast} / {len(decoded)})'))
    rows.append(('missing / dropped messages', f'{missing} / {dropped}'))
    return rows


def format_table(results: Sequence[dict[str, Any]], names: Sequence[str]) -> str:
    """The metrics of several runs side by side, one column per bag."""
    columns = [_rows(m) for m in results]
    labels = [label for label, _ in columns[0]]
    widths = [max(len('metric'), *(len(x) for x in labels))]
    for name, col in zip(names, columns):
        widths.append(max(len(name), *(len(v) for _, v in col)))
    lines = ['  '.join(h.ljust(w) for h, w in zip(['metric', *names], widths))]
    lines.append('  '.join('-' * w for w in widths))
    for i, label in enumerate(labels):
        cells = [label] + [col[i][1] if i < len(col) else '' for col in columns]
        lines.append('  '.join(c.ljust(w) for c, w in zip(cells, widths)).rstrip())
    return '\n'.join(lines)


# -- pairing and files ------------------------------------------------------------------------

def _unique_names(bases: Sequence[str]) -> list[str]:
    """The bags' names (their folder names), made unique with _2, _3, ..."""
    names: list[str] = []
    for base in bases:
        base = base or 'bag'
        name, i = base, 2
        while name in names:
            name, i = f'{base}_{i}', i + 1
        names.append(name)
    return names


def _same_motion(a: Run, b: Run) -> bool:
    keys = ('trajectory_generator', 'impedance_controller', '/**')
    return all(a.config.get(k) == b.config.get(k) for k in keys)


def _match_score(free: Run, contact: Run) -> tuple:
    """How well a free run suits a contact run in Fig. 3.3c (larger is better): the same
    target, gains and arm first, then the same plant settings, folder and duration."""
    plant_f = {k: v for k, v in free.config.get('plant', {}).items() if k != 'use_contact'}
    plant_c = {k: v for k, v in contact.config.get('plant', {}).items() if k != 'use_contact'}
    return (_same_motion(free, contact), plant_f == plant_c,
            free.path.resolve().parent == contact.path.resolve().parent,
            -abs(free.duration - contact.duration))


def pair_runs(runs: Sequence[Run]) -> list[tuple[Run | None, Run | None]]:
    """(free, contact) pairs for Fig. 3.3c: each contact run with the free run that suits it
    best (same target, gains and arm; then plant settings, folder, duration); with no
    contact run, the first free run alone."""
    free = [r for r in runs if not r.has_contact]
    contact = [r for r in runs if r.has_contact]
    if not contact:
        return [(free[0], None)] if free else []
    return [(max(free, key=lambda f: _match_score(f, c)) if free else None, c) for c in contact]


def _check_args(args: argparse.Namespace) -> list[tuple[int, str, Path]]:
    """Reject bad arguments before anything is read; return the exports to write."""
    if args.gif and not args.out:
        raise Robot2RError('--gif: needs --out DIR to write the GIF to')
    for name in ('settle', 'threshold', 'converge_tol', 'gif_seconds'):
        value = getattr(args, name)
        if not math.isfinite(value) or value < 0:
            raise Robot2RError(f'--{name.replace("_", "-")}: must be a non-negative number, got {value!r}')
    if args.out:
        writable_folder('--out', args.out)   # tried, and left as it was: nothing written yet
    return _export_plan(args)


def _export_plan(args: argparse.Namespace) -> list[tuple[int, str, Path]]:
    """(bag index, format, file) of each --export, its folder checked writable."""
    plan: list[tuple[int, str, Path]] = []
    names = _unique_names([Path(b).name for b in args.bags])
    folder = Path(args.out or '.')
    for value in args.export:
        fmt = value.lower()
        if fmt in export.FORMATS:
            writable_folder('--out' if args.out else '--export', folder)
            plan += [(i, fmt, folder / f'{name}_timeseries{export.FORMATS[fmt]}')
                     for i, name in enumerate(names)]
            continue
        if Path(value).suffix.lower() not in export.FORMATS.values():
            raise Robot2RError(f'--export: unknown format {value!r}: expected '
                               f'{", ".join(export.FORMATS)} or a file name ending '
                               f'{", ".join(export.FORMATS.values())}')
        if len(args.bags) > 1:
            raise Robot2RError(f'--export {value}: a file name takes one bag, got {len(args.bags)}; '
                               f'give a format ({", ".join(export.FORMATS)}) to export several')
        path = writable_file('--export', value)
        plan.append((0, export.format_of(path), path))
    return list(dict.fromkeys(plan))


def _write_exports(runs: Sequence[Run], exports: list[tuple[int, str, Path]]) -> list[Path]:
    """Write each planned export (bag index, format, file); the files written."""
    written, tables = [], {}
    for i, fmt, path in exports:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise Robot2RError(f'{path.parent}: cannot create the folder: {err.strerror or err}') from err
        if i not in tables:
            tables[i] = export.time_series(runs[i])
        written.append(export.write(tables[i], path, fmt))
    return written


def run(args: argparse.Namespace) -> int:
    exports = _check_args(args)
    runs = [load_run(path) for path in args.bags]
    names = _unique_names([r.name for r in runs])
    results = [metrics.compute(r, settle=args.settle, threshold=args.threshold,
                               converge_tol=args.converge_tol) for r in runs]
    exported = _write_exports(runs, exports)
    pairs = pair_runs(runs)
    written: list[Path] = []
    pair_info = []
    if args.out:
        from robot_2r.analysis import figures
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for r, name, m in zip(runs, names, results):
            files = {'tracking_error': figures.tracking_error(r, out / f'{name}_tracking_error.png',
                                                              settle=args.settle,
                                                              threshold=args.threshold),
                     'torques': figures.torques(r, out / f'{name}_torques.png')}
            if r.has_contact:
                files['contact'] = figures.contact(r, out / f'{name}_contact.png')
            if args.gif:
                files['animation'] = figures.animate(r, out / f'{name}_arm.gif',
                                                     seconds=args.gif_seconds or None)
            m['figures'] = {k: str(v) for k, v in files.items()}
            written += files.values()
        for free, contact in pairs:
            other = contact if contact is not None else free
            label = names[runs.index(other)]
            fname = 'fig3_3c.png' if len(pairs) == 1 else f'fig3_3c_{label}.png'
            path = figures.trajectories(free, contact, out / fname)
            written.append(path)
            pair_info.append({'free': None if free is None else str(free.path),
                              'contact': None if contact is None else str(contact.path),
                              'figure': str(path)})
        report = {'settings': {'settle_s': args.settle, 'threshold_m': args.threshold,
                               'converge_tolerance_m': args.converge_tol},
                  'runs': results, 'fig3_3c': pair_info}
        (out / 'metrics.json').write_text(json.dumps(metrics.json_safe(report), indent=2) + '\n')
        written.append(out / 'metrics.json')
    if args.json:
        print(json.dumps(metrics.json_safe(results), indent=2))
    else:
        print(format_table(results, names))
        if written:
            print(f'\nwrote {len(written)} files to {args.out}: '
                  + ', '.join(p.name for p in written))
        if exported:
            print(('' if written else '\n') + 'exported the time series: '
                  + ', '.join(str(p) for p in exported))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Console script entry point; returns the exit code (see the module docstring)."""
    parser = _parser()
    try:
        try:
            args = parser.parse_args(None if argv is None else list(argv))
        except SystemExit as exc:   # --help
            return int(exc.code or 0)
        return run(args)
    except Robot2RError as err:
        message = ' '.join(str(err).split()) or type(err).__name__   # one line, always
        print(f'{PROG}: error: {message}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
