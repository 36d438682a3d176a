"""The view's page: a viser server showing the arm's plane (scene nodes made once, then
updated in place from :class:`robot_2r.view.scene.Frame` s), the run's status line and
three scrolling plots over simulation time (tracking error, contact force, joint torques).
The live view (:mod:`robot_2r.view.live`) and the bag player (:mod:`robot_2r.view.player`)
both draw on it; the page and its assets are viser's, from the installed wheel.

The scene, by name (what a test reads back from the page's WebSocket):
``/arm/links`` (line segments A-B-C), ``/arm/elbow`` and ``/arm/effector`` (spheres at B
and C), ``/arm/trace`` (C's recent path), ``/target/point`` (p~(t_k)), ``/target/ellipse``,
``/object`` (its outline), ``/contact/force`` (an arrow from C, FORCE_SCALE m per N).
"""
from __future__ import annotations

import contextlib
import io
import math
import socket
from collections import deque

import numpy as np

from robot_2r.errors import Robot2RError
from robot_2r.model.arm import ArmParameters
from robot_2r.view import scene
from robot_2r.view.scene import COLOURS, Frame

__all__ = ['DEFAULT_HOST', 'DEFAULT_PORT', 'PLOT_WINDOW', 'Page', 'check_port']

DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8080
PLOT_WINDOW = 10.0    # s of simulation time the scrolling plots show
PLOT_EVERY = 6        # frames between two plot updates (5 a second at 30 frames a second)
_NAN2 = (math.nan, math.nan)


