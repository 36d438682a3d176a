"""Pictures of a sweep (matplotlib, Agg): each metric of interest against the swept
parameters, and the trade-off of tracking error against peak contact force.

Written to ``DIR/plots/``: ``<metric>.png`` for each metric of :data:`METRICS` the rows hold
(a line against the one swept parameter; a heatmap over a grid of exactly two; otherwise
one scatter panel per parameter), and ``tradeoff.png`` (RMS tracking error against the
peak contact force, both after the transient, or over the whole run for runs shorter
than the transient, one dot a point, for contact runs). Failed points are left out (a
heatmap shows them as blank cells).

Axis labels name the parameter, what of its value is drawn and its unit (from the
schema's description): a parameter whose values are lists is drawn against the element
that varies when only one does, or several always equal (``impedance_controller.stiffness:
diagonal K11 = K22 (N/m)`` for a diagonal gain, ``contact_emulator.point: x (m)``), else
against the values written out (``diag(600, 300)``, ``(0.5, 0)``) in sweep order.

The trade-off's dots show two more swept parameters: the colour is the number parameter
whose values rank most like the peak forces (Spearman's |rho|: the object's stiffness in a
contact study, which sets the force), the marker the parameter of at most 7 values,
among the rest, whose groups differ most in tracking error (the share of its variance
between the groups); the legend and colour bar name them.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robot_2r.sweep.spec import SweepSpec

__all__ = ['METRICS', 'axis', 'encodings', 'tradeoff_figure', 'value_text', 'warm_up', 'write_plots']

# (column, label, scale to the unit, unit)
METRICS = (
    ('tracking.rms_after_settle_m', 'RMS tracking error after the transient', 1e3, 'mm'),
    ('tracking.rms_m', 'RMS tracking error, whole run', 1e3, 'mm'),
    ('tracking.max_m', 'max tracking error', 1e3, 'mm'),
    ('contact.peak_force_after_settle_N', 'peak contact force after the transient', 1.0, 'N'),
    ('contact.peak_force_N', 'peak contact force, whole run', 1.0, 'N'),
    ('contact.max_penetration_m', 'max penetration', 1e3, 'mm'),
    ('torques.peak_command_after_settle_Nm', 'peak |tau| command after the transient (max of the joints)',
     1.0, 'N m'),
    ('torques.peak_command_Nm', 'peak |tau| command, whole run (max of the joints)', 1.0, 'N m'),
    ('power_balance.relative_difference', 'power balance, relative difference', 1.0, ''),
)
MARKERS = ('o', 's', '^', 'D', 'v', 'P', 'X')
MATRIX = ('11', '12', '21', '22')   # a 2x2 row-major parameter's elements
SYMBOLS = {'stiffness': 'K', 'damping': 'D', 'friction': 'b', 'friction_estimate': 'b_hat'}


def _metric(row: dict[str, Any], column: str, scale: float) -> float:
    value = row.get(column)
    if isinstance(value, (list, tuple)):
        value = max((v for v in value if v is not None), default=None)
    return float('nan') if value is None else float(value) * scale


def _schema(key: str):
    """The parameter's ParamSpec, or None for a key the schema does not know."""
    from robot_2r import config as cfg
    node, _, name = key.partition('.')
    return next((p for p in cfg.SCHEMA.get(node, ()) if p.name == name), None)


def _unit(key: str) -> str:
    """The unit a parameter's description starts with ('N/m, stiffness K ...'), or ''."""
    param = _schema(key)
    head = param.description.split(', ', 1)[0] if param is not None and ', ' in param.description else ''
    return head if len(head) <= 10 and all(len(word) <= 5 for word in head.split()) else ''


def _elements(key: str, length: int) -> list[str]:
    """Names of a list parameter's elements: K11 ... K22 of a 2x2 row-major matrix, joint
    1 / 2 of a per-joint pair, x / y of a point or size; else [0], [1], ..."""
    param = _schema(key)
    name = key.partition('.')[2]
    text = param.description if param is not None else ''
    if length == 4 and '2x2 row-major' in text:
        return [SYMBOLS.get(name, name) + ij for ij in MATRIX]
    if length == 2 and (_unit(key).startswith(('rad', 'N m')) or 'joint' in text):
        return ['joint 1', 'joint 2']
    if length == 2:
        return ['x', 'y']
    return [f'[{i}]' for i in range(length)]


