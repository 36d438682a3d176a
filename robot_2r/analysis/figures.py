"""Pictures of recorded runs (matplotlib, Agg canvas, no pyplot state, no display).

* :func:`trajectories` -- Fig. 3.3c: the target ellipse p~ (dashed blue), the free
  trajectory p (red dash-dot) and the trajectory with contact p_F (solid amber, drawn under
  the red so that their common parts read as "coincident"), with the object drawn from the
  contact run's configuration (a wall as a hatched half-plane, a box, a disk).
* :func:`tracking_error` -- |p~ - p| over time (log scale) and its components after the
  transient, contact intervals shaded.
* :func:`torques` -- per joint: the command and its three terms (gravity, friction,
  impedance) and the external torque of the contact; the whole run and one target period.
* :func:`contact` -- the contact force (magnitude and components) and the penetration; the
  whole run and one contact episode.
* :func:`animate` -- a GIF of the arm moving, links drawn from the recorded q.

Every function takes :class:`~robot_2r.analysis.bag.Run` objects and a path, writes the
file and returns its path.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from robot_2r.analysis import metrics
from robot_2r.analysis.bag import Run
from robot_2r.errors import Robot2RError
from robot_2r.model.contact import Box, Disk, HalfPlane

DPI = 120
TARGET_COLOR = '#1f5fbf'
FREE_COLOR = '#d62728'
CHANGE_COLOR = '#9467bd'   # live parameter changes
CONTACT_COLOR = '#f5a800'
OBJECT_FACE = '#d9d9d9'
OBJECT_EDGE = '#6b6b6b'
TERM_COLORS = {'command': 'black', 'gravity': '#1f77b4', 'friction': '#2ca02c',
               'impedance': '#d62728', 'external': '#9467bd'}


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout='constrained')
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def _ellipse_curve(run: Run, samples: int = 721) -> np.ndarray:
    e = run.ellipse
    phase = np.linspace(0.0, 2.0 * math.pi, samples)
    return np.stack((e.ax * np.cos(phase) + e.bx, e.ay * np.sin(phase) + e.by), axis=1)


def _clip_half_plane(box: tuple[float, float, float, float], point: Sequence[float],
                     normal: Sequence[float]) -> np.ndarray:
    """The part of the rectangle (x0, x1, y0, y1) inside the object (n . (x - point) <= 0)
    as a polygon (Sutherland-Hodgman against one line)."""
    x0, x1, y0, y1 = box
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    nx, ny = normal
    px, py = point

    def side(c: tuple[float, float]) -> float:
        return (c[0] - px) * nx + (c[1] - py) * ny

    out: list[tuple[float, float]] = []
    for i, a in enumerate(corners):
        b = corners[(i + 1) % 4]
        sa, sb = side(a), side(b)
        if sa <= 0.0:
            out.append(a)
        if (sa < 0.0 < sb) or (sb < 0.0 < sa):
            r = sa / (sa - sb)
            out.append((a[0] + r * (b[0] - a[0]), a[1] + r * (b[1] - a[1])))
    return np.array(out).reshape(-1, 2)


def _draw_object(ax, shape, view: tuple[float, float, float, float], label: str = 'object') -> None:
    style = dict(facecolor=OBJECT_FACE, edgecolor=OBJECT_EDGE, hatch='///', linewidth=1.2,
                 zorder=1, label=label)
    if isinstance(shape, HalfPlane):
        poly = _clip_half_plane(view, shape.point, shape.normal)
        if len(poly) >= 3:
            ax.add_patch(Polygon(poly, closed=True, **style))
        # The face itself, bold, across the view.
        nx, ny = shape.normal
        tx, ty = -ny, nx
        span = 4.0 * max(view[1] - view[0], view[3] - view[2])
        px, py = shape.point
        ax.plot([px - span * tx, px + span * tx], [py - span * ty, py + span * ty],
                color=OBJECT_EDGE, linewidth=1.6, zorder=1.5)
    elif isinstance(shape, Box):
        (cx, cy), (hx, hy) = shape.center, shape.half_extents
        ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, **style))
    elif isinstance(shape, Disk):
        ax.add_patch(Circle(shape.center, shape.radius, **style))


def _shape_or_none(run: Run | None):
    if run is None:
        return None
    try:
        return run.shape
    except Robot2RError:
        return None


def _view(points: Iterable[np.ndarray], shape, margin: float = 0.06) -> tuple[float, float, float, float]:
    pts = np.vstack([p[~np.isnan(p).any(axis=1)] for p in points if p is not None and len(p)])
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    if isinstance(shape, Box):
        (cx, cy), (hx, hy) = shape.center, shape.half_extents
        x0, x1, y0, y1 = min(x0, cx - hx), max(x1, cx + hx), min(y0, cy - hy), max(y1, cy + hy)
    elif isinstance(shape, Disk):
        (cx, cy), r = shape.center, shape.radius
        x0, x1, y0, y1 = min(x0, cx - r), max(x1, cx + r), min(y0, cy - r), max(y1, cy + r)
    elif isinstance(shape, HalfPlane):
        # Show a slab of the wall's inside too.
        px, py = shape.point
        nx, ny = shape.normal
        if abs(nx) >= abs(ny):
            x0, x1 = min(x0, px - 0.08 * (nx > 0)), max(x1, px + 0.08 * (nx < 0))
        else:
            y0, y1 = min(y0, py - 0.08 * (ny > 0)), max(y1, py + 0.08 * (ny < 0))
    return x0 - margin, x1 + margin, y0 - margin, y1 + margin


def trajectories(free: Run | None, contact: Run | None, path: str | Path, *,
                 title: str | None = None) -> Path:
    """Fig. 3.3c from a free run and/or a contact run (at least one)."""
    if free is None and contact is None:
        raise Robot2RError('trajectories: need a free run or a contact run')
    ref = free if free is not None else contact
    p_free = metrics.positions(free) if free is not None else None
    p_contact = metrics.positions(contact) if contact is not None else None
    target = _ellipse_curve(ref)
    shape = _shape_or_none(contact)
    view = _view([target, p_free, p_contact], shape)

    aspect = (view[3] - view[2]) / (view[1] - view[0])
    fig = _figure(7.2, min(10.0, max(4.0, 6.4 * aspect + 1.4)))
    ax = fig.add_subplot()
    if shape is not None:
        _draw_object(ax, shape, view, label=f'object ({contact.config["contact_emulator"]["shape"].replace("_", "-")})')
    ax.plot(target[:, 0], target[:, 1], linestyle=(0, (6, 4)), color=TARGET_COLOR,
            linewidth=1.8, label=r'target $\tilde{p}$ (eq. 3.12)', zorder=3)
    if p_contact is not None:
        ax.plot(p_contact[:, 0], p_contact[:, 1], color=CONTACT_COLOR, linewidth=3.2,
                solid_capstyle='round', label=r'with contact $p_F$', zorder=4)
    if p_free is not None:
        ax.plot(p_free[:, 0], p_free[:, 1], linestyle='-.', color=FREE_COLOR, linewidth=1.4,
                label=r'free $p$', zorder=5)
    start = (p_free if p_free is not None else p_contact)[0]
    ax.plot(*start, marker='o', markersize=6, color='black', zorder=6, linestyle='none',
            label='start')
    ax.plot(0.0, 0.0, marker='^', markersize=9, color='black', zorder=6, linestyle='none',
            label='base (joint A)')
    if contact is not None and contact.object_replaced:
        ax.text(0.02, 0.02, "object not drawn: contact_emulator was not the suite's", fontsize=8,
                color='#666666', transform=ax.transAxes)
    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect('equal', adjustable='box')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.grid(True, color='#e6e6e6', linewidth=0.8, zorder=0)
    ax.set_axisbelow(True)
    _figure_legend(fig, [ax], ncols=3)
    names = ' and '.join(r.name for r in (free, contact) if r is not None)
    ax.set_title(title or f'Fig. 3.3c: end-effector trajectories ({names})', fontsize=11)
    return _save(fig, path)


def _figure_legend(fig: Figure, axes: Iterable, ncols: int | None = None) -> None:
    """One legend under the figure with every labelled artist of ``axes`` once."""
    seen: dict[str, object] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(label, handle)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc='outside lower center',
                   ncols=ncols or len(seen), fontsize=9, frameon=False)


def _shade_contact(ax, run: Run) -> None:
    flag = run.in_contact
    if flag is None:
        return
    for i, (a, b) in enumerate(metrics.contact_intervals(run.t, flag, run.dt)):
        ax.axvspan(a, b, color=CONTACT_COLOR, alpha=0.18, linewidth=0,
                   label='in contact' if i == 0 else None)


def _mark_changes(ax, run: Run) -> None:
    """A vertical line at each live parameter change, at the t_k it applied from."""
    for i, change in enumerate(run.parameter_changes):
        ax.axvline(change['t'], color=CHANGE_COLOR, linestyle='--', linewidth=1.0,
                   label='parameter change' if i == 0 else None)


def _background(ax, run: Run) -> None:
    """What every time plot shows behind its curves: contact intervals, parameter changes."""
    _shade_contact(ax, run)
    _mark_changes(ax, run)


def tracking_error(run: Run, path: str | Path, *, settle: float = metrics.SETTLE,
                   threshold: float = metrics.THRESHOLD) -> Path:
    """|p~ - p| over time (log scale) and the error components after the transient."""
    p = metrics.positions(run)
    err = metrics.tracking_error(run, p) * 1e3
    comp = (run.p_target - p) * 1e3
    t = run.t
    converge = metrics.time_to_converge(t, p, metrics.target_period(run))
    fig = _figure(8.0, 5.6)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    _background(top, run)
    top.semilogy(t, np.maximum(err, 1e-6), color='black', linewidth=1.0, label=r'$|\tilde{p} - p|$')
    top.axhline(threshold * 1e3, color='#7f7f7f', linestyle=':', linewidth=1.2,
                label=f'{threshold * 1e3:g} mm')
    top.axvspan(t[0], t[0] + settle, color='#888888', alpha=0.12, linewidth=0,
                label=f'transient (first {settle:g} s)')
    if converge is not None:
        top.axvline(converge, color='#2ca02c', linestyle='-.', linewidth=1.0,
                    label=f'converged to periodic motion ({converge:.2f} s)')
    top.set_ylabel('tracking error [mm]')
    after = t >= t[0] + settle
    rms = metrics._rms(err[after] / 1e3)
    info = f'RMS after {settle:g} s: {rms * 1e3:.2f} mm' if rms is not None else ''
    fig.suptitle(f'Tracking error, {run.name}' + (f'  ({info})' if info else ''), fontsize=11)
    top.grid(True, which='both', color='#eeeeee', linewidth=0.6)

    _background(bottom, run)
    bottom.plot(t[after], comp[after, 0], color='#1f77b4', linewidth=1.0, label=r'$\tilde{x} - x$')
    bottom.plot(t[after], comp[after, 1], color='#ff7f0e', linewidth=1.0, label=r'$\tilde{y} - y$')
    bottom.axhline(0.0, color='#999999', linewidth=0.6)
    bottom.set_ylabel(f'after {settle:g} s [mm]')
    bottom.set_xlabel('t [s]')
    bottom.grid(True, color='#eeeeee', linewidth=0.6)
    bottom.set_xlim(t[0], t[-1])
    _figure_legend(fig, [top, bottom], ncols=4)
    return _save(fig, path)


def _steady_window(run: Run) -> tuple[float, float]:
    """The last full target period of the run (or its last 2 s)."""
    period = metrics.target_period(run) or 2.0
    end = float(run.t[-1])
    return max(float(run.t[0]), end - period), end


def torques(run: Run, path: str | Path) -> Path:
    """Per joint: the command tau and its terms tau_g, tau_f, tau_i (eq. 3.9), whole run
    and the last target period."""
    fig = _figure(10.5, 6.2)
    axes = fig.subplots(2, 2, sharex='col', width_ratios=(3, 2))
    w0, w1 = _steady_window(run)
    window = (run.t >= w0) & (run.t <= w1)
    series = [('command', r'$\tau$ (command)', run.tau_command, '-', 1.4),
              ('gravity', r'$\tau_g = N(q)$', run.tau_g, '-', 1.1),
              ('friction', r'$\tau_f = \hat{b}\,\dot{q}$', run.tau_f, '--', 1.1),
              ('impedance', r'$\tau_i = J^T F$', run.tau_i, '-', 1.1),
              ('external', r'$J^T F_c$ (contact)', run.external_effort, ':', 1.3)]
    for j in range(2):
        for col, sel in enumerate((slice(None), window)):
            ax = axes[j, col]
            _background(ax, run)
            for key, label, values, style, width in series:
                if values is None:
                    continue
                ax.plot(run.t[sel], values[sel, j], linestyle=style, linewidth=width,
                        color=TERM_COLORS[key], label=label)
            ax.axhline(0.0, color='#999999', linewidth=0.6)
            ax.grid(True, color='#eeeeee', linewidth=0.6)
            if col == 0:
                ax.set_ylabel(f'joint {j + 1} torque [N m]')
        # The transient's first-step peak dwarfs everything: scale the whole-run panel to
        # the run after the transient and say so.
        ax = axes[j, 0]
        after = run.t >= run.t[0] + metrics.SETTLE
        vals = [v[after, j] for _, _, v, _, _ in series if v is not None]
        if after.any() and vals:
            stack = np.concatenate(vals)
            stack = stack[~np.isnan(stack)]
            if stack.size:
                lo, hi = float(stack.min()), float(stack.max())
                pad = 0.15 * max(hi - lo, 1e-3)
                peak = float(np.nanmax(np.abs(run.tau_command[:, j])))
                if peak > max(abs(lo), abs(hi)) * 1.5:
                    ax.set_ylim(lo - pad, hi + pad)
                    ax.text(0.01, 0.97, f'first-step peak {peak:.0f} N m off scale',
                            transform=ax.transAxes, fontsize=8, va='top', color='#555555',
                            bbox=dict(facecolor='white', alpha=0.85, edgecolor='none', pad=1.5))
    fig.suptitle(f'Joint torques and the terms of eq. 3.9, {run.name}', fontsize=11)
    axes[0, 0].set_title('whole run', fontsize=10)
    axes[0, 1].set_title(f'last target period ({w0:.1f}-{w1:.1f} s)', fontsize=10)
    axes[1, 0].set_xlabel('t [s]')
    axes[1, 1].set_xlabel('t [s]')
    axes[0, 0].set_xlim(run.t[0], run.t[-1])
    axes[0, 1].set_xlim(w0, w1)
    _figure_legend(fig, [axes[0, 0]])
    return _save(fig, path)


def contact(run: Run, path: str | Path) -> Path:
    """Contact force (magnitude, x, y) and penetration; whole run and one episode."""
    if not run.has_contact:
        raise Robot2RError(f'{run.path}: no contact topics, no contact figure')
    n = run.n
    fc = run.contact_force if run.contact_force is not None else np.full((n, 2), np.nan)
    mag = np.hypot(fc[:, 0], fc[:, 1])
    pen = (run.contact_state[:, 0] if run.contact_state is not None else np.full(n, np.nan)) * 1e3
    flag = run.in_contact
    spans = metrics.contact_intervals(run.t, flag if flag is not None else np.zeros(n, bool), run.dt)
    # Zoom on the last complete episode (ends before the run does), else the last one.
    zoom = None
    if spans:
        complete = [s for s in spans if s[1] < run.t[-1]] or spans
        a, b = complete[-1]
        pad = 0.25 * (b - a) + 0.02
        zoom = (max(run.t[0], a - pad), min(run.t[-1], b + pad))
    fig = _figure(10.5, 6.0)
    axes = fig.subplots(2, 2, sharex='col', width_ratios=(3, 2))
    for col in range(2):
        sel = slice(None) if col == 0 or zoom is None else \
            (run.t >= zoom[0]) & (run.t <= zoom[1])
        t = run.t[sel]
        ax = axes[0, col]
        _background(ax, run)
        ax.plot(t, mag[sel], color='black', linewidth=1.3, label=r'$|F_c|$')
        ax.plot(t, fc[sel, 0], color='#1f77b4', linewidth=1.0, label=r'$F_{c,x}$')
        ax.plot(t, fc[sel, 1], color='#ff7f0e', linewidth=1.0, label=r'$F_{c,y}$')
        ax.axhline(0.0, color='#999999', linewidth=0.6)
        ax.grid(True, color='#eeeeee', linewidth=0.6)
        ax = axes[1, col]
        _background(ax, run)
        ax.plot(t, pen[sel], color='#8c564b', linewidth=1.2, label='penetration')
        ax.grid(True, color='#eeeeee', linewidth=0.6)
        ax.set_xlabel('t [s]')
    axes[0, 0].set_ylabel('contact force on C [N]')
    axes[1, 0].set_ylabel('penetration [mm]')
    if run.object_replaced:   # nothing to measure a penetration against
        for ax in axes[1]:
            ax.text(0.5, 0.5, "object unknown: contact_emulator was not the suite's", ha='center',
                    va='center', transform=ax.transAxes, fontsize=9, color='#666666')
    m = metrics.contact_metrics(run)
    summary = []
    if m['peak_force_N'] is not None:
        summary.append(f'peak {m["peak_force_N"]:.1f} N')
    if m['mean_force_in_contact_N'] is not None:
        summary.append(f'mean in contact {m["mean_force_in_contact_N"]:.1f} N')
    if m['max_penetration_m'] is not None:
        summary.append(f'max penetration {m["max_penetration_m"] * 1e3:.2f} mm')
    summary.append(f'{m["time_in_contact_s"]:.3f} s in contact')
    source = ' (/contact/wrench of your node)' if run.object_replaced else ''
    fig.suptitle(f'Contact{source}, {run.name}: ' + ', '.join(summary), fontsize=11)
    axes[0, 0].set_title('whole run', fontsize=10)
    axes[0, 0].set_xlim(run.t[0], run.t[-1])
    if zoom is not None:
        axes[0, 1].set_xlim(*zoom)
        axes[0, 1].set_title(f'one episode ({zoom[0]:.2f}-{zoom[1]:.2f} s)', fontsize=10)
    _figure_legend(fig, [axes[0, 0], axes[1, 0]])
    return _save(fig, path)


def animate(run: Run, path: str | Path, *, fps: float = 25.0, seconds: float | None = 10.0,
            speed: float = 1.0, size_px: int = 480) -> Path:
    """A GIF of the arm moving: links from q, the target, the recent path, the object.

    ``seconds`` of simulated time from the start (None: the whole run), shown at ``speed``
    x real time, ``fps`` frames per second of the GIF.
    """
    arm = run.arm
    p = metrics.positions(run)
    q = run.q
    elbow = np.stack((arm.l1 * np.cos(q[:, 0]), arm.l1 * np.sin(q[:, 0])), axis=1)
    end_t = run.t[-1] if seconds is None else min(run.t[-1], run.t[0] + seconds)
    step = max(1, int(round(speed / (fps * run.dt))))
    frames = np.arange(0, int(np.searchsorted(run.t, end_t, side='right')), step)
    if frames.size == 0:
        raise Robot2RError(f'{run.path}: nothing to animate')
    shape = _shape_or_none(run)
    upto = int(frames[-1]) + 1
    view = _gif_view(_view([p[:upto], elbow[:upto], run.p_target[:upto], np.zeros((1, 2))], shape,
                           margin=0.08))
    fig, ax, artists = _animation_figure(run, view, shape, size_px)
    draw = _frame_drawer(run, p, elbow, artists)
    return _write_gif(fig, ax, draw, tuple(artists.values()), frames, Path(path), fps)


def _gif_view(view):
    """The view padded to a height of at least 0.8 x its width, so the GIF is no sliver."""
    cx, cy = 0.5 * (view[0] + view[1]), 0.5 * (view[2] + view[3])
    half = 0.5 * max(view[1] - view[0], view[3] - view[2])
    return (cx - half, cx + half, cy - half * 0.8, cy + half * 0.8) \
        if (view[3] - view[2]) < 0.8 * (view[1] - view[0]) else view


def _animation_figure(run: Run, view, shape, size_px: int):
    """The figure with its static part (object, target ellipse, base) and the moving
    artists: trail, links, goal, push (the contact force) and label."""
    height_px = int(round(size_px * (view[3] - view[2]) / (view[1] - view[0]))) + 40
    fig = Figure(figsize=(size_px / 80, height_px / 80), dpi=80, layout='constrained')
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if shape is not None:
        _draw_object(ax, shape, view)
    target = _ellipse_curve(run)
    ax.plot(target[:, 0], target[:, 1], linestyle=(0, (5, 4)), color=TARGET_COLOR, linewidth=1.0)
    artists = {
        'trail': ax.plot([], [], color=CONTACT_COLOR if run.has_contact else FREE_COLOR, linewidth=1.6)[0],
        'links': ax.plot([], [], color='#333333', linewidth=4.0, solid_capstyle='round', marker='o',
                         markersize=7, markerfacecolor='white', markeredgecolor='#333333')[0],
        'push': ax.plot([], [], color=TERM_COLORS['external'], linewidth=2.5)[0],
        'goal': ax.plot([], [], marker='x', markersize=9, color=TARGET_COLOR, mew=2, linestyle='none')[0],
        'label': ax.text(0.98, 0.03, '', transform=ax.transAxes, va='bottom', ha='right',
                         fontsize=10, family='monospace'),
    }
    ax.plot(0, 0, marker='^', markersize=10, color='black')
    ax.set_xlim(view[0], view[1])
    ax.set_ylim(view[2], view[3])
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(run.name, fontsize=10)
    return fig, ax, artists


def _frame_drawer(run: Run, p, elbow, artists: dict):
    """draw(k): set the moving artists to step k (the last second of path as the trail,
    the contact force as an arrow of 2 mm per N while in contact)."""
    force_scale = 2e-3   # m of arrow per N of contact force
    trail_len = int(round(1.0 / run.dt))
    flag = run.in_contact
    trail, links, push, goal, label = (artists[k] for k in ('trail', 'links', 'push', 'goal', 'label'))

    def draw(k: int) -> None:
        links.set_data([0.0, elbow[k, 0], p[k, 0]], [0.0, elbow[k, 1], p[k, 1]])
        a = max(0, k - trail_len)
        trail.set_data(p[a:k + 1, 0], p[a:k + 1, 1])
        goal.set_data([run.p_target[k, 0]], [run.p_target[k, 1]])
        touching = flag is not None and bool(flag[k])
        if touching and run.contact_force is not None and not np.isnan(run.contact_force[k]).any():
            f = run.contact_force[k] * force_scale
            push.set_data([p[k, 0], p[k, 0] + f[0]], [p[k, 1], p[k, 1] + f[1]])
            label.set_text(f't = {run.t[k]:5.2f} s  |Fc| = {np.hypot(*run.contact_force[k]):5.1f} N')
        else:
            push.set_data([], [])
            label.set_text(f't = {run.t[k]:5.2f} s')
    return draw


def _write_gif(fig, ax, draw, moving, frames, path: Path, fps: float) -> Path:
    """Lay the figure out and draw its static part once, then blit the moving artists on a
    copy of it for every frame (a full draw with layout costs ~150 ms a frame), quantised to
    one palette, into the GIF at ``path``."""
    from PIL import Image
    for artist in moving:
        artist.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    fig.set_layout_engine('none')
    background = canvas.copy_from_bbox(fig.bbox)

    def render(k: int) -> Image.Image:
        canvas.restore_region(background)
        draw(k)
        for artist in moving:
            ax.draw_artist(artist)
        return Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy())

    # One palette for all frames, from a frame showing every colour (the trail is long).
    palette = render(int(frames[len(frames) // 2])).quantize(colors=96, method=Image.Quantize.MEDIANCUT)

    def quantized(ks):   # a generator: frames are rendered while the GIF is written
        for k in ks:
            yield render(int(k)).quantize(palette=palette, dither=Image.Dither.NONE)

    path.parent.mkdir(parents=True, exist_ok=True)
    first = next(quantized(frames[:1]))
    first.save(path, save_all=True, append_images=quantized(frames[1:]), loop=0,
               duration=max(20, int(round(1000.0 / fps))), optimize=False, disposal=1)
    return path
