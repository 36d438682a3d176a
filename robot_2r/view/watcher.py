"""The outside watcher (``ROS_DOMAIN_ID=N robot-2r-view``): the page of a run on a domain,
heard as an outside node that only watches.

It subscribes best effort, depth 1, to /joint_states, /target_pose, /effort_command and
/contact/wrench (a best-effort reader never holds a writer, so the run is never slowed or
stalled by it; an in-process run does write those topics to DDS once a reader outside it
is matched), and reliably to /robot_2r/parameter_changes (its writers keep their last
WRITER_DEPTH records and never wait for a reader: this reader holds nothing either).

The run's configuration is read from the live nodes themselves, over their
``get_parameters`` services (:class:`ConfigReader`): the link lengths from /plant, the
ellipse from /trajectory_generator, the object from /contact_emulator; a node never seen
on the graph is not drawn, one that left it (a finished run) stays drawn as it last was. A node is read again when it appears on the graph (a new run on
the domain), when /robot_2r/parameter_changes says one of its drawn parameters took
effect, and every REREAD s in any case. The page shows the latest sample at most RATE
times a second, and only while a browser is connected; until a state is heard, its status
line says so (a best-effort reader that matched the plant after it published t_0 of a run
paused there hears the first state after the next step).
"""
from __future__ import annotations

import json
import math
import os
import threading
import time
from collections.abc import Callable

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError

__all__ = ['ARM_WAIT', 'READS', 'ConfigReader', 'Watcher']

RATE = 30.0          # frames a second of wall time, at most
READ_TIMEOUT = 5.0   # s of wall time a node has to answer a get_parameters
GRAPH_PERIOD = 1.0   # s of wall time between two looks at which nodes are on the graph
REREAD = 5.0         # s of wall time after which a node on the graph is read again, changed or not
ARM_WAIT = 3.0       # s of wall time the state waits for /plant's link lengths before the defaults draw it
READS = {   # node -> the parameters the page draws from
    'plant': tuple(s.name for s in cfg.ARM) + ('dt',),
    'trajectory_generator': ('ax', 'ay', 'f', 'bx', 'by'),
    'contact_emulator': ('shape', 'point', 'normal', 'center', 'half_extents', 'radius'),
}


class ConfigReader:
    """The drawn parameters of the run's nodes, read over their ``get_parameters``
    services from ``node`` (an rclpy node spun by the caller's thread).

    Attributes:
        values: {node: {name: value}} of each node read (a node that left the graph keeps
            its last values).
    """

    def __init__(self, node):
        from rclpy.parameter_client import AsyncParameterClient
        self.node = node
        self.values: dict[str, dict] = {}
        self._clients = {name: AsyncParameterClient(node, '/' + name) for name in READS}
        self._pending: dict[str, tuple[object, float]] = {}   # node -> (future, deadline)
        self._stale: set[str] = set(READS)                    # nodes to (re)read when reachable
        self._present: set[str] = set()
        self._next_graph = 0.0
        self._next_reread = time.monotonic() + REREAD

    def changed(self, data: str) -> None:
        """A /robot_2r/parameter_changes record: its node is read again if it is drawn from it."""
        try:
            record = json.loads(data)
            node, name = record['node'], record['name']
        except (ValueError, TypeError, KeyError):
            return   # not a change record of the suite's: ignored
        if name in READS.get(node, ()):
            self._stale.add(node)

    def poll(self) -> bool:
        """Look at the graph (every GRAPH_PERIOD s), ask the nodes to read, take their
        answers; True when what is drawn changed."""
        now = time.monotonic()
        changed = False
        if now >= self._next_graph:
            self._next_graph = now + GRAPH_PERIOD
            names = {n for n, ns in self.node.get_node_names_and_namespaces() if ns == '/'}
            present = names & set(READS)
            # a node (back) on the graph is read; one that left keeps what it last said (the
            # page keeps a finished run's last state, and draws it as that run had it)
            self._stale |= present - self._present
            self._present = present
        if now >= self._next_reread:
            self._next_reread = now + REREAD
            self._stale |= self._present
        for name in sorted(self._stale & self._present):
            if name not in self._pending and self._clients[name].services_are_ready():
                self._stale.discard(name)
                self._pending[name] = (self._clients[name].get_parameters(list(READS[name])), now + READ_TIMEOUT)
        for name, (future, deadline) in list(self._pending.items()):
            if future.done():
                del self._pending[name]
                changed |= self._take(name, future)
            elif now > deadline:
                del self._pending[name]
                self._stale.add(name)   # asked again
        return changed

    def _take(self, name: str, future) -> bool:
        from rclpy.parameter import parameter_value_to_python

        from robot_2r.nodes.live import plain
        if future.exception() is not None:
            self._stale.add(name)
            return False
        values = [plain(parameter_value_to_python(v)) for v in future.result().values]
        if len(values) != len(READS[name]) or any(v is None for v in values):
            return False   # not the suite's node: not drawn
        read = dict(zip(READS[name], values))
        if self.values.get(name) == read:
            return False
        self.values[name] = read
        return True

    def arm(self):
        """The arm's parameters of /plant; None until read."""
        values = self.values.get('plant')
        return cfg.arm_parameters(values) if values else None

    def ellipse(self):
        """The target ellipse of /trajectory_generator; None when not read."""
        values = self.values.get('trajectory_generator')
        return cfg.ellipse(values) if values else None

    def shape(self):
        """The object of /contact_emulator; None when not read (or not a valid object)."""
        values = self.values.get('contact_emulator')
        if not values:
            return None
        try:
            return cfg.contact_shape(values)
        except Robot2RError:
            return None


