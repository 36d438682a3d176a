"""The plant's pacing hook: pause, single step and a pace for a lockstep run, and a sampler
that hands the state to a watcher (the browser view, robot_2r.view) at most ``rate`` times
a second of wall time. The plant calls :meth:`Pacer.hold` once before each step; with no
pacer (``plant.pacer is None``, every run without ``--view``) it pays one attribute test.

Lockstep stays lockstep: the plant still waits for every answer, and a pacer only delays
when the next step is taken, so the messages, and the bag, are the unpaced run's.

* Pace ``x`` (> 0): step k + 1 is taken no earlier than ``k dt / x`` s of wall time after
  the pace was set (a short sleep in the executor, at most one step's worth); a run that
  falls behind (a slow machine, a pause) starts counting again from where it is. 0: as
  fast as it goes.
* Pause: :meth:`hold` answers True and the plant returns without stepping, its executor
  free (its parameter services still answer); :meth:`resume` or :meth:`step_once`, from
  any thread, only set flags: a steady timer of the plant's, running only while a step is
  held, looks at them every WAKE s and has the plant take the step it held (the events
  executor has no guard conditions, and timers are reset only from its own thread).
  Free-running (``real_time_factor`` > 0) a paused plant skips its timer's steps.
* Free-running, the pace is the period of the plant's own timer: at the first step after
  the pace was set (or after a pause) :meth:`hold`, in the executor's thread, has the plant
  step at ``x`` real time from then on (:meth:`Plant.repace`: the timer made again at
  dt / x, the lag behind the wall clock counted from there); 0 is the fastest the timer
  goes (its period that of the factor's highest, 1000 x: each step taken as soon as the
  executor can). The run's ``real_time_factor`` is the pace it starts at.
* Sampling: ``on_sample(plant)`` is called in the executor's thread at most ``rate`` times
  a second, and always at the step a pause holds; it must be quick (copy, never block).

In a plant process of its own (``robot-2r-sim --view --mode processes``) the view is in
another process: $ROBOT_2R_PACING (set by robot-2r-sim for the plant's process alone)
holds ``{"topic", "pace", "paused"}``, and :func:`steered` gives the plant a pacer set from
``topic``, a hidden (its name has a token starting with ``_``), latched topic on which the
view publishes ``{"pace", "paused", "steps"}`` (``steps``: single steps asked for so far):
:class:`Channel`. No topic of the run is touched: the recorder records the run's topics
only, so the bag is the same.
"""
from __future__ import annotations

import json
import math
import os
import threading
import time
from collections.abc import Callable

from robot_2r.errors import Robot2RError

__all__ = ['BEHIND', 'PACING_ENV', 'WAKE', 'Channel', 'Pacer', 'pacing_word', 'steered']

PACING_ENV = 'ROBOT_2R_PACING'

BEHIND = 0.25     # s of wall time behind the pace after which the pace counts from now
WAKE = 0.01       # s of wall time between two looks at the flags while a step is held