def _number(v: Any) -> str:
    return f'{float(v):g}'


def value_text(key: str, value: Any) -> str:
    """A parameter's value as a tick label: a number, ``diag(600, 300)`` for a diagonal 2x2
    matrix, ``[600 10; 10 300]`` for another, ``(0.5, 0)`` for a pair."""
    if isinstance(value, (list, tuple)) and all(isinstance(v, (int, float)) for v in value):
        names = _elements(key, len(value))
        if len(value) == 4 and names[0].endswith('11'):
            if value[1] == value[2] == 0:
                return f'diag({_number(value[0])}, {_number(value[3])})'
            return f'[{_number(value[0])} {_number(value[1])}; {_number(value[2])} {_number(value[3])}]'
        return '(' + ', '.join(_number(v) for v in value) + ')'
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _number(value)
    return str(value)


def axis(key: str, values: Sequence[Any]) -> tuple[str, list[float] | None, list[str]]:
    """(axis label, numeric positions or None for categories, tick labels) of a parameter.

    >>> axis('impedance_controller.stiffness', [[300.0, 0.0, 0.0, 300.0], [900.0, 0.0, 0.0, 900.0]])
    ('impedance_controller.stiffness: diagonal K11 = K22 (N/m)', [300.0, 900.0], ['300', '900'])
    >>> axis('contact_emulator.point', [[-0.2, 0.0], [0.5, 0.0]])[0]
    'contact_emulator.point: x (m)'
    >>> axis('impedance_controller.stiffness', [[600.0, 0.0, 0.0, 300.0], [900.0, 0.0, 0.0, 900.0]])[1:]
    (None, ['diag(600, 300)', 'diag(900, 900)'])
    """
    unit = _unit(key)
    suffix = f' ({unit})' if unit else ''
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return key + suffix, [float(v) for v in values], [f'{v:g}' for v in values]
    if all(isinstance(v, list) for v in values) and len({len(v) for v in values}) == 1:
        varying = [i for i in range(len(values[0])) if len({v[i] for v in values}) > 1]
        if varying and all(v[i] == v[varying[0]] for v in values for i in varying):
            i = varying[0]   # one element varies, or several always equal (a diagonal gain)
            names = _elements(key, len(values[0]))
            what = ' = '.join(names[j] for j in varying)
            if len(names) == 4 and varying == [0, 3] and names[0].endswith('11'):
                what = f'diagonal {what}'
            return f'{key}: {what}{suffix}', [float(v[i]) for v in values], [f'{v[i]:g}' for v in values]
    return key + suffix, None, [value_text(key, v) for v in values]


def _distinct(values: Sequence[Any]) -> list[Any]:
    out: list[Any] = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def warm_up() -> None:
    """Draw one small figure of the kind :func:`write_plots` draws and throw it away:
    matplotlib's first figure of a process pays for loading its fonts, glyphs and tick
    machinery (about 0.1 s here, after pyplot's own 0.36 s import), which a sweep then pays
    while its points run (the engine's import thread) rather than on the way to its exit."""
    import io

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(2.0, 1.5))
    ax.plot([0.0, 1.0], [0.0, 1.0], 'o-')
    ax.set_xlabel('x (unit)')
    ax.set_ylabel('y')
    ax.set_title('warm-up')
    ax.grid(True, alpha=0.3)
    fig.suptitle('warm-up')
    fig.tight_layout()
    fig.savefig(io.BytesIO(), format='png', dpi=50)
    plt.close(fig)


