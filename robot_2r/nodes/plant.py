"""plant: the arm's dynamics. Publishes /clock and /joint_states, applies /effort_command
(and /contact/wrench) held over each step (docs/design.md section 4); with contact, also J^T F
on /plant/external_effort unless publish_diagnostics is false.

Lockstep (real_time_factor 0): publish /clock = t_k and the state stamped t_k, wait for the
command (and the wrench, with use_contact) stamped t_k, integrate to t_k+1, repeat. A message
stamped anything but the awaited t_k, malformed, or from a publisher other than the one its
input is bound to (robot_2r.nodes.binding), is dropped and counted, never applied.
Free-running (real_time_factor > 0): a wall-clock timer steps at dt / factor, applying the
latest valid command. Until the first command arrives the arm is held (tau = N(q) -
watchdog_damping qd: gravity compensated, joints braked), counted as held steps; from the
first command on, the watchdog holds it the same way whenever no command arrived for
watchdog_timeout s, and says so. The plant also measures how far it falls behind the wall
clock: step k is due k dt / factor after the start; the worst lag is in its summary.
"""
from __future__ import annotations

import json
import os
import time
from math import isfinite

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from robot_2r import config as cfg
from robot_2r import topics, wire
from robot_2r.arguments import writable_file
from robot_2r.errors import Robot2RError
from robot_2r.model.closed_loop import PlantSettings, plant_step_floats, safe_torque
from robot_2r.model.simtime import step_ns
from robot_2r.nodes.acks import AckPacer
from robot_2r.nodes.base import SuiteNode, run
from robot_2r.nodes.binding import Binding
from robot_2r.nodes.common import Rejections, StepClock, declare_parameters
from robot_2r.nodes.first_step import FirstDelivery
from robot_2r.nodes.live import LiveParameters
from robot_2r.nodes.readiness import Readiness
from robot_2r.topics import DATA_QOS, DATA_WRITER_QOS, LATCHED_QOS, READY_QOS, READY_TOPIC

NODE_NAME = 'plant'
PROGRESS_PERIOD = 2.0  # s of wall time between progress files (robot-2r-sim shows them)
RESEND_FIRST = 0.05    # s of wall time without a first answer before t_0 is announced again
RESEND_AFTER = 1.0     # s of wall time without an answer before a later step is announced again
READY_HOLD = 0.03      # s of wall time the graph must look ready before the first step
# (none for a plant re-initialised in place with its suite, robot_2r.nodes.reset: the
# graph it looks at is the last run's, every endpoint matched, nothing to discover)
RECORDER_WINDOW = 8    # steps the plant may run ahead of the recorder's reported progress
# Started on its own, told of no node to expect, the plant gives discovery longer to show
# every reader (two announcement periods of the Fast DDS profile, robot_2r/fastdds.py).
READY_HOLD_ALONE = 1.0
FASTEST = 1000.0       # x real time of the free-running timer at pace 0, as fast as it goes (the factor's highest)
# The saturation warning's throttle clock, one for every plant: rclpy keeps a log call's
# filter arguments per call site and refuses other ones later, so a plant re-initialised in
# place (a warm run, robot_2r.run.warm) must pass the same clock, not a new one of its own.
_THROTTLE_CLOCK = RosClock(clock_type=ClockType.STEADY_TIME)


def plant_settings(p: dict) -> PlantSettings:
    """The model's PlantSettings of the plant's flat parameters."""
    return PlantSettings(
        arm=cfg.arm_parameters(p), dt_ns=step_ns(p['dt']), substeps=p['substeps'],
        friction=np.array(p['friction'], dtype=float).reshape(2, 2),
        torque_limit=np.array(p['torque_limit'], dtype=float))


def _pair(values) -> tuple[float, float]:
    return float(values[0]), float(values[1])


