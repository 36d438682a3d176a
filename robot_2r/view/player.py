"""The bag player (``robot-2r-view BAG``): a recorded run on the view's page, without ROS.

The bag is read once with :func:`robot_2r.analysis.bag.load_run` (arrays on the step grid);
step k is drawn as the live view draws it, with the ellipse and object in effect at t_k
(the configuration in the bag, with the live changes recorded on
``/robot_2r/parameter_changes`` up to t_k applied). Controls: play / pause, speed (x real
time), a time slider that scrubs to any step, the parameter changes marked on it (and
listed). A thread of the player's own advances the step while playing, at most RATE
frames a second of wall time.
"""
from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from robot_2r import config as cfg
from robot_2r.analysis.bag import Run, load_run
from robot_2r.errors import Robot2RError
from robot_2r.model.arm import forward_kinematics
from robot_2r.view.page import DEFAULT_HOST, DEFAULT_PORT, PLOT_WINDOW, Page, status_line
from robot_2r.view.scene import Frame

__all__ = ['SPEEDS', 'Player', 'frame_at']

RATE = 30.0
SPEEDS = ('0.1x', '0.25x', '0.5x', '1x', '2x', '5x', '10x')


def _section_at(run: Run, node: str, t: float) -> dict:
    """``node``'s parameters in effect at t (s): the bag's configuration, then every
    recorded change of that node from a step at or before t."""
    values = dict(run.config.get(node, {}))
    for change in run.parameter_changes:
        if change.get('node') == node and change.get('t', math.inf) <= t + 1e-12:
            values[change['name']] = change['new']
    return values


def frame_at(run: Run, k: int) -> Frame:
    """Row k of the bag as the page draws it."""
    t = float(run.t[k])
    ellipse = cfg.ellipse(_section_at(run, 'trajectory_generator', t)) if 'trajectory_generator' in run.config else None
    shape = None
    if run.shape is not None:
        shape = cfg.contact_shape(_section_at(run, 'contact_emulator', t))

    def pair(a):
        return (float(a[k, 0]), float(a[k, 1]))
    return Frame(k=int(round(run.stamp_ns[k] / (run.dt * 1e9))) if run.dt > 0 else k, t=t, q=pair(run.q),
                 qd=pair(run.qd), tau=pair(run.tau_command),
                 force=pair(run.contact_force) if run.contact_force is not None else None,
                 target=pair(run.p_target), ellipse=ellipse, shape=shape)


class Player:
    """One bag on one page (module doc)."""

    def __init__(self, bag: str | Path, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT):
        self.run = run = load_run(bag)
        if run.n == 0:
            raise Robot2RError(f'{bag}: no steps to play')
        self.page = Page(run.arm, host=host, port=port, title=f'robot_2r: {run.name}')
        p = np.array([forward_kinematics(q, run.arm) for q in run.q]) if run.n else np.zeros((0, 2))
        self._error_mm = np.hypot(*(run.p_target - p).T) * 1000.0
        self.index = 0
        self.playing = False
        self.speed = 1.0
        self._shown = -1
        gui = self.page.server.gui
        marks = tuple((float(c['t']), c['name']) for c in run.parameter_changes if 't' in c)
        with gui.add_folder('Player', order=-1):
            self.play = gui.add_button('Play')
            self.speed_control = gui.add_dropdown('Speed', SPEEDS, initial_value='1x')
            self.slider = gui.add_slider('t (s)', min=float(run.t[0]), max=float(run.t[-1]), step=run.dt or 0.001,
                                         initial_value=float(run.t[0]), marks=marks or None)
        if run.parameter_changes:
            lines = [f'- t = {c["t"]:.3f} s: {c["node"]}.{c["name"]} {c["old"]} → {c["new"]}'
                     for c in run.parameter_changes]
            self.page.notice.content = '**parameter changes**\n\n' + '\n'.join(lines)

        @self.play.on_click
        def _(_event) -> None:
            self.playing = not self.playing
            if self.playing and self.index >= run.n - 1:
                self.seek_index(0)
            self.play.label = 'Pause' if self.playing else 'Play'

        @self.speed_control.on_update
        def _(_event) -> None:
            self.speed = float(self.speed_control.value.rstrip('x'))

        @self.slider.on_update
        def _(event) -> None:
            if event.client is not None:   # a browser's scrub (the player's own sets have none)
                self.seek(self.slider.value)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='view-player', daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address."""
        return self.page.url

    def seek(self, t: float) -> None:
        """Show the step nearest to ``t`` s."""
        self.seek_index(int(np.clip(np.searchsorted(self.run.t, t - 0.5 * (self.run.dt or 0.0)), 0, self.run.n - 1)))

    def seek_index(self, k: int) -> None:
        """Show step ``k`` (the plots and trace start again from there)."""
        self.index = k
        self.page.reset_history()
        self._shown = -1

    def _draw(self) -> None:
        k = self.index
        frame = frame_at(self.run, k)
        state = 'playing' if self.playing else 'paused'
        self.page.show(frame, status_line(frame, state=f'{state} at {self.speed:g}x'), history=False)
        run = self.run
        lo = int(np.searchsorted(run.t, run.t[k] - PLOT_WINDOW))
        window = slice(lo, k + 1, max(1, (k + 1 - lo) // 600))   # at most ~600 points a plot
        self.page.plot_window(run.t[window], self._error_mm[window],
                              run.contact_force[window] if run.contact_force is not None else None,
                              run.tau_command[window])
        self.slider.value = float(self.run.t[k])
        self._shown = k

    def _loop(self) -> None:
        last = time.monotonic()
        exact = float(self.index)
        while not self._done.wait(1.0 / RATE):
            now = time.monotonic()
            if self.playing:
                if self._shown != self.index:
                    exact = float(self.index)
                exact += (now - last) * self.speed / (self.run.dt or 0.001)
                self.index = min(int(exact), self.run.n - 1)
                if self.index >= self.run.n - 1:
                    self.playing = False
                    self.play.label = 'Play'
            last = now
            if self.index != self._shown and self.page.clients():
                self._draw()
            elif self.page.clients() == 0:
                self._shown = -1   # a browser that connects gets the frame drawn

    def close(self) -> None:
        """Stop playing and close the server."""
        self._done.set()
        self._thread.join(timeout=2.0)
        self.page.stop()