def write_plots(folder: Path, spec: SweepSpec, rows: Sequence[dict[str, Any]]) -> list[Path]:
    """Every picture of the sweep's rows into ``folder``; returns the files written."""
    import matplotlib
    matplotlib.use('Agg')
    folder.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if r.get('status') == 'ok']
    written = []
    for column, label, scale, unit in METRICS:
        if not any(r.get(column) is not None for r in ok):
            continue
        title = f'{label}' + (f' ({unit})' if unit else '')
        path = folder / f'{column}.png'
        if len(spec.parameters) == 2 and spec.grid_keys == spec.parameters:
            _heatmap(path, spec, rows, column, scale, title)
        else:
            _panels(path, spec, ok, column, scale, title)
        written.append(path)
    if any(r.get('contact.peak_force_N') is not None for r in ok):
        written.append(_tradeoff(folder / 'tradeoff.png', spec, ok))
    return written


def _panels(path: Path, spec: SweepSpec, rows, column: str, scale: float, title: str) -> None:
    """One panel a parameter: a line for a single swept parameter, dots otherwise."""
    import matplotlib.pyplot as plt
    n = len(spec.parameters)
    fig, axes = plt.subplots(1, n, figsize=(5.0 * n, 3.8), squeeze=False)
    for ax, key in zip(axes[0], spec.parameters):
        values = [r[key] for r in rows]
        ys = [_metric(r, column, scale) for r in rows]
        label, xs, ticks = axis(key, values)
        if xs is None:
            order = _distinct(ticks)
            xs = [float(order.index(t)) for t in ticks]
            ax.set_xticks(range(len(order)), order, rotation=20, fontsize=7)
        if n == 1:
            pairs = sorted(zip(xs, ys))
            ax.plot([p[0] for p in pairs], [p[1] for p in pairs], 'o-')
        else:
            ax.plot(xs, ys, 'o', alpha=0.7)
        ax.set_xlabel(label)
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel(title)
    fig.suptitle(f'{title}: {Path(spec.scenario).stem}, {spec.duration:g} s, {len(rows)} points')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _heatmap(path: Path, spec: SweepSpec, rows, column: str, scale: float, title: str) -> None:
    """The metric over a grid of two parameters, each cell annotated (blank: failed)."""
    import matplotlib.pyplot as plt
    import numpy as np
    kx, ky = spec.parameters
    xs, ys = _distinct([p.values[kx] for p in spec.points]), _distinct([p.values[ky] for p in spec.points])
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        if r.get('status') == 'ok':
            grid[ys.index(r[ky]), xs.index(r[kx])] = _metric(r, column, scale)
    fig, ax = plt.subplots(figsize=(1.6 * len(xs) + 3.0, 1.0 * len(ys) + 2.2))
    image = ax.imshow(grid, origin='lower', aspect='auto', cmap='viridis')
    fig.colorbar(image, ax=ax, label=title)
    low, high = np.nanmin(grid), np.nanmax(grid)
    for (i, j), value in np.ndenumerate(grid):
        if not np.isnan(value):
            bright = high > low and (value - low) / (high - low) > 0.6   # viridis turns yellow
            ax.text(j, i, f'{value:.3g}', ha='center', va='center', color='k' if bright else 'w', fontsize=8)
    xlabel, _, xticks = axis(kx, xs)
    ylabel, _, yticks = axis(ky, ys)
    ax.set_xticks(range(len(xs)), xticks, fontsize=8)
    ax.set_yticks(range(len(ys)), yticks, fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(f'{title}\n{Path(spec.scenario).stem}, {spec.duration:g} s', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _ranks(x: Sequence[float]):
    import numpy as np
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind='stable')
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x))
    for value in np.unique(x):   # ties share their mean rank
        ranks[x == value] = ranks[x == value].mean()
    return ranks


def _spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """|Spearman's rho| of two series, NaN pairs dropped; 0 when either is constant."""
    import numpy as np
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = ~(np.isnan(x) | np.isnan(y))
    if keep.sum() < 3:
        return 0.0
    rx, ry = _ranks(x[keep]), _ranks(y[keep])
    if rx.std() == 0 or ry.std() == 0:
        return 0.0
    return float(abs(np.corrcoef(rx, ry)[0, 1]))