class Plant(SuiteNode):
    """The simulated arm. ``finished`` turns true when ``duration`` is reached; ``failure``
    holds a one-line reason when the run cannot go on (a stalled peer, say)."""

    NODE_NAME = NODE_NAME
    LINGER = True  # as a process, keep publishers alive after the last step until stopped

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(context=context, parameter_overrides=parameter_overrides)
        p = declare_parameters(self, NODE_NAME)
        self.params = p
        self.step_clock = StepClock(self)
        self.settings = plant_settings(p)
        self.live = LiveParameters(self, NODE_NAME, p, plant_settings)
        self.use_contact = p['use_contact']
        self.rtf = p['real_time_factor']
        self.steps_total = round(p['duration'] * 1e9) // self.settings.dt_ns if p['duration'] > 0 else None
        # Standalone (ros2 run) the plant exits once done and acknowledged; under
        # robot-2r-sim (summary_path set) it lingers until stopped, writers alive.
        self.LINGER = bool(p['summary_path'])
        if p['summary_path']:
            writable_file('plant.summary_path', p['summary_path'])

        # The state and what was applied over the last step, as float pairs (the step's
        # arithmetic is on floats: robot_2r.model.closed_loop.plant_step_floats); the
        # properties q, qd, applied, applied_ext give them as arrays.
        self._q = _pair(p['initial_position'])
        self._qd = _pair(p['initial_velocity'])
        self.k = 0
        self._applied = self._ext = (0.0, 0.0)
        self.command: tuple[float, float] | None = None   # (tau1, tau2) N m for the awaited step
        self.force: tuple[float, float] | None = None     # (fx, fy) N for the awaited step
        self.saturated_steps = 0
        self.watchdog_steps = 0
        self.watchdog_active = False
        self.held_steps = 0      # free-running, before the first command: held, not the watchdog
        self.worst_lag = 0.0     # free-running: s of wall time the latest step was late, at worst
        self.started = False
        self._steady = RosClock(clock_type=ClockType.STEADY_TIME)
        self._last_progress = time.monotonic()
        self._last_command_wall = None
        self._started_wall = self._finished_wall = None
        self._next_progress = 0.0
        self._last_resend = 0.0
        self._resent_ns = -1
        self._answered = False  # any input accepted yet (fast re-announcements until then)
        self._ready_since: float | None = None
        self.waiting_for: str | None = 'the ROS graph'
        self.first: FirstDelivery | None = None  # lockstep, until t_1: the bag must hold t_0 first
        self._first_held = False  # t_0 answered, held until the bag holds t_0 (announced every RESEND_FIRST s)
        self.resends = 0
        self.pacer = None   # robot_2r.nodes.pacing.Pacer: pause, step and pace (robot-2r-sim --view)
        self._retired = None   # free-running: the timer a new pace replaced, destroyed at the next step
        self._lag_from = None   # free-running, from the start: (wall s, step, x) the lag counts from; None: none
        self.pace_asked = self.rtf   # free-running: the factor asked now (the view's Pace changes it; 0: as fast as it goes)
        self.pace_changes = 0

        self.rejections = Rejections(self)
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, DATA_WRITER_QOS)
        self.pub_state = self.create_publisher(JointState, topics.JOINT_STATES, DATA_WRITER_QOS)
        self.pub_ext = (self.create_publisher(JointState, topics.EXTERNAL_EFFORT, DATA_WRITER_QOS)
                        if self.use_contact and self.params['publish_diagnostics'] else None)
        # Hot-path topics travel as raw CDR (see conversions): decoded and checked here,
        # from the one publisher each input is bound to (robot_2r.nodes.binding).
        # each binding announced as it is made: the recorder, in lockstep, follows it
        self.pub_bindings = self.create_publisher(String, topics.BINDINGS_TOPIC, LATCHED_QOS)
        self.binding = Binding(self, self.rejections, on_ambiguous=self.on_ambiguous_input,
                               on_bind=self._announce_binding)
        self._inputs = [self.binding.subscribe(JointState, topics.EFFORT_COMMAND, self.on_command, DATA_QOS)]
        if self.use_contact:
            self._inputs.append(self.binding.subscribe(WrenchStamped, topics.CONTACT_WRENCH, self.on_wrench,
                                                       DATA_QOS))
        # wait_for_readers: every EVERY steps the next waits for the readers' acknowledgements
        self.acks = AckPacer(self, [self.pub_clock, self.pub_state] + ([self.pub_ext] if self.pub_ext else []),
                             self.settings.dt_ns) if p['wait_for_readers'] and self.rtf == 0.0 else None
        self._acking = False
        self.ready = Readiness(self, inputs=self._inputs, publishers=[self.pub_clock, self.pub_state] + (
            [self.pub_ext] if self.pub_ext else []), state=self.pub_state, expect_nodes=p['expect_nodes'],
            lockstep=self.rtf == 0.0, rejections=self.rejections)
        self.create_subscription(String, READY_TOPIC, self.on_ready_report, READY_QOS)
        # The recorder's progress: from its first report on, a lockstep step waits while the
        # recorder is more than RECORDER_WINDOW steps behind (none without a recorder).
        self._recorded_ns = -1
        self._held = False
        self.create_subscription(Clock, topics.RECORDED_TOPIC, self.on_recorded, DATA_QOS, raw=True)
        self._start_deadline = time.monotonic() + p['start_timeout']
        self._poll = self.create_timer(0.01, self.poll, clock=self._steady)

    @property
    def q(self) -> np.ndarray:
        """Joint angles (rad) at t_k."""
        return np.array(self._q)

    @property
    def qd(self) -> np.ndarray:
        """Joint rates (rad/s) at t_k."""
        return np.array(self._qd)

    @property
    def applied(self) -> np.ndarray:
        """The actuator torque (N m) applied over the step ending at t_k."""
        return np.array(self._applied)

    @property
    def applied_ext(self) -> np.ndarray:
        """The external torque J^T F (N m) applied over the step ending at t_k."""
        return np.array(self._ext)

    # --- start-up handshake and watchdogs ------------------------------------------------
    @property
    def reports(self) -> dict[str, dict]:
        """The latest readiness report of each node, by name (until the first step)."""
        return self.ready.reports

    def readiness(self) -> str | None:
        """What the first step still waits for (None: ready): :meth:`Readiness.waiting_for`."""
        return self.ready.waiting_for()

    def on_ready_report(self, msg) -> None:
        """A node's readiness report; re-initialised in place (no hold), the first step may
        go at once rather than at the next poll."""
        self.ready.on_report(msg)
        if self.reinitialised and not self.started and not self.finished:
            self.try_start(time.monotonic())

    def poll(self) -> None:
        now = time.monotonic()
        if self.started and not self.finished and now >= self._next_progress:
            self._next_progress = now + PROGRESS_PERIOD
            self.write_progress()
        if not self.started:
            if not self.finished:  # a start-up failure is final: no second look, no late start
                self.try_start(now)
            return
        if self.first is not None:
            self.try_step()  # the recorder's report that the bag holds t_0 may be in
        wait = RESEND_FIRST if not self._answered or self._first_held else RESEND_AFTER
        paused = self.pacer is not None and self.pacer.holding
        if paused:
            self._last_progress = now   # paused: no answer is awaited
        if self.rtf == 0.0 and not self.finished and not self._held and not self._acking and not paused \
                and now - self._last_progress > wait \
                and now - self._last_resend > wait:
            self.resend_state(wait)
        if self.rtf == 0.0 and self.params['stall_timeout'] > 0 and not self.finished \
                and now - self._last_progress > self.params['stall_timeout']:
            waiting = 'the recorder' if self._held else 'effort_command' if self.command is None else \
                'contact wrench' if self.use_contact and self.force is None else self.waiting_for
            self.fail(f'stalled at t = {self.k * self.settings.dt:.3f} s waiting for {waiting} '
                      f'for {self.params["stall_timeout"]:g} s')

    def try_start(self, now: float) -> None:
        """Start once the graph has looked ready for READY_HOLD s; fail after start_timeout."""
        waiting = self.readiness()
        if waiting != self.waiting_for:
            self.waiting_for = waiting
            self._ready_since = now if waiting is None else None
            if waiting is not None:
                self.get_logger().info(f'waiting for {waiting}')
        hold = READY_HOLD_ALONE if not self.ready.expect_nodes else 0.0 if self.reinitialised else READY_HOLD
        if waiting is None and now - self._ready_since >= hold:
            self.start()
        elif now > self._start_deadline:
            self.fail(f'start-up: still waiting for {waiting or "the ROS graph"} after '
                      f'{self.params["start_timeout"]:g} s')

    def fail(self, reason: str) -> None:
        self.failure = reason
        self.get_logger().error(reason)
        self.finish()

    def write_progress(self) -> None:
        """With summary_path set, <summary_path>.progress holds how far the run has got:
        robot-2r-sim, in another process, shows it as the run's progress."""
        if not self.params['summary_path']:
            return
        wall = time.monotonic() - self._started_wall
        path = self.params['summary_path'] + '.progress'
        with open(path + '.tmp', 'w') as f:
            json.dump({'steps': self.k, 'sim_time': self.k * self.settings.dt, 'wall_time': wall,
                       'pace_asked': self.pace_asked, 'lag': self.lag()}, f)
        os.replace(path + '.tmp', path)

    def finish(self) -> None:
        """Stop stepping; write the summary file (robot-2r-sim waits for it)."""
        if self.finished:
            return
        self._finished_wall = time.monotonic()
        summary = self.summary()
        self.get_logger().info(f'done: {summary["steps"]} steps ({summary["sim_time"]:.3f} s simulated) in '
                               f'{summary["wall_time"]:.3f} s of wall time from the first step')
        self.mark_finished()
        if self.params['summary_path']:
            tmp = self.params['summary_path'] + '.tmp'
            with open(tmp, 'w') as f:
                json.dump(self.summary(), f)
            os.replace(tmp, self.params['summary_path'])

    def _announce_binding(self, topic: str, gid: bytes) -> None:
        """Say on topics.BINDINGS_TOPIC (latched, every binding so far) which publisher
        ``topic`` is bound to: the recorder binds it to the same one."""
        bound = {t: g.hex() for t, g in self.binding.bound.items()}
        self.pub_bindings.publish(String(data=json.dumps({'bound': bound})))

    def start(self) -> None:
        self.started = True
        self.waiting_for = None
        self._started_wall = time.monotonic()
        if self.rtf == 0.0:  # every input's writer is matched: only those can be bound
            self.binding.freeze()
            self.first = FirstDelivery(self, self.reports, published=[p.topic_name for p in self.publishers],
                                       inputs=[sub.topic_name for sub in self._inputs])
        self.reports.clear()
        self._last_progress = time.monotonic()
        if self.rtf > 0.0:
            self._pace = self.create_timer(self.settings.dt / self.rtf, self.free_step, clock=self._steady)
            self._lag_from = (self._started_wall, 0, self.rtf)
        self.publish_state()

    # --- lockstep ------------------------------------------------------------------------
    @property
    def stamp_ns(self) -> int:
        return self.k * self.settings.dt_ns

    def publish_state(self, *, clock: bool = True) -> None:
        ns = self.k * self.settings.dt_ns
        self.step_clock.set(ns)
        if clock:
            self.pub_clock.publish(wire.encode_clock(ns))
        self.pub_state.publish(wire.encode_state(ns, *self._q, *self._qd, *self._applied))
        if self.pub_ext is not None:
            self.pub_ext.publish(wire.EFFORT.encode_floats(ns, *self._ext))

    def resend_state(self, after: float) -> None:
        """Announce the awaited step again, ``after`` s without an answer. A reader that
        matched a writer a moment too late misses the writer's first samples (reliable,
        volatile DDS): t_0 is announced again every RESEND_FIRST s until a first answer
        comes, a later step after RESEND_AFTER s. Every node answers a repeat of its latest
        stamp with its answer again, the plant takes one answer per step and the recorder
        keeps one message per step, so a resend changes no recorded message."""
        self._last_resend = time.monotonic()
        self._resent_ns = self.stamp_ns
        self.resends += 1
        if self._answered and not self._first_held:
            self.get_logger().warning(f'no answer for t = {self.k * self.settings.dt:.3f} s after '
                                      f'{after:g} s; announcing it again')
        self.publish_state()

    def _accept(self, topic: str, ns: int, slot_full: bool) -> bool:
        if not self.started:  # it answers no state of ours: t_0 is not even published yet
            self.rejections.reject(topic, 'received before the first step')
            return False
        if self.rtf == 0.0 and ns == self._resent_ns and (ns < self.stamp_ns or slot_full):
            return False  # the second answer to a step announced twice: expected, ignored
        if self.rtf == 0.0 and ns != self.stamp_ns:
            when = 'past' if ns < self.stamp_ns else 'future'
            self.rejections.reject(topic, f'stamp {ns} ns from the {when}, awaiting {self.stamp_ns} ns')
            return False
        if self.rtf == 0.0 and slot_full:
            self.rejections.reject(topic, f'second message for {ns} ns')
            return False
        return True

    def _take(self, topic: str, read, data: bytes, slot_full: bool) -> tuple[float, float] | None:
        """Decode and check one input for the awaited step: its pair of floats, or None
        (counted) if refused."""
        if self.finished:
            return None
        try:
            ns, a, b = read(data)
        except Robot2RError as err:
            self.rejections.reject(topic, str(err))
            return None
        if not self._accept(topic, ns, slot_full):
            return None
        self._answered = True
        return a, b

    def on_ambiguous_input(self, reason: str) -> None:
        """Jazzy: a message on an input whose publisher cannot be told (binding). In
        lockstep the run stops, in one line; free-running, the watchdog holds the arm."""
        if self.rtf == 0.0 and not self.finished:
            self.fail(f'stopped: {reason}')

    def on_command(self, data: bytes) -> bool:
        """Take a command for the awaited step (True) or refuse it (False, counted)."""
        tau = self._take(topics.EFFORT_COMMAND, wire.read_effort_floats, data, self.command is not None)
        if tau is None:
            return False
        self.command = tau
        self._last_command_wall = time.monotonic()
        if self.rtf == 0.0:
            self.try_step()
        return True

    def on_wrench(self, data: bytes) -> bool:
        """Take a contact force for the awaited step (True) or refuse it (False, counted)."""
        force = self._take(topics.CONTACT_WRENCH, wire.read_force_floats, data, self.force is not None)
        if force is None:
            return False
        self.force = force
        if self.rtf == 0.0:
            self.try_step()
        return True

    def on_recorded(self, data: bytes) -> None:
        try:
            self._recorded_ns = wire.decode_clock(data)
        except Robot2RError as err:
            self.rejections.reject(topics.RECORDED_TOPIC, str(err))
            return
        if self._held:
            self._held = False
            self.try_step()

    def try_step(self) -> None:
        if self.command is None or (self.use_contact and self.force is None):
            return
        if self.first is not None and self.hold_first():
            return
        if self.acks is not None and self.acks.due(self.stamp_ns + self.settings.dt_ns) and self.hold_for_readers():
            return
        if self._recorded_ns >= 0 and self.stamp_ns - self._recorded_ns > RECORDER_WINDOW * self.settings.dt_ns:
            self._held = True  # the recorder's next report steps it
            return
        if self.pacer is not None and self.pacer.hold(self):
            return  # paused: the pacer steps it on resume
        self.advance(self.command, self.force)
        self.command = None
        self.force = None

    def hold_first(self) -> bool:
        """Whether t_0 is held (announced again every RESEND_FIRST s) until the recorder
        holds t_0 of every topic of the run (robot_2r.nodes.first_step)."""
        waiting = self.first.waiting_for()
        self._first_held = waiting is not None
        if waiting is None:
            self.first = self.waiting_for = None
            return False
        if waiting != self.waiting_for:
            self.waiting_for = waiting
            self.get_logger().info(f'waiting for {waiting}')
        return True

    def hold_for_readers(self) -> bool:
        """wait_for_readers: whether the next step waits until every reader has acknowledged
        all the plant wrote (robot_2r.nodes.acks); it is then taken once they have."""
        topic = self.acks.unacknowledged()
        self._acking = topic is not None
        if topic is not None:
            self.waiting_for = f'the readers of {topic} to acknowledge its samples'
            self.acks.hold(lambda: None if self.finished else self.try_step())
        return self._acking

    def _take_live(self) -> None:
        """A live change (torque_limit, friction, watchdog_*) from this step (t_k) on."""
        settings = self.live.take(self.stamp_ns)
        if settings is not None:
            self.settings = settings
            self.params = {**self.params, **self.live.values}

    def advance(self, tau, force) -> None:
        """Step from t_k to t_k+1 under the command ``tau`` (a pair, N m) and the contact
        force ``force`` (a pair, N, or None), held over the step; publish the next state."""
        if self.live.armed:
            self._take_live()
        last = self.steps_total is not None and self.k + 1 >= self.steps_total
        if not last:
            # The target at t_k+1 does not depend on the state: announcing the time before
            # integrating lets the trajectory generator (another process, perhaps) work
            # while the plant does. /clock still precedes the state it belongs to.
            self.pub_clock.publish(wire.encode_clock((self.k + 1) * self.settings.dt_ns))
        q1, q2 = self._q
        qd1, qd2 = self._qd
        q1, q2, qd1, qd2, a1, a2, e1, e2, saturated = plant_step_floats(
            q1, q2, qd1, qd2, float(tau[0]), float(tau[1]),
            None if force is None else (float(force[0]), float(force[1])), self.settings)
        self._q, self._qd, self._applied, self._ext = (q1, q2), (qd1, qd2), (a1, a2), (e1, e2)
        if saturated:
            self.saturated_steps += 1
            self.get_logger().warning(
                f'command saturated to the torque limit {self.params["torque_limit"]} N m '
                f'({self.saturated_steps} steps so far)', throttle_duration_sec=1.0,
                throttle_time_source_type=_THROTTLE_CLOCK)
        if not (isfinite(q1) and isfinite(q2) and isfinite(qd1) and isfinite(qd2)):
            self.fail(f'state not finite at t = {(self.k + 1) * self.settings.dt:.3f} s')
            return
        self.k += 1
        self._last_progress = time.monotonic()
        if last:
            self.finish()
            return
        self.publish_state(clock=False)

    # --- free-running --------------------------------------------------------------------
    def repace(self, factor: float) -> None:
        """Free-running: step at ``factor`` x real time from now on (the pacer's, in the
        executor's thread; 0: as fast as it goes, FASTEST x): the timer is made again at
        dt / factor (the one running is cancelled, and destroyed at the new one's first
        step), and the lag behind the wall clock is counted from this step at that factor
        (none at 0)."""
        period_ns = max(1, round(self.settings.dt_ns / (factor or FASTEST)))
        if period_ns != self._pace.timer_period_ns:
            self._pace.cancel()
            self._retired = self._pace
            self._pace = self.create_timer(period_ns * 1e-9, self.free_step, clock=self._steady)
        self._lag_from = (time.monotonic(), self.k, factor) if factor > 0.0 else None
        self.pace_asked = factor
        self.pace_changes += 1

    def lag(self) -> float:
        """Free-running: s of wall time the run is behind the pace asked now, counted from the
        last change of pace (0 in lockstep, before the start, or as fast as it goes)."""
        return self._behind(time.monotonic(), self.k)

    def _behind(self, now: float, steps: int) -> float:
        """How late ``steps`` steps are at ``now`` for the pace asked, in s of wall time
        (``_lag_from``; 0 without one)."""
        if self._lag_from is None:
            return 0.0
        wall0, k0, factor = self._lag_from
        return now - wall0 - (steps - k0) * self.settings.dt / factor

    def free_step(self) -> None:
        if self._retired is not None:
            self.destroy_timer(self._retired)
            self._retired = None
        if self.finished or (self.pacer is not None and self.pacer.hold(self)):
            return
        if self.live.armed:
            self._take_live()
        now = time.monotonic()
        self.worst_lag = max(self.worst_lag, self._behind(now, self.k + 1))   # the step it takes now
        first = self._last_command_wall is None   # the watchdog arms at the first command
        stale = not first and now - self._last_command_wall > self.params['watchdog_timeout']
        if stale and not self.watchdog_active:
            self.get_logger().error(
                f'watchdog: no command for {self.params["watchdog_timeout"]:g} s; holding the arm '
                'against gravity and braking the joints until commands return')
        elif not stale and self.watchdog_active:
            self.get_logger().info('watchdog: commands are back')
        self.watchdog_active = stale
        self.watchdog_steps += stale
        self.held_steps += first
        if first or stale:
            tau = safe_torque(self.q, self.qd, self.settings.arm, self.params['watchdog_damping'])
        else:
            tau = self.command
        self.advance(tau, self.force if self.use_contact else None)

    def summary(self) -> dict:
        wall = (self._finished_wall or time.monotonic()) - self._started_wall if self.started else 0.0
        return {'steps': self.k, 'sim_time': self.k * self.settings.dt, 'wall_time': wall,
                'rejected': dict(self.rejections.counts), 'saturated_steps': self.saturated_steps,
                'watchdog_steps': self.watchdog_steps, 'held_steps': self.held_steps,
                'worst_lag': self.worst_lag, 'real_time_factor': self.rtf,
                'pace_asked': self.pace_asked, 'pace_changes': self.pace_changes,
                'resends': self.resends, 'failure': self.failure,
                'strangers': self.binding.count,
                'q': list(self._q), 'qd': list(self._qd)}

    def close(self) -> None:
        """On the way out (its publishers are flushed by the node runner)."""
        if not self.finished:  # stopped early (a signal): still say how far it got
            self.finish()


def main(argv=None) -> int:
    from robot_2r.nodes.pacing import steered
    return run(steered(Plant), argv)


if __name__ == '__main__':
    raise SystemExit(main())
