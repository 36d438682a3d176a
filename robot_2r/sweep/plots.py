"""Pictures of a sweep (matplotlib, Agg): each metric of interest against the swept
parameters, and the trade-off of tracking error against peak contact force.

Written to ``DIR/plots/``: ``<metric>.png`` for each metric of :data:`METRICS` the rows hold
(a line against the one swept parameter; a heatmap over a grid of exactly two; otherwise
one scatter panel per parameter), and ``tradeoff.png`` (RMS tracking error after the
transient, or over the whole run for runs shorter than the transient, against the peak
contact force, one dot a point, for contact runs). Failed
points are left out (a heatmap shows them as blank cells).

A parameter whose values are lists (a 2x2 gain) is drawn against the element that varies
when only one does, or several always equal (``impedance_controller.stiffness[0]=[3]``
for a diagonal gain), else against the values' labels in sweep order.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robot_2r.sweep.spec import SweepSpec

__all__ = ['METRICS', 'axis', 'write_plots']

# (column, label, scale to the unit, unit)
METRICS = (
    ('tracking.rms_after_settle_m', 'RMS tracking error after the transient', 1e3, 'mm'),
    ('tracking.rms_m', 'RMS tracking error, whole run', 1e3, 'mm'),
    ('tracking.max_m', 'max tracking error', 1e3, 'mm'),
    ('contact.peak_force_N', 'peak contact force', 1.0, 'N'),
    ('contact.max_penetration_m', 'max penetration', 1e3, 'mm'),
    ('torques.peak_command_Nm', 'peak |tau| command (max of the joints)', 1.0, 'N m'),
    ('power_balance.relative_difference', 'power balance, relative difference', 1.0, ''),
)


def _metric(row: dict[str, Any], column: str, scale: float) -> float:
    value = row.get(column)
    if isinstance(value, (list, tuple)):
        value = max((v for v in value if v is not None), default=None)
    return float('nan') if value is None else float(value) * scale


def axis(key: str, values: Sequence[Any]) -> tuple[str, list[float] | None, list[str]]:
    """(axis label, numeric positions or None for categories, tick labels) of a parameter."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return key, [float(v) for v in values], [f'{v:g}' for v in values]
    if all(isinstance(v, list) for v in values) and len({len(v) for v in values}) == 1:
        varying = [i for i in range(len(values[0])) if len({v[i] for v in values}) > 1]
        if varying and all(v[i] == v[varying[0]] for v in values for i in varying):
            i = varying[0]   # one element varies, or several always equal (a diagonal gain)
            label = f'{key}[{"]=[".join(str(j) for j in varying)}]'
            return label, [float(v[i]) for v in values], [f'{v[i]:g}' for v in values]
    return key, None, [str(v) for v in values]


def _distinct(values: Sequence[Any]) -> list[Any]:
    out: list[Any] = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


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


def _tradeoff(path: Path, spec: SweepSpec, rows) -> Path:
    """RMS tracking error after the transient against peak contact force, a dot a point
    (coloured by the first swept parameter when it is a number)."""
    import matplotlib.pyplot as plt
    force = [_metric(r, 'contact.peak_force_N', 1.0) for r in rows]
    after = any(r.get('tracking.rms_after_settle_m') is not None for r in rows)
    column = 'tracking.rms_after_settle_m' if after else 'tracking.rms_m'   # runs shorter than the transient
    error = [_metric(r, column, 1e3) for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    key = spec.parameters[0]
    label, xs, _ = axis(key, [r[key] for r in rows])
    if xs is not None and len(set(xs)) > 1:
        dots = ax.scatter(force, error, c=xs, cmap='viridis')
        fig.colorbar(dots, ax=ax, label=label)
    else:
        ax.scatter(force, error)
    if len(rows) <= 40:
        for r, x, y in zip(rows, force, error):
            ax.annotate(r['point'], (x, y), fontsize=6, xytext=(3, 3), textcoords='offset points')
    ax.set_xlabel('peak contact force (N)')
    ax.set_ylabel('RMS tracking error' + (' after the transient' if after else ', whole run') + ' (mm)')
    ax.set_title(f'trade-off: {Path(spec.scenario).stem}, {spec.duration:g} s, {len(rows)} points', fontsize=10)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