def _between_share(groups: Sequence[str], y: Sequence[float]) -> float:
    """The share of ``y``'s variance that lies between the groups (eta squared)."""
    import numpy as np
    y = np.asarray(y, dtype=float)
    keep = ~np.isnan(y)
    labels = [g for g, k in zip(groups, keep) if k]
    y = y[keep]
    if y.size < 2 or y.var() == 0:
        return 0.0
    between = sum((np.array(labels) == g).sum() * (y[np.array(labels) == g].mean() - y.mean()) ** 2
                  for g in set(labels))
    return float(between / (y.size * y.var()))


def encodings(spec: SweepSpec, rows, force: Sequence[float], error: Sequence[float]):
    """The trade-off's (colour, marker) parameters, each (key, label, values or ticks), or
    None: colour the number parameter ranking most like ``force``; marker, of the rest, the
    one of 2..7 values whose groups differ most in ``error`` (see the module docstring)."""
    found = []
    for key in spec.parameters:
        label, xs, ticks = axis(key, [r[key] for r in rows])
        if len(set(ticks)) > 1:
            found.append((key, label, xs, ticks))
    numbers = [f for f in found if f[2] is not None]
    colour = max(numbers, key=lambda f: _spearman(f[2], force), default=None)
    rest = [f for f in found if f is not colour and len(set(f[3])) <= len(MARKERS)]
    marker = max(rest, key=lambda f: _between_share(f[3], error), default=None)
    return colour, marker


def _tradeoff(path: Path, spec: SweepSpec, rows) -> Path:
    """The trade-off figure (:func:`tradeoff_figure`) written to ``path``."""
    import matplotlib.pyplot as plt
    fig = tradeoff_figure(spec, rows)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def tradeoff_figure(spec: SweepSpec, rows):
    """RMS tracking error against peak contact force, both after the transient, a dot a
    point (the ok rows); colour and marker two of the swept parameters (:func:`encodings`).
    A matplotlib Figure (Agg), for the caller to save and close."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    late = any(r.get('contact.peak_force_after_settle_N') is not None for r in rows)
    force = [_metric(r, 'contact.peak_force_after_settle_N' if late else 'contact.peak_force_N', 1.0)
             for r in rows]
    after = any(r.get('tracking.rms_after_settle_m') is not None for r in rows)
    column = 'tracking.rms_after_settle_m' if after else 'tracking.rms_m'   # runs shorter than the transient
    error = [_metric(r, column, 1e3) for r in rows]
    fig, ax = plt.subplots(figsize=(7.6, 5.2))
    colour, marker = encodings(spec, rows, force, error)
    groups = _distinct(marker[3]) if marker is not None else [None]
    dots = None
    for i, group in enumerate(groups):
        mine = [k for k in range(len(rows)) if marker is None or marker[3][k] == group]
        style = {'marker': MARKERS[i % len(MARKERS)], 's': 42, 'edgecolors': 'k', 'linewidths': 0.4,
                 'label': None if marker is None else group}
        if colour is not None:
            xs = colour[2]
            style.update(c=[xs[k] for k in mine], cmap='viridis', vmin=min(xs), vmax=max(xs))
        dots = ax.scatter([force[k] for k in mine], [error[k] for k in mine], **style)
    if colour is not None:
        fig.colorbar(dots, ax=ax, label=colour[1])
    if marker is not None:
        legend = ax.legend(title=marker[1], fontsize=7, title_fontsize=7, loc='best')
        for handle in legend.legend_handles:
            handle.set_facecolor('0.85')
    if len(rows) <= 40:
        for r, x, y in zip(rows, force, error):
            ax.annotate(r['point'], (x, y), fontsize=6, xytext=(4, 4), textcoords='offset points')
    ax.set_xlabel('peak contact force' + (' after the transient' if late else ', whole run') + ' (N)')
    ax.set_ylabel('RMS tracking error' + (' after the transient' if after else ', whole run') + ' (mm)')
    ax.set_title(f'trade-off: {Path(spec.scenario).stem}, {spec.duration:g} s, {len(rows)} points', fontsize=10)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig
