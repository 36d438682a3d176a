"""The live view of an in-process run (``robot-2r-sim --view``, ``simulate(view=True)``).

The plant's :class:`robot_2r.nodes.pacing.Pacer` samples the run in the executor's thread
at most RATE times a second of wall time (a :class:`Frame`: a few floats copied, the
target computed from the trajectory generator's ellipse in effect); a thread of the view's
own draws the latest sample on the page (:mod:`robot_2r.view.page`) and drops the ones it
had no time for. Nothing the page or a browser does holds a step: viser sends to each
browser from its own event loop, and a browser that stalls or leaves only misses frames.
With no browser connected nothing is drawn.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from robot_2r import config as cfg
from robot_2r.model.trajectory import target_floats
from robot_2r.nodes.pacing import Pacer
from robot_2r.view.controls import add_steering
from robot_2r.view.page import DEFAULT_HOST, DEFAULT_PORT, Page, check_port, status_line
from robot_2r.view.scene import Frame

__all__ = ['RATE', 'LiveView', 'ViewSettings']

RATE = 30.0   # frames a second of wall time, at most
LOCAL_HOSTS = ('127.0.0.1', 'localhost', '::1')


@dataclass(frozen=True)
class ViewSettings:
    """How ``simulate(view=...)`` serves its page.

    Attributes:
        host, port: where (127.0.0.1:8080 by default).
        control: steering from the page (parameters, pause, pace); None: only when served
            on this machine alone (127.0.0.1), since anyone who reaches the port could steer.
        pace: lockstep pace, x real time (0: as fast as it goes); free-running, the run
            starts at its real_time_factor instead.
        linger: keep the page up after the last step until Ctrl-C (the stop event).
        paused: start paused: the first step waits for Resume or Step on the page (refused
            by :meth:`check` for a view-only page, which has neither).
    """

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    control: bool | None = None
    pace: float = 1.0
    linger: bool = True
    paused: bool = False

    @property
    def editable(self) -> bool:
        """Whether the page may steer the run."""
        return self.host in LOCAL_HOSTS if self.control is None else bool(self.control)

    def check(self) -> None:
        """Robot2RError (one line) for a port that cannot be served, a bad pace, or a
        view-only page started paused."""
        from robot_2r.errors import Robot2RError
        if not isinstance(self.pace, (int, float)) or not 0.0 <= self.pace <= 1000.0 or math.isnan(self.pace):
            raise Robot2RError(f'view pace: must be 0 (as fast as it goes) to 1000 x real time, got {self.pace!r}')
        if self.paused and not self.editable:
            raise Robot2RError('--view-paused: a view-only page (--view-host beyond 127.0.0.1 without '
                               '--view-control) could never resume the run')
        check_port(self.host, self.port)


class LiveView:
    """The page of one run: served from construction on (before any node starts), fed by
    :meth:`attach` once the nodes are built, closed by :meth:`close`."""

    def __init__(self, settings: ViewSettings, config: cfg.Config, nodes, *, domain_id: int, title: str,
                 quiet: bool = True):
        self.settings = settings
        self.config = config
        self.lockstep = config['plant']['real_time_factor'] == 0.0
        self.page = Page(cfg.arm_parameters(config[cfg.SHARED]), host=settings.host, port=settings.port,
                         title=title)
        rtf = config['plant']['real_time_factor']
        self.pacer = Pacer(pace=settings.pace if self.lockstep else rtf, rate=RATE, on_sample=self._sample)
        self.pacer.paused = settings.paused
        self._latest: Frame | None = None
        self._drawn: Frame | None = None
        self._sources: dict = {}
        self._dt = config[cfg.SHARED]['dt']
        self._done = threading.Event()
        self.finished = False
        self.client, self.run_controls, self.controls = add_steering(
            self.page, self.pacer, config, nodes, domain_id=domain_id, editable=settings.editable, quiet=quiet)
        self._thread = threading.Thread(target=self._draw_loop, name='view-draw', daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address."""
        return self.page.url

    def attach(self, instances: dict) -> None:
        """Feed the page from the run's nodes (in the executor's thread, by the pacer)."""
        self._sources = instances
        self.pacer.attach(instances['plant'])

    def _sample(self, plant) -> None:
        """The pacer's sample: the plant's state at t_k and what answered it (quick)."""
        t = plant.k * self._dt
        tg = self._sources.get('trajectory_generator')
        ce = self._sources.get('contact_emulator')
        ellipse = getattr(tg, 'ellipse', None)
        target = target_floats(t, ellipse)[:2] if ellipse is not None else (math.nan, math.nan)
        started = getattr(plant, '_started_wall', None)
        last = self._latest
        tau = plant.command if plant.command is not None else last.tau if last else (math.nan, math.nan)
        force = plant.force if plant.force is not None else last.force if last else None
        self._latest = Frame(
            k=plant.k, t=t, q=tuple(plant.q), qd=tuple(plant.qd), tau=tau,
            force=force if plant.use_contact else None, target=target, ellipse=ellipse,
            shape=getattr(ce, 'shape', None), wall=time.monotonic() - started if started else 0.0)

    def finish(self, plant=None) -> None:
        """The run is over (the executor has stopped): its last state stays on the page."""
        if plant is not None and plant.started:
            self._sample(plant)
        self.finished = True

    def _state(self) -> str:
        if self.finished:
            return 'finished (Ctrl-C closes the page)'
        if self.pacer.paused:
            return 'paused'
        return 'running' + (f' at {self.pacer.pace:g}x' if self.pacer.pace else '')

    def _draw_loop(self) -> None:
        period = 1.0 / RATE
        seen_clients, shown = 0, ''
        while not self._done.wait(period):
            frame = self._latest
            clients = self.page.clients()
            if frame is None or clients == 0:
                seen_clients = clients
                continue
            rtf = frame.t / frame.wall if frame.wall > 0 else None
            status = status_line(frame, rtf=rtf, state=self._state())
            if frame is self._drawn and clients == seen_clients and status == shown:
                continue   # nothing new: nothing sent
            seen_clients, shown = clients, status
            self.page.show(frame, status, history=frame is not self._drawn)
            self._drawn = frame

    def close(self) -> None:
        """Stop drawing, leave the domain, close the server."""
        self._done.set()
        self._thread.join(timeout=2.0)
        if self.client is not None:
            self.client.close()
        self.page.stop()