def check_port(host: str, port: int) -> None:
    """Robot2RError (one line) unless ``host``:``port`` can be served (tried before any node
    starts: viser itself would move to the next free port)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise Robot2RError(f'--view-port: must be a whole number 1..65535, got {port!r}')
    probe = socket.socket(socket.AF_INET6 if ':' in host else socket.AF_INET, socket.SOCK_STREAM)
    probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # as the server's: a closed one's TIME_WAIT is no use
    try:
        probe.bind((host, port))
        probe.listen(1)
    except OSError as err:
        raise Robot2RError(f'--view-port: cannot serve {host}:{port}: {err.strerror or err}') from None
    finally:
        probe.close()


def _segments(points: np.ndarray) -> np.ndarray:
    return np.stack((points[:-1], points[1:]), axis=1).astype(np.float32)


def _colour(name: str, n: int) -> np.ndarray:
    return np.tile(np.array(COLOURS[name], dtype=np.uint8), (n, 2, 1))


class Page:
    """One viser server and what it draws.

    Args:
        arm: the arm's parameters (link lengths for FK).
        host, port: where to serve (``check_port`` first).
        title: the page's heading (the scenario, the bag).
    """

    def __init__(self, arm: ArmParameters, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 title: str = 'robot_2r'):
        import viser
        check_port(host, port)
        self.arm = arm
        self.host, self.port = host, port
        with contextlib.redirect_stdout(io.StringIO()):   # viser's banner: our stdout is the summary's
            self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        if self.server.get_port() != port:
            self.server.stop()
            raise Robot2RError(f'--view-port: cannot serve {host}:{port}: in use')
        self.server.scene.set_up_direction('+y')
        # The arm's plane seen face on, lit by the default lights alone: no environment map
        # (its image-based lighting kept a software-rendering browser, headless Chromium on
        # SwiftShader, at about 2 cores even with the page idle: docs/design.md, the view's
        # cost) and no shadows (nothing here stands out of the plane to cast one).
        self.server.scene.configure_environment_map(hdri=None)
        self.server.scene.configure_default_lights(True, cast_shadow=False)
        self.server.initial_camera.position = (0.0, 0.3, 2.4)
        self.server.initial_camera.look_at = (0.0, 0.3, 0.0)
        self.server.initial_camera.up = (0.0, 1.0, 0.0)
        self._trace: deque = deque(maxlen=scene.TRACE_LENGTH)
        self._history: deque = deque()
        self._frames = 0
        self._ellipse = self._shape = None
        self._force_shown = False
        self._trace_coloured = 0   # segments the trace's colours are sent for
        self._make_scene()
        gui = self.server.gui
        gui.add_markdown(f'**{title}**')
        self.status = gui.add_markdown('waiting for the first step')
        self.notice = gui.add_markdown('')
        self.folder_plots = gui.add_folder('Plots')
        with self.folder_plots:
            self.plot_error = self._plot('tracking error |p~ - p| (mm)', ('error',), ('#d62728',))
            self.plot_force = self._plot('contact force (N)', ('Fx', 'Fy'), ('#9467bd', '#8c564b'))
            self.plot_tau = self._plot('joint torques (N m)', ('tau1', 'tau2'), ('#1f77b4', '#ff7f0e'))

    @property
    def url(self) -> str:
        """The page's address."""
        host = f'[{self.host}]' if ':' in self.host else self.host
        return f'http://{host}:{self.port}/'

    def _plot(self, title: str, labels, strokes):
        series = ({'label': 't (s)'},) + tuple({'label': la, 'stroke': s, 'width': 1.5}
                                               for la, s in zip(labels, strokes))
        # uPlot is made with two points: made with none, it never draws the data set later
        data = (np.array([0.0, 0.001]),) + tuple(np.zeros(2) for _ in labels)
        return self.server.gui.add_uplot(data, series, title=title, aspect=2.0,
                                         scales={'x': {'time': False, 'auto': True}, 'y': {'auto': True}})

    def _make_scene(self) -> None:
        s = self.server.scene
        s.add_grid('/grid', width=2.0, height=2.0, plane='xy', cell_size=0.1, section_size=0.5,
                   position=(0.0, 0.0, -0.001))
        zero = np.zeros((2, 2, 3), dtype=np.float32)
        self.links = s.add_line_segments('/arm/links', zero, _colour('link', 2), thickness=0.02)
        s.add_icosphere('/arm/base', radius=0.025, color=COLOURS['joint'])
        self.elbow = s.add_icosphere('/arm/elbow', radius=0.022, color=COLOURS['joint'])
        self.effector = s.add_icosphere('/arm/effector', radius=0.018, color=COLOURS['effector'])
        self.trace = s.add_line_segments('/arm/trace', np.zeros((1, 2, 3), np.float32), _colour('trace', 1),
                                         thickness=0.004)
        self.target = s.add_icosphere('/target/point', radius=0.014, color=COLOURS['target'])
        self.ellipse = s.add_line_segments('/target/ellipse', np.zeros((1, 2, 3), np.float32),
                                           _colour('ellipse', 1), thickness=0.003)
        self.object = s.add_line_segments('/object', np.zeros((1, 2, 3), np.float32), _colour('object', 1),
                                          thickness=0.006, visible=False)
        self.force = s.add_line_segments('/contact/force', zero[:1], _colour('force', 1), thickness=0.01,
                                         visible=False)
        self.force_head = s.add_icosphere('/contact/force_head', radius=0.01, color=COLOURS['force'],
                                          visible=False)

    # --- drawing ---------------------------------------------------------------------------
    def clients(self) -> int:
        """Browsers connected now."""
        return len(self.server.get_clients())

    def reset_history(self) -> None:
        """Forget the trace and the plots' history (the player after a jump)."""
        self._trace.clear()
        self._history.clear()
        self._trace_coloured = 0

    def show(self, frame: Frame, status: str, *, history: bool = True) -> None:
        """Draw ``frame`` (in place), the status line, and, every PLOT_EVERY frames, the
        plots. ``history`` False: the frame is drawn but not added to trace and plots.

        One frame is one atomic group of viser messages (one window on the wire, applied at
        once by each browser); what did not change (the trace's colours, the ellipse, the
        object, a hidden force arrow) is not sent again."""
        with self.server.atomic():
            self._show(frame, status, history)

    def _show(self, frame: Frame, status: str, history: bool) -> None:
        arm = self.arm
        pts = scene.arm_points(frame.q, arm)
        self.links.points = _segments(pts)
        self.elbow.position = tuple(pts[1])
        self.effector.position = tuple(pts[2])
        if history:
            self._trace.append(pts[2])
        if len(self._trace) > 1:
            self.trace.points = _segments(np.array(self._trace))
            if self._trace_coloured != len(self._trace) - 1:
                self._trace_coloured = len(self._trace) - 1
                self.trace.colors = _colour('trace', self._trace_coloured)
        if not math.isnan(frame.target[0]):
            self.target.position = (frame.target[0], frame.target[1], 0.0)
        if frame.ellipse is not None and frame.ellipse != self._ellipse:
            self._ellipse = frame.ellipse
            ell = scene.ellipse_points(frame.ellipse)
            self.ellipse.points = _segments(ell)
            self.ellipse.colors = _colour('ellipse', len(ell) - 1)
        if frame.shape is not None and frame.shape != self._shape:
            self._shape = frame.shape
            segs = scene.outline_segments(scene.object_outline(frame.shape), frame.shape).astype(np.float32)
            self.object.points = segs
            self.object.colors = _colour('object', len(segs))
            self.object.visible = True
        self._show_force(pts[2], frame.force)
        self.status.content = status
        self._frames += 1
        if history:
            self._history.append((frame.t, frame.tracking_error(arm) * 1000.0, frame.force or _NAN2,
                                  frame.tau))
            while self._history and self._history[0][0] < frame.t - PLOT_WINDOW:
                self._history.popleft()
        if self._frames % PLOT_EVERY == 0 or not history:
            self.draw_plots()

    def _show_force(self, c, force) -> None:
        if force is None or math.isnan(force[0]) or math.hypot(force[0], force[1]) < 1e-9:
            if self._force_shown:
                self.force.visible = self.force_head.visible = self._force_shown = False
            return
        arrow = scene.force_arrow(c, force)
        self.force.points = arrow.reshape(1, 2, 3).astype(np.float32)
        self.force_head.position = tuple(arrow[1])
        if not self._force_shown:
            self.force.visible = self.force_head.visible = self._force_shown = True

    def draw_plots(self) -> None:
        """The plots from the frames' history (the last PLOT_WINDOW s)."""
        if not self._history:
            return
        t = np.array([h[0] for h in self._history])
        err = np.array([h[1] for h in self._history])
        f = np.array([h[2] for h in self._history], dtype=float)
        tau = np.array([h[3] for h in self._history], dtype=float)
        for plot, ys in ((self.plot_error, (err,)), (self.plot_force, (f[:, 0], f[:, 1])),
                         (self.plot_tau, (tau[:, 0], tau[:, 1]))):
            ok = np.isfinite(t) & np.all([np.isfinite(y) for y in ys], axis=0)   # uPlot draws no NaN
            plot.data = (t[ok],) + tuple(y[ok] for y in ys)

    def plot_window(self, t: np.ndarray, err_mm: np.ndarray, force: np.ndarray | None, tau: np.ndarray) -> None:
        """The plots drawn from arrays (the player: the bag's last PLOT_WINDOW s up to the
        shown step) instead of the frames' history."""
        f = force if force is not None else np.full((len(t), 2), np.nan)
        for plot, ys in ((self.plot_error, (err_mm,)), (self.plot_force, (f[:, 0], f[:, 1])),
                         (self.plot_tau, (tau[:, 0], tau[:, 1]))):
            ok = np.isfinite(t) & np.all([np.isfinite(y) for y in ys], axis=0)
            plot.data = (t[ok],) + tuple(y[ok] for y in ys)

    def stop(self) -> None:
        """Close the server (every browser's connection with it)."""
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()


def status_line(frame: Frame, *, rtf: float | None = None, state: str = '') -> str:
    """The status line: simulation time, step, the real-time factor achieved, the state."""
    parts = [f't = {frame.t:.3f} s', f'step {frame.k}']
    if rtf is not None:
        parts.append(f'real-time factor {rtf:.2f}')
    if state:
        parts.append(state)
    return ' · '.join(parts)