class Watcher:
    """The page of the run on a domain (module doc): served from construction on, fed by a
    thread of its own, closed by :meth:`close`.

    Args:
        host, port: where to serve a page of its own (robot-2r-view).
        page: a page to draw on instead (the view of a run in processes, robot_2r.view.remote).
        domain_id: the domain; default ROS_DOMAIN_ID.
        state: () -> the run's state for the status line (default: 'watching ROS_DOMAIN_ID=N').

    Attributes:
        context: its rclpy Context, on the run's domain.
    """

    def __init__(self, *, host: str = '', port: int = 0, page=None, domain_id: int | None = None,
                 state: Callable[[], str] | None = None):
        from robot_2r.domain import user_context
        from robot_2r.view.page import Page
        self.domain = os.environ['ROS_DOMAIN_ID'] if domain_id is None else str(domain_id)
        self.page = page if page is not None else Page(
            cfg.arm_parameters(cfg.defaults()[cfg.SHARED]), host=host, port=port,
            title=f'robot_2r: ROS_DOMAIN_ID={self.domain}')
        self.state = state or (lambda: f'watching ROS_DOMAIN_ID={self.domain}')
        try:
            self.context, _ = user_context(domain_id)   # here: a failure is one line, not a thread's traceback
        except Robot2RError:
            self.page.stop()
            raise
        self.latest: dict[str, bytes] = {}
        self.reader: ConfigReader | None = None
        self._first_state = None   # wall time the first state came
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._main, name='view-watcher', daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address."""
        return self.page.url

    def _subscribe(self, node) -> None:
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from robot_2r import topics
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        for msg_type, topic in ((JointState, topics.JOINT_STATES), (PoseStamped, topics.TARGET_POSE),
                                (JointState, topics.EFFORT_COMMAND), (WrenchStamped, topics.CONTACT_WRENCH)):
            node.create_subscription(msg_type, topic, lambda data, t=topic: self.latest.__setitem__(t, data), qos,
                                     raw=True)
        # reliable, so that a change is not lost to a busy socket: the change records' writers
        # keep their last WRITER_DEPTH and never wait for a reader, so this one holds nothing
        changes = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(String, topics.PARAMETER_CHANGES, lambda msg: self.reader.changed(msg.data),
                                 changes)

    def _main(self) -> None:
        import rclpy

        from robot_2r import topics
        from robot_2r.nodes.base import make_executor
        context = self.context
        node = rclpy.create_node(f'_robot_2r_view_watcher_{os.getpid()}', context=context, enable_rosout=False,
                                 start_parameter_services=False)
        self.reader = ConfigReader(node)
        self._subscribe(node)
        executor = make_executor(context)
        executor.add_node(node)
        last, next_frame = (None, ''), 0.0
        try:
            while not self._done.is_set():
                executor.spin_once(timeout_sec=1.0 / RATE)
                config_changed = self.reader.poll()
                shown = (self.latest.get(topics.JOINT_STATES), self.state())
                now = time.monotonic()
                if (shown != last or config_changed) and now >= next_frame and self.page.clients():
                    if self._show(shown[1], history=shown[0] != last[0]):
                        last, next_frame = shown, now + 1.0 / RATE
                    elif shown[0] is None and shown[1] != last[1]:   # no state heard yet: the run's state alone
                        self.page.status.content = f'{shown[1]} · no state heard yet'
                        last = (None, shown[1])
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.try_shutdown(context=context)
            context.destroy()

    def _arm_ready(self) -> bool:
        """Whether the state can be drawn: /plant's link lengths are read, or it has not
        answered for ARM_WAIT s since the first state (the defaults' then, said so)."""
        arm = self.reader.arm()
        if arm is not None:
            self.page.arm = arm
            return True
        if self._first_state is None:
            self._first_state = time.monotonic()
        return time.monotonic() - self._first_state > ARM_WAIT

    def _show(self, state: str, *, history: bool = True) -> bool:
        """Draw the latest sample, ``state`` on the status line (``history`` False: a state
        drawn before, not added to the trace and plots again); False when there is none to
        draw yet."""
        from robot_2r import topics, wire
        from robot_2r.model.simtime import step_ns
        from robot_2r.view.scene import Frame
        nan2 = (math.nan, math.nan)
        if topics.JOINT_STATES not in self.latest or not self._arm_ready():
            return False
        try:
            ns, q1, q2, qd1, qd2 = wire.read_state_floats(self.latest[topics.JOINT_STATES])
            pose = self.latest.get(topics.TARGET_POSE)
            target = wire.read_point_floats(pose)[1:] if pose is not None else nan2
            command = self.latest.get(topics.EFFORT_COMMAND)
            tau = wire.read_effort_floats(command)[1:] if command is not None else nan2
            wrench = self.latest.get(topics.CONTACT_WRENCH)
            force = wire.read_force_floats(wrench)[1:] if wrench is not None else None
        except Robot2RError:
            return False   # a malformed or foreign sample: not drawn
        plant = self.reader.values.get('plant')
        try:
            k = ns // step_ns(plant['dt']) if plant else -1
        except (ValueError, TypeError):
            k = -1
        frame = Frame(k=k, t=ns * 1e-9, q=(q1, q2), qd=(qd1, qd2), tau=tau,
                      force=force, target=target, ellipse=self.reader.ellipse(), shape=self.reader.shape())
        note = '' if 'plant' in self.reader.values else ' · link lengths: the defaults (/plant not read)'
        step = f' · step {k}' if k >= 0 else ''
        self.page.show(frame, f't = {frame.t:.3f} s{step} · {state}{note}', history=history)
        return True

    def close(self) -> None:
        """Stop watching, leave the domain, close the page."""
        self._done.set()
        self._thread.join(timeout=3.0)
        self.page.stop()
