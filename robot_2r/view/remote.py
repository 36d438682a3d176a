"""The view of a run in processes (``robot-2r-sim --view --mode processes``): the plant is
in a process of its own, so the page cannot be fed by its pacer. It is drawn as the outside
watcher draws a run (:class:`robot_2r.view.watcher.Watcher`: best-effort readers, the
configuration from the nodes' parameter services), its parameters steered through the
nodes' ``set_parameters`` services as in-process (:mod:`robot_2r.view.controls`), and its
pause, single step and pace sent to the plant's process over a hidden, latched topic of
the view's own (:class:`RemotePacer`; the plant's side is
:class:`robot_2r.nodes.pacing.Channel`), which the recorder does not record.
"""
from __future__ import annotations

import json
import os
import threading

from robot_2r import config as cfg
from robot_2r.nodes.pacing import PACING_ENV
from robot_2r.view.controls import add_steering
from robot_2r.view.page import Page

__all__ = ['RemotePacer', 'RemoteView']


class RemotePacer:
    """What the page's run controls ask (the interface of :class:`robot_2r.nodes.pacing.Pacer`
    that :func:`robot_2r.view.controls.add_run_controls` drives), kept as the plant's pacer
    keeps it and published, latched, on ``topic`` as ``{"pace", "paused", "steps"}``."""

    def __init__(self, context, topic: str, *, pace: float, paused: bool):
        import rclpy
        from std_msgs.msg import String

        from robot_2r.topics import LATCHED_QOS
        self.pace, self.paused, self.steps = float(pace), bool(paused), 0
        self._string = String
        self._lock = threading.Lock()
        self._node = rclpy.create_node(f'_robot_2r_view_pacing_{os.getpid()}', context=context,
                                       enable_rosout=False, start_parameter_services=False)
        self._pub = self._node.create_publisher(String, topic, LATCHED_QOS)
        self._send()

    def _send(self) -> None:
        self._pub.publish(self._string(data=json.dumps({'pace': self.pace, 'paused': self.paused,
                                                        'steps': self.steps})))

    def set_pace(self, pace: float) -> None:
        """X real time from the plant's next step (0: as fast as it goes)."""
        with self._lock:
            self.pace = max(0.0, float(pace))
            self._send()

    def pause(self) -> None:
        """Hold the plant before its next step."""
        with self._lock:
            self.paused = True
            self._send()

    def resume(self) -> None:
        """Let the plant step again."""
        with self._lock:
            self.paused = False
            self._send()

    def step_once(self) -> None:
        """Paused: one step more; running: pause (as the plant's pacer)."""
        with self._lock:
            if self.paused:
                self.steps += 1
            self.paused = True
            self._send()

    def close(self) -> None:
        """Leave the domain (the plant keeps the last word it had)."""
        self._node.destroy_node()


class RemoteView:
    """The page of one run in processes: served from construction on (before any node
    starts), closed by :meth:`close`; :meth:`plant_environment` is what the plant's process
    needs in its environment to be paced from it."""

    def __init__(self, settings, config: cfg.Config, nodes, *, domain_id: int, title: str, quiet: bool = True):
        from robot_2r.view.watcher import Watcher
        self.settings = settings
        self.lockstep = config['plant']['real_time_factor'] == 0.0
        self.finished = False
        self.topic = f'/_robot_2r_view_{os.getpid()}/pacing'
        self.page = Page(cfg.arm_parameters(config[cfg.SHARED]), host=settings.host, port=settings.port, title=title)
        self.watcher = Watcher(page=self.page, domain_id=domain_id, state=self._state)
        pace = settings.pace if self.lockstep else config['plant']['real_time_factor']
        self.pacer = RemotePacer(self.watcher.context, self.topic, pace=pace, paused=settings.paused)
        self.client, self.run_controls, self.controls = add_steering(
            self.page, self.pacer, config, nodes, domain_id=domain_id, editable=settings.editable, quiet=quiet)

    @property
    def url(self) -> str:
        """The page's address."""
        return self.page.url

    def plant_environment(self) -> dict[str, str]:
        """$ROBOT_2R_PACING for the plant's process: the topic, the pace and pause it starts at."""
        return {PACING_ENV: json.dumps({'topic': self.topic, 'pace': self.pacer.pace, 'paused': self.pacer.paused})}

    def _state(self) -> str:
        if self.finished:
            return 'finished (Ctrl-C closes the page)'
        if self.pacer.paused:
            return 'paused'
        return 'running' + (f' at {self.pacer.pace:g}x' if self.pacer.pace else '')

    def finish(self) -> None:
        """The run is over: the page says so under the last state it heard."""
        self.finished = True

    def close(self) -> None:
        """Leave the domain, close the page."""
        if self.client is not None:
            self.client.close()
        self.pacer.close()
        self.watcher.close()