class Pacer:
    """Pause, single step and pace for one plant (module doc).

    Attributes:
        pace: x real time; 0 for as fast as it goes.
        paused: True while the plant is to hold (a single step still goes).
        holding: True while the plant holds a step for the pause.
        held_s: s of wall time the plant has held steps for pauses, in all.
    """

    def __init__(self, *, pace: float = 1.0, rate: float = 30.0,
                 on_sample: Callable[[object], None] | None = None):
        self.pace = float(pace)
        self.paused = False
        self.holding = False
        self.held_s = 0.0
        self._held_since = 0.0
        self.period = 1.0 / rate
        self.on_sample = on_sample
        self._credit = 0          # single steps asked for while paused
        self._anchor: tuple[float, int] | None = None   # (wall s, step) the pace counts from
        self._next_sample = 0.0
        self._plant = None
        self._wake = None
        self._lock = threading.Lock()

    def attach(self, plant) -> None:
        """Become ``plant``'s pacer (its timer wakes a held step)."""
        from rclpy.clock import Clock, ClockType
        self._plant = plant
        self._wake = plant.create_timer(WAKE, self._on_wake, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._wake.cancel()
        plant.pacer = self

    # --- from any thread -------------------------------------------------------------------
    def set_pace(self, pace: float) -> None:
        """X real time from the next step (0: as fast as it goes)."""
        self.pace = max(0.0, float(pace))
        self._anchor = None

    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        self.paused = False
        self._anchor = None

    def step_once(self) -> None:
        """Paused: take one step, then hold again; running: pause."""
        with self._lock:
            if self.paused:
                self._credit += 1
            self.paused = True

    # --- in the executor -------------------------------------------------------------------
    def _on_wake(self) -> None:
        plant = self._plant
        if not self.holding or plant is None or plant.finished:
            self._wake.cancel()
            self.holding = False
            return
        if self.paused and self._credit <= 0:
            return
        self._wake.cancel()
        self.holding = False
        self.held_s += time.monotonic() - self._held_since
        if plant.rtf == 0.0:
            plant.try_step()

    def hold(self, plant) -> bool:
        """Called by the plant before the step from t_k: True to hold it (paused), after
        sampling and, at a pace, sleeping until the step is due."""
        now = time.monotonic()
        if now >= self._next_sample:
            self._next_sample = now + self.period
            self._sample(plant)
        if self.paused:
            with self._lock:
                if self._credit <= 0:
                    if not self.holding:
                        self.holding = True
                        self._held_since = now
                        self._sample(plant)   # the state the pause holds, whatever the rate
                        if self._wake is not None:
                            self._wake.reset()
                    return True
                self._credit -= 1
            self._anchor = None
            return False
        pace = self.pace
        if plant.rtf > 0.0:   # free-running: the plant's timer paces it
            if self._anchor is None:
                self._anchor = (now, plant.k)
                plant.repace(pace)
            return False
        if pace > 0.0:
            anchor = self._anchor
            if anchor is None:
                self._anchor = anchor = (now, plant.k)
            due = anchor[0] + (plant.k - anchor[1]) * plant.settings.dt / pace
            if now - due > BEHIND:
                self._anchor = (now, plant.k)
            elif due > now:
                time.sleep(min(due - now, 0.1))
        return False

    def _sample(self, plant) -> None:
        if self.on_sample is not None:
            self.on_sample(plant)


def pacing_word(text: str, keys: tuple[str, ...]) -> dict:
    """A pacing channel's JSON (``keys`` of pace, paused, steps, topic), checked; Robot2RError
    (one line) when it is not one."""
    try:
        word = json.loads(text)
        out = {key: word[key] for key in keys}
    except (ValueError, TypeError, KeyError):
        raise Robot2RError(f'{PACING_ENV}: not a pacing word with {", ".join(keys)}: {text[:80]!r}') from None
    pace = out.get('pace', 0.0)
    if isinstance(pace, bool) or not isinstance(pace, (int, float)) or not 0.0 <= pace <= 1000.0 \
            or math.isnan(pace):
        raise Robot2RError(f'{PACING_ENV}: pace must be 0 to 1000 x real time, got {pace!r}')
    if not isinstance(out.get('paused', False), bool) or not isinstance(out.get('topic', ''), str) \
            or not isinstance(out.get('steps', 0), int):
        raise Robot2RError(f'{PACING_ENV}: paused a bool, steps a whole number, topic a name: {text[:80]!r}')
    return out


class Channel:
    """A plant's pacer set from the view in another process (module doc): made from the
    start word (``topic``, ``pace``, ``paused``), then each word on ``topic`` applied."""

    def __init__(self, plant, start: dict):
        from std_msgs.msg import String

        from robot_2r.topics import LATCHED_QOS
        self.plant = plant
        self.pacer = Pacer(pace=start['pace'])
        self.pacer.paused = start['paused']
        self.pacer.attach(plant)
        self.steps = 0
        plant.create_subscription(String, start['topic'], self.on_word, LATCHED_QOS)

    def on_word(self, msg) -> None:
        """Apply one word: new single steps, the pace, pause or resume (in that order, as
        the view's own pacer took them)."""
        try:
            word = pacing_word(msg.data, ('pace', 'paused', 'steps'))
        except Robot2RError as err:
            self.plant.get_logger().warning(f'pacing word dropped: {err}')
            return
        pacer = self.pacer
        for _ in range(min(max(0, word['steps'] - self.steps), 1000)):
            pacer.step_once()
        self.steps = max(self.steps, word['steps'])
        if float(word['pace']) != pacer.pace:
            pacer.set_pace(word['pace'])
        if word['paused'] and not pacer.paused:
            pacer.pause()
        elif not word['paused'] and pacer.paused:
            pacer.resume()


def steered(plant_class):
    """``plant_class``, or, with $ROBOT_2R_PACING set, a subclass whose plant is paced by a
    :class:`Channel` (module doc); a bad word there fails the plant's start in one line."""
    text = os.environ.get(PACING_ENV)
    if not text:
        return plant_class

    class Steered(plant_class):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.channel = Channel(self, pacing_word(text, ('topic', 'pace', 'paused')))
    Steered.__name__ = Steered.__qualname__ = plant_class.__name__
    return Steered
